"""A faster update for sb3-contrib's RecurrentPPO: the same forward passes, the same training to float rounding.

sb3-contrib's update cuts each minibatch into sequences (at the episode starts and where the data changes
env), pads every sequence to the longest one and runs the LSTMs and the heads on the padded batch; when any
sequence holds an episode start it steps the LSTM one time step at a time over all of them (one small LSTM
call per step, forward and backward), and a minibatch nearly always holds one. Two changes, each exact up to
float rounding:

- **Whole sequences** (:meth:`SequenceLstmPolicy._process_sequence`): the rollout buffer cuts the sequences
  at the episode starts, so a start is only ever a sequence's first step; the policy resets those sequences'
  initial states first (the same product by 1 − start that the step-by-step loop makes) and then runs every
  sequence through the LSTM in one call. The update of one 4096-step rollout of
  ``conf/algo/recurrent_ppo.yaml`` took 1.37 s instead of 8.1 s on one thread (BENCHMARKS.md).
- **Heads on the real steps only** (:class:`PackedRolloutBuffer` and :meth:`SequenceLstmPolicy.evaluate_actions`):
  a third of a padded minibatch can be padding early in training (1.51 padded steps per real one on
  ``urban5`` with ``conf/algo/recurrent_ppo.yaml``, where short episodes cut many sequences). The buffer
  builds the same padded minibatch in one vectorised copy per field and marks the padded steps
  (``episode_starts`` is :data:`PAD` there instead of 0, a value only the update reads); the policy runs the
  MLP heads and the distribution on the real steps only and returns 0 at the padded ones, which the loss
  masks. The update of a rollout is 6 % faster (1.52 s against 1.62 s, medians of 5 on one thread, Intel
  Xeon). The LSTMs still run on the padding: run in groups of similar length, each padded to its own
  longest, they were no faster, as one LSTM call costs about 0.6 ms forward and backward whatever its size
  (about 100 sequence-steps of hidden 128), and a step's cost is compute-bound.

The outputs agree to float rounding (the example below: bit for bit on the Intel Xeon it was written on, in
the last bits apart on an AMD EPYC, whose AVX2 kernels block a long call differently from short ones); the
weights' gradients sum the time steps in another order, so training agrees to float rounding
(``tests/agents/test_recurrent.py``). :func:`uavexp.agents.learned.sequence_lstm` gives a model's policy and
buffer these classes; a saved model names sb3-contrib's classes, as before.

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

from typing import Any

import numpy as np
import torch as th
from sb3_contrib.common.recurrent.buffers import RecurrentRolloutBuffer
from sb3_contrib.common.recurrent.policies import RecurrentActorCriticPolicy
from sb3_contrib.common.recurrent.type_aliases import RecurrentRolloutBufferSamples, RNNStates
from stable_baselines3.common.distributions import CategoricalDistribution

from uavexp.agents.categorical import categorical_terms

PAD = -1.0
"""``episode_starts`` of a padded step in :class:`PackedRolloutBuffer`'s minibatches (sb3-contrib pads with 0,
which reads as "no start"); any value below 0 marks padding."""


class PackedRolloutBuffer(RecurrentRolloutBuffer):
    """sb3-contrib's ``RecurrentRolloutBuffer`` whose minibatches are built by one vectorised copy per field
    (sb3-contrib's ``pad`` makes a tensor per sequence) and whose padded steps have ``episode_starts`` =
    :data:`PAD`: every other field is the same as sb3-contrib's, value for value."""

    def _get_samples(  # type: ignore[override]  # sb3-contrib's signature, not SB3's
        self, batch_inds: np.ndarray, env_change: np.ndarray, env: Any = None
    ) -> Any:
        if env is not None:
            return super()._get_samples(batch_inds, env_change, env)
        first = np.logical_or(self.episode_starts[batch_inds], env_change[batch_inds]).reshape(-1)
        first[0] = True
        starts = np.flatnonzero(first)
        lengths = np.diff(np.append(starts, len(batch_inds)))
        n_seq, longest = len(starts), int(lengths.max())
        seq = np.cumsum(first) - 1
        where = seq * longest + (np.arange(len(batch_inds)) - starts[seq])  # each step's place in the padding
        self.seq_start_indices = starts  # type: ignore[assignment]  # sb3-contrib declares it None

        def padded(array: np.ndarray, fill: float = 0.0) -> th.Tensor:
            part = array[batch_inds]
            out = np.full((n_seq * longest, *part.shape[1:]), fill, dtype=part.dtype)
            out[where] = part
            return th.as_tensor(out, device=self.device)

        def states(hidden: np.ndarray, cell: np.ndarray) -> tuple[th.Tensor, th.Tensor]:
            return tuple(  # type: ignore[return-value]
                self.to_torch(a[batch_inds][starts].swapaxes(0, 1)).contiguous() for a in (hidden, cell)
            )

        return RecurrentRolloutBufferSamples(
            observations=padded(self.observations).reshape((n_seq * longest, *self.obs_shape)),
            actions=padded(self.actions).reshape((n_seq * longest, *self.actions.shape[1:])),
            old_values=padded(self.values).reshape(-1),
            old_log_prob=padded(self.log_probs).reshape(-1),
            advantages=padded(self.advantages).reshape(-1),
            returns=padded(self.returns).reshape(-1),
            lstm_states=RNNStates(
                states(self.hidden_states_pi, self.cell_states_pi), states(self.hidden_states_vf, self.cell_states_vf)
            ),
            episode_starts=padded(self.episode_starts, PAD).reshape(-1),
            mask=padded(np.ones_like(self.returns)).reshape(-1),
        )


class SequenceLstmPolicy(RecurrentActorCriticPolicy):
    """sb3-contrib's ``RecurrentActorCriticPolicy`` (``MlpLstmPolicy``) whose LSTM runs a whole sequence in
    one call when the only episode starts are at the sequences' first steps (every update minibatch), and
    whose update skips the padding :class:`PackedRolloutBuffer` marks; otherwise, and in the rollouts
    (sequences of one step), sb3-contrib's own pass."""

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

    def evaluate_actions(  # type: ignore[override]  # sb3-contrib's signature, not SB3's
        self, obs: th.Tensor, actions: th.Tensor, lstm_states: RNNStates, episode_starts: th.Tensor
    ) -> tuple[th.Tensor, th.Tensor, th.Tensor]:
        """sb3-contrib's values, log-probabilities and entropies, 0 at the padded steps (which the loss masks)."""
        n_seq = lstm_states.pi[0].shape[1]
        real = episode_starts >= 0
        by_seq = episode_starts.reshape(n_seq, -1)
        if bool(real.all()) or bool((by_seq[:, 1:] > 0).any()):  # no padding marked, or starts inside sequences
            return super().evaluate_actions(obs, actions, lstm_states, episode_starts.clamp(min=0.0))
        starts = by_seq.clamp(min=0.0).reshape(-1)

        def run(features: th.Tensor, states: tuple[th.Tensor, ...], lstm: th.nn.LSTM) -> th.Tensor:
            return self._process_sequence(features, (states[0], states[1]), starts, lstm)[0][real]

        features: Any = self.extract_features(obs)
        pi_features, vf_features = (features, features) if self.share_features_extractor else features
        latent_pi = run(pi_features, lstm_states.pi, self.lstm_actor)
        if self.lstm_critic is not None:
            latent_vf = run(vf_features, lstm_states.vf, self.lstm_critic)
        elif self.shared_lstm:
            latent_vf = latent_pi.detach()
        else:
            assert self.critic is not None  # sb3-contrib's critic network when the critic has no LSTM
            latent_vf = self.critic(vf_features[real])
        latent_pi = self.mlp_extractor.forward_actor(latent_pi)
        values = self.value_net(self.mlp_extractor.forward_critic(latent_vf))

        def full(part: th.Tensor) -> th.Tensor:
            return part.new_zeros((real.shape[0], *part.shape[1:])).index_put((real,), part)

        if isinstance(self.action_dist, CategoricalDistribution):  # the distribution's own calls, without it
            logits = self.action_net(latent_pi)
            if not bool(th.isnan(logits).any()):  # torch's Categorical refuses these: let it raise its error
                log_prob, entropy = categorical_terms(logits, actions[real])
                return full(values), full(log_prob), full(entropy)
        distribution = self._get_action_dist_from_latent(latent_pi)
        entropy = distribution.entropy()
        return full(values), full(distribution.log_prob(actions[real])), full(entropy)  # type: ignore[arg-type]
