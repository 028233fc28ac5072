"""The thesis's published ICR results (section 3.2.5, Tables 1 and 2) and the report's default settings.

The published numbers are carried as package data (``icrcage/report/data/table{1,2}_published.csv``,
transcribed from the thesis text) so that the regenerated tables can be printed beside them without
any outside file. Which of our objects is printed beside which published object, and which table it
goes in, is data: the ``analogues`` and ``tables`` mappings of the report config section, whose
defaults live in ``config/report/default.yaml`` (:func:`report_cfg` merges a section over them).
"""

from __future__ import annotations

import copy
from importlib import resources
from typing import Any

import pandas as pd

#: Columns of the published tables, in the thesis's order.
PUBLISHED_COLUMNS = [
    "object",
    "triangles",
    "theta_deg",
    "best_h",
    "best_icr_size_1",
    "best_icr_size_2",
    "cpu_ms",
    "speedup_omp1",
    "speedup_omp2",
    "speedup_omp4",
    "speedup_gpu",
]

#: The published tables shipped with the package: table key -> data file name (under ``data/``).
PUBLISHED_FILES = {
    "table1": "table1_published.csv",
    "table2": "table2_published.csv",
    "table6": "table6_network_structures.csv",
    "table7": "table7_datasets.csv",
    "table11": "table11_feature_contribution.csv",
    "dataset_counts": "dataset_counts.csv",
}

#: The published tables of chapter 3 (:data:`PUBLISHED_COLUMNS`), which :func:`load_published`
#: concatenates.
ICR_TABLES = ("table1", "table2")


def merge_cfg(base: dict[str, Any], override: dict[str, Any] | None) -> dict[str, Any]:
    """Deep-merge ``override`` over a copy of ``base``: dicts merge key by key, the rest replaces."""
    out = copy.deepcopy(base)
    for key, value in (override or {}).items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = merge_cfg(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def report_cfg(section: dict[str, Any] | None = None) -> dict[str, Any]:
    """The effective report settings: ``section`` (the config's ``report`` dict, or part of it)
    over the defaults of ``config/report/default.yaml`` (dicts merge key by key; lists and scalars
    replace; ``null`` removes an analogue)."""
    from icrcage.config import section_defaults

    return merge_cfg(section_defaults("report"), section)


def published_table(key: str) -> pd.DataFrame:
    """One published table of :data:`PUBLISHED_FILES` as the file holds it (``#`` lines are
    comments), e.g. ``published_table("table6")``: columns ``network``, ``activation``,
    ``hidden_layers`` (str), ``loss``, ``correlation`` (float64), one row per structure.

    Raises KeyError for a key that is not there.
    """
    if key not in PUBLISHED_FILES:
        raise KeyError(f"no published table {key!r} (have {', '.join(PUBLISHED_FILES)})")
    ref = resources.files("icrcage.report").joinpath("data", PUBLISHED_FILES[key])
    with ref.open("rb") as fh:
        return pd.read_csv(fh, comment="#")


def load_published(table: str | None = None) -> pd.DataFrame:
    """The thesis's published rows of Tables 1 and 2 as a DataFrame.

    ``table`` is ``"table1"``, ``"table2"`` or None (both, concatenated). Columns are
    :data:`PUBLISHED_COLUMNS` plus ``table`` (which published table the row comes from); the counts
    (``triangles``, ``theta_deg``, ``best_h``, sizes) are int64, times and ratios float64.
    """
    keys = list(ICR_TABLES) if table is None else [table]
    frames = []
    for key in keys:
        if key not in ICR_TABLES:
            raise KeyError(f"no published ICR table {key!r} (have {', '.join(ICR_TABLES)})")
        df = published_table(key)
        if list(df.columns) != PUBLISHED_COLUMNS:
            raise ValueError(f"{PUBLISHED_FILES[key]}: unexpected columns {list(df.columns)}")
        df["table"] = key
        frames.append(df)
    return pd.concat(frames, ignore_index=True)
