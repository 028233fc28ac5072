"""The learning stage (thesis §4.5): cross-validation jobs, final networks, tables and figures.

Steps, each one ``icrcage learn <step>`` and one kind of Snakemake job:

* ``cv``: k-fold CV of one structure on one dataset, optionally without one feature (ablation);
  writes ``cv.json`` (per-fold and mean metrics, loss curves, features used), ``oof.parquet``
  (object, i, j, label, fold, prediction: the out-of-fold predictions) and ``models.pt`` (the
  fold networks) under :func:`cv_dir`;
* ``predict``: the best structure trained on every row of a dataset, predicting every grasp of the
  feature table: ``<out_dir>/predictions/<dataset>.parquet`` (object, i, j, prediction, missing)
  and ``<out_dir>/models/<dataset>.pt`` (a list of networks: the dataset's, then one per set of
  features some grasps lack, e.g. f_pc of the silhouettes, trained on the same rows without them);
* ``tables``: merges the CV results into Tables 6, 7, 11 and the comparisons (``compare_*``),
  beside the published values (package data), and draws Figures 17 and 18;
* ``figures``: the best grasps per object (Figures 19–40).

Every step is an MLflow stage run (``icrcage.stage=learn``, tag ``icrcage.learn.step``); a ``cv``
job nests one run per fold under its stage run (:func:`icrcage.tracking.child_run`) with the
parameters, the per-iteration training RMSE as a metric history, the fold's metrics and its model.
"""

from __future__ import annotations

import io
import json
import logging
import math
from importlib import resources
from pathlib import Path

import numpy as np

from icrcage.errors import UserError

from . import datasets as ds
from .defaults import learn_defaults
from .networks import structure
from .train import TrainSettings

log = logging.getLogger("icrcage.learn")

#: the partial-cage feature, ablated when the cage stage runs
PARTIAL_CAGE = "f_pc"


def merged(section: dict | None) -> dict:
    """``section`` over the defaults of config/learn/default.yaml (nested mappings merged key by
    key; :func:`.defaults.learn_defaults`, the one source of the section's defaults)."""
    from icrcage.config import merge_defaults

    return merge_defaults(learn_defaults(), section)


def _int(section, key, low):
    v = section[key]
    if not isinstance(v, int) or isinstance(v, bool) or v < low:
        raise UserError(f"learn.{key}={v!r}: must be an integer >= {low}")


def check_section(section: dict) -> None:
    """UserError (one line) for an impossible value of the learn section."""
    s = merged(section)
    structs = s["structures"]
    if not isinstance(structs, (list, tuple)) or not structs:
        raise UserError(f"learn.structures={structs!r}: expected a non-empty list of structures")
    for name in structs:
        structure(name)
    if len(set(structs)) != len(structs):
        raise UserError(f"learn.structures={list(structs)}: a structure is listed twice")
    structure(s["best"])
    if s["best"] not in structs:
        raise UserError(f"learn.best={s['best']}: must be one of learn.structures={list(structs)}")
    _int(s, "folds", 2)
    _int(s, "seed", 0)
    _int(s, "threads", 1)
    TrainSettings.from_section(s["train"])
    if not isinstance(s["predict"]["fallback"], bool):
        raise UserError(f"learn.predict.fallback={s['predict']['fallback']!r}: expected true or false")
    k = s["best_grasps"]["k"]
    if not isinstance(k, int) or isinstance(k, bool) or k < 1:
        raise UserError(f"learn.best_grasps.k={k!r}: must be an integer >= 1")
    feats = s["ablation"]["features"]
    if feats is not None and (not isinstance(feats, (list, tuple))
                              or not all(isinstance(f, str) and f.startswith("f_") for f in feats)):
        raise UserError(f"learn.ablation.features={feats!r}: expected null or a list of f_* names")
    for key in ("datasets",):
        v = s[key]
        if v is not None and (not isinstance(v, (list, tuple)) or not all(isinstance(x, str) for x in v)):
            raise UserError(f"learn.{key}={v!r}: expected null or a list of dataset names")


