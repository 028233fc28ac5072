"""Do the ICR and partial-cage features predict a grasp that holds? Features against D_P.

``run_correlations(section, features)`` reads the feature table (``features.out_dir``/
features.parquet, column ``label_D_P``) and writes

* ``<tables_dir>/physics_correlations.{csv,md}``: Spearman's rank correlation
  (:func:`scipy.stats.spearmanr`) of every feature column (f_fc ... f_id, f_pc) with D_P, over
  all objects and per object kind (known objects, silhouettes), on the grasps where both are
  defined, with the number of grasps and the p-value;
* ``<figures_dir>/fig_dp_correlations.png``: the same as bars;
* ``<figures_dir>/fig_dp_binned.png``: D_P against f_pc and f_is, binned (``correlations.bins``
  equal-width bins over each feature's range): mean, quartiles and count per bin.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from icrcage.errors import UserError

from .settings import DATASET, check_section

log = logging.getLogger("icrcage.physics")

#: the object kinds of the feature table, as the table names them
KINDS = {"all": None, "known": "known", "silhouettes": "unknown"}
BINNED = ("f_pc", "f_is")


def correlation_table(table):
    """Spearman's rho of every feature with D_P, over all objects and per kind.

    Parameters
    ----------
    table : pandas.DataFrame, the feature table (``kind``, ``f_*``, ``label_D_P``)

    Returns
    -------
    pandas.DataFrame with ``feature, objects, grasps, rho, p_value`` (rho NaN where fewer than
    three grasps or a constant column)
    """
    import pandas as pd
    from scipy.stats import spearmanr

    from icrcage.learn.datasets import feature_columns

    label = f"label_{DATASET}"
    if label not in table.columns:
        raise UserError(f"features.parquet: no column {label} (run the physics stage and the "
                        "features stage with features.labels.physics)")
    y = table[label].to_numpy(dtype=np.float64)
    kind = table["kind"].to_numpy()
    rows = []
    for feature in feature_columns(table):
        x = table[feature].to_numpy(dtype=np.float64)
        for name, k in KINDS.items():
            ok = np.isfinite(x) & np.isfinite(y) & (True if k is None else kind == k)
            n = int(ok.sum())
            rho = p = float("nan")
            if n >= 3 and np.ptp(x[ok]) > 0 and np.ptp(y[ok]) > 0:
                res = spearmanr(x[ok], y[ok])
                rho, p = float(res.statistic), float(res.pvalue)
            rows.append({"feature": feature, "objects": name, "grasps": n, "rho": rho,
                         "p_value": p})
    return pd.DataFrame(rows)


def binned(x: np.ndarray, y: np.ndarray, bins: int):
    """D_P per equal-width bin of a feature.

    Parameters
    ----------
    x, y : (m,) float64, the feature and D_P (NaN rows dropped)
    bins : int

    Returns
    -------
    pandas.DataFrame with ``lo, hi, grasps, mean, q25, q75`` per bin (empty bins: NaN)
    """
    import pandas as pd

    ok = np.isfinite(x) & np.isfinite(y)
    x, y = x[ok], y[ok]
    lo, hi = (float(x.min()), float(x.max())) if len(x) else (0.0, 1.0)
    edges = np.linspace(lo, hi if hi > lo else lo + 1.0, bins + 1)
    which = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, bins - 1)
    frame = pd.DataFrame({"bin": which, "y": y}).groupby("bin")["y"]
    stats = pd.DataFrame({"grasps": frame.size(), "mean": frame.mean(),
                          "q25": frame.quantile(0.25), "q75": frame.quantile(0.75)})
    stats = stats.reindex(range(bins))
    stats.insert(0, "hi", edges[1:])
    stats.insert(0, "lo", edges[:-1])
    stats["grasps"] = stats["grasps"].fillna(0).astype(int)
    return stats.reset_index(drop=True)


def correlation_figure(frame, path: Path, dpi: int) -> Path:
    """Bars of Spearman's rho per feature, one colour per object kind."""
    from icrcage.plotting import pyplot, save_png

    plt = pyplot()
    features = list(dict.fromkeys(frame["feature"]))
    fig, ax = plt.subplots(figsize=(8, 4.2))
    width = 0.8 / len(KINDS)
    for k, name in enumerate(KINDS):
        sub = frame[frame["objects"] == name].set_index("feature").reindex(features)
        x = np.arange(len(features)) + (k - 1) * width
        ax.bar(x, sub["rho"].fillna(0.0), width,
               label=f"{name} ({int(sub['grasps'].max()) if len(sub) else 0} grasps)")
        for xk in x[sub["rho"].isna().to_numpy()]:  # too few grasps or a constant column
            ax.text(xk, 0.01, "n/a", rotation=90, ha="center", va="bottom", fontsize=6)
    ax.axhline(0.0, color="k", lw=0.6)
    ax.set_xticks(np.arange(len(features)), features)
    ax.set_ylabel("Spearman's rho with D_P")
    ax.set_title("Which features predict a grasp that holds? (physics labels D_P)", fontsize=10)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return save_png(fig, path, dpi)


