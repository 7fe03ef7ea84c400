"""The markdown tables and the machine description that every ``uavexp-bench`` report prints.

Shared by all sub-commands (``uavexp-bench <sub> ...``; ``uavexp-bench --help`` lists them).
"""

from __future__ import annotations

import os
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
    """The processor, core count, Python and numpy versions, as the first line of each report names them."""
    cpu = platform.processor() or platform.machine()
    return f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}, numpy {np.__version__}"