# --------------------------------------------------------------------------------------------
# file names (cheap: the Snakefile calls these)


def cv_dir(section: dict, dataset: str, structure_name: str, drop: str | None = None) -> Path:
    """``<out_dir>/cv/<dataset>/<structure>`` or ``<out_dir>/ablation/<dataset>/without_<f>``."""
    out = Path(merged(section)["out_dir"])
    if drop:
        return out / "ablation" / dataset / f"without_{drop}"
    return out / "cv" / dataset / structure_name


CV_FILES = ("cv.json", "oof.parquet", "models.pt")


def ablation_features(section: dict, cage_enabled: bool) -> list[str]:
    """The features Table 11 removes one at a time: ``learn.ablation.features``, or the eight
    thesis features plus f_pc when the cage stage runs."""
    s = merged(section)
    if not s["ablation"]["enabled"]:
        return []
    if s["ablation"]["features"] is not None:
        return list(s["ablation"]["features"])
    return [*ds.THESIS_FEATURES, *([PARTIAL_CAGE] if cage_enabled else [])]


def table_files(section: dict, features: dict) -> list[str]:
    """The tables the ``tables`` step writes (CSV and Markdown)."""
    s = merged(section)
    out = Path(s["tables_dir"])
    names = ["table6", "table7"]
    if s["ablation"]["enabled"]:
        names.append("table11")
    names += comparison_stems(s, features)
    return [str(out / f"{n}.{ext}") for n in names for ext in ("csv", "md")]


def figure_files(section: dict, objects: list[str]) -> dict[str, list[str]]:
    """``tables``: Figures 17 and 18; ``best``: the best-grasp figure of each object."""
    s = merged(section)
    if not s["figures"]["enabled"]:
        return {"tables": [], "best": []}
    out = Path(s["figures_dir"])
    return {"tables": [str(out / "fig17_class_histogram.png"), str(out / "fig18_training_loss.png")],
            "best": [str(out / f"fig_best_grasps_{o}.png") for o in objects]}


def comparison_stems(section: dict, features: dict) -> list[str]:
    """``compare_<a>_vs_<b>`` for every pair of label sources (the plain ones: D_S and each user
    file), and ``compare_<d>_vs_P_<d>`` (labels against out-of-fold predictions) per dataset."""
    s = merged(section)
    sets = ds.dataset_list(features, s)
    plain = [d.name for d in ds.dataset_list(features, {**s, "datasets": None, "combinations": False})]
    stems = [f"compare_{a}_vs_{b}" for k, a in enumerate(plain) for b in plain[k + 1:]]
    wanted = s["compare"]["datasets"]
    stems += [f"compare_{d.name}_vs_P_{d.name}" for d in sets if wanted is None or d.name in wanted]
    return stems


# --------------------------------------------------------------------------------------------
# common


def _set_threads(section: dict) -> None:
    import torch

    torch.set_num_threads(int(merged(section)["threads"]))


def read_table(path):
    """The feature table (features.parquet); UserError when it is missing or unreadable."""
    import pandas as pd

    path = Path(path)
    if not path.is_file():
        raise UserError(f"{path}: no feature table (run `icrcage features` first)")
    try:
        return pd.read_parquet(path)
    except Exception as exc:  # pyarrow's many error types: one line
        raise UserError(f"{path}: cannot read the feature table ({type(exc).__name__}: {exc})") from None


def _parquet(frame) -> bytes:
    buf = io.BytesIO()
    frame.to_parquet(buf, index=False)
    return buf.getvalue()


def _models_bytes(models, features) -> bytes:
    return _models_bytes_raw([m.to_bytes(features) for m in models])


def _models_bytes_raw(files: list[bytes]) -> bytes:
    """One ``torch.save`` file of a list of :meth:`GraspQualityRegressor.to_bytes` files."""
    import torch

    buf = io.BytesIO()
    torch.save(list(files), buf)
    return buf.getvalue()


