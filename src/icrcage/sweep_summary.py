"""The comparison at the end of a sweep: one row per point, one figure per headline figure.

``icrcage sweep summary --overrides "experiment=quick" --sweep "features.theta_deg=10,20"``
re-plans the sweep (:func:`icrcage.sweep.plan`, the same folders the workflow used) and reads,
for every point, the headline figures of each stage that ran (:data:`HEADLINES`): Tables 1–2
(best ICR sizes, reference times, speed-ups), Tables 6–7 (loss = ``rmse_scaled``, the thesis's
OpenNN loss, and correlation per network / dataset), Table 11 (change per feature and its
Spearman ρ against the thesis's), f_pc and D_P of the feature table. It writes
``results/sweeps/<name>/summary.{csv,md}``, ``figures/<figure>.png`` (the figure against the first
swept key, a line per value of the others), ``points/<point>/<stage>`` links to the point's stage
folders, and the headline figures as metrics of every point's MLflow run (tagged with the sweep
and its values, its stage runs beneath it: :mod:`icrcage.sweep_tracking`), so MLflow's compare
view lines the points up.
"""

from __future__ import annotations

import logging
import math
import os
from collections.abc import Callable, Mapping
from pathlib import Path

from icrcage import sweep as sweeps

log = logging.getLogger("icrcage.sweep")


def _read_table(path: Path):
    """A table CSV of the pipeline (lines starting with ``#`` are its notes)."""
    import io

    import pandas as pd

    text = "".join(line for line in path.read_text().splitlines(keepends=True)
                   if not line.startswith("#"))
    return pd.read_csv(io.StringIO(text))


def _number(value) -> float:
    try:
        f = float(value)
    except (TypeError, ValueError):
        return math.nan
    return f if math.isfinite(f) else math.nan


def icr_headlines(folder: Path, cfg: Mapping) -> dict[str, float]:
    """Tables 1 and 2: mean best ICR size (N1 + N2), median reference time and speed-ups."""
    out: dict[str, float] = {}
    for n in (1, 2):
        path = folder / "tables" / f"table{n}.csv"
        if not path.is_file():
            continue
        t = _read_table(path)
        if t.empty:
            continue
        size = t["best_icr_size_1"].map(_number) + t["best_icr_size_2"].map(_number)
        out[f"table{n}.best_size_mean"] = float(size.mean())
        for col in ("reference_ms", "speedup_cpu_t1", "speedup_cpu_t2", "speedup_cuda"):
            if col in t:
                values = t[col].map(_number)
                if values.notna().any():
                    out[f"table{n}.{col}_median"] = float(values.median())
    return out


def learn_headlines(folder: Path, cfg: Mapping) -> dict[str, float]:
    """Tables 6, 7, 11: loss (rmse_scaled) and correlation per network and dataset; Table 11's
    change per feature and Spearman's ρ of the changes against the thesis's."""
    from scipy.stats import spearmanr

    tables = folder / sweeps._relative_to_results(cfg["learn"]["tables_dir"], "learn.tables_dir")
    out: dict[str, float] = {}
    for n, key in ((6, "network"), (7, "dataset")):
        path = tables / f"table{n}.csv"
        if path.is_file():
            for _, row in _read_table(path).iterrows():
                out[f"table{n}.{row[key]}.loss"] = _number(row["rmse_scaled_mean"])
                out[f"table{n}.{row[key]}.correlation"] = _number(row["correlation_mean"])
    path = tables / "table11.csv"
    if path.is_file():
        t = _read_table(path)
        for _, row in t.iterrows():
            out[f"table11.{row['dataset']}.{row['feature']}.change_pct"] = _number(row["change_pct"])
        for dataset, rows in t.groupby("dataset"):
            both = rows[["change_pct", "published_change_pct"]].apply(
                lambda c: c.map(_number)).dropna()
            if len(both) >= 3:
                rho = spearmanr(both["change_pct"], both["published_change_pct"]).statistic
                out[f"table11.{dataset}.spearman_vs_thesis"] = float(rho)
    return out


#: columns of the feature table summarised by their count, mean and standard deviation:
#: f_pc (partial cages) and D_P (the physics stage's labels), where those stages ran
FEATURE_COLUMNS = {"f_pc": "f_pc", "label_D_P": "D_P"}


def features_headlines(folder: Path, cfg: Mapping) -> dict[str, float]:
    """f_pc and D_P of the feature table: grasps with a value, mean, standard deviation."""
    import pyarrow.parquet as pq

    table = (folder / sweeps._relative_to_results(cfg["features"]["out_dir"], "features.out_dir")
             / "features.parquet")
    if not table.is_file():
        return {}
    present = [c for c in FEATURE_COLUMNS if c in pq.read_schema(table).names]
    data = pq.read_table(table, columns=present).to_pandas()
    out: dict[str, float] = {}
    for column in present:
        values = data[column].dropna()
        if len(values):
            name = FEATURE_COLUMNS[column]
            out.update({f"{name}.count": float(len(values)), f"{name}.mean": float(values.mean()),
                        f"{name}.std": float(values.std())})
    return out


#: stage -> what it contributes to the summary (from its folder and the point's config).
#: A new stage adds one line.
HEADLINES: dict[str, Callable[[Path, Mapping], dict[str, float]]] = {
    "report": icr_headlines,
    "features": features_headlines,
    "learn": learn_headlines,
}


def summary_table(plan: sweeps.Sweep, root: Path = Path(".")):
    """One row per point: ``point``, the swept keys' values, the headline figures (NaN where a
    point's stage did not run). Returns a pandas DataFrame."""
    import pandas as pd

    rows = []
    for point in plan.points:
        row: dict = {"point": point.name, **point.values}
        for stage, extract in HEADLINES.items():
            if stage in point.folders:
                row.update(extract(root / point.folders[stage], point.cfg))
        rows.append(row)
    table = pd.DataFrame(rows)
    for axis in plan.axes:  # numbers as numbers, so that the figures space them
        table[axis.key] = _maybe_numeric(table[axis.key])
    return table


