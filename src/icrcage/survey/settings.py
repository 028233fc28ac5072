"""The ``survey`` section of the config: defaults, checks, file names, and the rater files.

The rater files (``survey.raters``: label files ``D_<name>.csv`` as ``icrcage survey export``
writes them, or folders holding them) are label datasets like any other: :func:`with_rater_files`
adds them to ``features.labels.files`` of a composed tree (``icrcage.config.compose`` calls it), so
the feature table gets a ``label_D_<name>`` column per rater and the learning stage trains, tables
and compares them through the one path that reads label files (:mod:`icrcage.grasp2d.labels`).
"""

from __future__ import annotations

import math
from pathlib import Path

from icrcage.errors import UserError

KINDS = ("expert", "volunteer")
#: The expert survey's five answers (thesis §4.3): button name -> value.
EXPERT_LABELS = {"Worst": 0.0, "Bad": 0.25, "Mediocre": 0.5, "Good": 0.75, "Best": 1.0}
#: A rater file in a folder of ``survey.raters``; ``duplicates_D_<name>.csv`` sits beside it.
RATER_GLOB = "D_*.csv"
DUPLICATES_PREFIX = "duplicates_"

#: The section's defaults (config/survey/default.yaml mirrors them).
DEFAULTS: dict = {
    "enabled": True,
    "kind": "expert",
    "name": "expert",
    "objects": None,
    "per_object": 100,
    "seed": 0,
    "predictions": "D_S",
    "groups": {"high": {"above": 0.8, "count": 20}, "low": {"below": 0.2, "count": 20},
               "middle": {"count": 51}, "duplicates_per_group": 3},
    "out_dir": "results/survey",
    "db": "results/survey/survey.db",
    "host": "127.0.0.1",
    "port": 8000,
    "raters": [],
    "tables_dir": "results/tables",
    "figures_dir": "results/figures",
    "dpi": 100,
}


def merged(section: dict | None) -> dict:
    """``section`` over :data:`DEFAULTS` (nested mappings merged key by key)."""
    from icrcage.config import merge_defaults

    return merge_defaults(DEFAULTS, section)


def _count(value, key: str, low: int = 0) -> int:
    if not isinstance(value, int) or isinstance(value, bool) or value < low:
        raise UserError(f"survey.{key}={value!r}: must be an integer >= {low}")
    return value


def _bound(value, key: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 <= value <= 1:
        raise UserError(f"survey.{key}={value!r}: must be a number in [0, 1]")
    return float(value)


def check_section(section: dict) -> dict:
    """The merged section; UserError (one line) for an impossible value."""
    s = merged(section)
    if s["kind"] not in KINDS:
        raise UserError(f"survey.kind={s['kind']!r}: choose from {', '.join(KINDS)}")
    name = str(s["name"])
    if not name or "/" in name or name.startswith("."):
        raise UserError(f"survey.name={s['name']!r}: must be a plain folder name")
    per_object = _count(s["per_object"], "per_object", 1)
    _count(s["seed"], "seed")
    _count(s["port"], "port", 1)
    objects = s["objects"]
    if objects is not None and (not isinstance(objects, (list, tuple)) or not objects
                                or not all(isinstance(o, str) for o in objects)):
        raise UserError(f"survey.objects={objects!r}: expected null or a list of object names")
    g = s["groups"]
    high, low = _bound(g["high"]["above"], "groups.high.above"), _bound(g["low"]["below"],
                                                                        "groups.low.below")
    if not low < high:
        raise UserError(f"survey.groups: low.below={low} must be under high.above={high}")
    counts = [_count(g[k]["count"], f"groups.{k}.count") for k in ("high", "low", "middle")]
    dup = _count(g["duplicates_per_group"], "groups.duplicates_per_group")
    if s["kind"] == "expert" and sum(counts) + 3 * dup != per_object:
        raise UserError(f"survey.per_object={per_object}: the expert plan's groups add up to "
                        f"{sum(counts)} + 3 x {dup} duplicates = {sum(counts) + 3 * dup}")
    raters = s["raters"]
    if isinstance(raters, str):
        raters = [raters]
    if not isinstance(raters, (list, tuple)) or not all(isinstance(r, str) for r in raters):
        raise UserError(f"survey.raters={s['raters']!r}: expected a list of label files or folders")
    s["raters"] = list(raters)
    return s


def plan_path(section: dict) -> Path:
    """``<out_dir>/<name>/plan.parquet``."""
    s = merged(section)
    return Path(s["out_dir"]) / str(s["name"]) / "plan.parquet"


def db_url(db: str | Path) -> str:
    """An SQLAlchemy URL: ``db`` as given when it is one (``postgresql://...``), else SQLite."""
    text = str(db)
    if "://" in text:
        return text
    return f"sqlite:///{Path(text).resolve()}"


def rater_files(raters) -> list[Path]:
    """The label files of ``survey.raters``: files as listed, folders expanded to their
    ``D_*.csv`` (sorted). A missing file or folder is a UserError."""
    if isinstance(raters, str):
        raters = [raters]
    out: list[Path] = []
    for entry in raters or []:
        path = Path(str(entry))
        if path.is_dir():
            out += sorted(p for p in path.glob(RATER_GLOB) if p.is_file())
        elif path.is_file():
            out.append(path)
        else:
            raise UserError(f"survey.raters: {path}: no such label file or folder")
    return out


def duplicates_file(rater_file: Path) -> Path:
    """``duplicates_D_<name>.csv`` beside ``D_<name>.csv``: every answer of a repeated grasp."""
    rater_file = Path(rater_file)
    return rater_file.with_name(DUPLICATES_PREFIX + rater_file.name)


def with_rater_files(cfg: dict) -> dict:
    """``cfg`` with the rater files of ``survey.raters`` appended to ``features.labels.files``
    (a file listed in both counts once); unchanged when there are none."""
    survey, features = cfg.get("survey"), cfg.get("features")
    if not isinstance(survey, dict) or not isinstance(features, dict) or not survey.get("raters"):
        return cfg
    files = rater_files(survey["raters"])
    labels = dict(features.get("labels") or {})
    listed = [str(p) for p in labels.get("files") or []]
    seen = {Path(p).resolve() for p in listed}
    labels["files"] = listed + [str(p) for p in files if p.resolve() not in seen]
    return {**cfg, "features": {**features, "labels": labels}}


def is_expert_value(value: float) -> bool:
    """Whether ``value`` is one of the expert survey's five answers."""
    return math.isfinite(value) and value in EXPERT_LABELS.values()