def dataset_matrix(table, features: dict, section: dict, dataset: str, drop: str | None = None):
    """Rows, features used, X and y of one dataset (``drop``: a feature left out)."""
    d = ds.find_dataset(features, merged(section), dataset)
    rows, y = ds.dataset_rows(table, d)
    used, left_out = ds.select_features(table, rows, d.name)
    if drop is not None and drop not in used:
        return d, rows, used, left_out, None, y
    cols = [c for c in used if c != drop]
    if not cols:
        raise UserError(f"dataset {dataset}: no feature left after removing {drop}")
    X = table[cols].to_numpy(dtype=np.float64)[rows]
    return d, rows, cols, left_out, X, y


# --------------------------------------------------------------------------------------------
# cv


def run_cv(section: dict, features: dict, table_path, dataset: str, structure_name: str,
           drop: str | None = None, out: str | Path | None = None,
           tracking: dict | None = None) -> dict:
    """k-fold CV of one structure on one dataset (without ``drop``); writes :data:`CV_FILES`."""
    import pandas as pd

    from icrcage.outputs import atomic_write, output_set
    from icrcage.tracking import child_run, stage_run

    from .cv import cross_validate

    s = merged(section)
    check_section(s)
    structure(structure_name)
    settings = TrainSettings.from_section(s["train"])
    out = Path(out) if out is not None else cv_dir(s, dataset, structure_name, drop)
    _set_threads(s)
    table = read_table(table_path)
    d, rows, cols, left_out, X, y = dataset_matrix(table, features, s, dataset, drop)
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
                atomic_write(out / "oof.parquet", _parquet(pd.DataFrame(
                    {"object": [], "i": [], "j": [], "label": [], "fold": [], "prediction": []})))
                atomic_write(out / "models.pt", _models_bytes([], cols))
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
            atomic_write(out / "oof.parquet", _parquet(oof))
            atomic_write(out / "models.pt", _models_bytes(res["models"], cols))
            atomic_write(out / "cv.json", json.dumps(result, indent=1, allow_nan=True))
        run.log_metrics(res["summary"])
        for f in CV_FILES:
            run.log_artifact(out / f)
        sm = res["summary"]
        log.info("learn: %s: mean test rmse %.4f (sd %.4f), r %.4f (sd %.4f)", name,
                 sm["rmse_mean"], sm["rmse_std"], sm["correlation_mean"], sm["correlation_std"])
    return result


# --------------------------------------------------------------------------------------------
# predict


def run_predict(section: dict, features: dict, table_path, dataset: str, out=None, model_out=None,
                tracking: dict | None = None) -> Path:
    """Train the best structure on every row of ``dataset``; predict every grasp of the table.

    A grasp that lacks a feature the dataset's network uses (f_pc of a silhouette: the cage stage
    scores the known objects) is rated, with ``learn.predict.fallback``, by the same structure
    trained on the same rows without the features it lacks; the column ``missing`` of the
    predictions names them ("" for the dataset's own network). Without the fallback its
    prediction is NaN.
    """
    import pandas as pd

    from icrcage.outputs import atomic_write, output_set
    from icrcage.tracking import stage_run

    from .train import GraspQualityRegressor

    s = merged(section)
    check_section(s)
    settings = TrainSettings.from_section(s["train"])
    base = Path(s["out_dir"])
    out = Path(out) if out else base / "predictions" / f"{dataset}.parquet"
    model_out = Path(model_out) if model_out else base / "models" / f"{dataset}.pt"
    _set_threads(s)
    table = read_table(table_path)
    d, rows, cols, _, X, y = dataset_matrix(table, features, s, dataset)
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
            atomic_write(model_out, _models_bytes_raw(models))
            atomic_write(out, _parquet(frame))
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


# --------------------------------------------------------------------------------------------
# tables


def published(name: str):
    """A published table carried as package data (``icrcage/learn/data/<name>.csv``)."""
    import pandas as pd

    with resources.files("icrcage.learn").joinpath("data", f"{name}.csv").open("rb") as fh:
        return pd.read_csv(fh, comment="#")


