"""The oracle: a planner that knows the map, giving the ceiling of what is feasible.

It plans with :mod:`uavexp.sim.planner` over the UAV's own move lattice (the
start plus multiples of the 10 m stride along each axis, inside the airspace),
using the simulator's own box tests, so flying over what is low enough comes
for free. Without wind every move costs the same energy P(V̄)·Δt, so the fewest
moves (breadth-first search) is also the least energy; with wind each axis
direction has its own energy and Dijkstra minimises the energy. The charge
decision is taken from the planned paths' energy: fly straight to the target
when the battery lasts, else to the charging station (of several, the one with
the cheapest detour) first and on with a full battery. The simulator clips
every move to the airspace, so a goal nearer a wall than the lattice's last
layer is also entered by the clipped move
(:meth:`~uavexp.sim.planner.Grid.wall_entries`), and after a station entered
so the flight goes on from the lattice through the clipped position. On static
boxes an episode the oracle cannot complete is then infeasible for any policy
that moves on this lattice; what it does not search are paths that fly on
through clipped positions elsewhere (along a wall, on the lattice shifted to
it; rare: a goal within a stride of a wall).

On moving boxes (the ``dynamic`` family) it plans in space-time
(:func:`plan_spacetime`, :mod:`uavexp.sim.spacetime`): the boxes' velocities
are known, so their positions at every future step are those of
:func:`~uavexp.sim.geometry.move_boxes` applied step after step, the
simulator's own arithmetic, and the search runs over (lattice node, step)
states up to the episode's step limit, hover being a wait, each action tested
with the simulator's collision semantics (its segment against the boxes where
they are after that step's motion) and the battery drained by the world's
action energies (:meth:`~uavexp.sim.core.BatchSim.action_energies_j`, hover's
included), charging where the path passes a station. That search is exact, so
on moving boxes too the oracle is a ceiling: an episode it cannot complete is
infeasible for any policy that moves on this lattice (hovering allowed) within
the step limit. What that assumes: the boxes move as ``move_boxes`` says (their
velocities known at the start, as the simulator has them); the battery drains
by the steady action energies (in gusts it plans with the episode's steady
wind, as the gusts are not known in advance: no bound there); and a margin of
1 µm (:data:`uavexp.sim.spacetime.MARGIN`), by which the search widens every box
and narrows the goal balls, so that it never plans a move the simulator would
call a collision. Every plan is replayed with the simulator's arithmetic
(:func:`replay_plan`) before the oracle flies it.

Example:
    >>> import numpy as np
    >>> from uavexp.sim import BatchSim, make_config, parse_scenario
    >>> cfg = make_config(n_obstacles=0)
    >>> sim = BatchSim(cfg, 1)
    >>> s = parse_scenario({"start": [100, 100, 50], "target": [300, 100, 50], "charging_station": [900, 900, 50],
    ...                     "obstacles": [[190, 0, 20, 1000, 150]], "battery": 1.0}, cfg.world)
    >>> _ = sim.reset_worlds([0], rngs=[np.random.default_rng(0)], scenarios=[s])
    >>> plan = plan_episode(sim, 0)
    >>> plan.feasible, plan.charge_first, len(plan.actions)  # up 10 strides, over the wall, down again
    (True, False, 39)
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from uavexp.sim.core import HOVER, BatchSim
from uavexp.sim.geometry import move_boxes, points_in_boxes
from uavexp.sim.planner import DIRECTIONS, UNREACHED, Grid
from uavexp.sim.spacetime import SUCCESS, replay, search


@dataclass
class Plan:
    """A planned episode: actions in order, whether it charges first, and whether it can succeed."""

    actions: list[int] = field(default_factory=list)
    feasible: bool = False
    charge_first: bool = False
    #: How much shorter than ``moves`` strides the path is: its moves clipped at the airspace's walls.
    shortfall_m: float = 0.0

    @property
    def moves(self) -> int:
        return len(self.actions)

    def length_m(self, stride_m: float) -> float:
        """The path's length: ``moves`` strides less :attr:`shortfall_m`."""
        return self.moves * stride_m - self.shortfall_m


#: A goal's distance fields: (field, the clipped move that enters the goal from the field's sources, or None
#: where the sources are the goal's own nodes); see :meth:`uavexp.sim.planner.Grid.wall_entries`.
Fields = list[tuple[np.ndarray, int | None]]


