"""Policies: learned (SB3) and baselines."""

from uavexp.agents.heuristic import ClimbCruisePolicy, RandomPolicy

__all__ = ["ClimbCruisePolicy", "RandomPolicy"]