def read_cv(folder) -> dict:
    path = Path(folder) / "cv.json"
    if not path.is_file():
        raise UserError(f"{path}: missing (run `icrcage learn cv` for it first)")
    return json.loads(path.read_text())


def _fmt(v) -> str:
    if isinstance(v, (float, np.floating)):
        return "" if not np.isfinite(v) else f"{v:.4f}"
    return "" if v is None else str(v)


def markdown(frame, title: str, notes: list[str] = ()) -> str:
    """A GitHub pipe table of ``frame`` with a title and notes (floats with 4 decimals)."""
    import pandas as pd

    from icrcage.markdown import document, pipe_table

    shown = pd.DataFrame([[_fmt(v) for v in row] for row in frame.itertuples(index=False)],
                         columns=[str(c) for c in frame.columns])
    notes = "\n".join(f"- {n}" for n in notes)
    return document(title, pipe_table(shown), *([notes] if notes else []))


def write_table(frame, out_dir, name: str, title: str, notes: list[str] = ()) -> list[Path]:
    from icrcage.outputs import atomic_write, output_set

    out_dir = Path(out_dir)
    paths = [out_dir / f"{name}.csv", out_dir / f"{name}.md"]
    with output_set():
        atomic_write(paths[0], frame.to_csv(index=False, lineterminator="\n"))
        atomic_write(paths[1], markdown(frame, title, notes))
    log.info("learn: wrote %s and %s (%d rows)", paths[0], paths[1], len(frame))
    return paths


METRIC_NOTE = [
    "rmse: root-mean-square error on the test fold (labels in [0, 1]); nse: OpenNN's normalised "
    "squared error, SSE / sum of squared deviations of the targets from their mean (= 1 - R^2); "
    "rmse_scaled: the RMSE with the targets min-max scaled to [-1, 1] (OpenNN's default scaling), "
    "2 * rmse / (max - min) — the metric comparable with the thesis's loss; correlation: Pearson's "
    "r; *_std: standard deviation over the folds.",
]


def _cv_row(result: dict) -> dict:
    sm = result["summary"]
    return {k: sm.get(k, float("nan")) for k in (
        "rmse_mean", "rmse_std", "nse_mean", "nse_std", "rmse_scaled_mean", "rmse_scaled_std",
        "correlation_mean", "correlation_std", "train_rmse_mean")}


def table6(section: dict) -> tuple:
    import pandas as pd

    s = merged(section)
    pub = published("table6_network_structures").set_index("network")
    rows, results = [], {}
    for name in s["structures"]:
        r = read_cv(cv_dir(s, ds.SYNTHETIC, name))
        results[name] = r
        fit = [f["fit_s"] for f in r["per_fold"]]
        rows.append({"network": name, "hidden_layers": "-".join(map(str, structure(name).hidden)),
                     **_cv_row(r), "fit_s_mean": float(np.mean(fit)),
                     "published_loss": pub["loss"].get(name, float("nan")),
                     "published_correlation": pub["correlation"].get(name, float("nan"))})
    return pd.DataFrame(rows), results


def _published_row(pub, name: str):
    """The published row whose dataset name matches ``name`` (case-insensitive: D_S ~ D_s)."""
    match = pub[pub["dataset"].str.lower() == name.lower()]
    return match.iloc[0] if len(match) else None


def table7(section: dict, features: dict) -> tuple:
    import pandas as pd

    s = merged(section)
    pub = published("table7_datasets")
    counts = published("dataset_counts")
    rows, results = [], {}
    for d in ds.dataset_list(features, s):
        r = read_cv(cv_dir(s, d.name, s["best"]))
        results[d.name] = r
        p, c = _published_row(pub, d.name), _published_row(counts, d.name)
        rows.append({"dataset": d.name, "sources": "+".join(d.sources), "grasps": r["rows"],
                     "features": " ".join(r["features"]), **_cv_row(r),
                     "published_grasps": int(c["grasps"]) if c is not None else None,
                     "published_loss": float(p["loss"]) if p is not None else float("nan"),
                     "published_correlation": float(p["correlation"]) if p is not None else float("nan")})
    return pd.DataFrame(rows), results


