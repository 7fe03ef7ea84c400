"""Runs trained on a mixture of world families (``train.worlds``, experiments/generalist.yaml) in the benchmark's
tables: a generalist counts on every family of its mixture, a leave-one-family-out run (``train.leave_out``)
only on the family it left out.

A mixture run whose command line sets its algorithm (``algo=``) or a lever (:func:`uavexp.report.benchmark.
lever_labels`) is its own column, named after the plain one and its training method (:func:`label`), so that
two generalist recipes do not pool their seeds.

Example:
    >>> label(GENERALIST, "")
    'generalist'
    >>> label(LEFT_OUT, "MaskablePPO (tuned), train.timesteps=1200000")
    'generalist (family left out), MaskablePPO (tuned), train.timesteps=1200000'
    >>> plain("generalist (family left out), MaskablePPO (tuned)"), variant_of("generalist, MaskablePPO (tuned)")
    ('generalist (family left out)', 'MaskablePPO (tuned)')
"""

from __future__ import annotations

import pandas as pd

#: The columns of a run trained on a mixture of families (``train.worlds``, :func:`place_mixtures`): on all of
#: them, and on all but the family it is tested on (``train.leave_out``).
GENERALIST, LEFT_OUT = "generalist", "generalist (family left out)"


def label(column: str, variant: str) -> str:
    """The column of a mixture run: :data:`GENERALIST` or :data:`LEFT_OUT`, then its ``variant`` (its training
    method where its command line chose it, "" otherwise)."""
    return f"{column}, {variant}" if variant else column


def plain(method: str) -> str:
    """The plain mixture column (:data:`GENERALIST` or :data:`LEFT_OUT`) of a column name, or "" for another
    method."""
    for column in (LEFT_OUT, GENERALIST):  # LEFT_OUT first: it starts with GENERALIST
        if method == column or method.startswith(f"{column}, "):
            return column
    return ""


def variant_of(method: str) -> str:
    """The variant of a mixture column (:func:`label`'s second argument); "" for a plain one."""
    column = plain(method)
    return method[len(column) + 2 :] if column and method != column else ""


def place_mixtures(frame: pd.DataFrame) -> pd.DataFrame:
    """The rows of runs trained on a mixture of families (``train_worlds``) and of their evaluations, placed as
    the tables count them: a run on the whole mixture is the :data:`GENERALIST` on each family of it it was
    tested on (at the end of its training, or re-tested there: ``uavexp-eval run=ID world=FAMILY``); a run that
    left a family out (``leave_out``) counts only on that family, as :data:`LEFT_OUT`. Each such row takes
    its training run's seed and setting and no ``source`` (it is that run's own result on its family); other
    rows are unchanged. The rows of a leave-one-out run on the families it trained on are dropped. A run with a
    ``variant`` (the training method its command line chose) gets its own column (:func:`label`).

    >>> frame = pd.DataFrame({"run_id": ["g", "e", "l", "f"], "kind": ["train", "eval", "train", "eval"],
    ...     "world": ["urban5", "windy", "urban5", "windy"], "method": ["PPO (tuned)", "x", "PPO (tuned)", "x"],
    ...     "source": ["", "g", "", "l"], "seed": [1, 0, 2, 0], "setting": ["map_free"] * 4,
    ...     "train_worlds": ["urban5 windy", "", "urban5 windy", ""], "leave_out": ["", "", "windy", ""],
    ...     "variant": ["", "", "MaskablePPO (tuned)", ""]})
    >>> placed = place_mixtures(frame)
    >>> for row in placed[["run_id", "world", "method", "seed", "source"]].values.tolist():
    ...     print(row)
    ['g', 'urban5', 'generalist', 1, '']
    ['e', 'windy', 'generalist', 1, '']
    ['f', 'windy', 'generalist (family left out), MaskablePPO (tuned)', 2, '']
    """
    if frame.empty or "train_worlds" not in frame:
        return frame
    frame = frame.assign(
        train_worlds=frame["train_worlds"].fillna(""),
        leave_out=frame["leave_out"].fillna("") if "leave_out" in frame else "",
    )
    mixtures = frame[(frame["kind"] == "train") & (frame["train_worlds"] != "")].set_index("run_id")
    if mixtures.empty:
        return frame
    rows, dropped = [], []
    for i, r in frame.iterrows():
        m_id = r["run_id"] if r["run_id"] in mixtures.index else r["source"]
        if m_id not in mixtures.index:
            continue
        m = mixtures.loc[m_id]
        left_out = str(m["leave_out"] or "")
        if left_out and r["world"] != left_out:
            dropped.append(i)
            continue
        variant = str(m["variant"]) if "variant" in m and not pd.isna(m["variant"]) else ""
        rows.append((i, label(LEFT_OUT if left_out else GENERALIST, variant), m["seed"], m["setting"]))
    placed = frame.drop(index=dropped).copy()
    for i, method, seed, setting in rows:
        placed.loc[i, ["method", "seed", "setting", "source"]] = [method, seed, setting, ""]
    return placed


def tested_on(run: pd.Series) -> list[str]:
    """The families a training run (a row of :func:`uavexp.report.benchmark.runs_frame`) is tested on in the
    benchmark: its own, each of its mixture's (a generalist), or the one it left out (:func:`place_mixtures`).

    >>> tested_on(pd.Series({"world": "urban5", "train_worlds": "", "leave_out": ""}))
    ['urban5']
    >>> tested_on(pd.Series({"world": "urban5", "train_worlds": "urban5 windy", "leave_out": ""}))
    ['urban5', 'windy']
    >>> tested_on(pd.Series({"world": "urban5", "train_worlds": "urban5 windy", "leave_out": "windy"}))
    ['windy']
    """
    if run.get("leave_out"):
        return [str(run["leave_out"])]
    if run.get("train_worlds"):
        return str(run["train_worlds"]).split()
    return [str(run["world"])]
