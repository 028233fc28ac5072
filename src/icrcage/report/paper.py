"""The paper's index: every table and figure of the thesis that the pipeline regenerates, where it
lies, and how it lines up with the published values.

:data:`PAPER` is the registry, one :class:`PaperItem` per thesis table or figure (and a few
unnumbered tables of the thesis's text and of this pipeline: the dataset sizes of section 4.5.1,
the partial-cage scores, the feature table, the D_P correlations), in the thesis's order: its
number and title, its section, the stage that makes it, the folder (a config key) and file
names (glob patterns) it is written as, and the published table it is compared with, if any.

:func:`paper_index` looks at a results folder (it only reads files, never recomputes) and gives
one row per item with its status (:data:`STATUSES`): regenerated (with or without published
values to compare), waiting for rater files (the survey's tables), or not made in this run (its
stage disabled in the config, or a file missing). For an item with published values it reads the
regenerated CSV and the published table (:func:`icrcage.report.published.published_table`), joins
them on the item's key columns and counts the cells compared and Spearman's rank correlation of
each pair of columns (:func:`compare`). :func:`write_paper` writes the index as
``paper.csv`` (columns :data:`COLUMNS`) and ``paper.md`` under ``report.paper_dir``;
``icrcage report`` (:mod:`icrcage.report.cli`) and the workflow's ``paper`` rule call it.
"""

from __future__ import annotations

import fnmatch
import io
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from icrcage.errors import UserError

REGENERATED = "regenerated"
NO_PUBLISHED = "regenerated, no published values"
WAITING = "waiting for rater files"
NOT_MADE = "not made in this run"
#: Every status an item can have.
STATUSES = (REGENERATED, NO_PUBLISHED, WAITING, NOT_MADE)

#: Columns of ``paper.csv``, one row per :data:`PAPER` item. ``files``: the files found, ``;``
#: between them; ``published``: the key of the published table (empty: none); ``rows_compared``,
#: ``cells_compared`` (int, empty without a comparison): rows of the regenerated table matched to
#: a published row, and published values with a regenerated value beside them; ``spearman``
#: (float): Spearman's rho of the item's first pair of columns (empty where fewer than three pairs
#: or a constant column); ``headline``: every pair's count and rho, in words.
COLUMNS = ["item", "kind", "title", "section", "stage", "status", "note", "files", "published",
           "rows_compared", "cells_compared", "spearman", "headline"]


@dataclass(frozen=True)
class Pair:
    """A regenerated column and the published column it is compared with; ``exact``: the values
    should be equal (counts), so the headline says how many are."""

    ours: str
    published: str
    exact: bool = False


@dataclass(frozen=True)
class Comparison:
    """How a regenerated table lines up with a published one.

    published : key of :data:`icrcage.report.published.PUBLISHED_FILES`.
    keys : (regenerated column, published column) pairs naming a row; matched case-insensitively,
      numbers by value (``20`` = ``20.0``).
    pairs : the value columns compared; the first gives the ``spearman`` column.
    melt : a wide published table (one column per feature, Table 11) becomes long first: its
      columns but the first key's become rows of (``melt[0]``, ``melt[1]``) = (name, value).
    """

    published: str
    keys: tuple[tuple[str, str], ...]
    pairs: tuple[Pair, ...]
    melt: tuple[str, str] | None = None


@dataclass(frozen=True)
class PaperItem:
    """One table or figure of the thesis.

    item, kind, title, section : ``"Table 1"``, ``"table"`` or ``"figure"``, the thesis's caption
      (shortened), its section (``"3.2.5"``, ``"App. D"``; ``"-"``: not in the thesis).
    stage : the workflow rule that makes it (``tables``, ``learn_tables``, ...).
    folder : the config key of its folder (``"report.tables_dir"``).
    files : file names or glob patterns in that folder, every one needed; the first is the CSV
      compared when ``comparison`` is set.
    exclude : glob patterns of names the ``files`` patterns match that belong to another item.
    requires : dotted config keys that must all be true for the stage to make it.
    raters : it is made from the survey's rater files (``survey.raters``).
    """

    item: str
    kind: str
    title: str
    section: str
    stage: str
    folder: str
    files: tuple[str, ...]
    exclude: tuple[str, ...] = ()
    requires: tuple[str, ...] = ()
    raters: bool = False
    comparison: Comparison | None = None


