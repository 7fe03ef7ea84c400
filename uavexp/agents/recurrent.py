"""A faster update for sb3-contrib's RecurrentPPO: the same forward passes, the same training to float rounding.

sb3-contrib resets the LSTM state where an episode starts. In the update, when any sequence of a minibatch
holds a start, ``RecurrentActorCriticPolicy._process_sequence`` steps the LSTM one time step at a time over
all the sequences (one small LSTM call per step, forward and backward), and a minibatch nearly always holds
one. Its rollout buffer cuts the sequences at the episode starts, so a start is only ever a sequence's first
step: :class:`SequenceLstmPolicy` resets those sequences' initial states first (the same product by
1 − start that the step-by-step loop makes) and then runs every sequence through the LSTM in one call. The
outputs are the same to float rounding (the example below; bit for bit on the Intel Xeon it was written on,
in the last bits apart on an AMD EPYC, whose AVX2 kernels block the one long call differently from the short
ones); the weights' gradients sum the time steps in another order, so training agrees to float rounding
(3e-8 after three updates, ``tests/agents/test_learned.py``).
The update of one 4096-step rollout of ``conf/algo/recurrent_ppo.yaml`` takes 1.37 s instead of 8.1 s on
one thread, and training runs 3.9x as many env steps per second (``uavexp-bench train algo=recurrent_ppo``,
BENCHMARKS.md). :func:`uavexp.agents.learned.sequence_lstm`
gives a model's policy this class; a saved model names sb3-contrib's class, as before.

Example:
    >>> import torch as th
    >>> lstm = th.nn.LSTM(3, 4)
    >>> x, starts = th.randn(2 * 5, 3), th.zeros(2 * 5)  # 2 sequences of 5 steps (sequence-major)
    >>> starts[0] = starts[5] = 1.0                       # each begins an episode
    >>> state = (th.randn(1, 2, 4), th.randn(1, 2, 4))
    >>> fast, _ = SequenceLstmPolicy._process_sequence(x, state, starts, lstm)
    >>> slow, _ = RecurrentActorCriticPolicy._process_sequence(x, state, starts, lstm)
    >>> bool(th.allclose(fast, slow, rtol=0, atol=1e-6))
    True
"""

from __future__ import annotations

import torch as th
from sb3_contrib.common.recurrent.policies import RecurrentActorCriticPolicy


class SequenceLstmPolicy(RecurrentActorCriticPolicy):
    """sb3-contrib's ``RecurrentActorCriticPolicy`` (``MlpLstmPolicy``) whose LSTM runs a whole sequence in
    one call when the only episode starts are at the sequences' first steps (every update minibatch);
    otherwise, and in the rollouts (sequences of one step), sb3-contrib's own pass."""

    @staticmethod
    def _process_sequence(
        features: th.Tensor,
        lstm_states: tuple[th.Tensor, th.Tensor],
        episode_starts: th.Tensor,
        lstm: th.nn.LSTM,
    ) -> tuple[th.Tensor, th.Tensor]:
        n_seq = lstm_states[0].shape[1]
        starts = episode_starts.reshape((n_seq, -1)).swapaxes(0, 1)  # (time, sequence), as sb3-contrib's
        if starts.shape[0] > 1 and th.all(starts[1:] == 0.0):
            keep = (1.0 - starts[0]).view(1, n_seq, 1)
            lstm_states = (keep * lstm_states[0], keep * lstm_states[1])
            episode_starts = th.zeros_like(episode_starts)
        return RecurrentActorCriticPolicy._process_sequence(features, lstm_states, episode_starts, lstm)
