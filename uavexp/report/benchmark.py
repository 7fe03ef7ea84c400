"""The benchmark report: methods x world families, from the runs of one MLflow experiment.

``uavexp-report`` writes it (:mod:`uavexp.report.study`) for an experiment whose training runs cover more than one
world family, such as ``+experiment=benchmark``. Each run is placed by its config choices: its ``world``
(the row) and its method (the column): the ``algo`` of a training run, or the ``policy`` of an evaluation
run (``policy=heuristic``, ``policy=oracle``). An evaluation of a trained run's model (``uavexp-eval
run=ID world=NAME``) goes into the second table, the training run's method and world evaluated zero-shot
on another family; on the run's own family (``uavexp-eval run=ID eval.seed=N``) it is a re-test of that run
on other test worlds, the run's result there. Every run is evaluated on its family's own obstacle count
(``eval.obstacles``). The tables hold one test range, the freshest of the runs' (:func:`freshest_range`):
results on earlier ranges stay in ``runs.csv``.

A cell is the completion rate: with several training seeds their mean and 95% Student-t interval across
seeds; with one run (the deterministic baselines) its Wilson 95% interval over episodes. A cell still
without runs says so.

Example:
    >>> runs = pd.DataFrame({
    ...     "kind": ["train"] * 3, "world": ["urban5"] * 3, "method": ["PPO (recipe)"] * 3, "source": [""] * 3,
    ...     "completion": [0.93, 0.94, 0.95], "completion_lo": [0.91, 0.92, 0.93], "completion_hi": [0.95] * 3,
    ... })
    >>> cell = matrix(runs).iloc[0]
    >>> cell["world"], cell["method"], int(cell["seeds"]), round(float(cell["completion"]), 3)
    ('urban5', 'PPO (recipe)', 3, 0.94)
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from uavexp.report import aggregate
from uavexp.report.aggregate import interval_of
from uavexp.report.mixtures import GENERALIST, LEFT_OUT, label, plain, variant_of

#: The rows, in this order; other families follow, sorted.
WORLDS = ("urban5", "urban10", "grid_city", "dense30", "dynamic", "windy", "gusty", "multi_cs")
#: ``algo`` choice or ``policy`` -> the column's name, in the columns' order. "(tuned)": the best trial of
#: ``uavexp-tune --algo NAME +experiment=tuning`` (experiments/results/tuning/); "PPO (recipe)": the main
#: job's ``ppo_tuned`` (trial 0 of PPO's study).
METHODS = {
    "ppo_protocol": "PPO (tuned)",
    "ppo_tuned": "PPO (recipe)",
    "ppo": "PPO (SB3 defaults)",
    "a2c_tuned": "A2C (tuned)",
    "a2c": "A2C",
    "dqn_tuned": "DQN (tuned)",
    "dqn": "DQN",
    "recurrent_ppo_tuned": "RecurrentPPO (tuned)",
    "recurrent_ppo": "RecurrentPPO",
    "maskable_ppo_tuned": "MaskablePPO (tuned)",
    "maskable_ppo": "MaskablePPO",
    "heuristic": "heuristic",
    "oracle": "oracle",
}
#: The tables' columns, in order: the learned methods, the mixtures' two, then the baselines.
COLUMNS = [
    *(m for m in METHODS.values() if m not in ("heuristic", "oracle")),
    GENERALIST,
    LEFT_OUT,
    "heuristic",
    "oracle",
]
#: The information settings (``conf/setting``), in the report's order, and what the learned methods and the
#: heuristic read in each. A run from before the setting group had the recipe's.
SETTINGS = {
    "map_free": "no map: the lookahead observation (what the UAV senses) and the reach charge decision",
    "map_aware": "the map: the guided observation (shortest-path moves) and the planner's charge decision",
    "recipe": "the lookahead observation (no map) and the planner's charge decision (reads the map)",
    "paper": "no map: the default observation and eq. (9)'s charge decision",
}
#: The mark of a cell above its row's oracle, where the oracle is no ceiling.
ABOVE_ORACLE = "▲"
RATES = ("completion", "collision", "low_battery", "stuck")
#: What each column's policy reads, for the reports' "information" line.
INFORMATION = {
    "heuristic": "the observation only (sensors, goal offsets, task flag)",
    "oracle": "the whole map and the boxes' motion (plans on the move lattice)",
}


#: The columns a part's ``runs.csv`` must have to be merged (``uavexp-report parts=``).
PART_COLUMNS = (
    "run_id",
    "kind",
    "setting",
    "world",
    "method",
    "source",
    "seed",
    "eval_seed",
    "obstacles",
    *(f"{rate}{suffix}" for rate in RATES for suffix in ("", "_lo", "_hi")),
)


#: The keys that make a training run that sets them on its command line its own method: the levers of
#: experiments/levers.yaml, and any key under :data:`LEVER_PREFIXES`. The observation is labelled by its name,
#: the others as ``key=value``.
LEVERS = (
    "world.observation",
    "world.memory_steps",
    "world.mask_margin_m",
    "world.mask_margin_moving_only",
    "train.timesteps",
)
#: Key prefixes whose every key is a lever: the warm start's keys, a mixture's weight, an algorithm's
#: hyperparameter or a reward's value set on the command line.
LEVER_PREFIXES = ("train.warm_start", "train.worlds.", "algo.kwargs.", "reward.", "selector.")
#: The levers that act when a policy is tested, not only in its training: the charge decision. A test's own
#: (``uavexp-eval run=ID selector.wind_aware=true``, a baseline's too) labels its row "METHOD, LEVER".
TEST_LEVER_PREFIXES = ("selector.",)


def lever_labels(overrides: Sequence[str], prefixes: Sequence[str] | None = None) -> list[str]:
    """The labels of the :data:`LEVERS` among a run's command-line ``overrides``, in the order given (with
    ``prefixes``: only the keys under those).

    >>> lever_labels(["world.observation=memory", "seed=1", "train.warm_start=heuristic", "algo.kwargs.gamma=0.995"])
    ['memory', 'train.warm_start=heuristic', 'algo.kwargs.gamma=0.995']
    >>> lever_labels(["train.worlds.grid_city=3", "world.mask_margin_m=5"])
    ['train.worlds.grid_city=3', 'world.mask_margin_m=5']
    """
    labels = []
    for override in overrides:
        key, _, value = override.lstrip("+").partition("=")
        if (key in LEVERS or key.startswith(LEVER_PREFIXES)) and (prefixes is None or key.startswith(tuple(prefixes))):
            labels.append(value if key == "world.observation" else f"{key}={value}")
    return labels


def runs_frame(runs: Sequence[Any]) -> pd.DataFrame:
    """One row per finished run (MLflow ``Run`` records): kind, world, method, source run, seed and the rates
    at its one obstacle count (a run evaluated on several counts gives its first)."""
    rows = []
    for run in runs:
        tags, metrics = run.tags, run.metrics
        kind = tags.get("uavexp.kind", "")
        overrides = tags.get("uavexp.overrides", "").split()
        policy = next((o.split("=", 1)[1] for o in overrides if o.startswith("policy=")), None)
        source = next((o.split("=", 1)[1] for o in overrides if o.startswith("run=")), "")
        key = policy or tags.get("uavexp.choice.algo", "")
        method = METHODS.get(key, key)
        levers = lever_labels(overrides)
        chosen = bool(levers) or any(o.lstrip("+").startswith("algo=") for o in overrides)
        tested_with = lever_labels(overrides, TEST_LEVER_PREFIXES) if kind != "train" else []
        if kind == "train":
            method = ", ".join([method, *levers])
        elif policy:  # a baseline tested with a lever of its own
            method = ", ".join([method, *tested_with])
        counts = sorted(
            {int(k.split("/")[1].split("_")[1]) for k in metrics if k.startswith("eval/obstacles_")}, key=int
        )
        if not counts:
            continue
        prefix = f"eval/obstacles_{counts[0]}"
        row: dict[str, Any] = {
            "run_id": run.run_id,
            "run_name": run.name,
            "kind": kind,
            "setting": tags.get("uavexp.choice.setting", "recipe"),
            "world": tags.get("uavexp.choice.world", ""),
            "method": method,
            "source": source,
            "seed": int(run.params.get("seed", 0)),
            "eval_seed": int(run.params.get("eval.seed", -1)),
            "obstacles": counts[0],
            "train_wall_time_s": metrics.get("train/wall_time_s"),
            "machine": tags.get("uavexp.machine", ""),
            "commit": tags.get("mlflow.source.git.commit", "")[:8],
            "overrides": tags.get("uavexp.overrides", ""),
            # A training run on a mixture of families: its families, and the one it left out.
            "train_worlds": " ".join(sorted(k.split(".", 2)[2] for k in run.params if k.startswith("train.worlds."))),
            "leave_out": "" if run.params.get("train.leave_out") in (None, "None") else run.params["train.leave_out"],
            # Its training method where its command line chose the algorithm or a lever: a mixture run's column.
            "variant": method if kind == "train" and chosen else "",
            # A re-test's own levers (:data:`TEST_LEVER_PREFIXES`): its row is "its run's method, these".
            "test_levers": ", ".join(tested_with),
        }
        for rate in RATES:
            for suffix in ("", "_lo", "_hi"):
                row[f"{rate}{suffix}"] = metrics.get(f"{prefix}/{rate}_rate{suffix}")
        rows.append(row)
    return pd.DataFrame(rows)


def split_zero_shot(frame: pd.DataFrame) -> tuple[pd.DataFrame, pd.DataFrame]:
    """The runs on their own family (trained there, a baseline, or a trained run re-tested there on other
    worlds, with that run's method, setting and seed), and the zero-shot evaluations of trained runs' models
    with those runs' own results, each labelled "METHOD, trained on WORLD" by the training run.

    >>> frame = pd.DataFrame({"run_id": ["a", "b", "c"], "method": ["PPO (recipe)"] * 3, "seed": [2, 0, 0],
    ...                       "world": ["urban5", "windy", "urban5"], "source": ["", "a", "a"]})
    >>> own, zero = split_zero_shot(frame)
    >>> own["run_id"].tolist(), own["seed"].tolist(), zero["world"].tolist(), zero["method"].unique().tolist()
    (['a', 'c'], [2, 2], ['urban5', 'windy'], ['PPO (recipe), trained on urban5'])
    """
    if frame.empty:
        return frame, frame
    trained = {r.run_id: f"{r.method}, trained on {r.world}" for r in frame.itertuples()}
    # Each run's own values, by run id: a re-test takes its source run's.
    of_run = {c: dict(zip(frame["run_id"], frame[c])) for c in ("world", "method", "setting", "seed") if c in frame}
    retest = frame[(frame["source"] != "") & (frame["source"].map(of_run["world"]) == frame["world"])]
    retest = retest.assign(**{c: retest["source"].map(v) for c, v in of_run.items() if c != "world"})
    if "test_levers" in retest:
        extra = retest["test_levers"].fillna("")
        retest = retest.assign(method=[f"{m}, {x}" if x else m for m, x in zip(retest["method"], extra)])
    frame = frame.drop(index=retest.index)
    zero = frame[frame["source"] != ""]
    zero = zero.assign(method=[trained.get(s, f"run {s[:8]}") for s in zero["source"]])
    # The evaluated runs on their own family: the table's row of the family they were trained on.
    home = frame[frame["run_id"].isin(set(zero["source"]))]
    zero = pd.concat([home.assign(method=[trained[i] for i in home["run_id"]]), zero], ignore_index=True)
    own = pd.concat([frame[frame["source"] == ""], retest]) if len(retest) else frame[frame["source"] == ""]
    return own, zero


def freshest_range(runs: pd.DataFrame) -> tuple[pd.DataFrame, int | None]:
    """The runs of ``runs`` tested on the latest test range (the largest ``eval_seed``), and that first seed
    (None without the column): a benchmark rerun on fresh worlds, or its runs re-tested there, replaces the
    earlier range's table instead of mixing with it.

    >>> frame = pd.DataFrame({"run_id": ["a", "b", "c"], "eval_seed": [6_000_000, 8_000_000, 8_000_000]})
    >>> fresh, seed = freshest_range(frame)
    >>> fresh["run_id"].tolist(), seed
    (['b', 'c'], 8000000)
    """
    if runs.empty or "eval_seed" not in runs:
        return runs, None
    seed = int(runs["eval_seed"].max())
    return runs[runs["eval_seed"] == seed], seed


def _order(values: Sequence[str], first: Sequence[str]) -> list[str]:
    """``values`` once each: those in ``first`` in its order, a variant of one ("NAME, levers": a method with
    levers, a mixture column's recipe, :mod:`uavexp.report.mixtures`) right after it, then the rest sorted.

    >>> _order(["b", "generalist, A2C", "x", "b, memory", "generalist"], ["a", "generalist", "b"])
    ['generalist', 'generalist, A2C', 'b', 'b, memory', 'x']
    """
    present = list(dict.fromkeys(values))
    rank = {v: (first.index(v), "") for v in present if v in first}
    base = {v: v.split(", ", 1)[0] for v in present if v not in rank}
    rank |= {v: (first.index(b), v) for v, b in base.items() if b in first}
    return sorted(rank, key=rank.__getitem__) + sorted(v for v in present if v not in rank)


def matrix(runs: pd.DataFrame) -> pd.DataFrame:
    """One row per (world, method): seeds, and each rate's mean and 95% interval (see the module's doc)."""
    rows = []
    keys = ["setting", "world", "method"] if "setting" in runs else ["world", "method"]
    for key, g in runs.groupby(keys, sort=False):
        row: dict[str, Any] = {**dict(zip(keys, key)), "seeds": len(g)}
        for rate in (r for r in RATES if r in g):
            mean, lo, hi = interval_of(g, rate)
            row.update({rate: mean, f"{rate}_lo": lo, f"{rate}_hi": hi})
        rows.append(row)
    table = pd.DataFrame(rows)
    if table.empty:
        return table
    worlds = _order(table["world"], WORLDS)
    methods = _order(table["method"], COLUMNS)
    table["_w"] = table["world"].map(worlds.index)
    table["_m"] = table["method"].map(methods.index)
    order = ["_w", "_m"]
    if "setting" in table:
        settings = _order(table["setting"], list(SETTINGS))
        table["_s"] = table["setting"].map(settings.index)
        order = ["_s", *order]
    return table.sort_values(order).drop(columns=order).reset_index(drop=True)


def above_oracle(table: pd.DataFrame) -> set[tuple[str, str]]:
    """The (world, method) cells of ``table`` (one setting) whose mean completion is above the oracle's in the
    same world: where the oracle is no ceiling.

    >>> t = pd.DataFrame({"world": ["w"] * 3, "method": ["A2C", "PPO (recipe)", "oracle"],
    ...                   "completion": [0.97, 0.90, 0.95]})
    >>> above_oracle(t)
    {('w', 'A2C')}
    """
    oracle = {r.world: r.completion for r in table.itertuples() if r.method == "oracle"}
    return {
        (r.world, r.method)
        for r in table.itertuples()
        if r.method != "oracle" and r.world in oracle and r.completion > oracle[r.world]
    }


def _cell(r: pd.Series, rate: str = "completion") -> str:
    return f"{100 * r[rate]:.1f} [{100 * r[f'{rate}_lo']:.1f}, {100 * r[f'{rate}_hi']:.1f}]"


def matrix_markdown(table: pd.DataFrame, worlds: Sequence[str] = WORLDS, methods: Sequence[str] | None = None) -> str:
    """Completion % per world (rows) and method (columns) of one setting; a missing cell reads "not run yet", a
    cell above its row's oracle carries :data:`ABOVE_ORACLE` and a line under the table says so."""
    methods = list(methods) if methods is not None else _order(table["method"], COLUMNS)
    worlds = _order([*worlds, *table["world"]], worlds)
    cells = {(r["world"], r["method"]): r for _, r in table.iterrows()}
    marked = above_oracle(table)
    lines = ["| world | " + " | ".join(methods) + " |", "|---|" + "---:|" * len(methods)]
    for w in worlds:
        row = [w]
        for m in methods:
            r = cells.get((w, m))
            mark = f" {ABOVE_ORACLE}" if (w, m) in marked else ""
            row.append("not run yet" if r is None else f"{_cell(r)} ({int(r['seeds'])}){mark}")
        lines.append("| " + " | ".join(row) + " |")
    if marked:
        lines += ["", f"{ABOVE_ORACLE}: above the oracle's completion in its row, where the oracle is no ceiling."]
    return "\n".join(lines) + "\n"


def breakdown_markdown(table: pd.DataFrame) -> str:
    """Every cell's failure breakdown: completion, collision, low battery and stuck, each with its interval."""
    lines = [
        "| world | method | seeds | completion % | collision % | low battery % | stuck % |",
        "|---|---|---:|---:|---:|---:|---:|",
    ]
    for _, r in table.iterrows():
        rates = " | ".join(_cell(r, rate) for rate in RATES)
        lines.append(f"| {r['world']} | {r['method']} | {int(r['seeds'])} | {rates} |")
    return "\n".join(lines) + "\n"


def heatmap_figure(table: pd.DataFrame, title: str = "completion %") -> Figure:
    """Completion % as a heatmap, worlds down and methods across; missing cells blank."""
    worlds = _order(table["world"], WORLDS)
    methods = _order(table["method"], COLUMNS)
    grid = np.full((len(worlds), len(methods)), np.nan)
    for _, r in table.iterrows():
        grid[worlds.index(r["world"]), methods.index(r["method"])] = 100 * r["completion"]
    fig = Figure(figsize=(1.6 + 1.3 * len(methods), 1.0 + 0.5 * len(worlds)), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    image = ax.imshow(
        np.ma.masked_invalid(grid), cmap="viridis", vmin=max(0.0, np.nanmin(grid) - 5), vmax=100, aspect="auto"
    )
    for i in range(len(worlds)):
        for j in range(len(methods)):
            text = "–" if np.isnan(grid[i, j]) else f"{grid[i, j]:.1f}"
            ax.text(j, i, text, ha="center", va="center", color="w" if grid[i, j] < 90 else "k", fontsize=8)
    ax.set_xticks(range(len(methods)), methods, rotation=30, ha="right", fontsize=8)
    ax.set_yticks(range(len(worlds)), worlds, fontsize=8)
    ax.set_title(title, fontsize=9)
    fig.colorbar(image, ax=ax, fraction=0.04)
    fig.tight_layout()
    return fig


def normalized_scores(runs: pd.DataFrame) -> tuple[dict[str, np.ndarray], list[str]]:
    """Per method of one setting's runs (the oracle's own left out): the (seeds, families) matrix of each run's
    completion divided by the oracle's on that family, and those families, in the rows' order.

    The methods are those run on the most of the oracle's families: a lever tried on one family (a column of
    its own, :func:`lever_labels`) is left out (:func:`partial_methods` names them) rather than shrinking the
    aggregate to that family. The families are those where each of them has as many runs as on its
    best-covered family: a family still running is left out rather than mixing seed counts.

    >>> runs = pd.DataFrame({"world": ["a", "a", "b", "b", "a", "b", "b", "a", "b", "c"],
    ...     "method": ["PPO"] * 4 + ["oracle", "oracle", "heuristic", "heuristic", "PPO, lever", "oracle"],
    ...     "seed": [0, 1, 0, 1, 0, 0, 0, 0, 0, 0],
    ...     "completion": [0.4, 0.6, 0.9, 0.7, 0.8, 1.0, 0.5, 0.4, 0.95, 0.9]})
    >>> scores, families = normalized_scores(runs)  # c: no PPO run yet; "PPO, lever": on b only
    >>> families, scores["PPO"].round(2).tolist(), scores["heuristic"].tolist(), partial_methods(runs)
    (['a', 'b'], [[0.5, 0.9], [0.75, 0.7]], [[0.5, 0.5]], ['PPO, lever'])
    """
    oracle = runs[runs["method"] == "oracle"].groupby("world")["completion"].first()
    others = runs[(runs["method"] != "oracle") & runs["world"].isin(oracle.index)]
    broad = set(others["method"]) - set(partial_methods(runs))
    others = others[others["method"].isin(broad)]
    counts = others.groupby(["method", "world"]).size().unstack(fill_value=0)
    full = counts.max(axis=1)
    families = [w for w in _order(list(counts.columns), WORLDS) if bool((counts[w] == full).all())]
    scores: dict[str, np.ndarray] = {}
    for method in _order(list(counts.index), COLUMNS):
        if not families:
            break
        own = others[(others["method"] == method) & others["world"].isin(families)].sort_values("seed", kind="stable")
        columns = [own.loc[own["world"] == w, "completion"].to_numpy(dtype=float) / oracle[w] for w in families]
        scores[method] = np.stack(columns, axis=1)
    return scores, families


def partial_methods(runs: pd.DataFrame) -> list[str]:
    """The methods of one setting's runs that were run on fewer of the oracle's families than the best-covered
    method: left out of the aggregates (:func:`normalized_scores`)."""
    oracle = set(runs.loc[runs["method"] == "oracle", "world"])
    others = runs[(runs["method"] != "oracle") & runs["world"].isin(oracle)]
    if others.empty:
        return []
    covered = others.groupby("method")["world"].nunique()
    return _order([m for m, n in covered.items() if n < covered.max()], COLUMNS)


def aggregates(runs: pd.DataFrame, reps: int = aggregate.REPS) -> tuple[pd.DataFrame, list[str]]:
    """One setting's aggregates across families (rliable's, :mod:`uavexp.report.aggregate`): per method the IQM
    of its normalized scores (:func:`normalized_scores`) over families x training seeds and the probability
    that one of its runs scores above the heuristic on a family, each with a stratified-bootstrap 95%
    interval; and the families they cover."""
    scores, families = normalized_scores(runs)
    if not scores:
        return pd.DataFrame(), families
    table = aggregate.iqm_table(scores, reps=reps)
    if "heuristic" in scores:
        poi = aggregate.improvement(scores, {m: "heuristic" for m in scores if m != "heuristic"}, reps=reps)
        table = table.merge(
            poi.rename(columns={"group": "group", "probability": "p_heuristic", "lo": "p_lo", "hi": "p_hi"})[
                ["group", "p_heuristic", "p_lo", "p_hi", "resolved"]
            ],
            on="group",
            how="left",
        )
    return table.rename(columns={"group": "method", "tasks": "families"}), families


def aggregates_markdown(table: pd.DataFrame, families: Sequence[str], partial: Sequence[str] = ()) -> str:
    """The aggregates of :func:`aggregates` as a report section: one row per method, then the ``partial``
    methods left out (:func:`partial_methods`)."""
    if table.empty:
        return "No family has the oracle and every method's runs yet: no aggregates.\n"
    left_out = f" Left out, run on fewer families: {'; '.join(partial)}." if partial else ""
    lines = [
        "Normalized score: a run's completion divided by the oracle's on its family. IQM over families x training "
        "seeds, and the probability that a run of the method completes more than the heuristic on a family "
        "(averaged over families), each with a stratified-bootstrap 95% interval: training seeds resampled "
        "within each family, the test worlds fixed (the interval covers training seeds only). A probability "
        "is resolved when its interval excludes 0.5.",
        "",
        f"Families: {', '.join(families)}.{left_out}",
        "",
        "| method | runs | families | IQM normalized score | P(method > heuristic) |",
        "|---|---:|---:|---:|---:|",
    ]
    for r in table.itertuples():
        p = "—"
        if "p_heuristic" in table and not pd.isna(r.p_heuristic):
            verdict = ("better" if r.p_lo > 0.5 else "worse") if r.resolved else "not resolved"
            p = f"{r.p_heuristic:.2f} [{r.p_lo:.2f}, {r.p_hi:.2f}] {verdict}"
        lines.append(f"| {r.method} | {r.runs} | {r.families} | {r.iqm:.3f} [{r.iqm_lo:.3f}, {r.iqm_hi:.3f}] | {p} |")
    return "\n".join(lines) + "\n"


def leave_one_out_markdown(table: pd.DataFrame) -> str:
    """Per family and mixture recipe of one setting's table with :data:`LEFT_OUT` cells: the run trained without
    the family and tested on it, beside the :data:`GENERALIST` of the same recipe (trained on it too) and the
    best per-family learned method (its specialist: the highest mean of the columns trained on that family
    alone); "" without such cells."""
    if table.empty or not any(plain(m) == LEFT_OUT for m in table["method"]):
        return ""
    baselines = ("heuristic", "oracle")
    lines = [
        "| world | recipe | trained without it | generalist | best specialist |",
        "|---|---|---:|---:|---:|",
    ]
    for world in _order(list(table["world"]), WORLDS):
        rows = table[table["world"] == world].set_index("method")
        specialists = rows[[not plain(m) and m not in baselines for m in rows.index]]
        if specialists.empty:
            best_cell = "not run yet"
        else:
            best = specialists["completion"].idxmax()
            best_cell = f"{best}: {_cell(specialists.loc[best])} ({int(specialists.loc[best, 'seeds'])})"
        for left_out in (m for m in _order(list(rows.index), COLUMNS) if plain(m) == LEFT_OUT):
            variant = variant_of(left_out)
            cells = [
                f"{_cell(rows.loc[m])} ({int(rows.loc[m, 'seeds'])})" if m in rows.index else "not run yet"
                for m in (left_out, label(GENERALIST, variant))
            ]
            recipe = variant or "the experiment file's"
            lines.append(f"| {world} | {recipe} | " + " | ".join([*cells, best_cell]) + " |")
    return "\n".join(lines) + "\n"