_ICR = (Pair("reference_ms", "cpu_ms"), Pair("triangles", "triangles", exact=True),
        Pair("best_h", "best_h", exact=True), Pair("best_icr_size_1", "best_icr_size_1", exact=True),
        Pair("best_icr_size_2", "best_icr_size_2", exact=True))
_ICR_KEYS = (("published_object", "object"), ("theta_deg", "theta_deg"))
_CV = (Pair("rmse_scaled_mean", "loss"), Pair("correlation_mean", "correlation"))
_LEARN = ("learn.enabled",)
_SURVEY = ("learn.enabled", "survey.enabled")

#: The paper's tables and figures that the pipeline regenerates, in the thesis's order.
PAPER: tuple[PaperItem, ...] = (
    PaperItem("Figure 2", "figure", "A partial cage in the workspace and the configuration space",
              "3.1.1", "cage", "cage.figures_dir", ("fig2_cage_*.png",),
              requires=("cage.enabled", "cage.figures.enabled")),
    PaperItem("Figure 3", "figure", "The quality of partial cages of different finger formations",
              "3.1.2", "cage", "cage.figures_dir", ("fig3_cage_*.png",),
              requires=("cage.enabled", "cage.figures.enabled")),
    PaperItem("Partial-cage scores", "table", "Partial-cage quality of every grasp, per object",
              "3.1.2", "cage", "cage.out_dir", ("*.parquet",), requires=("cage.enabled",)),
    PaperItem("Table 1", "table", "Result and runtime comparison for large objects", "3.2.5",
              "tables", "report.tables_dir", ("table1.csv", "table1.md"),
              comparison=Comparison("table1", _ICR_KEYS, _ICR)),
    PaperItem("Table 2", "table",
              "Result and runtime comparison for spherical objects with vary size", "3.2.5",
              "tables", "report.tables_dir", ("table2.csv", "table2.md"),
              comparison=Comparison("table2", _ICR_KEYS, _ICR)),
    PaperItem("Figure 8", "figure", "The largest ICRs of each object", "3.2.5", "figures",
              "report.figures_dir", ("fig8_*.png",)),
    PaperItem("Figure 9", "figure", "The relative quality Q of the ICRs of each triangle", "3.2.5",
              "figures", "report.figures_dir", ("fig9_*.png",)),
    PaperItem("Figure 10", "figure", "Preparing the training data: an object's contact points",
              "4.1", "features", "features.figures_dir", ("fig10_*.png",),
              requires=("features.figures.enabled",)),
    PaperItem("Feature table", "table", "The grasping features of every grasp, and its labels",
              "4.4", "features", "features.out_dir", ("features.parquet",)),
    PaperItem("Figure 13", "figure", "The linear mobility feature f_lm in 16 directions", "4.4",
              "features", "features.figures_dir", ("fig13_linear_mobility.png",),
              requires=("features.figures.enabled",)),
    PaperItem("Figure 14", "figure", "The test objects in the experiment", "4.5.1", "features",
              "features.figures_dir", ("fig14_known_objects.png",),
              requires=("features.figures.enabled",)),
    PaperItem("Figure 15", "figure", "The unknown objects (silhouettes)", "4.5.1", "features",
              "features.figures_dir", ("fig15_unknown_objects.png",),
              requires=("features.figures.enabled",)),
    PaperItem("Dataset sizes", "table", "The number of labelled grasps of each dataset", "4.5.1",
              "features", "features.out_dir", ("datasets.csv", "datasets.md"),
              comparison=Comparison("dataset_counts", (("dataset", "dataset"),),
                                    (Pair("grasps", "grasps", exact=True),))),
    PaperItem("Figure 16", "figure", "The histogram of the grasp quality of D_S and D_V", "4.5.1",
              "features", "features.figures_dir", ("fig16_ds_histogram.png",),
              requires=("features.figures.enabled",)),
    PaperItem("Figure 17", "figure", "The classes of the label sources and of their networks",
              "4.5.1", "learn_figures", "learn.figures_dir", ("fig17_class_histogram.png",),
              requires=(*_LEARN, "learn.figures.enabled")),
    PaperItem("Figure 17 (raters)", "figure", "The classes of the raters and of the network",
              "4.5.1", "survey_tables", "survey.figures_dir", ("fig17_survey_classes.png",),
              requires=_SURVEY, raters=True),
    PaperItem("Tables 3-5", "table", "The confusion matrix and F1 score between two raters",
              "4.5.1", "survey_tables", "survey.tables_dir",
              ("survey_agreement.csv", "survey_compare_*.csv"), exclude=("*_vs_P_*",),
              requires=_SURVEY, raters=True),
    PaperItem("Figure 18", "figure", "The training loss of the network structures on D_S",
              "4.5.3", "learn_figures", "learn.figures_dir", ("fig18_training_loss.png",),
              requires=(*_LEARN, "learn.figures.enabled")),
    PaperItem("Table 6", "table",
              "The 10-fold CV loss and correlation of every network structure on D_S", "4.5.3",
              "learn_tables", "learn.tables_dir", ("table6.csv", "table6.md"), requires=_LEARN,
              comparison=Comparison("table6", (("network", "network"),), _CV)),
    PaperItem("Table 7", "table", "The 10-fold CV loss and correlation of N_t20d on every dataset",
              "4.5.4", "learn_tables", "learn.tables_dir", ("table7.csv", "table7.md"),
              requires=_LEARN, comparison=Comparison("table7", (("dataset", "dataset"),), _CV)),
    PaperItem("Comparisons", "table",
              "Label sources against each other and against their networks' predictions", "4.5.4",
              "learn_tables", "learn.tables_dir", ("compare_*.csv",), requires=_LEARN),
    PaperItem("Tables 8-10", "table", "The confusion matrix and F1 score between human and "
              "predicted labels", "4.5.4", "survey_tables", "survey.tables_dir",
              ("survey_compare_*_vs_P_*.csv",), requires=_SURVEY, raters=True),
    PaperItem("Figures 19-40", "figure", "The best 20 grasps of each object by every network",
              "4.5.4", "learn_figures", "learn.figures_dir", ("fig_best_grasps_*.png",),
              requires=(*_LEARN, "learn.figures.enabled")),
    PaperItem("Table 11", "table",
              "The feature contribution: % change of the loss without one feature", "4.5.5",
              "learn_tables", "learn.tables_dir", ("table11.csv", "table11.md"),
              requires=(*_LEARN, "learn.ablation.enabled"),
              comparison=Comparison("table11", (("dataset", "dataset"), ("feature", "feature")),
                                    (Pair("change_pct", "change_pct"),),
                                    melt=("feature", "change_pct"))),
    PaperItem("Figure 41", "figure", "Labelled grasps of the heuristic methods (D_S)", "App. D",
              "features", "features.figures_dir", ("fig41_ds_grasps.png",),
              requires=("features.figures.enabled",)),
    PaperItem("D_P correlations", "table",
              "Spearman of every feature with the physics labels D_P (not in the thesis)", "-",
              "physics_correlations", "physics.tables_dir", ("physics_correlations.csv",),
              requires=("physics.enabled",)),
)


