"""``uavexp-report``: the Table II-style comparison of an MLflow experiment's runs.

Runs that differ only in their seed form one row group: the command-line
overrides of a run, less its seed and bookkeeping (e.g. ``reward=shaped``;
``defaults`` when there are none). For each group and obstacle
count: the mean rate across seeds with a 95% Student-t interval across seeds,
or, for a single seed, the run's own Wilson interval; the paper's Table II
beside it; the aggregate statistics across seeds and obstacle counts (IQM, probability of improvement
over ``shaped_charge`` and ``paper``, performance profiles) and the learning curves. Writes ``report.md``,
``report.csv``, ``completion.png``, ``aggregate.csv``, ``improvement.csv``, ``profile.png``, ``curves.png``.

A benchmark (runs on several world families) gets :mod:`uavexp.report.benchmark`'s report instead; one run in
parts on stores that did not survive (another machine, a session's scratch store) merges the parts' own
``runs.csv`` with ``parts=``: the store's runs first, then each part's rows of runs the store does not hold
(nor a rerun of their cell: :func:`uavexp.report.parts.merge_parts`).

Example:
    uavexp-report experiment=reward_ablation
    uavexp-report experiment=paper_table2 tracking.uri=http://127.0.0.1:5000 out=experiments/results
    uavexp-report experiment=benchmark parts=experiments/results/benchmark/runs.csv out=/tmp/benchmark
"""

from __future__ import annotations

import math
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

import pandas as pd
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from uavexp import tracking
from uavexp.report.aggregate import across_seeds, group_of, interval_of
from uavexp.report.heldout import collect, heldout_markdown, heldout_table
from uavexp.report.parts import merge_parts, read_parts
from uavexp.report.tables import PAPER_TABLE2, RATE_NAMES

_KEYS = ("experiment", "tracking.uri", "out", "figures", "parts")


def load_runs(uri: str | None, experiment: str, parent: str | None = None) -> pd.DataFrame:
    """One row per finished training run (with ``parent``: per finished job of that sweep, train or eval): its
    chosen groups, seed and evaluation metrics."""
    client = tracking.connect(uri)
    if parent is None:
        query = "tags.`uavexp.kind` = 'train' and attributes.status = 'FINISHED'"
    else:
        query = f"tags.`uavexp.sweep_parent` = '{parent}' and attributes.status = 'FINISHED'"
    runs = tracking.search_runs(client, experiment, query)
    rows = []
    for run in runs:
        row = {"run_id": run.run_id, "run_name": run.name, "seed": int(run.params.get("seed", 0))}
        row.update({k[len("uavexp.choice.") :]: v for k, v in run.tags.items() if k.startswith("uavexp.choice.")})
        row.update({k: v for k, v in run.metrics.items() if k.startswith("eval/")})
        row["train_wall_time_s"] = run.metrics.get("train/wall_time_s")
        row["host"] = run.tags.get("uavexp.host", "")
        row["machine"] = run.tags.get("uavexp.machine", "")
        row["commit"] = run.tags.get("mlflow.source.git.commit", "")[:8]
        row["overrides"] = run.tags.get("uavexp.overrides", "")
        rows.append(row)
    if not rows:
        what = f"sweep run {parent!r} has no finished jobs" if parent else "it has no finished training runs"
        raise ValueError(f"invalid experiment={experiment!r}: {what}")
    return pd.DataFrame(rows)


def obstacle_counts(runs: pd.DataFrame) -> list[int]:
    counts = {int(c.split("/")[1].split("_")[1]) for c in runs.columns if c.startswith("eval/obstacles_")}
    return sorted(counts)


