"""The observation: its layout and bounds, the range sensors, the lookahead and the vector itself.

What a UAV observes (docs/model.md, 'Observations'): ``n_rays`` range readings
scaled by the field of view, the target's and the charging station's offsets
scaled by the map size, then (all but ``paper``) the battery, the task flag and
the altitude; ``extended`` adds the current goal's offset at near-field scale,
and ``lookahead`` per move action how far outside the goal sphere it would end
(in strides) and whether its segment would touch a box; ``guided`` adds per move
whether it follows the shortest lattice path to the current goal (from the
map: the planner's distance field, :meth:`uavexp.sim.paths.GoalDistances.path_next`);
``memory`` adds instead per move how often the UAV was where it would end, in its
last ``memory_steps`` positions (its own track: a loop shows, without a map);
``hinted`` is ``memory`` plus the climb-and-cruise rule's move as a one-hot block
(:mod:`uavexp.sim.rule`, computed from the same vector: no map either).
The lookahead's touch
bits of every action (hover too) are returned to the caller: they are the next
step's collision test (:meth:`uavexp.sim.core.BatchSim.step`).

:class:`ObservationModel` works on arrays of the worlds asked about; the state
stays with :class:`~uavexp.sim.core.BatchSim`.

Example:
    >>> import numpy as np
    >>> from uavexp.sim.config import WorldConfig
    >>> from uavexp.sim.core import MOVES
    >>> from uavexp.sim.geometry import columns, to_boxes
    >>> world = WorldConfig(n_obstacles=1, observation="lookahead")
    >>> [name for name, _ in observation_layout(world.observation, world.n_rays)][-3:]
    ['goal_near', 'goal_next', 'blocked_next']
    >>> model = ObservationModel(world, 1000.0, MOVES * world.stride_m, np.array([0.0, 0.0, 0.0]),
    ...                          np.array([1000.0, 1000.0, 160.0]))
    >>> pos = np.array([[100.0, 100.0, 30.0]])
    >>> cols = columns(to_boxes([[105, 50, 40, 100, 35]])[None])  # a box 5 m ahead
    >>> sensors, touch, ends = model.sense(pos, cols)
    >>> touch.astype(int).tolist()  # up, down, forward, backward, left, right, hover
    [[0, 0, 1, 0, 0, 0, 0]]
    >>> obs = model.observe(pos, np.array([[900.0, 900.0, 50.0]]), np.array([[950.0, 50.0, 50.0]]),
    ...                     np.array([1000.0]), np.array([True]), sensors, touch, ends)
    >>> obs.shape, obs[0, -6:].tolist()
    ((1, 40), [0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
"""

from __future__ import annotations

import numpy as np

from uavexp.sim.config import WorldConfig
from uavexp.sim.geometry import ray_directions, ray_inverse, sensors_and_touches
from uavexp.sim.paths import GoalDistances
from uavexp.sim.rule import ClimbCruise

#: The move actions the lookahead reports on: the first rows of the action table; hover's row follows them.
N_MOVES = 6
#: The observations with the lookahead's per-move blocks.
LOOKAHEAD = ("lookahead", "guided", "memory", "hinted")
#: The observations with the memory block (they read the UAV's track).
MEMORY = ("memory", "hinted")
#: The ``memory`` block's cap: visits counted up to this many (the entry is visits / cap).
VISITS_CAP = 3
#: How close a remembered position must be to a move's end to count as a visit there (m): positions on the
#: lattice differ by rounding only, distinct ones by more than a metre (clipped ones included).
VISIT_TOLERANCE_M = 0.5


def observation_layout(observation: str, n_rays: int) -> list[tuple[str, int]]:
    """Named blocks of the observation vector, in order: (name, length).

    :param observation: the world's ``observation`` (one of :data:`uavexp.sim.config.OBSERVATIONS`).
    :param n_rays: the number of range sensors.
    """
    layout = [("sensors", n_rays), ("target_rel", 3), ("cs_rel", 3)]
    if observation != "paper":
        layout += [("battery", 1), ("task", 1), ("altitude", 1)]
    if observation == "extended" or observation in LOOKAHEAD:
        layout += [("goal_near", 3)]
    if observation in LOOKAHEAD:
        layout += [("goal_next", 6), ("blocked_next", 6)]
    if observation == "guided":
        layout += [("path_next", 6)]
    if observation in MEMORY:
        layout += [("visited_next", 6)]
    if observation == "hinted":
        layout += [("hint_next", 6)]
    return layout