def _fields(grid: Grid, goal: np.ndarray, radius: float, costs: np.ndarray, uniform: bool) -> Fields:
    """The distance fields into the ball of ``radius`` around ``goal``: from its lattice nodes, and from the
    nodes one clipped move away from it at the airspace's walls (one field per such move)."""

    def field(nodes: np.ndarray) -> np.ndarray:
        # Distances from the sources outwards (the graph is reversed for Dijkstra); the path walks down them.
        return grid.distances(nodes) if uniform else grid.energy_distances(nodes, costs)

    return [(field(grid.goal_nodes(goal, radius)), None)] + [(field(n), d) for d, n in grid.wall_entries(goal, radius)]


def _leg(
    grid: Grid, fields: Fields, start: int, costs: np.ndarray, uniform: bool
) -> tuple[list[int], int, int | None] | None:
    """The moves of the cheapest path from ``start`` into a goal, the lattice node its descent reached and
    the clipped move that ends it there (None where it ends on that node); None where the goal is unreachable.
    Of equal costs the path onto the goal's own nodes wins."""
    best: tuple[float, np.ndarray, int | None] | None = None
    for dist, d in fields:
        reached = dist[start] != UNREACHED if uniform else np.isfinite(dist[start])
        extra = 0.0 if d is None else (1.0 if uniform else float(costs[d]))
        if reached and (best is None or float(dist[start]) + extra < best[0]):
            best = (float(dist[start]) + extra, dist, d)
    if best is None:
        return None
    _, dist, d = best
    moves, node = grid.descend(start, dist) if uniform else grid.descend(start, dist, costs)
    return (moves, node, None) if d is None else ([*moves, d], node, d)


def _spent_before_last(moves: list[int], costs: np.ndarray, uniform: bool) -> float:
    """The energy drained before the last move: the battery must be above it for the path to succeed."""
    if uniform:
        return (len(moves) - 1) * float(costs[0])
    return float(costs[moves[:-1]].sum()) if moves else -float(costs.min())


def plan_episode(sim: BatchSim, i: int, boxes: np.ndarray | None = None) -> Plan:
    """Plan world ``i`` from its current state: direct if the battery lasts, else via the charging station
    whose detour costs least energy.

    ``boxes`` (5, N, 1) replaces the world's boxes (the replanning oracle plans on the boxes of the next step).
    Without wind every move costs the same energy and a breadth-first search finds the fewest moves; with
    wind the moves' energies differ and Dijkstra finds the least energy (:meth:`Grid.energy_distances`).
    A goal near a wall is also entered by the move the simulator clips there (:meth:`Grid.wall_entries`);
    after a station entered so, the second leg runs on the lattice through the clipped position.
    """
    cols = sim.boxes[:, :, i : i + 1] if boxes is None else boxes
    world = sim.world
    grid = Grid(sim.pos[i], cols, world)
    radius = world.goal_radius_m
    # The move actions 0-5 are the planner's DIRECTIONS in the same order.
    costs = np.asarray(sim.action_energies_j(i)[: len(DIRECTIONS)], dtype=float)
    uniform = bool(np.all(costs == costs[0]))
    start = grid.node_of(sim.pos[i])
    battery = sim.battery_j[i]
    to_target = _fields(grid, sim.target[i], radius, costs, uniform)
    direct = _leg(grid, to_target, start, costs, uniform)

    def short(leg: tuple[list[int], int, int | None], on: Grid) -> float:
        """How much shorter than a stride the leg's clipped last move is (0 for none)."""
        if leg[2] is None:
            return 0.0
        return on.stride - float(np.abs(on.clipped_end(leg[1], leg[2]) - on.points(np.array([leg[1]]))[0]).sum())

    if direct is not None and battery - _spent_before_last(direct[0], costs, uniform) > 0:
        return Plan(actions=direct[0], feasible=True, shortfall_m=short(direct, grid))
    best: tuple[float, list[int], float] | None = None
    for station in np.unique(sim.stations[i], axis=0):
        first = _leg(grid, _fields(grid, station, radius, costs, uniform), start, costs, uniform)
        if first is None or not battery - _spent_before_last(first[0], costs, uniform) > 0:
            continue
        there = grid
        if first[2] is None:
            second = _leg(grid, to_target, first[1], costs, uniform)
        else:  # charged at a clipped position, off this lattice: on from the lattice through it
            there = Grid(grid.clipped_end(first[1], first[2]), cols, world)
            to = _fields(there, sim.target[i], radius, costs, uniform)
            second = _leg(there, to, there.node_of(there.origin), costs, uniform)
        if second is not None and sim.energy.capacity_j - _spent_before_last(second[0], costs, uniform) > 0:
            path = first[0] + second[0]
            energy = float(costs[path].sum())
            if best is None or energy < best[0]:
                best = (energy, path, short(first, grid) + short(second, there))
    if best is not None:
        return Plan(actions=best[1], feasible=True, charge_first=True, shortfall_m=best[2])
    if direct is not None:
        return Plan(actions=direct[0], feasible=False, shortfall_m=short(direct, grid))
    return Plan(feasible=False)