def table11(section: dict, features: dict, cage_enabled: bool, full: dict) -> object:
    import pandas as pd

    s = merged(section)
    pub = published("table11_feature_contribution")
    rows = []
    for d in ds.dataset_list(features, s):
        base = full[d.name]["summary"]["rmse_mean"]
        p = _published_row(pub, d.name)
        for f in ablation_features(s, cage_enabled):
            r = read_cv(cv_dir(s, d.name, s["best"], drop=f))
            without = r["summary"]["rmse_mean"] if "summary" in r else float("nan")
            rows.append({"dataset": d.name, "feature": f, "rmse_full": base, "rmse_without": without,
                         "change_pct": 100.0 * (without - base) / base,
                         "published_change_pct": float(p[f]) if p is not None and f in p else float("nan"),
                         "note": r.get("skipped", "")})
    return pd.DataFrame(rows)


def _label_sources(table, features: dict, section: dict) -> dict[str, np.ndarray]:
    plain = ds.dataset_list(features, {**merged(section), "datasets": None, "combinations": False})
    return {d.name: table[d.columns[0]].to_numpy(dtype=np.float64) for d in plain}


def comparisons(section: dict, features: dict, table, out_dir) -> list[Path]:
    """Tables 3–5 / 8–10 style comparisons: every pair of label sources on their common grasps,
    and each dataset's labels against its out-of-fold predictions (P_<dataset>)."""
    import pandas as pd

    from icrcage.outputs import atomic_write

    from .compare import compare_sources, write_comparison

    s = merged(section)
    sources = _label_sources(table, features, s)
    written = []
    names = list(sources)
    for k, a in enumerate(names):
        for b in names[k + 1:]:
            stem = f"compare_{a}_vs_{b}"
            common = np.isfinite(sources[a]) & np.isfinite(sources[b])
            if not common.any():
                # the tidy layout of write_comparison, with only the count (0) in it
                frame = pd.DataFrame({"source_a": [a], "source_b": [b], "kind": ["summary"],
                                      "row": ["all"], "column": ["n"], "value": [0.0]})
                atomic_write(Path(out_dir) / f"{stem}.csv", frame.to_csv(index=False, lineterminator="\n"))
                atomic_write(Path(out_dir) / f"{stem}.md",
                             f"# {a} vs {b}\n\nNo common labelled grasps.\n")
                written += [Path(out_dir) / f"{stem}.csv", Path(out_dir) / f"{stem}.md"]
                continue
            res = compare_sources(sources[a], sources[b], a, b)
            written += write_comparison(res, out_dir, stem, title=f"{a} (rows) vs {b} (columns): "
                                        f"{res['n']} common grasps")
    wanted = s["compare"]["datasets"]
    for d in ds.dataset_list(features, s):
        if wanted is not None and d.name not in wanted:
            continue
        oof = pd.read_parquet(cv_dir(s, d.name, s["best"]) / "oof.parquet")
        res = compare_sources(oof["label"].to_numpy(), oof["prediction"].to_numpy(), d.name,
                              f"P_{d.name}")
        written += write_comparison(
            res, out_dir, f"compare_{d.name}_vs_P_{d.name}",
            title=f"{d.name} labels (rows) vs out-of-fold predictions of {s['best']} (columns)")
    return written