def shared_overrides(runs: pd.DataFrame) -> tuple[pd.DataFrame, str]:
    """``runs`` without the overrides that every run shares (they tell no group apart), and those overrides.

    >>> runs = pd.DataFrame({"overrides": ["+experiment=x reward=a seed=0", "+experiment=x reward=b seed=1"]})
    >>> stripped, shared = shared_overrides(runs)
    >>> stripped["overrides"].tolist(), shared
    (['reward=a seed=0', 'reward=b seed=1'], '+experiment=x')
    """
    jobs = [str(o or "").split() for o in runs.get("overrides", pd.Series([""] * len(runs)))]
    kept = [set(group_of(" ".join(job)).split()) - {"defaults"} for job in jobs]
    common = set.intersection(*kept) if kept else set()
    if not common or len(runs) < 2:
        return runs, ""
    stripped = runs.assign(overrides=[" ".join(o for o in job if o not in common) for job in jobs])
    return stripped, " ".join(sorted(common))


def with_groups(runs: pd.DataFrame) -> pd.DataFrame:
    return runs.assign(group=[group_of(o) for o in runs.get("overrides", pd.Series([""] * len(runs)))])


def build_table(runs: pd.DataFrame) -> pd.DataFrame:
    """Rows: swept value x obstacle count, with mean and 95% interval of each rate."""
    runs = with_groups(runs)
    rows = []
    for group, g in runs.groupby("group", sort=True):
        for n in obstacle_counts(runs):
            prefix = f"eval/obstacles_{n}"
            if f"{prefix}/completion_rate" not in g or g[f"{prefix}/completion_rate"].isna().all():
                continue
            sub = g.dropna(subset=[f"{prefix}/completion_rate"])
            row = {"group": group, "obstacles": n, "seeds": len(sub)}
            for rate in RATE_NAMES:
                mean, lo, hi = interval_of(sub, f"{prefix}/{rate}_rate")
                row.update({f"{rate}": mean, f"{rate}_lo": lo, f"{rate}_hi": hi})
            spl_key = f"{prefix}/spl"
            if spl_key in sub and sub[spl_key].notna().all():
                row["spl"], row["spl_lo"], row["spl_hi"] = across_seeds(sub[spl_key].tolist())
            paper = PAPER_TABLE2.get(n)
            row["paper_completion"] = paper["completion"] / 100 if paper else float("nan")
            rows.append(row)
    return pd.DataFrame(rows)


def header_markdown(experiment: str, source: str | None = None, shared: str = "") -> str:
    """The report's title and how to read it; ``source`` says where the runs came from (default: the
    experiment's finished training runs, as ``uavexp-report experiment=...`` reads them), ``shared`` the
    overrides every run had."""
    source = source or (
        f"Generated by `uavexp-report experiment={experiment}` on {time.strftime('%Y-%m-%d')} "
        f"from the finished training runs of MLflow experiment `{experiment}`."
    )
    if shared:
        source += f" Every run had the overrides `{shared}`; the groups are told apart by the rest."
    lines = [
        f"# {experiment}: completion and failure breakdown",
        "",
        source,
        "",
        "Mean across seeds with a 95% Student-t interval across seeds (one seed: the run's Wilson 95% interval).",
        "'above paper' means the interval's lower end is above the paper's completion rate. SPL: success",
        "weighted by the oracle's shortest path (Anderson et al., 2018), where the runs measured it (`eval.spl=true`).",
    ]
    return "\n".join(lines) + "\n"


def to_markdown(table: pd.DataFrame, experiment: str, source: str | None = None, shared: str = "") -> str:
    """The report's header (:func:`header_markdown`) and the comparison table."""
    return header_markdown(experiment, source, shared) + "\n" + table_markdown(table, shared)