def observation_bounds(world: WorldConfig) -> tuple[np.ndarray, np.ndarray]:
    """Low and high bounds (float32) of every entry of ``world``'s observation vector.

    :param world: the world config (its ``observation``, ``n_rays``, size and airspace).
    """
    dz = (world.h_max_m - world.h_min_m) / world.size_m
    parts = {
        "sensors": ([0.0] * world.n_rays, [1.0] * world.n_rays),
        "target_rel": ([-1.0, -1.0, -dz], [1.0, 1.0, dz]),
        "cs_rel": ([-1.0, -1.0, -dz], [1.0, 1.0, dz]),
        "battery": ([0.0], [1.0]),
        "task": ([0.0], [1.0]),
        "altitude": ([0.0], [1.0]),
        "goal_near": ([-1.0] * 3, [1.0] * 3),
        "goal_next": ([-1.0] * 6, [1.0] * 6),
        "blocked_next": ([0.0] * 6, [1.0] * 6),
        "path_next": ([-1.0] * 6, [1.0] * 6),
        "visited_next": ([0.0] * 6, [1.0] * 6),
        "hint_next": ([0.0] * 6, [1.0] * 6),
    }
    layout = observation_layout(world.observation, world.n_rays)
    low = np.concatenate([parts[name][0] for name, _ in layout])
    high = np.concatenate([parts[name][1] for name, _ in layout])
    return low.astype(np.float32), high.astype(np.float32)


