"""The markdown tables and the machine description that every ``uavexp-bench`` report prints.

Shared by all sub-commands (``uavexp-bench <sub> ...``; ``uavexp-bench --help`` lists them).
"""

from __future__ import annotations

import platform

import numpy as np


def markdown_table(header: list[str], rows: list[list[str]]) -> str:
    """A markdown table: the first column left-aligned, the numbers right-aligned.

    >>> print(markdown_table(["mode", "episodes/s"], [["batched", "12.5"]]))
    | mode | episodes/s |
    |---|---:|
    | batched | 12.5 |
    """
    lines = ["| " + " | ".join(header) + " |", "|---|" + "---:|" * (len(header) - 1)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines)


def machine() -> str:
    """The CPU model, core count, Python and numpy versions, as the first line of each report names them
    (e.g. ``AMD EPYC, 2 cores, Python 3.11.7, numpy 2.3.5``)."""
    from uavexp.tracking.provenance import machine as cpu

    return f"{cpu()}, Python {platform.python_version()}, numpy {np.__version__}"
