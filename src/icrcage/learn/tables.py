"""The learning stage's ``tables`` step: Tables 6, 7 and 11 from the CV results, beside the
published values, and the comparisons of label sources and predictions (:mod:`.compare`).

Table 6: every structure on D_S; Table 7: the best structure on every dataset; Table 11: the
best structure without one feature at a time (% change of the CV loss). Each table is written as
CSV (full precision) and Markdown (:func:`markdown`, through :mod:`icrcage.markdown`).
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from . import datasets as ds
from .compare import write_comparisons
from .files import read_cv
from .networks import structure
from .settings import ablation_features, check_section, cv_dir, merged

log = logging.getLogger("icrcage.learn")


def published(name: str):
    """A published table (``"table6"``, ``"table7"``, ``"table11"``, ``"dataset_counts"``) as
    :func:`icrcage.report.published.published_table` reads it from the package data."""
    from icrcage.report.published import published_table

    return published_table(name)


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
    pub = published("table6").set_index("network")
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
    pub = published("table7")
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
    pub = published("table11")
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


def run_tables(section: dict, features: dict, table_path, cage_enabled: bool = False,
               tracking: dict | None = None) -> list[Path]:
    """The ``tables`` step: Tables 6, 7, 11 and the comparisons (CSV and Markdown under
    ``learn.tables_dir``), from the CV results; the figures are the ``figures`` step's."""
    from icrcage.outputs import output_set
    from icrcage.tracking import stage_run

    s = check_section(section)
    out = Path(s["tables_dir"])
    with stage_run("learn", params=s, tracking=tracking, run_name="learn tables",
                   tags={"icrcage.learn.step": "tables"}) as run:
        table = ds.read_table(table_path)
        with output_set():  # every table of the step, or none
            t6, _ = table6(s)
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
            written += write_comparisons(s, features, table, out)
        best = t6.loc[t6["correlation_mean"].idxmax()]
        run.log_metrics({"table6.best_correlation": float(best["correlation_mean"]),
                         **{f"table7.{r.dataset}.correlation": r.correlation_mean for r in t7.itertuples()}})
        run.set_tags({"icrcage.learn.best_by_correlation": best["network"]})
        for p in written:
            run.log_artifact(p, "tables")
    return written