def loss_figure(results: dict, path, dpi: int = 100) -> Path:
    """Figure 18: the training RMSE per L-BFGS iteration of each structure (fold 0, and the
    spread over the folds as a band)."""
    from icrcage.plotting import pyplot, save_png

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 5))
    cmap = plt.get_cmap("tab10")
    sizes = sorted({n[3:] for n in results}, key=lambda z: list(results).index(
        next(n for n in results if n[3:] == z)))
    for name, r in results.items():
        k = sizes.index(name[3:])  # one colour per size; N_t solid, N_m dashed
        curves = [c for c in r["loss_curves"] if c]
        if not curves:
            continue
        n = max(len(c) for c in curves)
        stack = np.array([c + [c[-1]] * (n - len(c)) for c in curves])
        x = np.arange(1, n + 1)
        style = "-" if name.startswith("N_t") else "--"
        ax.plot(x, np.median(stack, axis=0), style, color=cmap(k % 10), lw=1.2,
                label=f"{name} ({stack[:, -1].mean():.4f})")
        ax.fill_between(x, stack.min(axis=0), stack.max(axis=0), color=cmap(k % 10), alpha=0.10, lw=0)
    ax.set_yscale("log")
    ax.set_xlabel("L-BFGS iteration")
    ax.set_ylabel("training RMSE (median over folds; band: min-max)")
    ax.set_title("Figure 18: training loss of the network structures on D_S\n"
                 "(legend: final training RMSE, mean over folds; N_t solid, N_m dashed)",
                 fontsize=10)
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    return save_png(fig, Path(path), dpi)


def class_histogram(section: dict, features: dict, table, path, predictions_dir, dpi=100) -> Path:
    """Figure 17: the five classes per label source, and per network (P_<dataset>) on the grasps
    the user label files share — on D_S's grasps when there is no user file."""
    import pandas as pd

    from .compare import class_histogram_figure

    s = merged(section)
    sources = _label_sources(table, features, s)
    user = [n for n in sources if n != ds.SYNTHETIC]
    where = np.zeros(len(table), dtype=bool)
    for n in user or list(sources):
        where |= np.isfinite(sources[n])
    shown = dict(sources)
    for d in ds.dataset_list(features, s):
        path_d = Path(predictions_dir) / f"{d.name}.parquet"
        if path_d.is_file():
            p = pd.read_parquet(path_d)["prediction"].to_numpy(dtype=np.float64)
            shown[f"P_{d.name}"] = np.where(where, p, np.nan)
    return class_histogram_figure(shown, path, dpi=dpi)


def run_tables(section: dict, features: dict, table_path, cage_enabled: bool = False,
               tracking: dict | None = None) -> list[Path]:
    """Tables 6, 7, 11, the comparisons and Figures 17-18, from the CV results."""
    from icrcage.outputs import output_set
    from icrcage.tracking import stage_run

    s = merged(section)
    check_section(s)
    out = Path(s["tables_dir"])
    with stage_run("learn", params=s, tracking=tracking, run_name="learn tables",
                   tags={"icrcage.learn.step": "tables"}) as run:
        table = read_table(table_path)
        with output_set():  # every table and figure of the step, or none
            t6, results6 = table6(s)
            written = write_table(t6, out, "table6", f"Table 6: network structures, {s['folds']}-fold CV on D_S", [*METRIC_NOTE, "published_*: thesis Table 6 "
                                  "(OpenNN loss, correlation)."])
            t7, results7 = table7(s, features)
            written += write_table(t7, out, "table7", f"Table 7: {s['best']} on every label dataset, "
                                   f"{s['folds']}-fold CV", [*METRIC_NOTE, "Combinations (D_ab ...): the "
                                   "union of the files' grasps, labels averaged where they overlap.",
                                   "published_*: thesis Table 7 and section 4.5.1 where the name matches."])
            if s["ablation"]["enabled"]:
                t11 = table11(s, features, cage_enabled, results7)
                written += write_table(t11, out, "table11", "Table 11: feature contribution, % change of "
                                       f"the CV loss of {s['best']} without one feature",
                                       ["change_pct = 100 (rmse_without - rmse_full) / rmse_full (mean test "
                                        "RMSE over the same folds; the same % as for OpenNN's scaled loss). "
                                        "Positive: the network is worse without the feature.",
                                        "published_change_pct: thesis Table 11."])
            written += comparisons(s, features, table, out)
            if s["figures"]["enabled"]:
                fig_dir = Path(s["figures_dir"])
                written.append(loss_figure(results6, fig_dir / "fig18_training_loss.png",
                                           s["figures"]["dpi"]))
                written.append(class_histogram(s, features, table, fig_dir / "fig17_class_histogram.png",
                                               Path(s["out_dir"]) / "predictions", s["figures"]["dpi"]))
        best = t6.loc[t6["correlation_mean"].idxmax()]
        run.log_metrics({"table6.best_correlation": float(best["correlation_mean"]),
                         **{f"table7.{r.dataset}.correlation": r.correlation_mean for r in t7.itertuples()}})
        run.set_tags({"icrcage.learn.best_by_correlation": best["network"]})
        for p in written:
            run.log_artifact(p, "tables" if p.suffix in (".csv", ".md") else "figures")
    return written


