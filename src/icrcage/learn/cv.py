"""k-fold cross-validation of one network structure on one dataset (thesis §4.5.3, Tables 6, 7, 11).

Folds are scikit-learn's ``KFold(n_splits, shuffle=True, random_state=seed)`` over the dataset's
rows: fixed by the seed, disjoint, covering every row, the same for every structure and for every
ablation of a dataset (the ablation compares losses on the same test rows).

Metrics of a fold, on its test rows (:func:`fold_metrics`):

* ``rmse``: root-mean-square error (the thesis's loss function, in the labels' [0, 1] units);
* ``nse``: the normalised squared error as OpenNN defines it, sum of squared errors over the sum of
  squared deviations of the targets from their mean (= 1 - R², scikit-learn's ``r2_score``);
* ``rmse_scaled``: the RMSE after scaling the targets to [-1, 1] by the dataset's minimum and
  maximum, as OpenNN's default target scaling does: ``2 * rmse / (max - min)`` — the metric that
  compares with the thesis's "loss" column (docs/learn.md says why);
* ``correlation``: Pearson's r of prediction and label (``scipy.stats.pearsonr``).

:func:`summarize` gives the mean and the standard deviation over the folds. :func:`run_cv` is the
stage's ``cv`` step (one Snakemake job): one dataset of the feature table, its files and its
MLflow runs (one nested run per fold).
"""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from icrcage.errors import UserError

from . import datasets as ds
from .files import models_bytes, parquet_bytes
from .networks import structure
from .settings import CV_FILES, check_section, cv_dir
from .train import GraspQualityRegressor, TrainSettings, set_torch_threads

log = logging.getLogger("icrcage.learn")

METRICS = ("rmse", "nse", "rmse_scaled", "correlation")


def make_folds(n: int, n_splits: int, seed: int) -> np.ndarray:
    """(n,) int64 fold of each row, from ``KFold(n_splits, shuffle=True, random_state=seed)``."""
    from sklearn.model_selection import KFold

    if not isinstance(n_splits, int) or isinstance(n_splits, bool) or n_splits < 2:
        raise UserError(f"learn.folds={n_splits!r}: must be an integer >= 2")
    if n < n_splits:
        raise UserError(f"{n} labelled rows: fewer than learn.folds={n_splits}")
    fold = np.empty(n, dtype=np.int64)
    for k, (_, test) in enumerate(KFold(n_splits, shuffle=True, random_state=seed).split(np.empty(n))):
        fold[test] = k
    return fold


def fold_metrics(y, prediction, label_range: tuple[float, float] | None = None) -> dict[str, float]:
    """The metrics of one fold (see the module docstring) from (n,) labels and predictions."""
    from scipy.stats import pearsonr
    from sklearn.metrics import mean_squared_error, r2_score

    y = np.asarray(y, dtype=np.float64)
    p = np.asarray(prediction, dtype=np.float64)
    rmse = float(np.sqrt(mean_squared_error(y, p)))
    lo, hi = label_range if label_range is not None else (float(y.min()), float(y.max()))
    span = hi - lo
    constant = np.ptp(y) == 0 or np.ptp(p) == 0
    return {
        "rmse": rmse,
        "nse": float(1.0 - r2_score(y, p)) if np.ptp(y) > 0 else float("nan"),
        "rmse_scaled": 2.0 * rmse / span if span > 0 else float("nan"),
        "correlation": float("nan") if constant else float(pearsonr(y, p).statistic),
    }


def summarize(folds: list[dict]) -> dict[str, float]:
    """``<metric>_mean`` and ``<metric>_std`` (over folds, ddof=0) of every metric."""
    out = {}
    for m in (*METRICS, "train_rmse"):
        values = np.array([f[m] for f in folds if m in f], dtype=np.float64)
        if len(values):
            out[f"{m}_mean"] = float(np.nanmean(values)) if np.isfinite(values).any() else float("nan")
            out[f"{m}_std"] = float(np.nanstd(values)) if np.isfinite(values).any() else float("nan")
    return out


