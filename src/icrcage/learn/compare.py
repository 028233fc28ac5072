"""Agreement between two grasp-quality label sources (thesis §4.5.1 and §4.5.4: Tables 3–5 and
8–10, Figure 17).

A label source is a ``(n,)`` float array of qualities in [0, 1] over the same grasps (rows of the
feature table), NaN where the source has no label for that grasp: a survey dataset (D_a, D_b, …),
D_S, or a network's predictions (P_a, …). Two sources are compared on their *common grasps*, the
rows where both are labelled (not NaN).

**The five classes** of Figure 17, from the thesis's wording ("lower than 0.1 is the worst, higher
than 0.9 is the best, a bad grasp has the score lower than 0.35, a good grasp higher than 0.65, the
other grasps are mediocre"), read with strict inequalities, so that each boundary value belongs to
the middle side::

    worst     q < 0.1
    bad       0.1  <= q < 0.35
    mediocre  0.35 <= q <= 0.65
    good      0.65 <  q <= 0.9
    best      0.9  <  q

The scheme is symmetric under ``q -> 1 - q`` and puts the survey's five answers 0, 0.25, 0.5, 0.75
and 1 into the five classes in order.

**Confusion matrix and F1** (:func:`compare_sources`): rows are the classes of the first source
``a``, columns those of the second ``b`` (as the thesis's tables: D_a rows against D_b columns,
the human labels D_x^2 rows against the predictions P_x columns). ``a`` is the *reference* (the
"true" labels of scikit-learn's metrics) and ``b`` the *prediction*: precision of a class is its
diagonal count over its column total, recall over its row total, support the row total. The
per-class F1 does not depend on this choice (swapping the sources swaps precision and recall); the
thesis's "Avg. F1" is the unweighted (macro) mean of the five F1 scores. RMSE is taken on the raw
values of the common grasps; ``rmse_class_values`` is the RMSE after mapping every value to its
class's survey value (0, 0.25, …, 1), which is how the thesis computed the RMSE of Tables 3–5
(for survey labels both are the same).

:func:`write_comparison` writes one comparison as ``<stem>.csv`` (tidy, see
:data:`CSV_COLUMNS`) and ``<stem>.md``; :func:`read_comparison` reads the CSV back.
:func:`class_histogram_figure` draws Figure 17. :func:`write_comparisons` writes every
comparison of the ``tables`` step: each pair of label sources, and each dataset against its
out-of-fold predictions.
"""

from __future__ import annotations

import io
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import pandas as pd

from icrcage.errors import UserError

from . import datasets as ds
from .settings import cv_dir, merged

#: The five quality classes of Figure 17, worst to best; class ``k`` is ``CLASSES[k]``.
CLASSES = ("worst", "bad", "mediocre", "good", "best")
#: A value equal to one of these belongs to the class above it ("lower than 0.1 is the worst").
LOWER_EDGES = (0.1, 0.35)
#: A value equal to one of these belongs to the class below it ("higher than 0.9 is the best").
UPPER_EDGES = (0.65, 0.9)
#: The survey's answer for each class (thesis §4.3): the value a class stands for.
CLASS_VALUES = np.array([0.0, 0.25, 0.5, 0.75, 1.0])
#: Columns of ``<stem>.csv``: one row per number. ``kind`` is ``confusion`` (``row``: class of
#: source a, ``column``: class of source b, ``value``: grasps), ``per_class`` (``row``: class,
#: ``column``: precision, recall, f1 or support) or ``summary`` (``row``: ``all``, ``column``: n,
#: rmse, rmse_class_values, accuracy, macro_f1).
CSV_COLUMNS = ("source_a", "source_b", "kind", "row", "column", "value")
SUMMARY_KEYS = ("n", "rmse", "rmse_class_values", "accuracy", "macro_f1")
PER_CLASS_COLUMNS = ("precision", "recall", "f1", "support")