def _world_args(sim: BatchSim, i: int) -> dict[str, Any]:
    """World ``i``'s state as :func:`uavexp.sim.spacetime.search` and ``replay`` take it."""
    e = sim.energy
    stations = np.unique(sim.stations[i], axis=0)
    return {
        "boxes": sim.boxes[:, :, i : i + 1],
        "vel": sim.box_vel[:, :, i : i + 1],
        "world": sim.world,
        "costs": np.asarray(sim.action_energies_j(i), dtype=float),
        "battery": float(sim.battery_j[i]),
        "capacity": float(e.capacity_j),
        "charge_j": None if e.charge_power_w is None else float(e.charge_power_w * e.dt_s),
        "target": sim.target[i],
        # One station: the simulator's charging test measures to it (``cs``), as replay does with one row.
        "stations": sim.cs[i : i + 1] if sim.stations.shape[1] == 1 else stations,
        "horizon": int(sim.max_steps - sim.steps[i]),
    }


def replay_plan(sim: BatchSim, i: int, actions: list[int]) -> int:
    """The outcome code (``uavexp.sim.core.OUTCOMES``) of flying ``actions`` in world ``i`` from its current
    state, its boxes moving as they will (:func:`uavexp.sim.spacetime.replay`, the simulator's arithmetic)."""
    args = _world_args(sim, i)
    moves = np.asarray(sim._moves, dtype=float)  # the simulator's own move table, stride included
    return replay(sim.pos[i], moves=moves, actions=actions, **args)[0]


def plan_spacetime(sim: BatchSim, i: int) -> Plan:
    """Plan world ``i`` in space-time (:func:`uavexp.sim.spacetime.search`) on its boxes' known motion, hover
    being a wait: direct if any path reaches the target before the battery runs out, the one of least energy;
    else the earliest arrival of the paths that charge on the way, at any station (the one that leaves the
    most battery, when several arrive at that step).

    The plan is checked by :func:`replay_plan` before it is returned feasible. An infeasible plan has no
    actions: no path on the lattice within the step limit gets there (up to the search's 1 µm margin).
    """
    args = _world_args(sim, i)
    stations = args.pop("stations")
    direct = search(sim.pos[i], stations=np.zeros((0, 3)), exhaustive=True, **args)
    if direct is not None and replay_plan(sim, i, direct[0]) == SUCCESS:
        return Plan(actions=direct[0], feasible=True)
    via = search(sim.pos[i], stations=stations, exhaustive=False, **args)
    if via is not None and replay_plan(sim, i, via[0]) == SUCCESS:
        return Plan(actions=via[0], feasible=True, charge_first=True)
    return Plan(feasible=False)


