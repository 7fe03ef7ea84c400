"""Reading runs back from a real SQLite store: a trained run's evaluations are found by its id."""

from __future__ import annotations

from runner_helpers import uri_of

from uavexp import tracking


def test_the_evaluations_of_a_run_are_the_finished_ones_of_its_model_in_its_experiment(tmp_path):
    client = tracking.connect(uri_of(tmp_path))
    ours, other = (client.create_experiment(name) for name in ("benchmark", "elsewhere"))
    trained = client.create_run(ours, run_name="train").info.run_id

    def evaluation(experiment: str, overrides: str, finished: bool = True) -> str:
        run_id = client.create_run(experiment, tags={"uavexp.overrides": overrides}).info.run_id
        client.set_terminated(run_id, "FINISHED" if finished else "FAILED")
        return run_id

    windy = evaluation(ours, f"run={trained} world=windy +experiment=benchmark")
    evaluation(ours, f"run={trained} world=gusty", finished=False)  # failed: not a result
    evaluation(ours, "run=0123456789abcdef world=windy")  # another run's model
    evaluation(other, f"run={trained} world=windy")  # the same model, in another experiment
    found = tracking.evaluations_of(client, tracking.get_run(client, trained))
    assert [r.run_id for r in found] == [windy]