def _as_values(q, source: str | None) -> np.ndarray:
    """``q`` as a (n,) float64 array, checked: 1-D, every non-NaN value in [0, 1]."""
    label = source or "quality values"
    try:
        values = np.asarray(q, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise UserError(f"{label}: not numbers ({exc})") from None
    if values.ndim != 1:
        raise UserError(f"{label}: expected a 1-D array of qualities, got shape {values.shape}")
    bad = ~np.isnan(values) & ((values < 0.0) | (values > 1.0) | ~np.isfinite(values))
    if bad.any():
        first = values[np.flatnonzero(bad)[0]]
        raise UserError(f"{label}: {int(bad.sum())} value(s) outside [0, 1] (e.g. {first:g})")
    return values


def quality_classes(q, source: str | None = None) -> np.ndarray:
    """The Figure 17 class of each quality.

    Parameters
    ----------
    q : (n,) float array-like
        Qualities in [0, 1]; NaN means "no label".
    source : str, optional
        Name of the label source, used in error messages.

    Returns
    -------
    (n,) int8 array: 0 (worst) … 4 (best), index into :data:`CLASSES`; -1 where ``q`` is NaN.

    Raises
    ------
    UserError
        ``q`` is not 1-D, or a value is outside [0, 1] (infinities included).
    """
    values = _as_values(q, source)
    with np.errstate(invalid="ignore"):  # NaN compares False; those rows are set to -1 below
        classes = ((values >= LOWER_EDGES[0]).astype(np.int8)
                   + (values >= LOWER_EDGES[1]) + (values > UPPER_EDGES[0])
                   + (values > UPPER_EDGES[1])).astype(np.int8)
    classes[np.isnan(values)] = -1
    return classes


def compare_sources(a, b, name_a: str, name_b: str) -> dict:
    """Confusion matrix, per-class F1 and RMSE of source ``b`` against reference ``a``.

    Parameters
    ----------
    a, b : (n,) float array-like
        Qualities in [0, 1] of the same n grasps (row k of both is the same grasp), NaN where
        unlabelled. Only the common rows, where both are labelled, are compared.
    name_a, name_b : str
        Names of the sources (e.g. ``"D_a"``, ``"P_a"``), used as axis names and in messages.

    Returns
    -------
    dict with
        ``names``: ``(name_a, name_b)``;
        ``confusion``: (5, 5) int64 DataFrame of grasp counts, index = classes of ``a`` (named
        ``name_a``), columns = classes of ``b`` (named ``name_b``), labels :data:`CLASSES`;
        ``f1``: DataFrame with columns class, precision, recall, f1, support (one row per class,
        ``a`` the reference; zero where a class is absent, scikit-learn's ``zero_division=0``);
        ``rmse``: float, on the raw values; ``rmse_class_values``: float, on the class values;
        ``accuracy``: float, fraction of common grasps in the same class;
        ``macro_f1``: float, unweighted mean of the five F1 (the thesis's "Avg. F1");
        ``n``: int, number of common grasps.

    Raises
    ------
    UserError
        Different lengths, a value outside [0, 1], or no common grasp.
    """
    from sklearn.metrics import (accuracy_score, confusion_matrix,
                                 precision_recall_fscore_support, root_mean_squared_error)

    va, vb = _as_values(a, name_a), _as_values(b, name_b)
    if len(va) != len(vb):
        raise UserError(f"{name_a} vs {name_b}: different numbers of grasps "
                        f"({len(va)} and {len(vb)})")
    common = ~np.isnan(va) & ~np.isnan(vb)
    n = int(common.sum())
    if n == 0:
        raise UserError(f"{name_a} vs {name_b}: no common labelled grasps")
    va, vb = va[common], vb[common]
    ca, cb = quality_classes(va, name_a), quality_classes(vb, name_b)
    labels = list(range(len(CLASSES)))
    matrix = confusion_matrix(ca, cb, labels=labels)
    confusion = pd.DataFrame(matrix.astype(np.int64),
                             index=pd.Index(CLASSES, name=name_a),
                             columns=pd.Index(CLASSES, name=name_b))
    precision, recall, f1, support = precision_recall_fscore_support(
        ca, cb, labels=labels, zero_division=0)
    per_class = pd.DataFrame({"class": CLASSES, "precision": precision, "recall": recall,
                              "f1": f1, "support": support.astype(np.int64)})
    return {
        "names": (name_a, name_b),
        "confusion": confusion,
        "f1": per_class,
        "rmse": float(root_mean_squared_error(va, vb)),
        "rmse_class_values": float(root_mean_squared_error(CLASS_VALUES[ca], CLASS_VALUES[cb])),
        "accuracy": float(accuracy_score(ca, cb)),
        "macro_f1": float(np.mean(f1)),
        "n": n,
    }


# --------------------------------------------------------------------------------------------------
# files


def comparison_frame(result: dict) -> pd.DataFrame:
    """The tidy table of ``<stem>.csv`` (columns :data:`CSV_COLUMNS`, one row per number)."""
    name_a, name_b = result["names"]
    rows = []
    for row_class, counts in result["confusion"].iterrows():
        for col_class, count in counts.items():
            rows.append(("confusion", row_class, col_class, float(count)))
    for rec in result["f1"].to_dict("records"):
        rows += [("per_class", rec["class"], key, float(rec[key])) for key in PER_CLASS_COLUMNS]
    rows += [("summary", "all", key, float(result[key])) for key in SUMMARY_KEYS]
    frame = pd.DataFrame(rows, columns=list(CSV_COLUMNS[2:]))
    frame.insert(0, "source_b", name_b)
    frame.insert(0, "source_a", name_a)
    return frame


def read_comparison(path) -> dict:
    """Read a ``<stem>.csv`` of :func:`write_comparison` back as :func:`compare_sources`'s dict."""
    path = Path(path)
    try:
        frame = pd.read_csv(path, keep_default_na=False)
    except (OSError, pd.errors.ParserError, pd.errors.EmptyDataError) as exc:
        raise UserError(f"{path}: cannot read comparison table ({exc})") from None
    missing = [c for c in CSV_COLUMNS if c not in frame.columns]
    if missing or frame.empty:
        raise UserError(f"{path}: not a comparison table (missing columns {missing})")
    name_a, name_b = str(frame["source_a"].iloc[0]), str(frame["source_b"].iloc[0])
    conf = frame[frame["kind"] == "confusion"].pivot(index="row", columns="column",
                                                      values="value")
    conf = conf.reindex(index=list(CLASSES), columns=list(CLASSES)).astype(np.int64)
    conf.index.name, conf.columns.name = name_a, name_b
    per = frame[frame["kind"] == "per_class"].pivot(index="row", columns="column", values="value")
    per = per.reindex(index=list(CLASSES), columns=list(PER_CLASS_COLUMNS))
    per["support"] = per["support"].astype(np.int64)
    per = per.rename_axis(index="class", columns=None).reset_index()
    summary = frame[frame["kind"] == "summary"].set_index("column")["value"]
    out = {"names": (name_a, name_b), "confusion": conf, "f1": per}
    out.update({key: float(summary[key]) for key in SUMMARY_KEYS if key != "n"})
    out["n"] = int(summary["n"])
    return out


def comparison_markdown(result: dict, title: str | None = None) -> str:
    """``<stem>.md``: title, confusion matrix, per-class precision/recall/F1, RMSE, n."""
    from icrcage.markdown import document, pipe_table

    name_a, name_b = result["names"]
    conf, per = result["confusion"], result["f1"]
    title = title or f"{name_a} against {name_b}: confusion matrix and F1"
    matrix = conf.astype(int)
    matrix["total"] = matrix.sum(axis=1)
    matrix.loc["total"] = matrix.sum(axis=0)
    matrix = matrix.rename_axis(f"{name_a} \\ {name_b}").reset_index()
    scores = pd.DataFrame({
        "class": per["class"].astype(str),
        **{name: [f"{v:.4f}" for v in per[key]]
           for name, key in (("precision", "precision"), ("recall", "recall"), ("F1", "f1"))},
        "support": per["support"].astype(int)})
    legend = (f"{result['n']} common grasps; rows: classes of {name_a} (the reference), columns: "
              f"classes of {name_b}. Classes (thesis Figure 17): worst < 0.1 <= bad < 0.35 <= "
              "mediocre <= 0.65 < good <= 0.9 < best.")
    notes = [f"- macro F1 (the thesis's Avg. F1): {result['macro_f1']:.4f}",
             f"- accuracy (same class): {result['accuracy']:.4f}",
             f"- RMSE of the values: {result['rmse']:.4f}",
             f"- RMSE of the class values (0, 0.25, 0.5, 0.75, 1; the thesis's Tables 3–5): "
             f"{result['rmse_class_values']:.4f}",
             f"- n (common grasps): {result['n']}"]
    return document(title, legend,
                    pipe_table(matrix, ["left"] + ["right"] * (len(matrix.columns) - 1)),
                    pipe_table(scores, ["left"] + ["right"] * 4), "\n".join(notes))


def write_comparison(result: dict, out_dir, stem: str, title: str | None = None) -> list[Path]:
    """Write ``<out_dir>/<stem>.csv`` and ``<out_dir>/<stem>.md`` atomically; returns both paths.

    The CSV is tidy (:data:`CSV_COLUMNS`; :func:`read_comparison` reads it back), the Markdown is
    :func:`comparison_markdown` (``title`` replaces its default title line).
    """
    from icrcage.outputs import atomic_write

    out_dir = Path(out_dir)
    csv_path, md_path = out_dir / f"{stem}.csv", out_dir / f"{stem}.md"
    atomic_write(csv_path, comparison_frame(result).to_csv(index=False, lineterminator="\n"))
    atomic_write(md_path, comparison_markdown(result, title))
    return [csv_path, md_path]


# --------------------------------------------------------------------------------------------------
# Figure 17


def class_counts(q, source: str | None = None) -> np.ndarray:
    """(5,) int64: number of labelled values of ``q`` in each class (NaN not counted)."""
    classes = quality_classes(q, source)
    return np.bincount(classes[classes >= 0], minlength=len(CLASSES)).astype(np.int64)


def class_histogram_figure(sources: Mapping[str, np.ndarray], path, dpi: int = 100,
                           title: str | None = None) -> Path:
    """Figure 17: for every label source, the share of its labelled grasps in each class.

    Grouped bars, one group per class and one bar per source; the height is the percentage of the
    source's labelled (non-NaN) grasps, the number above a bar the count, so that sources of very
    different sizes (D_S and a survey) compare. Written atomically as PNG; returns ``path``.
    """
    from icrcage.plotting import pyplot, save_png

    if not sources:
        raise UserError("class histogram: no label sources given")
    counts = {name: class_counts(q, name) for name, q in sources.items()}
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(max(6.0, 1.3 * len(CLASSES) * (0.4 + 0.25 * len(counts))),
                                    4.2))
    x = np.arange(len(CLASSES))
    width = 0.8 / len(counts)
    for s, (name, c) in enumerate(counts.items()):
        total = int(c.sum())
        share = 100.0 * c / total if total else np.zeros(len(CLASSES))
        bars = ax.bar(x - 0.4 + (s + 0.5) * width, share, width,
                      label=f"{name}: {total} labelled grasps")
        ax.bar_label(bars, labels=[str(int(v)) for v in c], fontsize=6, padding=1)
    ax.set_xticks(x, [f"{cls}\n{rng}" for cls, rng in zip(
        CLASSES, ("< 0.1", "0.1–0.35", "0.35–0.65", "0.65–0.9", "> 0.9"))])
    ax.set_ylabel("share of the source's labelled grasps (%)")
    ax.set_ylim(0, 1.12 * ax.get_ylim()[1])
    ax.grid(axis="y", alpha=0.3)
    ax.legend(fontsize=7, loc="best", ncols=min(3, len(counts)))
    ax.set_title(title or "Grasps per quality class and label source (thesis Figure 17; "
                          "numbers: counts)", fontsize=9)
    fig.tight_layout()
    return save_png(fig, Path(path), dpi)


def label_sources(table, features: dict, section: dict) -> dict[str, np.ndarray]:
    """Each plain label source of the feature table (D_S, D_P, each user file): its (n,) float64
    labels, NaN where it does not label a grasp."""
    plain = ds.dataset_list(features, {**merged(section), "datasets": None, "combinations": False})
    return {d.name: table[d.columns[0]].to_numpy(dtype=np.float64) for d in plain}


def write_comparisons(section: dict, features: dict, table, out_dir) -> list[Path]:
    """Tables 3–5 / 8–10 style comparisons: every pair of label sources on their common grasps,
    and each dataset's labels against its out-of-fold predictions (P_<dataset>)."""
    from icrcage.outputs import atomic_write

    s = merged(section)
    sources = label_sources(table, features, s)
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