# --------------------------------------------------------------------------------------------
# reading the results


def config_value(tree: Mapping[str, Any], key: str) -> Any:
    """The value at dotted ``key`` of ``tree``; UserError (one line) if it is not there."""
    from icrcage.config import value_at

    try:
        return value_at(tree, key)
    except KeyError:
        raise UserError(f"{key}: not in the config tree") from None


def item_folder(tree: Mapping[str, Any], item: PaperItem, root: Path | None = None) -> Path:
    """The folder ``item.folder`` names in ``tree``; with ``root``, a folder under ``results/``
    is taken under ``root`` instead (``results/tables`` -> ``<root>/tables``)."""
    path = Path(str(config_value(tree, item.folder)))
    if root is not None and not path.is_absolute() and path.parts[:1] == ("results",):
        path = Path(root, *path.parts[1:])
    return path


def found_files(folder: Path, item: PaperItem) -> tuple[list[Path], list[str]]:
    """The files of ``item`` in ``folder`` (sorted, per pattern) and the patterns with none."""
    names = sorted(p.name for p in folder.iterdir() if p.is_file()) if folder.is_dir() else []
    files, missing = [], []
    for pattern in item.files:
        hits = [n for n in fnmatch.filter(names, pattern)
                if not any(fnmatch.fnmatch(n, x) for x in item.exclude)]
        files += [folder / n for n in hits if folder / n not in files]
        if not hits:
            missing.append(pattern)
    return files, missing


