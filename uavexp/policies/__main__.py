"""Ship a training run's model as a package policy: ``python -m uavexp.policies RUN_ID [NAME] [tracking.uri=URI]``.

Copies the run's ``model/model.zip`` and ``config.yaml`` into ``uavexp/policies``
and writes ``NAME.json`` with the run id, the command, its commit and its
evaluation (completion per obstacle count, and the world seed it started from),
and its tests on other worlds (``uavexp-eval run=RUN_ID world=FAMILY``, e.g. a
generalist's on each family: per test its world, first world seed, episodes,
obstacle count and completion).
"""

from __future__ import annotations

import sys
import tempfile

from uavexp import tracking
from uavexp.policies import DEFAULT, ship


def main(argv: list[str]) -> int:
    uri = next((a.split("=", 1)[1] for a in argv if a.startswith("tracking.uri=")), None)
    args = [a for a in argv if not a.startswith("tracking.uri=")]
    if not 1 <= len(args) <= 2:
        print(__doc__, file=sys.stderr)
        return 2
    run_id, name = args[0], args[1] if len(args) > 1 else DEFAULT
    client = tracking.connect(uri)
    run = tracking.get_run(client, run_id)
    with tempfile.TemporaryDirectory() as tmp:
        model = tracking.download(client, run_id, "model/model.zip", tmp)
        config = tracking.download(client, run_id, "config.yaml", tmp)
        metrics = run.metrics
        completion = {
            k.split("/")[1].split("_")[1]: round(v, 4)
            for k, v in sorted(metrics.items())
            if k.startswith("eval/obstacles_") and k.endswith("/completion_rate")
        }
        info = {
            "run_id": run_id,
            "run_name": run.name,
            "command": f"uavexp-train {run.tags.get('uavexp.overrides', '')}".strip(),
            "commit": run.tags.get("mlflow.source.git.commit", ""),
            "completion": completion,
            # Where ``completion`` was measured: the first world seed of each obstacle count's episodes.
            "eval_seed": int(run.params.get("eval.seed", 1_000_000)),
            "train_wall_time_s": metrics.get("train/wall_time_s"),
        }
        tests = []
        for test in tracking.evaluations_of(client, run):
            for key, value in sorted(test.metrics.items()):  # its one obstacle count (the family's)
                if key.startswith("eval/obstacles_") and key.endswith("/completion_rate"):
                    tests.append({
                        "world": test.tags.get("uavexp.choice.world", ""),
                        "eval_seed": int(test.params.get("eval.seed", 1_000_000)),
                        "episodes": int(test.params.get("eval.episodes", 0)),
                        "obstacles": int(key.split("/")[1].split("_")[1]),
                        "completion": round(value, 4),
                    })  # fmt: skip
                    break
        if tests:
            info["tests"] = sorted(tests, key=lambda t: (t["eval_seed"], t["world"]))
        path = ship(model, config, info, name)
    print(f"shipped {run_id} as {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