def binned_figure(table, bins: int, path: Path, dpi: int) -> Path:
    """D_P against f_pc and f_is, binned: mean line, interquartile band, counts."""
    from icrcage.plotting import pyplot, save_png

    plt = pyplot()
    y = table[f"label_{DATASET}"].to_numpy(dtype=np.float64)
    fig, axes = plt.subplots(1, len(BINNED), figsize=(4.6 * len(BINNED), 4.0), squeeze=False)
    for ax, feature in zip(axes[0], BINNED):
        if feature not in table.columns:
            ax.set_title(f"{feature}: not in the table", fontsize=9)
            continue
        b = binned(table[feature].to_numpy(dtype=np.float64), y, bins)
        mid = 0.5 * (b["lo"] + b["hi"])
        ax.fill_between(mid, b["q25"], b["q75"], alpha=0.25, lw=0, label="quartiles")
        ax.plot(mid, b["mean"], "o-", ms=4, label="mean D_P")
        for xm, n, m in zip(mid, b["grasps"], b["mean"]):
            if n:
                ax.annotate(str(n), (xm, m), fontsize=6, textcoords="offset points",
                            xytext=(0, 4), ha="center")
        ax.set_xlabel(feature)
        ax.set_ylabel("D_P")
        ax.set_ylim(-0.02, 1.02)
        ax.set_title(f"D_P per bin of {feature} ({int(b['grasps'].sum())} grasps)", fontsize=9)
        ax.legend(fontsize=7)
    fig.tight_layout()
    return save_png(fig, path, dpi)


def run_correlations(section: dict | None, features: dict | None,
                     tracking: dict | None = None) -> list[Path]:
    """Read the feature table, write the table and the two figures (module docs)."""
    from icrcage.grasp2d.stage import merged as features_merged
    from icrcage.learn.datasets import read_table
    from icrcage.learn.tables import markdown
    from icrcage.outputs import atomic_write, output_set
    from icrcage.tracking import stage_run

    s = check_section(section)
    f = features_merged(features)
    table = read_table(Path(f["out_dir"]) / "features.parquet")
    with stage_run("physics", params={"correlations": s["correlations"]}, tracking=tracking,
                   run_name="physics correlations") as run:
        frame = correlation_table(table)
        out = Path(s["tables_dir"])
        wide = frame.pivot(index="feature", columns="objects", values="rho")
        wide = wide.reindex(index=list(dict.fromkeys(frame["feature"])), columns=list(KINDS))
        notes = ["scipy.stats.spearmanr on the grasps where the feature and D_P are both defined "
                 "(f_pc: the objects the cage stage scored); objects: all, the known objects, the "
                 "silhouettes. physics_correlations.csv has the grasp counts and p-values.",
                 f"D_P: {int(np.isfinite(table[f'label_{DATASET}']).sum())} labelled grasps."]
        written = [out / "physics_correlations.csv", out / "physics_correlations.md"]
        with output_set():
            atomic_write(written[0], frame.to_csv(index=False, lineterminator="\n"))
            # the CSV's rows, then rho alone as a feature x objects grid
            grid = markdown(wide.reset_index(), "rho by feature (rows) and objects (columns)")
            atomic_write(written[1], markdown(
                frame, "Spearman's rho of each feature with the physics label D_P", notes)
                + "\n#" + grid)
            if s["figures"]["enabled"]:
                figs = Path(s["figures_dir"])
                written.append(correlation_figure(frame, figs / "fig_dp_correlations.png",
                                                  s["figures"]["dpi"]))
                written.append(binned_figure(table, s["correlations"]["bins"],
                                             figs / "fig_dp_binned.png", s["figures"]["dpi"]))
        run.log_metrics({f"rho.{r.objects}.{r.feature}": r.rho for r in frame.itertuples()
                         if np.isfinite(r.rho)})
        for p in written:
            run.log_artifact(p, "tables" if p.suffix in (".csv", ".md") else "figures")
        log.info("physics: correlations of %d features with D_P -> %s", frame["feature"].nunique(),
                 out / "physics_correlations.md")
    return written