def read_table(path: Path):
    """A regenerated CSV as a DataFrame (lines starting with ``#`` are comments)."""
    import pandas as pd

    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise UserError(f"{path}: cannot read ({exc.strerror or exc})") from None
    body = "".join(line for line in text.splitlines(keepends=True) if not line.startswith("#"))
    try:
        return pd.read_csv(io.StringIO(body))
    except (pd.errors.ParserError, pd.errors.EmptyDataError) as exc:
        raise UserError(f"{path}: not a CSV table ({str(exc).splitlines()[0]})") from None


def _key(value: Any) -> str:
    """A key cell for matching: a number by value (``20`` = ``20.0``), text case-insensitively."""
    try:
        number = float(value)
    except (TypeError, ValueError):
        return str(value).strip().lower()
    return "nan" if math.isnan(number) else repr(number)


def compare(regenerated, spec: Comparison) -> dict[str, Any]:
    """Line a regenerated table up with its published one.

    Parameters
    ----------
    regenerated : DataFrame
      The regenerated table; must hold the key and value columns of ``spec``.
    spec : Comparison

    Returns
    -------
    dict
      ``rows`` (int): regenerated rows matched to a published row; ``cells`` (int): published
      values with a finite regenerated value beside them, over every pair; ``spearman`` (float,
      NaN where undefined): Spearman's rho of the first pair (``scipy.stats.spearmanr``);
      ``pairs``: per pair ``{"ours", "published", "n", "spearman", "equal"}`` (``equal``: how
      many values agree exactly, for an exact pair; else None); ``headline`` (str).
    """
    import numpy as np
    import pandas as pd
    from scipy.stats import spearmanr

    from icrcage.report.published import published_table

    pub = published_table(spec.published)
    if spec.melt is not None:
        first = spec.keys[0][1]
        pub = pub.melt(id_vars=[first], var_name=spec.melt[0], value_name=spec.melt[1])
    needed = [k for k, _ in spec.keys] + [p.ours for p in spec.pairs]
    absent = [c for c in needed if c not in regenerated.columns]
    if absent:
        raise UserError(f"{spec.published}: the regenerated table has no column "
                        f"{', '.join(absent)}")
    ours = pd.DataFrame({f"k{i}": regenerated[k].map(_key) for i, (k, _) in enumerate(spec.keys)})
    theirs = pd.DataFrame({f"k{i}": pub[k].map(_key) for i, (_, k) in enumerate(spec.keys)})
    for n, p in enumerate(spec.pairs):
        ours[f"a{n}"] = pd.to_numeric(regenerated[p.ours], errors="coerce")
        theirs[f"b{n}"] = pd.to_numeric(pub[p.published], errors="coerce")
    keys = [f"k{i}" for i in range(len(spec.keys))]
    merged = ours.merge(theirs.drop_duplicates(keys), on=keys, how="inner")
    pairs = []
    for n, p in enumerate(spec.pairs):
        a, b = merged[f"a{n}"].to_numpy(np.float64), merged[f"b{n}"].to_numpy(np.float64)
        ok = np.isfinite(a) & np.isfinite(b)
        rho = float("nan")
        if ok.sum() >= 3 and np.ptp(a[ok]) > 0 and np.ptp(b[ok]) > 0:
            rho = float(spearmanr(a[ok], b[ok]).statistic)
        equal = int(np.sum(a[ok] == b[ok])) if p.exact else None
        pairs.append({"ours": p.ours, "published": p.published, "n": int(ok.sum()),
                      "spearman": rho, "equal": equal})
    words = []
    for p in pairs:
        text = f"{p['ours']} ~ published {p['published']}: n={p['n']}"
        if p["equal"] is not None:
            text += f", {p['equal']} equal"
        if not math.isnan(p["spearman"]):
            text += f", Spearman {p['spearman']:.2f}"
        words.append(text)
    return {"rows": int(len(merged)), "cells": sum(p["n"] for p in pairs),
            "spearman": pairs[0]["spearman"],
            "pairs": pairs, "headline": f"{len(merged)} row{'' if len(merged) == 1 else 's'} "
                                        "beside published ones; " + "; ".join(words)}


def _enabled(tree: Mapping[str, Any], item: PaperItem) -> list[str]:
    """The ``requires`` keys of ``item`` that are off in ``tree``."""
    return [k for k in item.requires if not config_value(tree, k)]