# --------------------------------------------------------------------------------------------
# best grasps


def _rated(predictions, name: str) -> bool:
    """Whether ``predictions`` has a finite prediction for a grasp of object ``name``."""
    import numpy as np

    rows = predictions.loc[predictions["object"] == name, "prediction"]
    return bool(np.isfinite(rows.to_numpy(dtype=np.float64)).any())


def _unrated_figure(object_json: dict, datasets: list[str], path: Path, dpi: int) -> Path:
    """The object alone, with why no network rates it (instead of its best-grasp panels)."""
    import numpy as np

    from icrcage.plotting import draw_polygon, pyplot, save_png

    fig, ax = pyplot().subplots(figsize=(3.2, 3.4))
    draw_polygon(ax, np.asarray(object_json["vertices"], dtype=np.float64), alpha=0.6)
    ax.set_title(f"{object_json.get('name', '')}: no prediction", fontsize=9)
    ax.text(0.5, 0.02, f"the networks of {', '.join(datasets)} use a feature\n"
            "this object lacks (learn.predict.fallback=false)", transform=ax.transAxes,
            ha="center", va="bottom", fontsize=7)
    return save_png(fig, path, dpi)


def run_figures(section: dict, features: dict, objects: list[str], objects_dir,
                tracking: dict | None = None) -> list[Path]:
    """Figures 19-40: per object, the k best grasps by the network of each dataset."""
    import pandas as pd

    from icrcage.outputs import output_set
    from icrcage.tracking import stage_run

    from .best_grasps import best_grasps_figure

    s = merged(section)
    check_section(s)
    preds = {}
    for d in ds.dataset_list(features, s):
        path = Path(s["out_dir"]) / "predictions" / f"{d.name}.parquet"
        if not path.is_file():
            raise UserError(f"{path}: missing (run `icrcage learn predict --dataset {d.name}` first)")
        preds[d.name] = pd.read_parquet(path)
    written = []
    with stage_run("learn", params={"objects": objects, "k": s["best_grasps"]["k"],
                                    "datasets": list(preds)},
                   tracking=tracking, run_name="learn best grasps",
                   tags={"icrcage.learn.step": "figures"}) as run:
        with output_set():  # every object's figure, or none
            for name in objects:
                path = Path(objects_dir) / f"{name}.json"
                if not path.is_file():
                    raise UserError(f"{path}: missing (run `icrcage features` first)")
                obj = json.loads(path.read_text())
                out = Path(s["figures_dir"]) / f"fig_best_grasps_{name}.png"
                # With learn.predict.fallback=false a dataset's network cannot rate an object that
                # lacks one of its features (f_pc of a silhouette): no panel for it.
                usable = {d: p for d, p in preds.items() if _rated(p, name)}
                for d in sorted(set(preds) - set(usable)):
                    log.warning("learn: %s: no prediction of %s's network (a feature it uses is "
                                "missing for this object); no panel", name, d)
                if usable:
                    written.append(best_grasps_figure(obj, usable, out, k=s["best_grasps"]["k"],
                                                      dpi=s["figures"]["dpi"]))
                else:
                    written.append(_unrated_figure(obj, sorted(preds), out, s["figures"]["dpi"]))
        for out in written:
            run.log_artifact(out, "figures")
        log.info("learn: best-grasp figures of %d objects -> %s", len(objects), s["figures_dir"])
    return written
