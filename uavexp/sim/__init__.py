"""The simulation core: pure numpy, batched over worlds; no RL, Hydra or MLflow imports."""

from uavexp.sim.config import (
    EnergyConfig,
    RewardConfig,
    SelectorConfig,
    SimConfig,
    WorldConfig,
    make_config,
)
from uavexp.sim.core import ACTION_NAMES, HOVER, MOVES, N_ACTIONS, OUTCOMES, BatchSim, StepResult
from uavexp.sim.energy import EnergyModel, rotor_power
from uavexp.sim.observation import ObservationModel, observation_bounds, observation_layout
from uavexp.sim.selector import TaskSelector
from uavexp.sim.world import Scenario, parse_scenario, sample_scenario

__all__ = [
    "ACTION_NAMES",
    "HOVER",
    "MOVES",
    "N_ACTIONS",
    "OUTCOMES",
    "BatchSim",
    "EnergyConfig",
    "EnergyModel",
    "ObservationModel",
    "RewardConfig",
    "Scenario",
    "SelectorConfig",
    "SimConfig",
    "StepResult",
    "TaskSelector",
    "WorldConfig",
    "make_config",
    "observation_bounds",
    "observation_layout",
    "parse_scenario",
    "rotor_power",
    "sample_scenario",
]