def _maybe_numeric(column):
    import pandas as pd

    numbers = pd.to_numeric(column, errors="coerce")
    return numbers if numbers.notna().all() else column


def headline_columns(table, plan: sweeps.Sweep) -> list[str]:
    keys = {"point", *(a.key for a in plan.axes)}
    return [c for c in table.columns if c not in keys and table[c].notna().any()]


def write_figures(table, plan: sweeps.Sweep, folder: Path, dpi: int = 100) -> list[Path]:
    """One PNG per headline figure: its value against the first swept key, a line per value of
    the other keys."""
    from pandas.api.types import is_bool_dtype, is_numeric_dtype

    from icrcage.plotting import pyplot, save_png

    plt = pyplot()
    x_key = plan.axes[0].key
    others = [a.key for a in plan.axes[1:]]
    x_values = list(dict.fromkeys(table[x_key]))
    numeric_x = is_numeric_dtype(table[x_key]) and not is_bool_dtype(table[x_key])
    groups = table.groupby(others, sort=False) if others else [((), table)]
    paths = []
    for column in headline_columns(table, plan):
        fig, ax = plt.subplots(figsize=(5, 3.2), dpi=dpi)
        for label, rows in groups:
            label = label if isinstance(label, tuple) else (label,)
            x = rows[x_key] if numeric_x else [x_values.index(v) for v in rows[x_key]]
            name = ", ".join(f"{k.rsplit('.', 1)[-1]}={v}" for k, v in zip(others, label))
            ax.plot(list(x), list(rows[column]), marker="o", label=name or None)
        if not numeric_x:
            ax.set_xticks(range(len(x_values)), [str(v) for v in x_values])
        ax.set_xlabel(x_key)
        ax.set_ylabel(column)
        ax.set_title(f"sweep {plan.name}: {column}", fontsize=9)
        if others:
            ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
        fig.tight_layout()
        paths.append(save_png(fig, folder / f"{column}.png", dpi))
    return paths


def write_links(plan: sweeps.Sweep, root: Path = Path(".")) -> None:
    """``results/sweeps/<name>/points/<point>/<stage>`` -> the point's stage folder (relative
    links, replaced whole)."""
    for point in plan.points:
        folder = root / plan.dir / "points" / point.name
        folder.mkdir(parents=True, exist_ok=True)
        for stage, target in point.folders.items():
            link = folder / stage
            rel = os.path.relpath(root / target, folder)
            tmp = folder / f".{stage}.tmp"
            if tmp.is_symlink():
                tmp.unlink()
            tmp.symlink_to(rel, target_is_directory=True)
            os.replace(tmp, link)


def log_points(table, plan: sweeps.Sweep, tracking_section: Mapping | None) -> list[str]:
    """The headline figures of every point as metrics of its MLflow run. In a workflow the runs
    are those its start opened under the invocation's run, the point's stage runs nested under
    them (:mod:`icrcage.sweep_tracking`, ``$ICRCAGE_SWEEP_RUNS``): they are closed here. Without
    them (``icrcage sweep summary`` by hand) one run per point is opened, with the same tags
    (``icrcage.sweep``, ``icrcage.sweep.point``, one per swept key) and params (the swept
    values). Returns the run ids (empty when tracking is off)."""
    from icrcage import tracking
    from icrcage.sweep_tracking import point_tags, read_runs

    runs = read_runs()
    opened = runs["points"] if runs and runs.get("sweep") == plan.name else {}
    c = tracking.client(tracking.settings(tracking_section)["uri"]) if opened else None
    ids = []
    metrics = headline_columns(table, plan)
    for point, (_, row) in zip(plan.points, table.iterrows()):
        values = {m: row[m] for m in metrics}
        if point.name in opened:
            run_id = opened[point.name]
            tracking.StageRun(c, run_id).log_metrics(values)
            tracking.end_parent_run(run_id, "FINISHED", tracking_section)
            ids.append(run_id)
            continue
        with tracking.stage_run("sweep.point", params=point.values, tracking=tracking_section,
                                run_name=f"{plan.name}/{point.name}",
                                tags=point_tags(plan, point)) as run:
            run.log_metrics(values)
            if run.run_id:
                ids.append(run.run_id)
    return ids


def write_summary(plan: sweeps.Sweep, out: Path, root: Path = Path("."),
                  tracking_section: Mapping | None = None) -> Path:
    """summary.csv, summary.md, figures/, points/ links and the MLflow runs of ``plan``."""
    from icrcage.outputs import atomic_write, output_set

    table = summary_table(plan, root)
    header = (f"# Sweep {plan.name}\n\n{len(plan.points)} points over "
              f"{', '.join(f'`{a.key}`' for a in plan.axes)}; base overrides: "
              f"`{' '.join(plan.base) or '(none)'}`. Losses are `rmse_scaled` (the thesis's "
              "OpenNN loss); stage folders per point under `points/`.\n\n")
    with output_set():
        write_figures(table, plan, out / "figures")
        atomic_write(out / "summary.md", header + table.to_markdown(index=False, floatfmt=".4g") + "\n")
        atomic_write(out / "summary.csv", table.to_csv(index=False))
    write_links(plan, root)
    log_points(table, plan, tracking_section)
    log.info("sweep %s: %d points, %d headline figures -> %s", plan.name, len(plan.points),
             len(headline_columns(table, plan)), out)
    return out / "summary.csv"