def item_row(tree: Mapping[str, Any], item: PaperItem, root: Path | None = None) -> dict:
    """The :data:`COLUMNS` row of one item (see :func:`paper_index`)."""
    row = {"item": item.item, "kind": item.kind, "title": item.title, "section": item.section,
           "stage": item.stage, "status": NOT_MADE, "note": "", "files": "",
           "published": item.comparison.published if item.comparison else "",
           "rows_compared": None, "cells_compared": None, "spearman": None, "headline": ""}
    off = _enabled(tree, item)
    if off:
        row["note"] = "stage disabled: " + ", ".join(f"{k}=false" for k in off)
        return row
    if item.raters and not config_value(tree, "survey.raters"):
        row.update(status=WAITING, note="survey.raters is empty")
        return row
    folder = item_folder(tree, item, root)
    files, missing = found_files(folder, item)
    row["files"] = ";".join(str(f) for f in files)
    if missing:
        row["note"] = f"missing in {folder}: " + ", ".join(missing)
        return row
    if item.comparison is None:
        row["status"] = NO_PUBLISHED
        return row
    result = compare(read_table(files[0]), item.comparison)
    row.update(status=REGENERATED, rows_compared=result["rows"], cells_compared=result["cells"],
               spearman=None if math.isnan(result["spearman"]) else result["spearman"],
               headline=result["headline"])
    return row


def paper_index(tree: Mapping[str, Any], root: str | Path | None = None):
    """The paper's index of a results folder: one row per :data:`PAPER` item.

    Parameters
    ----------
    tree : mapping
      The composed config tree (:func:`icrcage.schemas.compose`): where each stage writes and
      which stages run.
    root : path, optional
      A results folder to read instead of ``results/`` (the folders of the tree under
      ``results/`` are taken under it).

    Returns
    -------
    DataFrame
      Columns :data:`COLUMNS`; ``rows_compared``, ``cells_compared`` Int64 (NA without a
      comparison), ``spearman`` float64 (NaN where undefined), the rest str.

    Raises UserError (one line) when ``root`` is not a folder, when none of the folders the items
    lie in exists, or when a regenerated table cannot be read or lacks a compared column.
    """
    import pandas as pd

    if root is not None:
        root = Path(root)
        if not root.is_dir():
            raise UserError(f"results={root}: no such folder")
    folders = sorted({str(item_folder(tree, item, root)) for item in PAPER})
    if not any(Path(f).is_dir() for f in folders):
        where = f"results={root}" if root is not None else "no results"
        raise UserError(f"{where}: none of the stages' folders exists ({', '.join(folders)}); "
                        "run the workflow first, or name a results folder with results=DIR")
    frame = pd.DataFrame([item_row(tree, item, root) for item in PAPER], columns=COLUMNS)
    for column in ("rows_compared", "cells_compared"):
        frame[column] = frame[column].astype("Int64")
    frame["spearman"] = pd.to_numeric(frame["spearman"]).astype("float64")
    return frame


def _shown_files(files: str) -> str:
    """``a;b;c`` -> ``a`` / ``a`` and 2 more, for the Markdown table."""
    parts = [p for p in files.split(";") if p]
    if len(parts) <= 2:
        return ", ".join(parts)
    return f"{parts[0]} and {len(parts) - 1} more"


def markdown(frame) -> str:
    """``paper.md``: the index as a pipe table, with a count of the statuses."""
    from icrcage.markdown import document, pipe_table

    shown = frame[["item", "title", "section", "status", "files", "headline"]].copy()
    shown["files"] = shown["files"].map(_shown_files)
    shown["headline"] = [h or n for h, n in zip(frame["headline"], frame["note"])]
    shown = shown.rename(columns={"headline": "published vs regenerated / note"})
    counts = frame["status"].value_counts()
    summary = ", ".join(f"{counts[s]} {s}" for s in STATUSES if s in counts)
    return document("The thesis's tables and figures in this run", pipe_table(shown),
                    f"{len(frame)} items: {summary}. Published values: package data "
                    "icrcage/report/data (transcribed from the thesis).")


def write_paper(tree: Mapping[str, Any], out_dir: str | Path, root: str | Path | None = None):
    """Write ``paper.csv`` and ``paper.md`` into ``out_dir`` (both or neither).

    Returns ``(frame, [csv path, md path])``; ``frame`` is :func:`paper_index`'s.
    """
    from icrcage.outputs import atomic_write, output_set

    frame = paper_index(tree, root)
    out = Path(out_dir)
    paths = [out / "paper.csv", out / "paper.md"]
    with output_set():
        atomic_write(paths[0], frame.to_csv(index=False, lineterminator="\n"))
        atomic_write(paths[1], markdown(frame))
    return frame, paths