class OraclePolicy:
    """Evaluation policy: plans each episode when it starts (needs the world, not only the observation).

    ``run_episodes`` calls :meth:`start` with the simulator and the slots that began an episode. On static
    boxes it flies :func:`plan_episode`'s plan. Where the world's boxes move, it replays that plan on their
    known motion (:func:`replay_plan`): a direct plan that succeeds there is flown as it is; otherwise (a
    plan that would collide, charges first or finds no way on the boxes as they are) it plans in space-time
    (:func:`plan_spacetime`, counted in :attr:`replans`), which finds a way wherever one exists on the
    lattice within the step limit, waits included (see the module's docstring for what that assumes). A
    plan checked on the boxes' motion is flown without replanning: on moving boxes the oracle is then a
    ceiling on the lattice, as on static ones. Where even the space-time search finds no way (the episode
    is infeasible), it falls back to the greedy replanning of before: it checks each planned move against
    the boxes of the next step and replans on those boxes (frozen) when the move would touch one, a UAV with
    no safe planned move taking any move (hover first) that touches nothing.

    ``spacetime=False`` gives that greedy oracle alone on moving boxes (a strong baseline, no ceiling), for
    comparison; on static boxes both are the same.
    """

    needs_world = True

    def __init__(self, spacetime: bool = True) -> None:
        #: Whether to plan in space-time on moving boxes (False: the greedy replanning alone, as before).
        self.spacetime = spacetime
        self.plans: dict[int, list[int]] = {}
        self.info: dict[int, Plan] = {}
        self.sim: BatchSim | None = None
        self.replans = 0
        #: Per slot: whether its plan was checked against the boxes' known motion (no replanning on the way).
        self.exact: dict[int, bool] = {}

    def start(self, sim: BatchSim, slots: Any) -> None:
        self.sim = sim
        for i in slots:
            i = int(i)
            plan = plan_episode(sim, i)
            exact = False
            if self.spacetime and sim.moving and np.any(sim.box_vel[:, :, i] != 0):
                # The static plan where it survives the boxes' known motion (and goes direct), else space-time.
                survives = plan.feasible and replay_plan(sim, i, plan.actions) == SUCCESS
                if survives and not plan.charge_first:
                    exact = True
                else:
                    self.replans += 1
                    timed = plan_spacetime(sim, i)
                    if timed.feasible or not survives:
                        plan = timed if timed.feasible else plan
                    exact = timed.feasible or survives
            self.exact[i] = exact
            self.info[i] = plan
            self.plans[i] = list(reversed(plan.actions))

    def predict(self, obs: np.ndarray, state: Any = None, episode_start: Any = None, deterministic: bool = True):
        n = len(np.atleast_2d(obs))
        actions = np.full(n, HOVER)
        for i in range(n):
            queue = self.plans.get(i)
            if queue:
                actions[i] = queue[-1]
        sim = self.sim
        if sim is not None and sim.moving and sim.num_worlds == n:
            self._avoid(sim, actions)
        for i in range(n):
            queue = self.plans.get(i)
            if queue and actions[i] == queue[-1]:
                queue.pop()
        return actions, state

    def _avoid(self, sim: BatchSim, actions: np.ndarray) -> None:
        """Replan the worlds whose next action would touch a box at its next position, or end where a box
        will be one step later (where no move could leave it), in place."""
        dt, size = sim.world.dt_s, sim.world.size_m
        nxt, vel = move_boxes(sim.boxes, sim.box_vel, dt, size)
        after, _ = move_boxes(nxt, vel, dt, size)

        def unsafe(acts: np.ndarray, worlds: np.ndarray) -> np.ndarray:
            ends = sim.move_ends(acts, worlds)
            doomed = points_in_boxes(ends, after[:, :, worlds]).any(axis=0)
            return sim.move_hits(acts, nxt, worlds) | doomed

        every = np.arange(sim.num_worlds)
        for i in np.flatnonzero(unsafe(actions, every)):
            if self.exact.get(int(i)):
                continue  # its plan was replayed on the boxes' motion: it touches nothing
            one = np.array([i])
            self.replans += 1
            # Plan around where the boxes are in the next two steps (a frozen, conservative picture).
            both = np.concatenate([nxt[:, :, i : i + 1], after[:, :, i : i + 1]], axis=1)
            plan = plan_episode(sim, int(i), boxes=both)
            self.plans[int(i)] = list(reversed(plan.actions))
            choices = ([plan.actions[0]] if plan.actions else []) + [HOVER, *range(HOVER)]
            ok = ~unsafe(np.array(choices), np.repeat(one, len(choices)))
            if not ok.any():  # nothing is safe two steps ahead: at least survive the next one
                ok = ~sim.move_hits(np.array(choices), nxt, np.repeat(one, len(choices)))
            if ok.any():
                actions[i] = choices[int(np.argmax(ok))]
