"""The rotary-wing propulsion power model (Zeng, Xu, Zhang 2019) and the battery.

This is the only place the physics of energy lives; the simulation core, the
task selector and the planners all call it.

Example:
    >>> from uavexp.sim.config import EnergyConfig
    >>> round(float(rotor_power(0.0, EnergyConfig())), 2), round(float(rotor_power(10.0, EnergyConfig())), 2)
    (168.49, 126.03)
    >>> model = EnergyModel.from_config(EnergyConfig(), speed_mps=10.0)
    >>> round(model.reachable_distance_m(model.capacity_j))
    3000
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from uavexp.sim.config import EnergyConfig

#: Flight range of a full battery at V̄ under the ``paper`` preset (docs/model.md, 'Energy model').
PAPER_RANGE_M = 3000.0
LIPO4S_VOLTAGE_V = 14.8
#: Seconds per hour: capacity [mAh] / 1000 * V * 3600 = joules.
_S_PER_H = 3600.0


def rotor_power(speed: ArrayLike, cfg: EnergyConfig) -> np.ndarray:
    """Propulsion power P(V) in watts at horizontal speed ``speed`` (m/s).

    P(V) = P0(1 + 3V²/U_tip²) + Pi(sqrt(1 + V⁴/(4v0⁴)) − V²/(2v0²))^½ + ½ d0 ρ s A V³
    """
    v = np.asarray(speed, dtype=float)
    blade = cfg.p0_w * (1.0 + 3.0 * v**2 / cfg.u_tip_mps**2)
    induced = cfg.pi_w * np.sqrt(np.sqrt(1.0 + v**4 / (4.0 * cfg.v0_mps**4)) - v**2 / (2.0 * cfg.v0_mps**2))
    parasite = 0.5 * cfg.d0 * cfg.rho_kgpm3 * cfg.solidity * cfg.rotor_area_m2 * v**3
    return blade + induced + parasite


def battery_voltage_v(cfg: EnergyConfig, speed_mps: float) -> float:
    """The voltage the battery preset implies (``voltage_v`` overrides it)."""
    if cfg.voltage_v is not None:
        return float(cfg.voltage_v)
    amp_hours = cfg.capacity_mah / 1000.0
    if cfg.battery_preset == "paper":
        energy_j = PAPER_RANGE_M / speed_mps * float(rotor_power(speed_mps, cfg))
        return energy_j / (amp_hours * _S_PER_H)
    if cfg.battery_preset == "lipo4s":
        return LIPO4S_VOLTAGE_V
    if cfg.battery_preset == "literal":
        # b = 4000 "mAh" read as 4000 J.
        return cfg.capacity_mah / (amp_hours * _S_PER_H)
    raise ValueError(f"invalid energy.battery_preset={cfg.battery_preset!r}")


@dataclass(frozen=True)
class EnergyModel:
    """Per-step energy of each action, battery capacity and reachable distance."""

    capacity_j: float
    speed_mps: float
    dt_s: float
    move_power_w: float
    hover_power_w: float
    climb_extra_w: float
    charge_power_w: float | None
    #: The config the powers were computed from (for the power at other airspeeds: :meth:`action_energy_j`).
    config: EnergyConfig = field(default_factory=EnergyConfig)

    @classmethod
    def from_config(cls, cfg: EnergyConfig, speed_mps: float, dt_s: float = 1.0) -> EnergyModel:
        capacity = cfg.capacity_mah / 1000.0 * battery_voltage_v(cfg, speed_mps) * _S_PER_H
        return cls(
            capacity_j=capacity,
            speed_mps=speed_mps,
            dt_s=dt_s,
            move_power_w=float(rotor_power(speed_mps, cfg)),
            hover_power_w=float(rotor_power(0.0, cfg)),
            climb_extra_w=cfg.weight_n * speed_mps if cfg.climb_power else 0.0,
            charge_power_w=cfg.charge_power_w,
            config=cfg,
        )

    def action_energy_j(self, wind: ArrayLike, directions: ArrayLike, up: int) -> np.ndarray:
        """Energy of each action in each wind: (B, 3) winds, (A, 3) unit moves (0 for hover) -> (B, A) joules.

        The UAV keeps its ground velocity V̄·u (the stride along the action's axis), so the rotors work at the
        airspeed |V̄·u − wind|: Zeng's P at that speed for Δt, plus the climb term on action ``up`` as without
        wind. Hover in a wind of speed w costs P(w)·Δt; without wind every entry is the windless table's.

        Example:
            >>> from uavexp.sim.config import EnergyConfig
            >>> model = EnergyModel.from_config(EnergyConfig(), speed_mps=10.0)
            >>> e = model.action_energy_j([[-5.0, 0.0, 0.0]], [[1, 0, 0], [-1, 0, 0], [0, 0, 0]], up=-1)
            >>> [round(float(x), 2) for x in e[0]]  # into the wind (15 m/s of air), with it (5 m/s), hover (5 m/s)
            [138.55, 143.61, 143.61]
        """
        air = (
            self.speed_mps * np.asarray(directions, dtype=float)[None, :, :] - np.asarray(wind, dtype=float)[:, None, :]
        )
        energy = rotor_power(np.sqrt(np.einsum("bak,bak->ba", air, air)), self.config) * self.dt_s
        if 0 <= up < energy.shape[1]:
            energy[:, up] += self.climb_extra_w * self.dt_s
        return energy

    def step_energy_j(self, wind: np.ndarray, directions: np.ndarray, climbing: np.ndarray) -> np.ndarray:
        """One action per world: (B, 3) winds, (B, 3) unit moves, (B,) whether each is the up action -> (B,)
        joules; each entry is :meth:`action_energy_j`'s for that world's wind and action (a gusty step's).

        Example:
            >>> from uavexp.sim.config import EnergyConfig
            >>> model = EnergyModel.from_config(EnergyConfig(), speed_mps=10.0)
            >>> e = model.step_energy_j(np.array([[-5.0, 0, 0], [-5.0, 0, 0]]), np.eye(3)[[0, 2]], np.array([0, 0]))
            >>> [round(float(x), 2) for x in e]  # into the wind (15 m/s of air); straight up in it (√125 m/s)
            [138.55, 126.54]
        """
        air = self.speed_mps * directions - wind
        energy = rotor_power(np.sqrt(np.einsum("bk,bk->b", air, air)), self.config) * self.dt_s
        return energy + climbing * (self.climb_extra_w * self.dt_s)

    @property
    def move_energy_j(self) -> float:
        """Energy of one move: P(V̄)·Δt."""
        return self.move_power_w * self.dt_s

    @property
    def hover_energy_j(self) -> float:
        """Energy of one hover step: P(0)·Δt."""
        return self.hover_power_w * self.dt_s

    def reachable_distance_m(self, battery_j: ArrayLike) -> np.ndarray:
        """Eq. (2): d_b(b_u) = b_u / P(V̄) · V̄."""
        return np.asarray(battery_j, dtype=float) / self.move_power_w * self.speed_mps

    def energy_for_distance_j(self, distance_m: ArrayLike) -> np.ndarray:
        """The inverse of eq. (2): the energy to fly ``distance_m`` at V̄."""
        return np.asarray(distance_m, dtype=float) / self.speed_mps * self.move_power_w
