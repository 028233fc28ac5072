"""The label datasets of the learning stage and the features each one uses.

A *label source* is one ``label_<name>`` column of ``features.parquet`` (``label_D_S``, the
synthetic labels of Appendix D, and one per user label file ``<stem>.csv``). A *dataset* is one
label source, or a combination of several user label files like the thesis's D_ab ... D_abc:

* its rows are the union of the grasps the files label;
* its label is the mean of the labels the files give a grasp (a grasp labelled by only one of the
  files keeps that file's label), so overlapping grasps count once.

Combination names: when every file stem is ``D_<one letter>`` the thesis's ``D_`` + letters
(``D_a`` + ``D_b`` -> ``D_ab``), else the stems joined by ``+``.

:func:`read_table` reads the feature table and :func:`dataset_matrix` gives one dataset's rows,
features and labels as arrays.

Feature selection: a dataset uses the ``f_*`` columns that have no NaN on its rows
(:func:`select_features`); the others are left out and logged — so ``f_pc`` (partial cage) enters
exactly when the cage stage computed it for every row of the dataset.
"""

from __future__ import annotations

import itertools
import logging
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from icrcage.errors import UserError

log = logging.getLogger("icrcage.learn")

SYNTHETIC = "D_S"
#: the physics-simulated labels (icrcage.physics.settings.DATASET)
PHYSICS = "D_P"
#: the eight features of thesis §4.4, then the ninth (partial cage), in Table 11's order of the issue
THESIS_FEATURES = ("f_fc", "f_hfc", "f_lm", "f_a", "f_oc", "f_c", "f_is", "f_id")
EXTRA_FEATURES = ("f_pc",)
_LETTER = re.compile(r"^D_([A-Za-z0-9])$")


@dataclass(frozen=True)
class Dataset:
    """A dataset: its name and the label sources it averages (one for a plain source)."""

    name: str
    sources: tuple[str, ...]

    @property
    def columns(self) -> list[str]:
        return [f"label_{s}" for s in self.sources]


def combination_name(stems) -> str:
    """``["D_a", "D_b"]`` -> ``"D_ab"``; other stems -> ``"x+y"``."""
    letters = [_LETTER.match(s) for s in stems]
    if all(letters):
        return "D_" + "".join(m[1] for m in letters)
    return "+".join(stems)


def dataset_list(features: dict, learn: dict) -> list[Dataset]:
    """Every dataset the stage trains on, from the features section (which label sources the table
    has) and ``learn.datasets``: ``D_S`` (when synthetic labels are on), ``D_P`` (when
    ``features.labels.physics`` names the physics tables), each user label file, and
    with ``learn.combinations`` every combination of two or more user files (cheap: no file read).

    ``learn.datasets`` (a list of names, or null for all) restricts the list.
    """
    from icrcage.grasp2d.labels import dataset_name

    labels = features.get("labels") or {}
    stems = [dataset_name(Path(str(p))) for p in labels.get("files") or []]
    out = []
    if labels.get("synthetic", True):
        out.append(Dataset(SYNTHETIC, (SYNTHETIC,)))
    if labels.get("physics"):  # the physics stage's labels (features.labels.physics: its folder)
        out.append(Dataset(PHYSICS, (PHYSICS,)))
    out += [Dataset(s, (s,)) for s in stems]
    if learn.get("combinations", True):
        for k in range(2, len(stems) + 1):
            for combo in itertools.combinations(stems, k):
                out.append(Dataset(combination_name(combo), tuple(combo)))
    names = [d.name for d in out]
    if len(set(names)) != len(names):
        raise UserError(f"learn: two datasets share a name ({', '.join(names)}): rename a label file")
    wanted = learn.get("datasets")
    if wanted is not None:
        unknown = sorted(set(wanted) - set(names))
        if unknown:
            raise UserError(f"learn.datasets: {', '.join(unknown)} not among the label datasets "
                            f"({', '.join(names) or 'none'})")
        out = [d for d in out if d.name in wanted]
    return out


