"""Imported by the forkserver of an evaluation's workers (:data:`uavexp.experiment.WORKER_MODULES`): a few
steps of two guided worlds, so that the searches compiled with numba are loaded once, in the server, and
every worker forked from it starts with them (each would load them itself, 0.5-1.4 s).

Importing it anywhere else costs those steps once and changes no result.
"""

from __future__ import annotations


def warm_up() -> None:
    """Fly two short guided episodes with the compiled searches (:func:`uavexp.sim.planner.expect_searches`)."""
    from uavexp.agents import ClimbCruisePolicy
    from uavexp.experiment.evaluate import run_episodes
    from uavexp.sim import make_config, planner

    cfg = make_config(n_obstacles=10, observation="guided", max_steps=5)
    planner.expect_searches(planner.COMPILE_AFTER)
    run_episodes(ClimbCruisePolicy(cfg), cfg, 10, [0, 1], batch_size=2)


warm_up()
