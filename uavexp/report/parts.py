"""A benchmark run in parts: the ``runs.csv`` of earlier parts (``uavexp-report parts=``), read and merged with
the runs of the store, a cell run again in the store replacing a part's row.

Example:
    >>> import pandas as pd
    >>> store = pd.DataFrame({"run_id": ["new"], **{c: ["x"] for c in CELL}})
    >>> part = pd.DataFrame({"run_id": ["old", "other"], **{c: ["x", "y"] for c in CELL}})
    >>> merge_parts(store, part)["run_id"].tolist()
    ['new', 'other']
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import pandas as pd


def read_parts(paths: Sequence[Path]) -> pd.DataFrame:
    """The rows of earlier parts' ``runs.csv`` (written by the benchmark report), one frame; a clear ValueError
    naming ``parts=`` for a missing file or one without the benchmark's columns."""
    from uavexp.report import benchmark

    frames = []
    for path in paths:
        if not path.is_file():
            raise ValueError(f"invalid parts={str(path)!r}: no such file (a runs.csv that uavexp-report wrote)")
        part = pd.read_csv(path, dtype={"run_id": str, "source": str})
        missing = [c for c in benchmark.PART_COLUMNS if c not in part]
        if missing:
            raise ValueError(f"invalid parts={str(path)!r}: not a benchmark runs.csv (no column {', '.join(missing)})")
        blanks = {"source": "", "machine": "", "commit": "", "overrides": "", "train_worlds": "", "leave_out": ""}
        frames.append(part.fillna({k: v for k, v in blanks.items() if k in part}))
    # A run in two parts (the same file twice, or a part's rows copied into a later one) counts once.
    return pd.concat(frames, ignore_index=True).drop_duplicates("run_id") if frames else pd.DataFrame()


#: What makes two benchmark rows the same cell: a run of one in the store replaces a part's row of the other.
CELL = ("kind", "setting", "world", "method", "source", "seed", "eval_seed", "obstacles")


def merge_parts(frame: pd.DataFrame, earlier: pd.DataFrame) -> pd.DataFrame:
    """The store's rows ``frame``, then the rows of earlier parts whose runs the store does not hold, nor a
    rerun of their cell (:data:`CELL`: a baseline evaluated again after a fix replaces its earlier row).

    """
    if frame.empty:
        return earlier.reset_index(drop=True)
    held = earlier["run_id"].isin(frame["run_id"])
    cells = pd.MultiIndex.from_frame(frame[list(CELL)].astype(str))
    rerun = pd.MultiIndex.from_frame(earlier[list(CELL)].astype(str)).isin(cells)
    return pd.concat([frame, earlier[~(held | rerun)]], ignore_index=True)