def table_markdown(table: pd.DataFrame, shared: str = "") -> str:
    """The comparison table, one row per group and obstacle count, and the command of each group."""
    lines = [
        "| swept | obstacles | seeds | completion % | collision % | low battery % | stuck % | SPL "
        "| paper completion % | above paper |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---|",
    ]
    for _, r in table.iterrows():
        cells = [str(r["group"]), str(int(r["obstacles"])), str(int(r["seeds"]))]
        for rate in RATE_NAMES:
            cells.append(f"{100 * r[rate]:.1f} [{100 * r[f'{rate}_lo']:.1f}, {100 * r[f'{rate}_hi']:.1f}]")
        spl = r.get("spl", float("nan"))
        if pd.isna(spl):
            cells.append("–")
        elif pd.isna(r["spl_lo"]):
            cells.append(f"{spl:.3f}")
        else:
            cells.append(f"{spl:.3f} [{r['spl_lo']:.3f}, {r['spl_hi']:.3f}]")
        paper = r["paper_completion"]
        cells.append("–" if math.isnan(paper) else f"{100 * paper:.1f}")
        lo = r["completion_lo"]
        cells.append("–" if math.isnan(paper) or math.isnan(lo) else ("yes" if lo > paper else "no"))
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", "Commands (add `seed=S` per seed; `uavexp-train` is the main job):", ""]
    for group in dict.fromkeys(table["group"]):
        command = " ".join(p for p in ("uavexp-train", shared, "" if group == "defaults" else group) if p)
        lines.append(f"- `{group}`: `{command}`")
    return "\n".join(lines) + "\n"


def runs_markdown(runs: pd.DataFrame) -> str:
    """Per run: completion with its Wilson 95% interval for each obstacle count."""
    counts = obstacle_counts(runs)
    lines = [
        "## Runs (completion %, Wilson 95% interval)",
        "",
        "| run | id | swept | seed | " + " | ".join(f"{n} obstacles" for n in counts) + " | training | machine |",
        "|---|---|---|---:|" + "---:|" * len(counts) + "---:|---|",
    ]
    for _, r in with_groups(runs).sort_values(["group", "seed"]).iterrows():
        cells = [str(r["run_name"]), str(r["run_id"])[:8], str(r["group"]), str(int(r["seed"]))]
        for n in counts:
            key = f"eval/obstacles_{n}/completion_rate"
            if key in r and not pd.isna(r[key]):
                cells.append(f"{100 * r[key]:.1f} [{100 * r[key + '_lo']:.1f}, {100 * r[key + '_hi']:.1f}]")
            else:
                cells.append("–")
        wall = r.get("train_wall_time_s")
        cells.append("–" if wall is None or pd.isna(wall) else f"{wall / 60:.1f} min")
        cells.append(str(r.get("machine") or r.get("host") or "–"))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def copy_figures(runs: pd.DataFrame, out: Path, uri: str | None) -> str:
    """Fig. 4 and Fig. 5 of each group's lowest-seed run, copied next to the report; their markdown."""
    client = tracking.connect(uri)
    lines = ["## Figures (each group's lowest seed)", ""]
    for group, g in with_groups(runs).groupby("group", sort=True):
        r = g.sort_values("seed").iloc[0]
        slug = "".join(c if c.isalnum() else "-" for c in group).strip("-")[:80] or "defaults"
        for name, title in (("training_curves", "training curves (Fig. 4)"), ("trajectories", "paths (Fig. 5)")):
            target = out / "figures" / f"{slug}-s{int(r['seed'])}-{name}.png"
            target.parent.mkdir(parents=True, exist_ok=True)
            with tempfile.TemporaryDirectory() as tmp:
                try:
                    local = tracking.download(client, r["run_id"], f"figures/{name}.png", tmp)
                except ValueError:  # a run without the figure (e.g. interrupted before the end): skip it
                    continue
                target.write_bytes(local.read_bytes())
            lines.append(f"`{group}`, seed {int(r['seed'])}, {title}:")
            lines.append("")
            lines.append(f"![{group} {title}](figures/{target.name})")
            lines.append("")
    return "\n".join(lines) + "\n"