def cross_validate(X, y, structure: str, settings: TrainSettings, n_splits: int, seed: int,
                   folds: list[int] | None = None,
                   on_fold: Callable[[int, GraspQualityRegressor, dict], None] | None = None) -> dict:
    """k-fold CV of ``structure`` on ``X`` (n, d) float, ``y`` (n,) float.

    Parameters
    ----------
    settings : TrainSettings
    n_splits, seed : int
      The folds (:func:`make_folds`); fold ``k``'s network is trained with ``random_state=seed + k``.
    folds : list of int, optional
      Run only these folds (default: all).
    on_fold : callable, optional
      Called after each fold with ``(k, fitted model, metrics)``.

    Returns
    -------
    dict with ``fold`` ((n,) int64 fold of each row), ``prediction`` ((n,) float64, out-of-fold;
    NaN on rows of folds not run), ``folds`` (list of per-fold metric dicts with ``fold``,
    ``train_rmse``, ``n_iter``, ``fit_s``), ``loss_curves`` (list of per-iteration training RMSE per
    fold), ``models`` (list of bytes), ``summary`` (:func:`summarize`).
    """
    X = np.asarray(X, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    fold = make_folds(len(y), n_splits, seed)
    run = list(range(n_splits)) if folds is None else [int(k) for k in folds]
    bad = [k for k in run if not 0 <= k < n_splits]
    if bad:
        raise UserError(f"folds {bad}: outside 0..{n_splits - 1}")
    label_range = (float(y.min()), float(y.max()))
    prediction = np.full(len(y), np.nan)
    per_fold, curves, models = [], [], []
    for k in run:
        train, test = fold != k, fold == k
        t0 = time.perf_counter()
        model = GraspQualityRegressor(structure, settings, random_state=seed + k).fit(X[train], y[train])
        prediction[test] = model.predict(X[test])
        metrics = fold_metrics(y[test], prediction[test], label_range)
        metrics.update(fold=k, train_rmse=model.loss_curve_[-1] if model.loss_curve_ else float("nan"),
                       n_iter=model.n_iter_, fit_s=time.perf_counter() - t0,
                       n_train=int(train.sum()), n_test=int(test.sum()))
        per_fold.append(metrics)
        curves.append(list(model.loss_curve_))
        models.append(model)
        log.info("learn: %s fold %d/%d: test rmse %.4f, r %.4f, %d iterations, %.1f s", structure,
                 k + 1, n_splits, metrics["rmse"], metrics["correlation"], model.n_iter_,
                 metrics["fit_s"])
        if on_fold is not None:
            on_fold(k, model, metrics)
    return {"fold": fold, "prediction": prediction, "folds": per_fold, "loss_curves": curves,
            "models": models, "summary": summarize(per_fold)}


def run_cv(section: dict, features: dict, table_path, dataset: str, structure_name: str,
           drop: str | None = None, out: str | Path | None = None,
           tracking: dict | None = None) -> dict:
    """The ``cv`` step: k-fold CV of one structure on one dataset (without ``drop``) of the
    feature table at ``table_path``; writes :data:`.settings.CV_FILES` under ``out`` (default
    :func:`.settings.cv_dir`) and returns what cv.json holds."""
    import pandas as pd

    from icrcage.outputs import atomic_write, output_set
    from icrcage.tracking import child_run, stage_run

    s = check_section(section)
    structure(structure_name)
    settings = TrainSettings.from_section(s["train"])
    out = Path(out) if out is not None else cv_dir(s, dataset, structure_name, drop)
    set_torch_threads(s["threads"])
    table = ds.read_table(table_path)
    d, rows, cols, left_out, X, y = ds.dataset_matrix(table, features, s, dataset, drop)
    params = {"structure": structure_name, "dataset": dataset, "sources": list(d.sources),
              "drop": drop or "", "folds": s["folds"], "seed": s["seed"], "threads": s["threads"],
              "train": s["train"], "rows": len(rows)}
    tags = {"icrcage.learn.step": "ablation" if drop else "cv", "icrcage.learn.dataset": dataset,
            "icrcage.learn.structure": structure_name}
    name = f"cv {structure_name} {dataset}" + (f" without {drop}" if drop else "")
    with stage_run("learn", params=params, tracking=tracking, run_name=name, tags=tags) as run:
        if X is None:
            # the dataset does not use this feature (NaN on its rows): nothing to remove
            result = {"dataset": dataset, "structure": structure_name, "drop": drop,
                      "skipped": f"{drop} is not among the features of {dataset}",
                      "features": cols, "left_out": left_out}
            with output_set():  # cv.json last: the set's marker
                atomic_write(out / "oof.parquet", parquet_bytes(pd.DataFrame(
                    {"object": [], "i": [], "j": [], "label": [], "fold": [], "prediction": []})))
                atomic_write(out / "models.pt", models_bytes([], cols))
                atomic_write(out / "cv.json", json.dumps(result, indent=1))
            log.info("learn: %s: skipped (%s)", name, result["skipped"])
            for f in CV_FILES:
                run.log_artifact(out / f)
            return result
        log.info("learn: %s: %d rows, features %s", name, len(rows), ", ".join(cols))
        from icrcage.progress import Progress

        folds_done = Progress(log, f"learn: {name}", s["folds"], "folds", every_s=0)

        def on_fold(k, model, metrics):
            folds_done.update(k + 1)  # one line per fold (each trains a network): rate and ETA
            fold_params = {**params, "fold": k, "random_state": s["seed"] + k}
            with child_run(run, f"{name} fold {k}", params=fold_params,
                           tags={**tags, "icrcage.stage": "learn.fold"}) as fold_run:
                fold_run.log_history("train_rmse", model.loss_curve_)
                fold_run.log_history("evolution_rmse", model.generation_loss_)
                # train_rmse is the last point of its history; fold is a parameter
                fold_run.log_metrics({k: v for k, v in metrics.items()
                                      if k not in ("train_rmse", "fold")})
                if fold_run.active:
                    import tempfile

                    with tempfile.TemporaryDirectory() as tmp:
                        path = Path(tmp) / f"model_fold{k}.pt"
                        path.write_bytes(model.to_bytes(cols))
                        fold_run.log_artifact(path, "model")

        res = cross_validate(X, y, structure_name, settings, s["folds"], s["seed"], on_fold=on_fold)
        sub = table.iloc[rows]
        oof = pd.DataFrame({"object": sub["object"].to_numpy(), "i": sub["i"].to_numpy(),
                            "j": sub["j"].to_numpy(), "label": y, "fold": res["fold"],
                            "prediction": res["prediction"]})
        result = {"dataset": dataset, "sources": list(d.sources), "structure": structure_name,
                  "drop": drop, "features": cols, "left_out": left_out, "rows": len(rows),
                  "folds": s["folds"], "seed": s["seed"], "train": s["train"],
                  "label_range": [float(y.min()), float(y.max())],
                  "summary": res["summary"], "per_fold": res["folds"],
                  "loss_curves": res["loss_curves"]}
        with output_set():  # cv.json last: the set's marker
            atomic_write(out / "oof.parquet", parquet_bytes(oof))
            atomic_write(out / "models.pt", models_bytes(res["models"], cols))
            atomic_write(out / "cv.json", json.dumps(result, indent=1, allow_nan=True))
        run.log_metrics(res["summary"])
        for f in CV_FILES:
            run.log_artifact(out / f)
        sm = res["summary"]
        log.info("learn: %s: mean test rmse %.4f (sd %.4f), r %.4f (sd %.4f)", name,
                 sm["rmse_mean"], sm["rmse_std"], sm["correlation_mean"], sm["correlation_std"])
    return result
