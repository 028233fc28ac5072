"""The thesis's published ICR results (section 3.2.5, Tables 1 and 2) and the report's default settings.

The published numbers are carried as package data (``icrcage/report/data/table{1,2}_published.csv``,
transcribed from the thesis text) so that the regenerated tables can be printed beside them without
any outside file. Which of our objects is printed beside which published object, and which table it
goes in, is data: the ``analogues`` and ``tables`` mappings of the report config section, whose
defaults are :data:`DEFAULT_REPORT_CFG` (the workflow's ``config/report/default.yaml`` mirrors them).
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

#: The published tables shipped with the package: table key -> data file name.
PUBLISHED_FILES = {"table1": "table1_published.csv", "table2": "table2_published.csv"}


def _analogue(name: str, origin: str) -> dict[str, Any]:
    return {"published": name, "same_object": False, "origin": origin}


def _same(name: str) -> dict[str, Any]:
    return {"published": name, "same_object": True, "origin": "Blender"}


#: Defaults of the ``report`` config section. A config section given to the report functions is
#: deep-merged over these (dicts merge key by key; lists and scalars replace; ``null`` removes an
#: analogue).
DEFAULT_REPORT_CFG: dict[str, Any] = {
    # variant role -> directory name under results/icr/<object>/theta<θ>/
    "variants": {
        "reference": "reference-t1",
        "cpu_t1": "cpu-t1",
        "cpu_t2": "cpu-t2",
        "cuda": "cuda-t1",
    },
    # output table -> its title and objects; "*" = every summarised object no other table names
    "tables": {
        "table1": {"title": "Result and runtime comparison for large objects", "objects": "*"},
        "table2": {
            "title": "Result and runtime comparison for spherical objects with vary size",
            "objects": ["sphere_s", "sphere_m", "sphere_l"],
        },
    },
    # our object -> the published object printed beside it. same_object: the thesis used the same
    # shape (Blender-made sphere/cube); otherwise ours is a YCB object standing in for the thesis's
    # KIT or Artec scan named by `origin` (thesis Figure 7). An object absent or null here has
    # empty published columns.
    "analogues": {
        "sphere_s": _same("Sphere S"),
        "sphere_m": _same("Sphere M"),
        "sphere_l": _same("Sphere L"),
        "sphere": _same("Sphere"),
        "cube": _same("Cube"),
        "banana": _analogue("Banana", "Artec"),
        "orange": _analogue("Melon", "Artec"),
        "pitcher_base": _analogue("Pitcher", "KIT"),
        "cup": _analogue("Cup", "KIT"),
        "tomato_soup_can": _analogue("Tin", "KIT"),
        "mustard_bottle": _analogue("Shower Gel", "KIT"),
        "bleach_cleanser": _analogue("Deodorant", "KIT"),
        "power_drill": None,
    },
    # Figures 8 and 9
    "figures": {
        "width_px": 1600,
        "height_px": 800,
        "dpi": 100,
        "mesh_alpha": 0.12,
        "region_alpha": 0.95,
        "elev_deg": 20.0,
        "azim_offset_deg": 50.0,
    },
}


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
    """The effective report settings: ``section`` (the config's ``report`` dict) over the defaults."""
    return merge_cfg(DEFAULT_REPORT_CFG, section)


def load_published(table: str | None = None) -> pd.DataFrame:
    """The thesis's published rows as a DataFrame.

    ``table`` is ``"table1"``, ``"table2"`` or None (both, concatenated). Columns are
    :data:`PUBLISHED_COLUMNS` plus ``table`` (which published table the row comes from); the counts
    (``triangles``, ``theta_deg``, ``best_h``, sizes) are int64, times and ratios float64.
    """
    keys = list(PUBLISHED_FILES) if table is None else [table]
    frames = []
    for key in keys:
        if key not in PUBLISHED_FILES:
            raise KeyError(f"no published table {key!r} (have {', '.join(PUBLISHED_FILES)})")
        ref = resources.files("icrcage.report").joinpath("data", PUBLISHED_FILES[key])
        with ref.open("r", encoding="utf-8") as fh:
            df = pd.read_csv(fh, comment="#")
        if list(df.columns) != PUBLISHED_COLUMNS:
            raise ValueError(f"{PUBLISHED_FILES[key]}: unexpected columns {list(df.columns)}")
        df["table"] = key
        frames.append(df)
    return pd.concat(frames, ignore_index=True)
