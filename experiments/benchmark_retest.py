"""Re-test the benchmark's finished training runs on the current test range (experiments/benchmark.yaml's
``eval.seed``): each on its own family, a run trained on a mixture of families (experiments/generalist.yaml)
on each family of it, and a run that left a family out (``train.leave_out``) on that family;
``uavexp-eval run=ID world=FAMILY +experiment=benchmark``, one after the other in this process. A test already
there (the run's own at the end of its training, or an earlier re-test) is skipped, so the script resumes
where it stopped. ``uavexp-report experiment=benchmark`` then counts each as its run's result.

    python experiments/benchmark_retest.py sqlite:///outputs/benchmark/mlflow.db [more overrides ...]
    python experiments/benchmark_retest.py URI --only RUN_ID,RUN_ID [more overrides ...]

``--only`` re-tests those training runs only (the ones a decision on the tuning worlds chose), not every run of
the store.
"""

from __future__ import annotations

import sys
import time

from uavexp import api, tracking
from uavexp.report import benchmark, mixtures


def main(uri: str, extra: list[str], only: set[str] | None = None) -> None:
    seed = api.config(["+experiment=benchmark", *extra]).eval.seed
    client = tracking.connect(uri)
    frame = benchmark.runs_frame(tracking.search_runs(client, "benchmark", "attributes.status = 'FINISHED'"))
    fresh = frame[(frame["eval_seed"] == seed) & (frame["test_levers"] == "")]  # a test with levers is another
    done = {(r.source or r.run_id, r.world) for r in fresh.itertuples()}  # (trained run, family) tested there
    todo = [
        (run, world)
        for _, run in frame[frame["kind"] == "train"].iterrows()
        if only is None or run["run_id"] in only
        for world in mixtures.tested_on(run)
        if (run["run_id"], world) not in done
    ]
    print(f"{len(todo)} tests to run on worlds from {seed:,} ({len(done)} there)", flush=True)
    for k, (run, world) in enumerate(todo, 1):
        t0 = time.perf_counter()
        overrides = [f"run={run['run_id']}", f"world={world}", "+experiment=benchmark", "render.episodes=0"]
        records = api.evaluate([*overrides, "eval.trajectories=0", f"tracking.uri={uri}", *extra])
        rate, took = (records["outcome"] == "success").mean(), time.perf_counter() - t0
        print(f"{k}/{len(todo)} {run['run_name']} ({world}): {100 * rate:.1f} % in {took:.1f} s", flush=True)


if __name__ == "__main__":
    args = sys.argv[2:]
    chosen = None
    if "--only" in args:
        at = args.index("--only")
        chosen = set(args[at + 1].split(","))
        del args[at : at + 2]
    main(sys.argv[1], args, chosen)