def find_dataset(features: dict, learn: dict, name: str) -> Dataset:
    """The dataset called ``name``; UserError naming the available ones otherwise."""
    for d in dataset_list(features, {**learn, "datasets": None}):
        if d.name == name:
            return d
    names = [d.name for d in dataset_list(features, {**learn, "datasets": None})]
    raise UserError(f"dataset {name!r}: not among the label datasets ({', '.join(names) or 'none'})")


def dataset_rows(table, dataset: Dataset) -> tuple[np.ndarray, np.ndarray]:
    """Rows and labels of ``dataset`` in the feature table.

    Returns
    -------
    rows : (m,) int64 — positions in ``table`` of the labelled grasps, in table order
    y : (m,) float64 — their label (mean over the dataset's sources that label the grasp)
    """
    missing = [c for c in dataset.columns if c not in table.columns]
    if missing:
        raise UserError(f"features.parquet: no column {', '.join(missing)} for dataset "
                        f"{dataset.name} (rerun the features stage with that label file)")
    labels = table[dataset.columns].to_numpy(dtype=np.float64)
    labelled = np.isfinite(labels)
    rows = np.flatnonzero(labelled.any(axis=1))
    if len(rows) == 0:
        raise UserError(f"dataset {dataset.name}: no labelled grasps in features.parquet")
    sums = np.where(labelled, labels, 0.0).sum(axis=1)
    y = sums[rows] / labelled[rows].sum(axis=1)
    return rows.astype(np.int64), y


def feature_columns(table) -> list[str]:
    """The ``f_*`` columns of the table: the thesis's eight in order, then any others (f_pc, ...)."""
    present = [c for c in table.columns if c.startswith("f_")]
    ordered = [c for c in (*THESIS_FEATURES, *EXTRA_FEATURES) if c in present]
    return ordered + sorted(c for c in present if c not in ordered)


def select_features(table, rows: np.ndarray, name: str = "") -> tuple[list[str], list[str]]:
    """The feature columns without NaN on ``rows`` (used) and those left out; logs the latter.

    A column NaN on every row (a feature not computed: f_pc without the cage stage) is left out
    with an INFO line; one NaN on only some rows is a WARNING naming them, since a few bad
    values then drop the feature for the whole dataset.
    """
    used, left_out = [], []
    for c in feature_columns(table):
        values = table[c].to_numpy(dtype=np.float64)[rows]
        finite = np.isfinite(values)
        (used if finite.all() else left_out).append(c)
        if not finite.all() and finite.any():
            bad = np.asarray(rows)[~finite]
            named = ", ".join(f"{o} ({i}, {j})" for o, i, j in table[["object", "i", "j"]]
                              .iloc[bad[:5]].itertuples(index=False, name=None))
            log.warning("learn: dataset %s leaves out %s: NaN on %d of its %d rows (%s%s)", name,
                        c, len(bad), len(rows), named, ", ..." if len(bad) > 5 else "")
    if left_out:
        log.info("learn: dataset %s leaves out %s (NaN on some of its %d rows)", name,
                 ", ".join(left_out), len(rows))
    if not used:
        raise UserError(f"dataset {name}: no feature column is complete on its rows")
    return used, left_out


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


def dataset_matrix(table, features: dict, section: dict, dataset: str, drop: str | None = None):
    """One dataset of the feature table, for a ``learn`` ``section`` (defaults merged in).

    Returns ``(dataset, rows, features used, features left out, X, y)``: rows (m,) int64 of the
    table, X (m, n_features) float64 of the used features without ``drop`` (None when the
    dataset does not use ``drop``: nothing to remove), y (m,) float64 labels.
    """
    d = find_dataset(features, section, dataset)
    rows, y = dataset_rows(table, d)
    used, left_out = select_features(table, rows, d.name)
    if drop is not None and drop not in used:
        return d, rows, used, left_out, None, y
    cols = [c for c in used if c != drop]
    if not cols:
        raise UserError(f"dataset {dataset}: no feature left after removing {drop}")
    X = table[cols].to_numpy(dtype=np.float64)[rows]
    return d, rows, cols, left_out, X, y