def completion_figure(table: pd.DataFrame) -> Figure:
    fig = Figure(figsize=(8, 4.5), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    groups = list(dict.fromkeys(table["group"]))
    counts = sorted(table["obstacles"].unique())
    width = 0.8 / max(1, len(groups))
    for k, group in enumerate(groups):
        g = table[table["group"] == group].set_index("obstacles").reindex(counts)
        x = [i + k * width for i in range(len(counts))]
        err = [  # rounding can make a zero-width interval's side a hair below 0
            (100 * (g["completion"] - g["completion_lo"])).fillna(0).clip(lower=0),
            (100 * (g["completion_hi"] - g["completion"])).fillna(0).clip(lower=0),
        ]
        ax.bar(x, 100 * g["completion"], width, yerr=err, capsize=3, label=group)
    paper = [PAPER_TABLE2[n]["completion"] if n in PAPER_TABLE2 else float("nan") for n in counts]
    ax.plot([i + 0.4 - width / 2 for i in range(len(counts))], paper, "k*", ms=10, label="paper")
    ax.set_xticks([i + 0.4 - width / 2 for i in range(len(counts))], [f"{n} obstacles" for n in counts])
    ax.set_ylabel("completion %")
    ax.set_ylim(0, 100)
    ax.legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    return fig


#: The variants that every other is compared with (probability of improvement), where a sweep has them.
REFERENCES = ("shaped_charge", "paper")


def aggregate_section(runs: pd.DataFrame, out: Path) -> str:
    """The aggregate statistics of the groups (:mod:`uavexp.report.aggregate`): ``aggregate.csv``,
    ``improvement.csv`` and ``profile.png`` in ``out``; their markdown."""
    from uavexp.report import aggregate

    grouped = with_groups(runs)
    scores = aggregate.score_matrices(grouped, obstacle_counts(runs), grouped["group"])
    if not scores:
        return ""
    iqm = aggregate.iqm_table(scores)
    poi = [aggregate.improvement(scores, aggregate.references(list(scores), r, "reward")) for r in REFERENCES]
    iqm.to_csv(out / "aggregate.csv", index=False)
    pd.concat(poi, ignore_index=True).to_csv(out / "improvement.csv", index=False)
    aggregate.profile_figure(scores).savefig(out / "profile.png")
    return aggregate.to_markdown(iqm, poi) + "\nPerformance profiles:\n\n![performance profiles](profile.png)\n"


def curves_section(runs: pd.DataFrame, out: Path, client: tracking.Client) -> str:
    """Learning curves of the groups (:func:`uavexp.report.figures.learning_curves`): training return and validation
    completion per obstacle count against env steps, a band across seeds; ``curves.png`` in ``out``."""
    from uavexp.report.figures import learning_curves

    keys = {"episode return (training worlds)": "rollout/ep_rew_mean"}
    keys.update(
        {f"validation completion, {n} obstacles": f"val/obstacles_{n}/success_rate" for n in obstacle_counts(runs)}
    )
    curves: dict[str, dict[str, list[list[tuple[int, float]]]]] = {title: {} for title in keys}
    for group, g in with_groups(runs).groupby("group", sort=True):
        for title, key in keys.items():
            histories = [tracking.metric_history(client, run_id, key) for run_id in g["run_id"]]
            if any(histories):
                curves[title][str(group)] = [h for h in histories if h]
    curves = {title: groups for title, groups in curves.items() if groups}
    if not curves:
        return ""
    learning_curves(curves).savefig(out / "curves.png")
    note = "Mean across seeds, band: 95% t-interval across seeds."
    return f"## Learning curves\n\n{note}\n\n![learning curves](curves.png)\n"


def write_report(
    runs: pd.DataFrame,
    out: Path,
    experiment: str,
    source: str | None = None,
    figures: bool = True,
    uri: str | None = None,
    heldout: bool = True,
) -> str:
    """Write ``report.md``, ``report.csv``, ``runs.csv``, ``completion.png``, the aggregate statistics and the
    learning curves of ``runs`` into ``out``, and with ``heldout``, where the experiment has evaluations of
    trained runs or of baselines, their held-out test table (:mod:`uavexp.report.heldout`: ``heldout.csv``,
    ``heldout_runs.csv``); the markdown. With ``figures``, each group's figures are copied
    beside it from the runs' store ``uri``."""
    runs, shared = shared_overrides(runs)
    table = build_table(runs)
    out.mkdir(parents=True, exist_ok=True)
    client = tracking.connect(uri)
    # The ranking first: a run's description (a sweep's parent) holds 8000 characters.
    markdown = header_markdown(experiment, source, shared) + "\n"
    markdown += aggregate_section(runs, out)
    markdown += "\n## Completion and failure breakdown\n\n" + table_markdown(table, shared)
    markdown += "\n" + curves_section(runs, out, client)
    frame = collect(experiment, uri) if heldout else None
    if frame is not None and not frame.empty:
        test = heldout_table(frame)
        markdown += "\n" + heldout_markdown(test)
        test.to_csv(out / "heldout.csv", index=False)
        frame.to_csv(out / "heldout_runs.csv", index=False)
    markdown += "\n" + runs_markdown(runs)
    if figures:
        markdown += "\n" + copy_figures(runs, out, uri)
    (out / "report.md").write_text(markdown)
    table.to_csv(out / "report.csv", index=False)
    runs.to_csv(out / "runs.csv", index=False)
    completion_figure(table).savefig(out / "completion.png")
    return markdown


def spans_worlds(experiment: str, uri: str | None) -> bool:
    """Whether the finished training runs and baseline evaluations (``policy=...``) of ``experiment`` cover more
    than one world family: a benchmark (:mod:`uavexp.report.benchmark`). A trained model tested in another world
    (``run=ID world=NAME``) does not make one. False when there is no such experiment (the usual error follows)."""
    try:
        runs = tracking.search_runs(tracking.connect(uri), experiment, "attributes.status = 'FINISHED'")
    except ValueError:
        return False
    worlds = {
        r.tags.get("uavexp.choice.world")
        for r in runs
        if r.tags.get("uavexp.kind") == "train"
        or (r.tags.get("uavexp.kind") == "eval" and "policy=" in r.tags.get("uavexp.overrides", ""))
    }
    return len(worlds) > 1


def write_benchmark_report(experiment: str, out: Path, uri: str | None, parts: Sequence[Path] = ()) -> str:
    """The benchmark's report (:mod:`uavexp.report.benchmark`) of every finished run of ``experiment``, and of the
    rows of ``parts`` (earlier parts' ``runs.csv``) whose runs the store does not hold: ``report.md`` (methods x
    families, the failure breakdown, the zero-shot table), ``heatmap.png``, ``zero_shot.png`` and ``runs.csv``
    in ``out``; the markdown. Without ``parts`` the experiment must be in the store; with them it may be absent
    (a report from the committed parts alone)."""
    from uavexp.report import aggregate, benchmark, mixtures

    client = tracking.connect(uri)
    try:
        frame = benchmark.runs_frame(tracking.search_runs(client, experiment, "attributes.status = 'FINISHED'"))
    except ValueError:
        if not parts:
            raise
        frame = pd.DataFrame()
    if parts:
        frame = merge_parts(frame, read_parts(parts))
    own, zero = benchmark.split_zero_shot(mixtures.place_mixtures(frame))
    tested, first_seed = benchmark.freshest_range(own)
    table = benchmark.matrix(tested)
    out.mkdir(parents=True, exist_ok=True)
    markdown = [
        f"# {experiment}: methods x world families",
        "",
        f"Generated by `uavexp-report experiment={experiment}` on {time.strftime('%Y-%m-%d')} from the finished "
        f"runs of MLflow experiment `{experiment}`"
        + (f" and the earlier parts {', '.join(f'`{p}`' for p in parts)}." if parts else "."),
        "",
        "Completion % on the family's own worlds: with several training seeds the mean and 95% Student-t "
        "interval across seeds, the number of seeds in brackets; a single run (the deterministic baselines) "
        "with its Wilson 95% interval over the episodes. One table per information setting; the oracle reads "
        f"the map in every setting. {benchmark.ABOVE_ORACLE} marks a cell above its row's oracle.",
        "",
    ]
    if first_seed is not None:
        earlier = len(own) - len(tested)
        markdown += [
            f"Test worlds: each run's worlds of its family from seed {first_seed:,}, the "
            "freshest test range of the runs"
            + (f"; {earlier} results on earlier ranges are in `runs.csv` only." if earlier else "."),
            "",
        ]
    breakdowns = []
    for setting, part in table.groupby("setting", sort=False) if not table.empty else []:
        part = part.drop(columns="setting")
        markdown += [
            f"## Setting `{setting}`",
            "",
            f"What the learned methods and the heuristic read: {benchmark.SETTINGS.get(str(setting), str(setting))}.",
            "",
            benchmark.matrix_markdown(part),
            f"![completion heatmap, {setting}](heatmap_{setting}.png)",
            "",
        ]
        benchmark.heatmap_figure(part, f"completion %, setting {setting}").savefig(out / f"heatmap_{setting}.png")
        summary, families = benchmark.aggregates(tested[tested["setting"] == setting])
        markdown += [f"### Aggregates across families, setting `{setting}`", ""]
        partial = benchmark.partial_methods(tested[tested["setting"] == setting])
        markdown += [benchmark.aggregates_markdown(summary, families, partial)]
        if not summary.empty:
            summary.to_csv(out / f"aggregate_{setting}.csv", index=False)
            scores, _ = benchmark.normalized_scores(tested[tested["setting"] == setting])
            aggregate.profile_figure(scores, tasks="families", score="normalized score").savefig(
                out / f"profile_{setting}.png"
            )
            markdown += [f"![performance profiles, {setting}](profile_{setting}.png)", ""]
        breakdowns += [f"### Setting `{setting}`", "", benchmark.breakdown_markdown(part)]
        held_out = benchmark.leave_one_out_markdown(part)
        if held_out:
            markdown += [
                f"### Leave one family out, setting `{setting}`",
                "",
                "Trained on the mixture of the other families and tested on this one, beside the generalist "
                "(trained on the mixture of all of them) and the best method trained on the family alone.",
                "",
                held_out,
            ]
    markdown += ["## Failure breakdown", "", *breakdowns]
    if not zero.empty:
        zero_table = benchmark.matrix(zero)
        markdown += [
            "## Zero-shot: trained on one family, tested on every family",
            "",
            benchmark.matrix_markdown(zero_table),
            "![zero-shot heatmap](zero_shot.png)",
            "",
            benchmark.breakdown_markdown(zero_table),
        ]
        benchmark.heatmap_figure(zero_table, "completion %, zero-shot").savefig(out / "zero_shot.png")
    # One row per run, a re-test with its trained run's method, setting and seed (as the tables count it).
    rows = frame if frame.empty else pd.concat([own, frame[~frame["run_id"].isin(own["run_id"])]])
    rows.to_csv(out / "runs.csv", index=False)
    text = "\n".join(markdown)
    (out / "report.md").write_text(text)
    return text


def parse_args(argv: Sequence[str]) -> dict[str, str]:
    args: dict[str, str] = {}
    for arg in argv:
        key, sep, value = arg.partition("=")
        if not sep or key not in _KEYS:
            raise ValueError(f"invalid argument {arg!r}: expected key=value with key one of {', '.join(_KEYS)}")
        args[key] = value
    if "experiment" not in args:
        raise ValueError("missing experiment=NAME (an MLflow experiment, e.g. reward_ablation)")
    return args


def main(argv: Sequence[str]) -> int:
    if any(a in ("-h", "--help") for a in argv):
        print(__doc__)
        return 0
    try:
        args = parse_args(argv)
        out = Path(args.get("out") or tracking.project_root() / "outputs" / "reports" / args["experiment"])
        parts = [Path(p) for p in args.get("parts", "").split(",") if p]
        if parts or spans_worlds(args["experiment"], args.get("tracking.uri")):
            print(write_benchmark_report(args["experiment"], out, args.get("tracking.uri"), parts))
            print(f"written to {out}/report.md, runs.csv, heatmap.png")
            return 0
        runs = load_runs(args.get("tracking.uri"), args["experiment"])
    except ValueError as e:
        print(f"uavexp-report: error: {e}", file=sys.stderr)
        return 2
    figures = args.get("figures", "true").lower() not in ("false", "0", "no")
    markdown = write_report(runs, out, args["experiment"], figures=figures, uri=args.get("tracking.uri"))
    print(markdown)
    print(f"written to {out}/report.md, report.csv, runs.csv, completion.png")
    return 0
