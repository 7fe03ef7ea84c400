"""Plain dataclass configs for the simulation, validated on construction.

The same dataclasses are the schemas of the Hydra config groups ``world``,
``energy``, ``reward`` and ``selector``; this module imports neither Hydra nor
Gymnasium. Every field is checked in ``__post_init__``, so an invalid config
cannot exist: a bad value raises :class:`ValueError` naming the field and what
would be valid.

Example:
    >>> cfg = make_config(n_obstacles=10, battery_preset="lipo4s", reward="shaped")
    >>> cfg.world.n_obstacles, cfg.energy.battery_preset, cfg.reward.terms["success"]
    (10, 'lipo4s', 100.0)
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from uavexp.sim import presets
from uavexp.sim.fields import Spec, check_fields, choice, finite_number, flag, integer, invalid, number

#: The largest share of the ground that ``n_obstacles`` boxes of the minimum
#: footprint may cover; above it non-overlapping placement can jam.
MAX_GROUND_FILL = 0.3

OBSERVATIONS = ("default", "paper", "extended", "lookahead", "guided", "memory", "hinted")
#: How the boxes are laid out: the paper's generator, or a Manhattan grid of building blocks.
LAYOUTS = ("random", "grid")
BATTERY_PRESETS = ("paper", "lipo4s", "literal")
METRICS = ("euclidean", "manhattan", "planner", "reach")
GOAL_DISTANCES = ("euclidean", "geodesic")
REWARD_TERMS = ("distance", "proximity", "collision", "success", "progress", "empty_battery", "step", "charge")


@dataclass(frozen=True)
class WorldConfig:
    """Airspace, obstacles, UAV kinematics, sensors, episode length (paper Sec. II, Table I)."""

    size_m: float = number(1000.0, gt=0, unit="m")
    h_min_m: float = number(0.0, ge=0, unit="m")
    h_max_m: float = number(160.0, gt=0, unit="m")
    n_obstacles: int = integer(5, ge=0)
    obstacle_size_min_m: float = number(20.0, gt=0, unit="m")
    obstacle_size_max_m: float = number(150.0, gt=0, unit="m")
    obstacle_height_min_m: float = number(20.0, gt=0, unit="m")
    obstacle_height_max_m: float = number(160.0, gt=0, unit="m")
    goal_radius_m: float = number(10.0, gt=0, unit="m")
    speed_mps: float = number(10.0, gt=0, unit="m/s")
    dt_s: float = number(1.0, gt=0, unit="s")
    n_rays: int = integer(16, ge=1)
    r_fov_m: float = number(100.0, gt=0, unit="m")
    #: None: enough steps for 3 world diagonals of flight.
    max_steps: int | None = integer(None, ge=1, optional=True)
    #: "default": sensors, relative target and CS, battery, task flag, altitude; "paper": the first three;
    #: "extended": default plus the current goal's offset at near-field scale (clipped at ``near_field_m``);
    #: "lookahead": extended plus, per move action, the distance it would end outside the goal sphere
    #: (in strides, clipped to [-1, 1]; <= 0: that move arrives) and whether it would touch a box (0 or 1).
    #: "guided": lookahead plus, per move action, −1 / 0 / +1 as it shortens / keeps / lengthens the shortest
    #: lattice path to the current goal (it reads the map, as the planner does; the boxes as they were at the
    #: episode's start, the fewest moves, not the least energy under wind).
    #: "memory": lookahead plus, per move action, how often the UAV was where it would end in its last
    #: ``memory_steps`` positions (capped at 3, over 3): its own track, no map.
    #: "hinted": memory plus the climb-and-cruise heuristic's move (one-hot, per move action; all zeros when
    #: it hovers), computed from the same observation: no map either.
    observation: str = choice("default", OBSERVATIONS)
    near_field_m: float = number(100.0, gt=0, unit="m")
    #: The "memory" and "hinted" observations' span: the UAV's last positions it remembers (the current one included).
    memory_steps: int = integer(32, ge=1)
    #: The action masks' clearance (MaskablePPO's, :meth:`uavexp.sim.core.BatchSim.action_masks`): an action,
    #: hover included, is masked when its segment passes within this horizontal distance of a box (0: a move
    #: when it touches one, the lookahead's box-touch bits, and never hover). A proximity sense of the boxes
    #: near the UAV, no map; on a world whose boxes move, the distance a box may move in one step keeps the
    #: masked policy clear of it.
    mask_margin_m: float = number(0.0, ge=0, unit="m")
    #: The margin around the boxes that move only (their velocity is not zero: what a radar's Doppler tells);
    #: a box at rest is masked where the touch bits see it, so a family without moving boxes flies as with no
    #: margin (one policy for static and moving cities).
    mask_margin_moving_only: bool = flag(False)
    #: "random": ``n_obstacles`` non-overlapping boxes anywhere (the paper's generator); "grid": a Manhattan
    #: grid of square blocks of ``block_size_m`` between streets ``street_min_m``-``street_max_m`` wide, with a
    #: building on ``n_obstacles`` of the blocks (all of them when there are fewer).
    layout: str = choice("random", LAYOUTS)
    block_size_m: float = number(100.0, gt=0, unit="m")
    street_min_m: float = number(30.0, gt=0, unit="m")
    street_max_m: float = number(60.0, gt=0, unit="m")
    #: Grid: the share of the buildings taller than the airspace (``h_max_m`` + one stride): no flying over them.
    tall_share: float = number(0.0, ge=0, le=1)
    #: The share of the boxes that move horizontally at a constant velocity, reflecting off the airspace's
    #: sides; their speeds are uniform in [``obstacle_speed_min_mps``, ``obstacle_speed_max_mps``], their
    #: directions uniform.
    moving_share: float = number(0.0, ge=0, le=1)
    obstacle_speed_min_mps: float = number(1.0, ge=0, unit="m/s")
    obstacle_speed_max_mps: float = number(5.0, ge=0, unit="m/s")
    #: A horizontal wind per episode: speed uniform in [``wind_speed_min_mps``, ``wind_speed_max_mps``]
    #: (0 and 0: no wind), direction uniform.
    wind_speed_min_mps: float = number(0.0, ge=0, unit="m/s")
    wind_speed_max_mps: float = number(0.0, ge=0, unit="m/s")
    #: Gusts on the wind (:mod:`uavexp.sim.wind`): per horizontal axis exponentially correlated noise of
    #: standard deviation ``wind_gust_std_mps`` (0: a steady wind) and correlation time ``wind_gust_time_s``.
    wind_gust_std_mps: float = number(0.0, ge=0, unit="m/s")
    wind_gust_time_s: float = number(5.0, gt=0, unit="s")
    #: Charging stations per world; arriving at any of them charges.
    n_charging_stations: int = integer(1, ge=1)

    def __post_init__(self) -> None:
        check_fields(self, "world")
        # What ties fields together: ranges, and what fits in the world.
        for low, high in (
            ("street_min_m", "street_max_m"),
            ("obstacle_speed_min_mps", "obstacle_speed_max_mps"),
            ("wind_speed_min_mps", "wind_speed_max_mps"),
        ):
            if getattr(self, high) < getattr(self, low):
                invalid(
                    f"world.{high}",
                    getattr(self, high),
                    f"the range is empty: must be >= world.{low}={getattr(self, low)}",
                )
        if self.layout == "grid" and self.block_size_m + 2 * self.street_min_m > self.size_m:
            invalid(
                "world.block_size_m",
                self.block_size_m,
                f"no block fits: block_size_m + 2 * street_min_m must be <= world.size_m={self.size_m}",
            )
        if self.h_max_m <= self.h_min_m:
            invalid("world.h_max_m", self.h_max_m, f"must be > world.h_min_m={self.h_min_m}")
        if self.obstacle_size_max_m < self.obstacle_size_min_m:
            invalid(
                "world.obstacle_size_max_m",
                self.obstacle_size_max_m,
                f"the size range is empty: must be >= world.obstacle_size_min_m={self.obstacle_size_min_m}",
            )
        if self.obstacle_size_max_m > self.size_m:
            invalid("world.obstacle_size_max_m", self.obstacle_size_max_m, f"must be <= world.size_m={self.size_m}")
        if self.obstacle_height_max_m < self.obstacle_height_min_m:
            invalid(
                "world.obstacle_height_max_m",
                self.obstacle_height_max_m,
                f"the height range is empty: must be >= world.obstacle_height_min_m={self.obstacle_height_min_m}",
            )
        fit = int(MAX_GROUND_FILL * self.size_m**2 / self.obstacle_size_min_m**2)
        if self.n_obstacles > fit:
            invalid(
                "world.n_obstacles",
                self.n_obstacles,
                f"more obstacles than fit: at most {fit} boxes of the minimum footprint "
                f"{self.obstacle_size_min_m} m fit in a {self.size_m} m world "
                f"({MAX_GROUND_FILL:.0%} of the ground)",
            )

    @property
    def stride_m(self) -> float:
        """Length of one move: V̄·Δt."""
        return self.speed_mps * self.dt_s

    @property
    def episode_steps(self) -> int:
        """The step limit: ``max_steps`` or enough for 3 world diagonals."""
        if self.max_steps is not None:
            return int(self.max_steps)
        diagonal = math.sqrt(2 * self.size_m**2 + (self.h_max_m - self.h_min_m) ** 2)
        return math.ceil(3 * diagonal / self.stride_m)


@dataclass(frozen=True)
class EnergyConfig:
    """Zeng et al. (2019) rotary-wing power model and the battery (docs/model.md, 'Energy model')."""

    #: "paper": a full battery flies 3 km at V̄; "lipo4s": 14.8 V; "literal": mAh read as joules.
    battery_preset: str = choice("paper", BATTERY_PRESETS)
    capacity_mah: float = number(4000.0, gt=0, unit="mAh")
    #: Overrides the preset's voltage when set.
    voltage_v: float | None = number(None, gt=0, unit="V", optional=True)
    p0_w: float = number(79.86, gt=0, unit="W")
    pi_w: float = number(88.63, gt=0, unit="W")
    u_tip_mps: float = number(120.0, gt=0, unit="m/s")
    v0_mps: float = number(4.03, gt=0, unit="m/s")
    d0: float = number(0.6, gt=0)
    rho_kgpm3: float = number(1.225, gt=0, unit="kg/m^3")
    solidity: float = number(0.05, gt=0)
    rotor_area_m2: float = number(0.503, gt=0, unit="m^2")
    #: Add W·v_climb on up moves (nothing regained on descent).
    climb_power: bool = flag(False)
    weight_n: float = number(20.0, gt=0, unit="N")
    #: None: charging is instant; else the battery gains this power while at the CS.
    charge_power_w: float | None = number(None, gt=0, unit="W", optional=True)

    def __post_init__(self) -> None:
        check_fields(self, "energy")


@dataclass(frozen=True)
class RewardConfig:
    """The reward as a weighted sum of named terms (see :mod:`uavexp.sim.reward`)."""

    #: Eq. (10)'s terms by default: the ``paper`` preset (``conf/reward/paper.yaml``).
    terms: dict[str, float] = field(default_factory=lambda: presets.load("reward", "paper")["terms"])
    #: Discount γ of the potential-based progress term γΦ(s') − Φ(s). With Φ = −d_goal ≤ 0, a γ < 1
    #: pays (1 − γ)·d_goal per step for hovering, so the default 1 pays for progress only.
    progress_gamma: float = number(1.0, gt=0, le=1)
    #: How d_goal is measured in the distance and progress terms: "euclidean" (eq. 10) or "geodesic", the
    #: shortest lattice path around and over the boxes (:class:`uavexp.sim.paths.GoalDistances`), whose
    #: progress term has no local optimum in front of a wall.
    goal_distance: str = choice("euclidean", GOAL_DISTANCES)

    def __post_init__(self) -> None:
        check_fields(self, "reward")
        if not isinstance(self.terms, Mapping):
            invalid("reward.terms", self.terms, f"expected a mapping of {', '.join(REWARD_TERMS)}")
        for name, weight in self.terms.items():
            Spec("choice", choices=REWARD_TERMS).check("reward.terms", name)
            finite_number(f"reward.terms.{name}", weight)
        object.__setattr__(self, "terms", {k: float(v) for k, v in self.terms.items()})

    @classmethod
    def preset(cls, name: str) -> RewardConfig:
        """The named preset ``conf/reward/<name>.yaml`` (:mod:`uavexp.sim.presets`), e.g. ``paper`` (eq. 10)."""
        return cls(**presets.load("reward", name))


@dataclass(frozen=True)
class SelectorConfig:
    """The task selector: eq. (9), go to the target iff d_b(b_u) > d_t(1 + δ[no LOS]) + d_CS, or the planner.

    ``metric="planner"`` decides at the episode's start from the shortest
    lattice paths (:func:`uavexp.sim.selector.plan_task`): the target when its
    path, ``margin`` longer, fits in the battery, else the charging station;
    during the flight it switches to the charging station only when the target
    is provably out of reach (the L1 bound), and back to the target after
    charging. ``metric="reach"`` decides the same way without the map: the
    target when an axis-aligned path to it (its L1 distance, climbs counted at
    their energy), ``margin`` longer, fits in the battery. ``delta`` applies to
    eq. (9) only, ``margin`` to the planner and to ``reach``.
    """

    delta: float = number(0.5, ge=0)
    #: "euclidean" (eq. 9, the paper), "manhattan" (eq. 9 with L1 distances), "planner" (path lengths, reads the
    #: map) or "reach" (the target iff its L1 path fits in the battery; no map).
    metric: str = choice("euclidean", METRICS)
    #: Charge -> target only after charging (no flip-flop near the boundary); the planner always latches.
    latch: bool = flag(True)
    #: The planner's (and ``reach``'s) safety margin on path length (0.1: the path is taken as 10% longer).
    margin: float = number(0.1, ge=0)
    #: ``reach`` only: count each leg of the axis-aligned path at its energy in the episode's steady wind (the
    #: airspeed the UAV senses; no map) instead of at the still-air P(V̄). The gusts stay unseen.
    wind_aware: bool = flag(False)
    #: ``planner`` only: in flight, the planner's decision again at every step on the boxes as they are then
    #: (:func:`uavexp.sim.selector.plan_task` on the battery left): to the charging station once the target's
    #: path, ``margin`` longer, no longer fits and the station's does, where the L1 bound alone waits until no
    #: path can reach the target. It reads the map, as the planner does.
    replan: bool = flag(False)

    def __post_init__(self) -> None:
        check_fields(self, "selector")
        if self.replan and self.metric != "planner":
            invalid(
                "selector.replan", self.replan, f"replans on the map for metric=planner only (metric is {self.metric})"
            )
        if self.wind_aware and self.metric != "reach":
            invalid(
                "selector.wind_aware",
                self.wind_aware,
                f"counts the wind for metric=reach only (metric is {self.metric})",
            )


@dataclass(frozen=True)
class SimConfig:
    """Everything the simulation needs."""

    world: WorldConfig = field(default_factory=WorldConfig)
    energy: EnergyConfig = field(default_factory=EnergyConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)
    selector: SelectorConfig = field(default_factory=SelectorConfig)

    def __post_init__(self) -> None:
        for name, cls in GROUP_TYPES.items():
            if not isinstance(getattr(self, name), cls):
                invalid(name, getattr(self, name), f"expected a {cls.__name__}")

    def to_dict(self) -> dict[str, Any]:
        """A plain nested dict, e.g. for logging or ``make_config(**cfg.to_dict())``."""
        return dataclasses.asdict(self)


#: The simulation's config groups and their dataclasses, in order (also the Hydra groups of the same names).
GROUP_TYPES: dict[str, type] = {
    "world": WorldConfig,
    "energy": EnergyConfig,
    "reward": RewardConfig,
    "selector": SelectorConfig,
}
SIM_GROUPS: tuple[str, ...] = tuple(GROUP_TYPES)

#: Flat keyword -> group, for every leaf field (names are unique across groups).
_FLAT: dict[str, str] = {f.name: group for group, cls in GROUP_TYPES.items() for f in dataclasses.fields(cls)}


def _group(name: str, value: Any) -> Any:
    cls = GROUP_TYPES[name]
    if isinstance(value, cls):
        return value
    if isinstance(value, str):  # a preset: conf/<group>/<value>.yaml
        return cls(**presets.load(name, value))
    if isinstance(value, Mapping):
        value = dict(value)
        if name == "reward" and "terms" not in value and "progress_gamma" not in value:
            value = {"terms": value}  # a bare mapping of term -> weight
        known = {f.name for f in dataclasses.fields(cls)}
        for key in value:
            if key not in known:
                invalid(f"{name}.{key}", value[key], f"unknown key; valid keys are {', '.join(sorted(known))}")
        return cls(**value)
    invalid(name, value, f"expected a {cls.__name__} or a mapping")
    raise AssertionError  # unreachable


def make_config(config: SimConfig | Mapping[str, Any] | None = None, **kwargs: Any) -> SimConfig:
    """Build a :class:`SimConfig` from a config object, group values and flat keywords.

    ``config`` is a SimConfig or a nested mapping. Group keywords (``world``,
    ``energy``, ``reward``, ``selector``) take a dataclass, a mapping, or the name
    of a preset, the file ``conf/<group>/<name>.yaml`` that ``uavexp-train
    <group>=<name>`` composes (:mod:`uavexp.sim.presets`); ``reward`` also takes a
    mapping of term -> weight. Any leaf field (``n_obstacles``,
    ``battery_preset``, ``metric``, ...) may be given flat and overrides the group
    value. ``setting`` names an information setting, ``conf/setting/<name>.yaml``
    (:func:`uavexp.sim.presets.setting`): its selector unless ``selector`` is
    given, its observation fields over the world's unless given flat, as
    ``uavexp-train setting=<name>`` composes them. Unknown keywords raise
    ValueError.

    Example:
        >>> cfg = make_config(world="urban10", reward="paper", observation="lookahead")
        >>> cfg.world.n_obstacles, cfg.world.observation, cfg.reward.terms["collision"]
        (10, 'lookahead', 100.0)
        >>> cfg = make_config(world="urban10", setting="map_free")
        >>> cfg.world.n_obstacles, cfg.world.observation, cfg.world.near_field_m, cfg.selector.metric
        (10, 'lookahead', 30.0, 'reach')
    """
    if config is None:
        base = SimConfig()
    elif isinstance(config, SimConfig):
        base = config
    elif isinstance(config, Mapping):
        for key in config:
            if key not in GROUP_TYPES:
                invalid(f"config.{key}", config[key], f"unknown group; valid groups are {', '.join(GROUP_TYPES)}")
        base = SimConfig(**{k: _group(k, v) for k, v in config.items()})
    else:
        invalid("config", config, "expected a SimConfig or a mapping")
        raise AssertionError  # unreachable
    groups = {name: getattr(base, name) for name in GROUP_TYPES}
    flat: dict[str, dict[str, Any]] = {name: {} for name in GROUP_TYPES}
    info = kwargs.pop(presets.SETTING_GROUP, None)
    if info is not None:
        # As `uavexp-train setting=NAME` composes it: the setting's selector unless a selector is given, its world
        # fields over the world group, an explicit field over both.
        chosen = presets.setting(info)
        groups["selector"] = _group("selector", chosen.selector)
        flat["world"].update(chosen.world)
    for key, value in kwargs.items():
        if key in GROUP_TYPES:
            groups[key] = _group(key, value)
        elif key in _FLAT:
            flat[_FLAT[key]][key] = value
        else:
            valid = sorted([*GROUP_TYPES, presets.SETTING_GROUP, *_FLAT])
            invalid(key, value, f"unknown setting; valid keywords are {', '.join(valid)}")
    for name, updates in flat.items():
        if updates:
            groups[name] = dataclasses.replace(groups[name], **updates)
    return SimConfig(**groups)


#: The world fields of what the UAV senses and how its action masks read the senses (``mask_margin_m``): a
#: mixture's families all take them from one world, so that one policy's inputs fit every family, and a model
#: tested in another world keeps them.
SENSOR_FIELDS: tuple[str, ...] = (
    "observation",
    "near_field_m",
    "n_rays",
    "r_fov_m",
    "memory_steps",
    "mask_margin_m",
    "mask_margin_moving_only",
)


def family_world(name: str, like: WorldConfig) -> WorldConfig:
    """World preset ``name`` (``conf/world/<name>.yaml`` over the field defaults) sensed as ``like`` senses
    (:data:`SENSOR_FIELDS`): a family of a training mixture, or the world a mixture-trained policy is tested on.

    Example:
        >>> w = family_world("grid_city", make_config(world="urban5", setting="map_free").world)
        >>> w.layout, w.n_obstacles, w.observation, w.near_field_m
        ('grid', 40, 'lookahead', 30.0)
    """
    sensed = {f: getattr(like, f) for f in SENSOR_FIELDS}
    return WorldConfig(**{**presets.load("world", name), **sensed})
