"""The simulation core: B worlds stepped together in numpy; their state, the dynamics and the step order.

One step, in order (docs/model.md, 'One step, in order'): moving boxes move
(reflecting off the airspace's sides) → drain the action's energy (clamped at
0; with wind, at the action's airspeed in the step's gust) → move, clipped to the airspace → collision of the move's
segment → success within the goal radius of the target → low battery (empty
and not at a CS) → charging at any CS → task selector with its latch →
step limit (truncation, outcome "stuck").

The observation (layout, bounds, sensors, the lookahead) lives in
:mod:`uavexp.sim.observation`, the task selector (eq. 9, the planner, the
latch) in :mod:`uavexp.sim.selector`; :class:`BatchSim` holds the state and
calls them in this order.

Each world has its own random generator, so world i of a batch seeded
``s + i`` evolves exactly like a single world seeded ``s + i``.

Example:
    >>> import numpy as np
    >>> from uavexp.sim.config import make_config
    >>> sim = BatchSim(make_config(n_obstacles=5), num_worlds=4)
    >>> obs = sim.reset_worlds(range(4), rngs=[np.random.default_rng(i) for i in range(4)])
    >>> obs.shape
    (4, 25)
    >>> res = sim.step(np.full(4, HOVER))
    >>> res.obs.shape, res.reward.shape
    ((4, 25), (4,))
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any, cast

import numpy as np

from uavexp.sim.config import SimConfig
from uavexp.sim.energy import EnergyModel
from uavexp.sim.geometry import PAD_HEIGHT, move_boxes, segment_hits_boxes
from uavexp.sim.observation import ObservationModel, observation_layout
from uavexp.sim.paths import GoalDistances
from uavexp.sim.queries import SimQueries
from uavexp.sim.reward import RewardFunction, StepEvents
from uavexp.sim.selector import TaskSelector
from uavexp.sim.world import Scenario, sample_scenario

# observation_layout is re-exported: it was defined here before the observation had its own module.
__all__ = [
    "ACTION_NAMES",
    "COLLISION",
    "HOVER",
    "LOW_BATTERY",
    "MOVES",
    "N_ACTIONS",
    "OUTCOMES",
    "RUNNING",
    "STUCK",
    "SUCCESS",
    "UP",
    "BatchSim",
    "StepResult",
    "observation_layout",
]

#: Action index -> unit move: 0 up (+z), 1 down (−z), 2 forward (+x), 3 backward (−x),
#: 4 left (+y), 5 right (−y), 6 hover.
MOVES = np.array([[0, 0, 1], [0, 0, -1], [1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 0]], dtype=float)
ACTION_NAMES = ("up", "down", "forward", "backward", "left", "right", "hover")
UP, HOVER = 0, 6
N_ACTIONS = len(MOVES)

#: Outcome codes: index into this tuple.
OUTCOMES = (None, "success", "collision", "low_battery", "stuck")
RUNNING, SUCCESS, COLLISION, LOW_BATTERY, STUCK = range(5)
#: The keys of every step's ``info`` (the public contract; :meth:`BatchSim.batch_info`).
INFO_KEYS = ("outcome", "battery", "energy_used_j", "distance_m", "task", "charges", "position", "wind")
_OUTCOME_NAMES = np.array(OUTCOMES, dtype=object)
_TASK_NAMES = np.array(["charge", "target"], dtype=object)


def _python(value: object) -> object:
    """A numpy scalar or row as a Python scalar or list; anything else (a str, None) as it is."""
    return value.tolist() if isinstance(value, (np.ndarray, np.generic)) else value


@dataclass
class StepResult:
    """The outcome of one batched step; ``outcome`` holds codes into :data:`OUTCOMES`."""

    obs: np.ndarray
    reward: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    outcome: np.ndarray


def _norm(v: np.ndarray) -> np.ndarray:
    """Row norms of (B, 3); cheaper than np.linalg.norm at small B."""
    return np.sqrt(np.einsum("ij,ij->i", v, v))


class BatchSim(SimQueries):
    """State and dynamics of ``num_worlds`` independent worlds."""

    def __init__(self, config: SimConfig, num_worlds: int) -> None:
        if isinstance(num_worlds, bool) or not isinstance(num_worlds, (int, np.integer)) or num_worlds < 1:
            raise ValueError(f"invalid num_worlds={num_worlds!r}: must be an integer >= 1")
        self.config = config
        w = config.world
        self.world = w
        self.num_worlds = b = int(num_worlds)
        self.energy = EnergyModel.from_config(config.energy, w.speed_mps, w.dt_s)
        self.reward_fn = RewardFunction(config.reward)
        self.max_steps = w.episode_steps
        self.low = np.array([0.0, 0.0, w.h_min_m])
        self.high = np.array([w.size_m, w.size_m, w.h_max_m])
        # Per-action tables: move vector (stride included) and energy.
        self._moves = MOVES * w.stride_m
        self._drain = np.where(np.arange(N_ACTIONS) == HOVER, self.energy.hover_energy_j, self.energy.move_energy_j)
        self._drain[UP] += self.energy.climb_extra_w * self.energy.dt_s
        #: Per world: its wind (B, 3) and its action energies (B, A), used when any world has a wind.
        self.wind = np.zeros((b, 3))
        self._drains = np.tile(self._drain, (b, 1))
        self._windy = False
        #: Per world and step: the gusts on its wind (B, T, 3); T = 0 until a world has gusts.
        self._gusts = np.zeros((b, 0, 3))
        #: The observation, its lookahead on the dynamics' move table and airspace.
        self.observer = ObservationModel(w, self.energy.capacity_j, self._moves, self.low, self.high)
        self.layout = self.observer.layout
        self.obs_dim = self.observer.dim
        self.directions = self.observer.directions
        self.selector = TaskSelector(config.selector, w, self.energy)
        self._no_los = self.selector.planner or self.selector.reach  # rules that need no line of sight

        #: (5, N, B) column layout of :mod:`uavexp.sim.geometry`.
        self.boxes = np.zeros((5, w.n_obstacles, b))
        self.boxes[4] = PAD_HEIGHT
        #: (2, N, B) horizontal velocities of the boxes, used when any box of any world moves.
        self.box_vel = np.zeros((2, w.n_obstacles, b))
        self._moving = False
        self.pos = np.zeros((b, 3))
        self.target = np.zeros((b, 3))
        #: Every world's charging stations (B, K, 3; a world with fewer repeats its first) and the charge
        #: goal among them, ``cs`` (B, 3): the station the selector chose (:meth:`TaskSelector.choose_station`).
        self.stations = np.zeros((b, w.n_charging_stations, 3))
        self.cs = np.zeros((b, 3))
        self.battery_j = np.zeros(b)
        self.energy_used_j = np.zeros(b)
        self.distance_m = np.zeros(b)
        self.steps = np.zeros(b, dtype=np.int64)
        self.charges = np.zeros(b, dtype=np.int64)
        self.task_target = np.ones(b, dtype=bool)
        self.in_cs = np.zeros(b, dtype=bool)
        self.outcome = np.zeros(b, dtype=np.int8)
        #: Each world's episode as it began: its scenario and initial battery (fraction), for ``scenario``.
        self.initial: list[Scenario | None] = [None] * b
        self.initial_battery = np.zeros(b)
        self.rngs: list[np.random.Generator | None] = [None] * b
        #: Per-world obstacle counts of sampled worlds (None: every world has ``world.n_obstacles``).
        self.obstacle_counts: np.ndarray | None = None
        #: Distance to the current task's goal, for the progress term.
        self._d_goal = np.zeros(b)
        terms = self.reward_fn.weights
        geodesic = config.reward.goal_distance == "geodesic" and ("progress" in terms or "distance" in terms)
        #: Shortest lattice paths to each world's goals (the guided observation, the geodesic reward), and the
        #: same where the reward's distance and progress terms measure along them.
        self._paths = GoalDistances(b, w) if geodesic or self.observer.guided else None
        self._geodesic = self._paths if geodesic else None
        #: The lookahead observation's box-touch bits of every action (hover too) at the positions in
        #: ``_touch_pos``, for ``_touch_boxes``: the next step's collision test is the bit of its action.
        self._touch = np.zeros((b, N_ACTIONS), dtype=bool)
        self._touch_pos = np.full((b, 3), np.nan)
        self._touch_boxes: np.ndarray | None = None
        #: The memory observation's track: each world's last positions (B, K, 3), NaN where not flown yet;
        #: position j of an episode in row j mod K (K = 0 without that observation).
        self._trail = np.full((b, self.observer.memory_steps, 3), np.nan)
        self._rows = np.arange(b)

    # ----------------------------------------------------------------- bounds
    def observation_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Low and high bounds (float32) of every observation entry."""
        return self.observer.bounds()

    # ------------------------------------------------------------------ reset
    def _fit_obstacles(self, n: int) -> None:
        if n > self.boxes.shape[1]:
            grown = np.zeros((5, n, self.num_worlds))
            grown[4] = PAD_HEIGHT
            grown[:, : self.boxes.shape[1]] = self.boxes
            self.boxes = grown
            vel = np.zeros((2, n, self.num_worlds))
            vel[:, : self.box_vel.shape[1]] = self.box_vel
            self.box_vel = vel

    def _fit_stations(self, k: int) -> None:
        if k > self.stations.shape[1]:
            grown = np.repeat(self.stations[:, :1], k, axis=1)
            grown[:, : self.stations.shape[1]] = self.stations
            self.stations = grown

    def reset_worlds(
        self,
        idx: Iterable[int],
        rngs: Sequence[np.random.Generator] | None = None,
        scenarios: Sequence[Scenario | None] | None = None,
    ) -> np.ndarray:
        """Start new episodes in worlds ``idx``; returns their observations.

        ``rngs`` replaces those worlds' generators (seeding); otherwise each
        world keeps drawing from its own. ``scenarios`` places explicit worlds
        (None entries are sampled).
        """
        idx = np.asarray(list(idx), dtype=np.int64)
        for k, i in enumerate(idx):
            if rngs is not None:
                self.rngs[i] = rngs[k]
            rng = self.rngs[i]
            if rng is None:
                rng = self.rngs[i] = np.random.default_rng()
            scenario = scenarios[k] if scenarios is not None else None
            if scenario is None:
                n = None if self.obstacle_counts is None else int(self.obstacle_counts[i])
                scenario = sample_scenario(rng, self.world, n)
            boxes = scenario.boxes
            self._fit_obstacles(len(boxes))
            self.boxes[:, :, i] = 0.0
            self.boxes[4, :, i] = PAD_HEIGHT
            self.boxes[:, : len(boxes), i] = boxes.T
            vel = scenario.obstacle_velocities
            if vel is not None or self._moving:
                self.box_vel[:, :, i] = 0.0
                if vel is not None:
                    self.box_vel[:, : len(vel), i] = vel.T
                    self._moving = self._moving or bool(np.any(vel != 0))
            self.pos[i] = scenario.start
            self.target[i] = scenario.target
            stations = scenario.charging_stations
            k = len(stations)
            self._fit_stations(k)
            self.stations[i] = self.cs[i] = stations[0]  # a world with fewer repeats its first
            if k > 1:
                self.stations[i, :k] = stations
            wind = scenario.wind
            if wind is not None or self._windy:
                self.wind[i] = 0.0 if wind is None else wind
                self._drains[i] = self._drain if wind is None else self.energy.action_energy_j(wind[None], MOVES, UP)[0]
                self._windy = self._windy or bool(wind is not None and np.any(wind != 0))
            if scenario.wind_gusts is not None or self._gusts.shape[1]:
                if not self._gusts.shape[1]:
                    self._gusts = np.zeros((self.num_worlds, self.max_steps, 3))
                gusts = scenario.wind_gusts
                self._gusts[i] = 0.0 if gusts is None else gusts.sequence(self.max_steps, self.world.dt_s)
            cap = self.energy.capacity_j
            if scenario.battery is None:
                # b_min solves d_b(b_min) = d_CS (Sec. III-C), to the nearest station; at most a full battery.
                d_cs = float(np.linalg.norm(scenario.start - stations[0]))
                if k > 1:
                    d_cs = min(float(np.linalg.norm(scenario.start - c)) for c in stations)
                b_min = min(float(self.energy.energy_for_distance_j(d_cs)), cap)
                self.battery_j[i] = rng.uniform(b_min, cap)
            else:
                self.battery_j[i] = scenario.battery * cap
            self.initial[i] = scenario
            self.initial_battery[i] = self.battery_j[i] / cap
        self.energy_used_j[idx] = 0.0
        self.distance_m[idx] = 0.0
        self.steps[idx] = 0
        self.charges[idx] = 0
        self.outcome[idx] = RUNNING
        if self.stations.shape[1] > 1:
            self.cs[idx] = self.stations[
                idx, self.selector.choose_station(self.pos[idx], self.stations[idx], self.boxes[:, :, idx])
            ]
        self.in_cs[idx] = self._at_station(self.pos[idx], idx)
        self.task_target[idx] = task = self.selector.start(
            self.pos[idx], self.target[idx], self.cs[idx], self.boxes[:, :, idx], self.battery_j[idx], self.wind[idx]
        )
        if self._trail.shape[1]:
            self._trail[idx] = np.nan
            self._trail[idx, 0] = self.pos[idx]
        if self._paths is not None:
            for i in idx:
                self._paths.reset(int(i), self.pos[i], self.boxes[:, :, i : i + 1], self.target[i], self.cs[i])
        if self._geodesic is not None:
            self._d_goal[idx] = self._geodesic(self.pos[idx], task, idx)
        else:
            goal = np.where(task[:, None], self.target[idx], self.cs[idx])
            self._d_goal[idx] = _norm(goal - self.pos[idx])
        return self._observe(idx, *self._sense(idx))

    def _at_station(self, pos: np.ndarray, sel: np.ndarray | slice) -> np.ndarray:
        """Whether each position of worlds ``sel`` is within the goal radius of one of its stations."""
        radius = self.world.goal_radius_m
        if self.stations.shape[1] == 1:
            return _norm(self.cs[sel] - pos) <= radius
        off = self.stations[sel] - pos[:, None, :]
        return (np.einsum("bkj,bkj->bk", off, off) <= radius * radius).any(axis=1)

    #: Per-world state, first axis the world (boxes and their velocities: the last axis).
    _WORLD_ARRAYS = (
        "pos", "target", "cs", "stations", "battery_j", "energy_used_j", "distance_m", "steps", "charges",
        "task_target", "in_cs", "outcome", "_d_goal", "_touch", "_touch_pos", "wind", "_drains",
        "initial_battery", "_gusts", "_trail",
    )  # fmt: skip

    def keep_worlds(self, idx: Sequence[int] | np.ndarray) -> None:
        """Keep only worlds ``idx``, renumbered 0, 1, ... in that order, each in the state it is in.

        A world evolves the same whatever the batch (its own generator, elementwise arithmetic), so a
        batch whose other worlds are done can shrink and step only the ones still flying.
        """
        idx = np.asarray(idx, dtype=np.int64).reshape(-1)
        if not len(idx):
            raise ValueError("invalid idx: keep at least one world")
        for name in self._WORLD_ARRAYS:
            setattr(self, name, getattr(self, name)[idx])
        touch_valid = self._touch_boxes is self.boxes
        self.boxes = np.ascontiguousarray(self.boxes[:, :, idx])
        self.box_vel = np.ascontiguousarray(self.box_vel[:, :, idx])
        self._touch_boxes = self.boxes if touch_valid else None
        self.rngs = [self.rngs[int(i)] for i in idx]
        self.initial = [self.initial[int(i)] for i in idx]
        if self.obstacle_counts is not None:
            self.obstacle_counts = self.obstacle_counts[idx]
        if self._paths is not None:
            self._paths.keep(idx)
        self.num_worlds = len(idx)
        self._rows = np.arange(self.num_worlds)

    # ------------------------------------------------------------ observation
    def _sense(self, sel: np.ndarray | slice) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
        """:meth:`ObservationModel.sense` of worlds ``sel``."""
        return self.observer.sense(self.pos[sel], self.boxes[:, :, sel])

    def _observe(
        self, sel: np.ndarray | slice, sensors_m: np.ndarray, touch: np.ndarray | None, ends: np.ndarray | None
    ) -> np.ndarray:
        """The observations of worlds ``sel`` from their :meth:`_sense`; keeps the lookahead's touch bits."""
        pos = self.pos[sel]
        task = self.task_target[sel]
        obs = self.observer.observe(
            pos, self.target[sel], self.cs[sel], self.battery_j[sel], task, sensors_m, touch, ends, self._paths,
            self._rows[sel], self._trail[sel] if self._trail.shape[1] else None,
        )  # fmt: skip
        if touch is not None:  # the lookahead observation
            self._touch[sel] = touch
            self._touch_pos[sel] = pos
            if isinstance(sel, slice):  # every world: the bits are for these boxes
                self._touch_boxes = self.boxes
        return obs

    def _collisions(self, old: np.ndarray, new: np.ndarray, a: np.ndarray) -> np.ndarray:
        """Whether each world's move old -> new touches a box: the lookahead's bit of the action where it was
        computed for these positions and boxes (the same segment test on the same numbers), else the test."""
        if self._touch_boxes is self.boxes and (self._touch_pos == old).all():  # NaN rows (never seen): never
            return self._touch[self._rows, a]
        # numpy's stubs type .any(axis=0) as bool | array; on the (N, B) hits it is the (B,) array.
        return cast(np.ndarray, segment_hits_boxes(old, new, self.boxes).any(axis=0))

    def observe(self) -> np.ndarray:
        """Observations of all worlds, (B, obs_dim) float32."""
        return self._observe(slice(None), *self._sense(slice(None)))

    # ------------------------------------------------------------------- step
    def _check_actions(self, actions: np.ndarray) -> np.ndarray:
        a = np.asarray(actions)
        if a.shape != (self.num_worlds,) or a.dtype.kind not in "iu":
            try:
                a = a.astype(np.int64, casting="same_kind").reshape(self.num_worlds)
            except (TypeError, ValueError):
                raise ValueError(
                    f"invalid actions {actions!r}: expected {self.num_worlds} integers in [0, {N_ACTIONS - 1}]"
                ) from None
        if a.min() < 0 or a.max() >= N_ACTIONS:
            raise ValueError(f"invalid actions {a.tolist()}: each must be in [0, {N_ACTIONS - 1}]")
        return a

    def step(self, actions: np.ndarray) -> StepResult:
        """Advance every world by one action; worlds that end are left for the caller to reset."""
        a = self._check_actions(actions)
        w, e = self.world, self.energy
        radius = w.goal_radius_m

        # 0. moving boxes move first (new arrays: the lookahead's touch bits were for the boxes before)
        if self._moving:
            self.boxes, self.box_vel = move_boxes(self.boxes, self.box_vel, w.dt_s, w.size_m)

        # 1. energy of the action (any move, even one clipped at the boundary; hover), at its airspeed
        if self._gusts.shape[1]:  # the wind of this step: the episode's and its gust
            wind = self.wind + self._gusts[self._rows, np.minimum(self.steps, self.max_steps - 1)]
            drain = e.step_energy_j(wind, MOVES[a], a == UP)
        else:
            drain = self._drains[self._rows, a] if self._windy else self._drain[a]
        self.battery_j = np.maximum(self.battery_j - drain, 0.0)
        self.energy_used_j += drain

        # 2. move, clipped to the airspace; 3. collision of the whole segment
        old = self.pos
        task_before = self.task_target
        new = np.minimum(np.maximum(old + self._moves[a], self.low), self.high)
        self.distance_m += np.abs(new - old).sum(axis=1)
        if self._no_los:  # eq. (9)'s line of sight is not needed
            collided, blocked = self._collisions(old, new, a), None
        elif self._touch_boxes is self.boxes:
            collided = self._collisions(old, new, a)
            blocked = cast(np.ndarray, segment_hits_boxes(new, self.target, self.boxes).any(axis=0))  # (B,), as above
        else:
            # One batched test for the move (old -> new) and the line of sight (new -> target).
            hits = cast(
                np.ndarray,  # (2, B), as above
                segment_hits_boxes(np.stack([old, new]), np.stack([new, self.target]), self.boxes).any(axis=0),
            )
            collided, blocked = hits[0], hits[1]
        self.pos = new

        # 4. success, 5. low battery, 6. charging
        d_t = _norm(self.target - new)
        d_cs = _norm(self.cs - new)
        success = (d_t <= radius) & ~collided
        in_cs = d_cs <= radius if self.stations.shape[1] == 1 else self._at_station(new, slice(None))
        low_battery = (self.battery_j <= 0.0) & ~(in_cs | collided | success)
        terminated = collided | success | low_battery
        charging = in_cs & ~terminated
        if e.charge_power_w is None:
            self.battery_j = np.where(charging, e.capacity_j, self.battery_j)
        else:
            self.battery_j = np.minimum(self.battery_j + charging * (e.charge_power_w * e.dt_s), e.capacity_j)
        arrived = charging & ~self.in_cs
        self.charges += arrived
        self.in_cs = in_cs

        # 7. task selector with its latch: charge -> target only after charging
        self.task_target = self.selector.update(
            task_before, charging, new, self.target, self.cs, self.boxes, self.battery_j, d_t, d_cs, blocked
        )
        if self.stations.shape[1] > 1:  # a new charge goal: the nearest station from here
            turned = np.flatnonzero(task_before & ~self.task_target)
            if turned.size:
                pick = self.selector.choose_station(new[turned], self.stations[turned], self.boxes[:, :, turned])
                self.cs[turned] = self.stations[turned, pick]
                if self._paths is not None:
                    self._paths.retarget_stations(turned, self.cs[turned])
                d_cs = d_cs.copy()
                d_cs[turned] = _norm(self.cs[turned] - new[turned])

        # 8. step limit
        self.steps += 1
        if self._trail.shape[1]:
            self._trail[self._rows, self.steps % self._trail.shape[1]] = new
        truncated = (self.steps >= self.max_steps) & ~terminated
        # The four flags exclude each other: each world gets the code of the one it has, if any.
        outcome = np.where(success, np.int8(SUCCESS), np.int8(RUNNING))
        outcome[collided] = COLLISION
        outcome[low_battery] = LOW_BATTERY
        outcome[truncated] = STUCK
        self.outcome = outcome

        sensed = self._sense(slice(None))
        sensors = sensed[0]
        geo = self._geodesic
        events = StepEvents(
            d_goal_before=self._d_goal,
            d_goal_after=np.where(task_before, d_t, d_cs) if geo is None else geo(new, task_before),
            sensors_m=sensors,
            r_fov_m=w.r_fov_m,
            collided=collided,
            success=success,
            low_battery=low_battery,
            charged=arrived & ~task_before,
        )
        reward = self.reward_fn(events)
        self._d_goal = np.where(self.task_target, d_t, d_cs) if geo is None else geo(new, self.task_target)
        return StepResult(
            obs=self._observe(slice(None), *sensed),
            reward=reward,
            terminated=terminated,
            truncated=truncated,
            outcome=outcome,
        )

    # ------------------------------------------------------------------- info
    def batch_info(self, idx: np.ndarray | slice | int = slice(None)) -> dict[str, Any]:
        """The ``info`` keys of the public contract (:data:`INFO_KEYS`) for worlds ``idx``, as arrays (numpy
        scalars and a row for one world ``idx``): what the vector envs return, and :meth:`info` of one world."""
        return {
            "outcome": _OUTCOME_NAMES[self.outcome[idx]],
            "battery": self.battery_j[idx] / self.energy.capacity_j,
            "energy_used_j": self.energy_used_j[idx].copy(),
            "distance_m": self.distance_m[idx].copy(),
            "task": _TASK_NAMES[self.task_target[idx].astype(np.int64)],
            "charges": self.charges[idx].copy(),
            "position": self.pos[idx].copy(),
            "wind": self.wind[idx].copy(),
        }

    def info(self, i: int | np.integer) -> dict:
        """The per-step ``info`` dict of world ``i`` (the public contract): :meth:`batch_info` as Python values."""
        return {key: _python(value) for key, value in self.batch_info(int(i)).items()}
