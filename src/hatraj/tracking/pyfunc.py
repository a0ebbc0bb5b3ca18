"""The consistency planner as an MLflow pyfunc model (``mlflow models serve`` ready).

Input: a DataFrame with one column ``scene`` holding scene JSON strings (the README's
format); output: a DataFrame with one column ``result`` holding the CLI's JSON result line.
Serving: ``mlflow models serve -m models:/hatraj-planner/latest --env-manager local``, then
``POST /invocations`` with ``{"dataframe_records": [{"scene": "{...}"}]}``.
"""

from __future__ import annotations

import json
import threading
from pathlib import Path
from typing import Any

import mlflow
import pandas as pd

__all__ = ["PlannerModel", "log_planner_model"]


class PlannerModel(mlflow.pyfunc.PythonModel):
    """Loads :class:`hatraj.planner.planner.Planner` from the model's artifacts. Requests
    are planned one at a time (a server may call ``predict`` from several threads; the
    planner's collision caches are not shared-state safe, and planning uses every core)."""

    def load_context(self, context) -> None:
        from hatraj.planner.planner import Planner

        self._lock = threading.Lock()
        self.planner = Planner.load(
            context.artifacts["checkpoint"], device="auto", params=context.artifacts["params"]
        )
        cfg = json.loads(Path(context.artifacts["config"]).read_text())
        self.n_candidates = int(cfg["n_candidates"])

    def predict(self, context, model_input: pd.DataFrame, params: dict | None = None):
        from hatraj.data.scene import SceneError, scene_from_dict

        out = []
        for text in model_input["scene"]:
            try:
                scene = scene_from_dict(json.loads(text))
                with self._lock:
                    self.planner.check_scene(scene)
                    res = self.planner.plan(scene, n_candidates=self.n_candidates).to_json()
            except (SceneError, ValueError) as exc:
                res = {"error": str(exc)}
            out.append(json.dumps(res))
        return pd.DataFrame({"result": out})


def log_planner_model(
    checkpoint: str | Path,
    params_file: str | Path,
    n_candidates: int,
    example_scene: dict[str, Any],
    registered_model_name: str | None = "hatraj-planner",
    work_dir: str | Path = "build",
):
    """Log (and register) the planner in the active MLflow run; returns the model info."""
    from mlflow.models import infer_signature

    work = Path(work_dir)
    work.mkdir(parents=True, exist_ok=True)
    cfg = work / "planner_config.json"
    cfg.write_text(json.dumps({"n_candidates": n_candidates}))
    example = pd.DataFrame({"scene": [json.dumps(example_scene)]})
    signature = infer_signature(example, pd.DataFrame({"result": ["{}"]}))
    return mlflow.pyfunc.log_model(
        name="planner",
        python_model=PlannerModel(),
        artifacts={"checkpoint": str(checkpoint), "params": str(params_file), "config": str(cfg)},
        signature=signature,
        input_example=example,
        registered_model_name=registered_model_name,
        pip_requirements=["hatraj", "torch", "pin", "ompl", "mlflow"],
    )
