"""The learning stage's ``predict`` step: the final network of a dataset and its predictions.

The best structure (``learn.best``) is trained on every labelled row of a dataset and rates every
grasp of the feature table: ``<out_dir>/predictions/<dataset>.parquet`` (object, i, j,
prediction, missing) and ``<out_dir>/models/<dataset>.pt`` (the dataset's network, then one per
set of features some grasps lack — f_pc of the silhouettes — trained on the same rows without
them: the fallback of ``learn.predict.fallback``).
"""

from __future__ import annotations

import logging
import math
from pathlib import Path

import numpy as np

from . import datasets as ds
from .files import models_file, parquet_bytes
from .settings import check_section, prediction_files
from .train import GraspQualityRegressor, TrainSettings, set_torch_threads

log = logging.getLogger("icrcage.learn")


def run_predict(section: dict, features: dict, table_path, dataset: str, out=None, model_out=None,
                tracking: dict | None = None) -> Path:
    """The ``predict`` step: train the best structure on every row of ``dataset``; predict
    every grasp of the feature table at ``table_path``; returns the predictions' path.

    A grasp that lacks a feature the dataset's network uses (f_pc of a silhouette: the cage stage
    scores the known objects) is rated, with ``learn.predict.fallback``, by the same structure
    trained on the same rows without the features it lacks; the column ``missing`` of the
    predictions names them ("" for the dataset's own network). Without the fallback its
    prediction is NaN.
    """
    import pandas as pd

    from icrcage.outputs import atomic_write, output_set
    from icrcage.tracking import stage_run

    s = check_section(section)
    settings = TrainSettings.from_section(s["train"])
    default_out, default_model_out = prediction_files(s, dataset)
    out = Path(out) if out else default_out
    model_out = Path(model_out) if model_out else default_model_out
    set_torch_threads(s["threads"])
    table = ds.read_table(table_path)
    d, rows, cols, _, X, y = ds.dataset_matrix(table, features, s, dataset)
    X_all = table[cols].to_numpy(dtype=np.float64)
    # the distinct patterns of present features: all present -> the dataset's own network; some
    # -> a fallback network on those; none -> no prediction
    patterns, which = np.unique(np.isfinite(X_all), axis=0, return_inverse=True)
    which = which.ravel()
    lacked = [[c for c, f in zip(cols, p) if not f] for p in patterns]
    missing = np.array([",".join(names) for names in lacked], dtype=object)[which]
    complete = patterns.all(axis=1)[which]
    fallbacks = ([k for k, p in enumerate(patterns) if p.any() and not p.all()]
                 if s["predict"]["fallback"] else [])
    params = {"structure": s["best"], "dataset": dataset, "seed": s["seed"], "train": s["train"],
              "features": cols, "rows": len(rows), "fallbacks": [lacked[k] for k in fallbacks]}
    with stage_run("learn", params=params, tracking=tracking, run_name=f"predict {dataset}",
                   tags={"icrcage.learn.step": "predict", "icrcage.learn.dataset": dataset}) as run:
        model = GraspQualityRegressor(s["best"], settings, random_state=s["seed"]).fit(X, y)
        prediction = np.full(len(table), np.nan)
        prediction[complete] = model.predict(X_all[complete])
        models = [model.to_bytes(cols)]
        for k in fallbacks:
            pattern, where = patterns[k], which == k
            fallback = GraspQualityRegressor(s["best"], settings,
                                             random_state=s["seed"]).fit(X[:, pattern], y)
            prediction[where] = fallback.predict(X_all[where][:, pattern])
            models.append(fallback.to_bytes([c for c, f in zip(cols, pattern) if f]))
            log.info("learn: %s without %s (train rmse %.4f) rates %d grasps that lack it",
                     dataset, missing[where][0], fallback.loss_curve_[-1], int(where.sum()))
        frame = pd.DataFrame({"object": table["object"].to_numpy(), "i": table["i"].to_numpy(),
                              "j": table["j"].to_numpy(), "prediction": prediction,
                              "missing": missing.astype(str)})
        with output_set():
            atomic_write(model_out, models_file(models))
            atomic_write(out, parquet_bytes(frame))
        run.log_history("train_rmse", model.loss_curve_)
        rated = int(np.isfinite(prediction).sum())
        run.log_metrics({"train_rmse": model.loss_curve_[-1] if model.loss_curve_ else float("nan"),
                         "predicted_rows": rated, "fallback_rows": rated - int(complete.sum())})
        run.log_artifact(out)
        run.log_artifact(model_out)
        log.info("learn: %s on all %d rows of %s (train rmse %.4f): predicted %d grasps "
                 "(%d by a network without a missing feature) -> %s",
                 s["best"], len(rows), dataset, model.loss_curve_[-1] if model.loss_curve_ else math.nan,
                 rated, rated - int(complete.sum()), out)
    return out
