"""Re-test the benchmark's finished training runs on the current test range (experiments/benchmark.yaml's
``eval.seed``), each on its own family: ``uavexp-eval run=ID world=FAMILY +experiment=benchmark``, one
after the other in this process. A run already re-tested there is skipped, so the script resumes where it
stopped. ``uavexp-report experiment=benchmark`` then counts each re-test as its run's result.

    python experiments/benchmark_retest.py sqlite:///outputs/benchmark/mlflow.db [more overrides ...]
"""

from __future__ import annotations

import sys
import time

from uavexp import api, tracking
from uavexp.report import benchmark


def main(uri: str, extra: list[str]) -> None:
    seed = api.config(["+experiment=benchmark", *extra]).eval.seed
    client = tracking.connect(uri)
    frame = benchmark.runs_frame(tracking.search_runs(client, "benchmark", "attributes.status = 'FINISHED'"))
    own, _ = benchmark.split_zero_shot(frame)  # the re-tests: own-family rows of another run (their source)
    done = set(own.loc[(own["source"] != "") & (own["eval_seed"] == seed), "source"])
    todo = own[(own["kind"] == "train") & (own["eval_seed"] != seed) & ~own["run_id"].isin(done)]
    print(f"{len(todo)} runs to re-test on worlds from {seed:,} ({len(done)} done)", flush=True)
    for k, run in enumerate(todo.itertuples(), 1):
        t0 = time.perf_counter()
        overrides = [f"run={run.run_id}", f"world={run.world}", "+experiment=benchmark", "render.episodes=0"]
        records = api.evaluate([*overrides, "eval.trajectories=0", f"tracking.uri={uri}", *extra])
        rate, took = (records["outcome"] == "success").mean(), time.perf_counter() - t0
        print(f"{k}/{len(todo)} {run.run_name} ({run.world}): {100 * rate:.1f} % in {took:.1f} s", flush=True)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2:])
