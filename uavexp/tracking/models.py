"""A trained policy as an MLflow model: a pyfunc that maps a batch of observations to actions.

Every training run logs its policy this way (:meth:`uavexp.tracking.RunLogger.log_policy_model`), beside the SB3 zip
``model/model.zip``. The model then appears under the experiment's Models in the MLflow UI, can be
registered, and loads without knowing SB3::

    model = mlflow.pyfunc.load_model(f"models:/{model_id}")    # or runs:/<run id>/policy
    actions = model.predict(observations)                       # (B, obs_dim) float32 -> (B,) int64

The pyfunc acts deterministically (the policy's mode), as the evaluation protocol does.

Example:
    >>> import numpy as np
    >>> policy = PolicyModel()
    >>> policy.model = type("Fixed", (), {"predict": lambda self, obs, deterministic: (np.zeros(len(obs)), None)})()
    >>> policy.predict(None, np.zeros((3, 40), dtype=np.float32)).tolist()
    [0, 0, 0]
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

import mlflow.pyfunc
import numpy as np
from mlflow.pyfunc import PythonModel

if TYPE_CHECKING:
    from uavexp.tracking.spool import ModelOp

#: The artifact path of the pyfunc model in a run (``runs:/<run id>/policy``).
MODEL_NAME = "policy"


class PolicyModel(PythonModel):
    """The pyfunc's Python model: loads the SB3 zip it was logged with and predicts actions."""

    model: Any = None

    def load_context(self, context: Any) -> None:
        from uavexp.agents.learned import load_model

        self.model = load_model(context.artifacts["sb3_zip"], inference=True)

    # An ``np.ndarray`` input hint; the logged model's signature is given explicitly (:func:`signature_of`).
    def predict(self, context: Any, model_input: np.ndarray, params: dict[str, Any] | None = None) -> np.ndarray:
        obs = np.asarray(model_input, dtype=np.float32)
        actions, _ = self.model.predict(obs, deterministic=True)
        return np.asarray(actions, dtype=np.int64).reshape(len(obs))


#: The model's code, as MLflow's models-from-code loads it (no pickled object in the model).
_MODEL_CODE = """from mlflow.models import set_model

from uavexp.tracking.models import PolicyModel

set_model(PolicyModel())
"""


def signature_of(observations: np.ndarray) -> Any:
    """The pyfunc's signature for observations like ``observations``: a float32 batch of their width in, an
    int64 action per row out. Given explicitly, MLflow does not load and run the model at logging to infer
    it from an input example (1-2 s per training run, most of it importing and loading the policy again).

    >>> signature_of(np.zeros((4, 46), dtype=np.float32)).inputs.to_dict()[0]["tensor-spec"]
    {'dtype': 'float32', 'shape': (-1, 46)}
    """
    from mlflow.models import ModelSignature
    from mlflow.types.schema import Schema, TensorSpec

    width = int(np.asarray(observations).shape[-1])
    return ModelSignature(
        inputs=Schema([TensorSpec(np.dtype(np.float32), (-1, width))]),
        outputs=Schema([TensorSpec(np.dtype(np.int64), (-1,))]),
    )


def deliver_model(client: Any, run_id: str, op: ModelOp) -> None:
    """Log the model of operation ``op`` to run ``run_id`` (the spool's handler of ``model`` operations); not
    again if an earlier try may have reached the store and the run has its model already."""
    import logging
    import tempfile
    from importlib import metadata

    from mlflow.models import Model

    exp_id = client.get_run(run_id).info.experiment_id
    if op.uncertain:
        found = client.search_logged_models(experiment_ids=[exp_id], filter_string=f"source_run_id = '{run_id}'")
        if any(m.name == MODEL_NAME for m in found):
            return
    with tempfile.TemporaryDirectory() as tmp:
        code = Path(tmp) / "policy_model.py"
        code.write_text(_MODEL_CODE)
        quiet = logging.getLogger("mlflow.pyfunc")
        level = quiet.level
        quiet.setLevel(logging.WARNING)  # not MLflow's notes on models from code
        try:
            with _fluent_store(client.tracking_uri, exp_id):
                Model.log(
                    None,  # the artifact path: MLflow 3 names a model by ``name``
                    name=MODEL_NAME,
                    flavor=mlflow.pyfunc,
                    run_id=run_id,
                    python_model=str(code),
                    artifacts={"sb3_zip": op.zip},
                    signature=signature_of(np.load(op.observations)),
                    # The package (and through it SB3 and torch) is what loading needs; nothing is inferred.
                    pip_requirements=[f"uavexp=={metadata.version('uavexp')}"],
                )
        finally:
            quiet.setLevel(level)


@contextmanager
def _fluent_store(uri: str, experiment_id: str) -> Iterator[None]:
    """MLflow's current store and experiment (where ``Model.log`` creates a model) set to ``uri`` and
    ``experiment_id`` for the duration, and put back after: a user's own ``mlflow.set_experiment`` stands."""
    from mlflow.tracking import fluent

    uri_before, exp_before = mlflow.get_tracking_uri(), fluent._active_experiment_id
    env_before = os.environ.get("MLFLOW_EXPERIMENT_ID")
    mlflow.set_tracking_uri(uri)
    setattr(fluent, "_active_experiment_id", experiment_id)  # noqa: B010 (MLflow types the global None)
    try:
        yield
    finally:
        mlflow.set_tracking_uri(uri_before)
        fluent._active_experiment_id = exp_before
        if env_before is None:
            os.environ.pop("MLFLOW_EXPERIMENT_ID", None)
        else:
            os.environ["MLFLOW_EXPERIMENT_ID"] = env_before