class ObservationModel:
    """Sensing and the observation vector of worlds of one config.

    :param world: the world config.
    :param capacity_j: the battery capacity, the battery entry's scale.
    :param moves: (N_MOVES + 1, 3) displacement of each action, stride included, hover last: the
        dynamics' table, so that the lookahead's ends are where the step would put the UAV.
    :param low: (3,) the airspace's low corner, where the step clips a move.
    :param high: (3,) the airspace's high corner.
    """

    def __init__(
        self, world: WorldConfig, capacity_j: float, moves: np.ndarray, low: np.ndarray, high: np.ndarray
    ) -> None:
        if moves.shape != (N_MOVES + 1, 3):
            raise ValueError(f"invalid moves of shape {moves.shape}: expected ({N_MOVES + 1}, 3), hover last")
        self.world = world
        self.capacity_j = capacity_j
        self.moves = moves
        self.low = low
        self.high = high
        self.layout = observation_layout(world.observation, world.n_rays)
        self.dim = sum(n for _, n in self.layout)
        self.lookahead = world.observation in LOOKAHEAD
        #: Whether the observation ends with the shortest path's per-move block (``observe`` reads ``paths``).
        self.guided = world.observation == "guided"
        #: How many of its last positions a UAV remembers (:meth:`observe` reads ``trail``): 0 without memory.
        self.memory_steps = world.memory_steps if world.observation in MEMORY else 0
        #: The climb-and-cruise rule whose move the ``hinted`` observation appends (None for the others).
        self.rule = ClimbCruise(world) if world.observation == "hinted" else None
        self.directions = ray_directions(world.n_rays)
        self._ray_inv = ray_inverse(self.directions)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Low and high bounds (float32) of every observation entry (:func:`observation_bounds`)."""
        return observation_bounds(self.world)

    def sense(self, pos: np.ndarray, cols: np.ndarray) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
        """Range readings (B', R) of UAVs at ``pos`` (B', 3) among boxes ``cols`` ((5, N, B') columns).

        With the lookahead observation also where each action would end (B', 7, 3), as the step computes
        it, and whether its segment touches a box (B', 7); else None for both.
        """
        w = self.world
        if not self.lookahead:
            return sensors_and_touches(pos, self.directions, cols, w.r_fov_m, None, self._ray_inv)[0], None, None
        # Hover's (zero-length) segment is tested too: with the moves' bits it is the next step's collision test.
        ends = np.minimum(np.maximum(pos[:, None, :] + self.moves[None], self.low), self.high)
        sensors, touch = sensors_and_touches(
            pos, self.directions, cols, w.r_fov_m, ends.transpose(1, 0, 2), self._ray_inv
        )
        assert touch is not None  # ends given: the touches are computed
        return sensors, touch.T, ends

    def observe(
        self,
        pos: np.ndarray,
        target: np.ndarray,
        cs: np.ndarray,
        battery_j: np.ndarray,
        task_target: np.ndarray,
        sensors_m: np.ndarray,
        touch: np.ndarray | None,
        ends: np.ndarray | None,
        paths: GoalDistances | None = None,
        worlds: np.ndarray | None = None,
        trail: np.ndarray | None = None,
    ) -> np.ndarray:
        """The observation vectors (B', dim) float32 of B' worlds.

        :param pos: (B', 3) positions; ``target``, ``cs``: (B', 3) the target and the charging station.
        :param battery_j: (B',) battery; ``task_target``: (B',) the selector's task (True: the target).
        :param sensors_m: (B', R) range readings; ``touch``, ``ends``: the lookahead's, from :meth:`sense`.
        :param paths: the worlds' shortest lattice paths and ``worlds`` (B',) the rows of these worlds in
            it: the guided observation's block (:meth:`~uavexp.sim.paths.GoalDistances.path_next` of the
            moves to ``ends``); needed by it only.
        :param trail: (B', K, 3) the UAVs' last K positions (NaN where not flown yet): the memory
            observation's block; needed by it only.
        """
        w = self.world
        obs = np.empty((pos.shape[0], self.dim), dtype=np.float32)
        r = w.n_rays
        np.multiply(sensors_m, 1.0 / w.r_fov_m, out=obs[:, :r], casting="unsafe")
        np.multiply(target - pos, 1.0 / w.size_m, out=obs[:, r : r + 3], casting="unsafe")
        np.multiply(cs - pos, 1.0 / w.size_m, out=obs[:, r + 3 : r + 6], casting="unsafe")
        if w.observation != "paper":
            obs[:, r + 6] = battery_j * (1.0 / self.capacity_j)
            obs[:, r + 7] = task_target
            obs[:, r + 8] = pos[:, 2] * (1.0 / w.h_max_m)
        if w.observation == "extended" or self.lookahead:
            # The current goal's offset resolved at metre scale near it: the last strides need it.
            goal = np.where(task_target[:, None], target, cs)
            # np.clip's value, without its Python wrapper's cost.
            near = np.maximum((goal - pos) * (1.0 / w.near_field_m), -1.0)
            np.minimum(near, 1.0, out=obs[:, r + 9 : r + 12], casting="unsafe")
        if self.lookahead:
            assert touch is not None and ends is not None  # from sense()
            # Per move action, how far outside the goal sphere it would end, in strides (<= 0: it arrives).
            off = ends[:, :N_MOVES] - goal[:, None, :]
            gap = np.sqrt(np.add.reduce(off * off, axis=2)) - w.goal_radius_m  # (off ** 2).sum(axis=2), cheaper
            np.minimum(np.maximum(gap * (1.0 / w.stride_m), -1.0), 1.0, out=obs[:, r + 12 : r + 18], casting="unsafe")
            # Per move action, whether its segment would touch a box (a bump sensor one stride out, up and down too).
            obs[:, r + 18 : r + 24] = touch[:, :N_MOVES]
        if self.guided:
            if paths is None or worlds is None:
                raise ValueError("the guided observation needs paths and worlds (the shortest lattice paths)")
            assert touch is not None and ends is not None  # from sense()
            obs[:, r + 24 : r + 30] = paths.path_next(ends[:, :N_MOVES], pos, task_target, worlds, touch[:, :N_MOVES])
        if self.memory_steps:
            if trail is None:
                raise ValueError("the memory observation needs trail (the UAVs' last positions)")
            assert ends is not None  # from sense()
            obs[:, r + 24 : r + 30] = visits(ends[:, :N_MOVES], trail)
        if self.rule is not None:
            # The rule reads entries before the lookahead's: the hint is the heuristic's move on this vector.
            move = self.rule.actions(obs[:, : r + 9])
            obs[:, r + 30 : r + 36] = move[:, None] == np.arange(N_MOVES)  # hover: all zeros
        return obs


def visits(ends: np.ndarray, trail: np.ndarray) -> np.ndarray:
    """Per world and move, how often ``trail`` (B, K, 3; NaN rows never match) holds the move's end ``ends``
    (B, M, 3), within :data:`VISIT_TOLERANCE_M` on each axis: visits up to :data:`VISITS_CAP`, over the cap.

    Example:
        >>> import numpy as np
        >>> trail = np.array([[[0.0, 0, 50], [10, 0, 50], [0, 0, 50], [np.nan] * 3]])
        >>> visits(np.array([[[0.0, 0, 50], [0, 10, 50]]]), trail).round(3).tolist()  # back home twice; new
        [[0.667, 0.0]]
    """
    near = (np.abs(ends[:, :, None, :] - trail[:, None, :, :]) <= VISIT_TOLERANCE_M).all(axis=3)  # (B, M, K)
    return np.minimum(near.sum(axis=2), VISITS_CAP) * (1.0 / VISITS_CAP)
