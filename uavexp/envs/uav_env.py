"""The single-world Gymnasium environment: a batch of one over the simulation core.

Example:
    >>> import gymnasium as gym
    >>> import uavexp  # registers the env
    >>> env = gym.make("uavexp/UAVNav-v0", n_obstacles=10)
    >>> obs, info = env.reset(seed=0)
    >>> obs.shape, info["task"] in ("target", "charge")
    ((25,), True)
    >>> obs, reward, terminated, truncated, info = env.step(6)  # hover
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from uavexp.sim.config import SimConfig, make_config
from uavexp.sim.core import N_ACTIONS, BatchSim
from uavexp.sim.world import parse_scenario


def make_spaces(sim: BatchSim) -> tuple[spaces.Box, spaces.Discrete]:
    """Observation and action spaces of one world of ``sim``."""
    low, high = sim.observation_bounds()
    return spaces.Box(low=low, high=high, dtype=np.float32), spaces.Discrete(N_ACTIONS)


class UAVNavEnv(gym.Env[np.ndarray, np.int64]):
    """Energy-aware UAV navigation to a target with an optional charging detour.

    A rotary-wing UAV flies on a lattice of 10 m strides through a city of box-shaped buildings
    (``world.n_obstacles``, 5 by default) to a target, with a battery drained by a rotor power model; a task
    flag says whether it should first fly to the charging station (CS). docs/model.md is the model in full.

    ## Action Space

    ``Discrete(7)``, one stride of ``world.speed_mps`` x ``world.dt_s`` (10 m) per step, clipped to the
    airspace: ``0`` up (+z), ``1`` down (−z), ``2`` forward (+x), ``3`` backward (−x), ``4`` left (+y),
    ``5`` right (−y), ``6`` hover (``uavexp.sim.core.MOVES``, ``ACTION_NAMES``).

    ## Observation Space

    ``Box(float32)`` of the blocks of :func:`uavexp.sim.observation.observation_layout`, by
    ``world.observation`` (its bounds: :func:`~uavexp.sim.observation.observation_bounds`):

    - ``sensors`` (``world.n_rays``, 16): horizontal range readings / ``world.r_fov_m``, in [0, 1];
    - ``target_rel``, ``cs_rel`` (3 each): the target's and the CS's offsets / ``world.size_m``;
    - ``battery``, ``task``, ``altitude`` (1 each; not with ``"paper"``): charge / capacity, 1 when the task
      is the target (0: charge first), altitude / ``world.h_max_m``;
    - ``goal_near`` (3; ``"extended"`` and the lookahead's): the current goal's offset at
      ``world.near_field_m`` scale, clipped to [−1, 1];
    - ``goal_next``, ``blocked_next`` (6 each; ``"lookahead"``, ``"guided"``, ``"memory"``, ``"hinted"``): per
      move action, how far outside the goal sphere it would end (in strides, clipped) and whether its segment
      touches a box;
    - ``path_next`` (6; ``"guided"``, which reads the map): per move, −1 / 0 / +1 as it shortens / keeps /
      lengthens the shortest lattice path to the current goal;
    - ``visited_next`` (6; ``"memory"``, ``"hinted"``, no map): per move, how often the UAV was where it
      would end in its last ``world.memory_steps`` positions, up to 3 visits, over 3.
    - ``hint_next`` (6; ``"hinted"``, no map): the climb-and-cruise heuristic's move on this observation,
      one-hot (all zeros when it hovers).

    Sizes: ``"default"`` 25, ``"paper"`` 22, ``"extended"`` 28, ``"lookahead"`` 40, ``"guided"`` 46,
    ``"memory"`` 46, ``"hinted"`` 52.

    The actions and the sizes above, as the code has them:

    >>> from uavexp.sim.core import ACTION_NAMES
    >>> from uavexp.sim.observation import observation_layout
    >>> dict(enumerate(ACTION_NAMES))
    {0: 'up', 1: 'down', 2: 'forward', 3: 'backward', 4: 'left', 5: 'right', 6: 'hover'}
    >>> from uavexp.sim.config import OBSERVATIONS
    >>> [sum(n for _, n in observation_layout(name, 16)) for name in OBSERVATIONS]
    [25, 22, 28, 40, 46, 46, 52]
    >>> import gymnasium as gym
    >>> env = gym.make("uavexp/UAVNav-v0", observation="guided")
    >>> env.observation_space.shape, env.action_space
    ((46,), Discrete(7))

    ## Rewards

    A weighted sum of named terms (:mod:`uavexp.sim.reward`, ``reward.terms``). The default is the paper's
    eq. (10), ``conf/reward/paper.yaml``: −0.025 x the distance to the current goal (m) plus the sum of
    (reading − r_FOV) over the sensors while flying, −100 on a collision step. ``uavexp-train`` uses
    ``reward=shaped_charge`` (``conf/reward/``).

    ## Starting State

    Each reset draws a world (``reset(seed=...)`` makes it reproducible): the boxes, a start, a target and
    the CS outside every box (``world.layout`` and the world family's fields), and a battery uniform between
    what the flight to the CS needs and full. ``reset(options={"scenario": {...}})`` starts from an explicit
    scenario instead (:func:`uavexp.sim.world.parse_scenario`; ``env.scenario`` is the current one).

    ## Episode End

    Terminated on success (within ``world.goal_radius_m``, 10 m, of the target without a collision),
    collision (the move's segment touches a box) or low battery (empty outside the CS radius); truncated at
    the step limit (``world.max_steps``, default enough steps for three map diagonals: 427), outcome
    ``"stuck"``. The endings exclude each other; ``info["outcome"]`` names the one that happened (None while
    flying).

    ## Info

    ``outcome``, ``battery`` (fraction), ``energy_used_j``, ``distance_m`` (L1 length flown), ``task``
    (``"target"`` or ``"charge"``), ``charges`` (arrivals at a CS), ``position`` and ``wind`` (3 floats each).

    ## Arguments

    Any world, energy, reward and selector setting as a keyword (:func:`uavexp.sim.config.make_config`,
    e.g. ``n_obstacles=10``, ``observation="lookahead"``, ``battery_preset="lipo4s"``, ``reward="shaped"``),
    or ``config=`` a :class:`SimConfig` or a mapping of groups; ``render_mode="rgb_array"`` draws the top
    view. ``gym.make_vec("uavexp/UAVNav-v0", num_envs=64, vectorization_mode="vector_entry_point")`` steps
    64 worlds in one call (:class:`uavexp.envs.vector_env.UAVNavVectorEnv`).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, config: SimConfig | dict | None = None, render_mode: str | None = None, **kwargs: Any):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"invalid render_mode={render_mode!r}: valid values are None, 'rgb_array'")
        self.config = make_config(config, **kwargs)
        self.sim = BatchSim(self.config, num_worlds=1)
        self.observation_space, self.action_space = make_spaces(self.sim)
        self.render_mode = render_mode
        self._path: list[np.ndarray] = []

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        scenario = None
        if options:
            unknown = set(options) - {"scenario"}
            if unknown:
                raise ValueError(f"invalid reset option(s) {sorted(unknown)}: the valid option is 'scenario'")
            if options.get("scenario") is not None:
                scenario = parse_scenario(options["scenario"], self.config.world)
        obs = self.sim.reset_worlds([0], rngs=[self.np_random], scenarios=[scenario])
        self._path = [self.sim.pos[0].copy()]
        return obs[0], self.sim.info(0)

    @property
    def scenario(self) -> dict[str, Any]:
        """The current episode's scenario as it began, as the dict ``reset(options={"scenario": ...})`` takes.

        Its battery is the one drawn at the reset, its boxes, velocities and wind those of the first step, so
        resetting to it replays the episode (:meth:`uavexp.sim.world.Scenario.to_dict`).
        """
        return self.sim.initial_scenario(0).to_dict()

    def step(self, action):
        res = self.sim.step(np.asarray(action).reshape(1))
        self._path.append(self.sim.pos[0].copy())
        return (
            res.obs[0],
            float(res.reward[0]),
            bool(res.terminated[0]),
            bool(res.truncated[0]),
            self.sim.info(0),
        )

    def action_masks(self) -> np.ndarray:
        """(7,) bool: the moves allowed now, for MaskablePPO (sb3-contrib's ``get_action_masks(env)``): those whose
        box-touch bit is clear, and hover (:meth:`uavexp.sim.core.BatchSim.action_masks`); no map."""
        return self.sim.action_masks()[0]

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        from uavexp.envs.render import render_top_view

        return render_top_view(self.sim, 0, np.array(self._path))
