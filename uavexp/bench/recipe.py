"""The default recipe (``conf/``) as the benchmarks compose it, with the labels and torch threads taken from it.

Shared by ``uavexp-bench train``, ``eval``, ``protocol``, ``profile`` and ``time-to-target``, and by
``uavexp-bench env --recipe`` and ``uavexp-bench scale --recipe``.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from typing import Any


def recipe(overrides: Sequence[str] = ()) -> Any:
    """The default recipe's config (``conf/``), as ``uavexp-train`` composes it (with its command-line overrides)."""
    from uavexp.cli import compose_typed

    return compose_typed(overrides)


def recipe_or_exit(parser: argparse.ArgumentParser, overrides: Sequence[str]) -> Any:
    """:func:`recipe` with ``overrides``; a bad override exits through ``parser.error`` (status 2, one line)."""
    from uavexp.cli import one_line

    try:
        return recipe(overrides)
    except Exception as e:  # composition, parse and validation errors of every kind
        parser.error(one_line(e))


def recipe_label(overrides: Sequence[str]) -> str:
    """The recipe as a report's first line names it: ``the default recipe``, with its overrides if any."""
    return "the default recipe" + (f" with {' '.join(overrides)}" if overrides else "")


def pick_threads(cfg: Any, torch_threads: int | None) -> int:
    """Sets torch's thread count, as ``uavexp-train`` picks it for one job unless given, and returns it."""
    import torch

    from uavexp.runtime import set_threads

    if torch_threads is None:
        return set_threads(cfg.train.torch_threads, 1)
    torch.set_num_threads(torch_threads)
    return torch_threads


def env_config(args: argparse.Namespace) -> Any:
    """The default recipe's SimConfig with ``--recipe`` (and its overrides, if any), else None (the env's
    defaults)."""
    if not args.recipe:
        return None
    return recipe(getattr(args, "overrides", ())).sim()


def env_label(args: argparse.Namespace) -> str:
    """The env of ``--recipe`` (or its absence) as a report's first line names it."""
    if not args.recipe:
        return "the env's defaults"
    overrides = getattr(args, "overrides", ())
    cfg = recipe(overrides)
    changed = f" ({' '.join(overrides)})" if overrides else ""
    return f"the default recipe's env{changed}: {cfg.world.observation} observation, {cfg.selector.metric} selector"
