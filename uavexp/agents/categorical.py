"""A categorical policy head's log-probabilities and entropies without ``torch.distributions.Categorical``:
the same torch calls in the same order (so the same numbers), without the object's argument checks, which cost
as much as a small network's arithmetic. PPO's fast path (:mod:`uavexp.agents.learned`) and RecurrentPPO's
update (:mod:`uavexp.agents.recurrent`) use it.
"""

from __future__ import annotations

from typing import Any


def categorical_terms(logits: Any, actions: Any) -> tuple[Any, Any]:
    """The log-probabilities of ``actions`` and the entropies of ``torch.distributions.Categorical(logits=...)``
    by its own torch calls in its order (the same numbers), without the distribution object, whose argument
    checks cost as much as a small network's arithmetic.

    >>> import torch as th
    >>> logits, actions = th.tensor([[0.5, -1.0, 2.0]]), th.tensor([2])
    >>> d = th.distributions.Categorical(logits=logits)
    >>> log_prob, entropy = categorical_terms(logits, actions)
    >>> bool(th.equal(log_prob, d.log_prob(actions)) and th.equal(entropy, d.entropy()))
    True
    """
    import torch as th
    import torch.nn.functional as F

    # Categorical(logits=...): normalise; log_prob gathers; entropy = -sum(clamp(logits) * softmax(logits)).
    logits = logits - logits.logsumexp(dim=-1, keepdim=True)
    log_prob = logits.gather(-1, actions.long().unsqueeze(-1)).squeeze(-1)
    p_log_p = th.clamp(logits, min=th.finfo(logits.dtype).min) * F.softmax(logits, dim=-1)
    return log_prob, -p_log_p.sum(-1)
