"""The ``survey`` section of the config: its schema (the defaults live in
``config/survey/default.yaml``), file names, and the rater files.

The rater files (``survey.raters``: label files ``D_<name>.csv`` as ``icrcage survey export``
writes them, or folders holding them) are label datasets like any other: :func:`with_rater_files`
adds them to ``features.labels.files`` of a composed tree (``icrcage.config.compose`` calls it), so
the feature table gets a ``label_D_<name>`` column per rater and the learning stage trains, tables
and compares them through the one path that reads label files (:mod:`icrcage.grasp2d.labels`).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Literal

from pydantic import AfterValidator, Field, model_validator

from icrcage.errors import UserError
from icrcage.schema import Section

KINDS = ("expert", "volunteer")
#: The expert survey's five answers (thesis §4.3): button name -> value.
EXPERT_LABELS = {"Worst": 0.0, "Bad": 0.25, "Mediocre": 0.5, "Good": 0.75, "Best": 1.0}
#: A rater file in a folder of ``survey.raters``; ``duplicates_D_<name>.csv`` sits beside it.
RATER_GLOB = "D_*.csv"
DUPLICATES_PREFIX = "duplicates_"

Count = Annotated[int, Field(ge=0)]
NonEmpty = Annotated[str, Field(min_length=1)]


def _bound(value: float) -> float:
    if not 0 <= value <= 1:
        raise ValueError("must be a number in [0, 1]")
    return value


def _folder_name(name: str) -> str:
    if not name or "/" in name or name.startswith("."):
        raise ValueError("must be a plain folder name")
    return name


Bound = Annotated[float, AfterValidator(_bound)]


class HighGroup(Section):
    """``survey.groups.high``: grasps the network rates above ``above``."""

    above: Bound
    count: Count


class LowGroup(Section):
    """``survey.groups.low``: grasps the network rates below ``below``."""

    below: Bound
    count: Count


class MiddleGroup(Section):
    """``survey.groups.middle``: grasps in between."""

    count: Count


class SurveyGroups(Section):
    """``survey.groups``: the expert plan's groups and the duplicates drawn from each."""

    high: HighGroup
    low: LowGroup
    middle: MiddleGroup
    duplicates_per_group: Count


class SurveySettings(Section):
    """``survey``: the plan, the web app, the rater files and the survey's tables."""

    enabled: bool
    kind: Literal[KINDS]  # type: ignore[valid-type]
    name: Annotated[str, AfterValidator(_folder_name)]
    objects: Annotated[list[str], Field(min_length=1)] | None
    per_object: Annotated[int, Field(ge=1)]
    seed: Count
    predictions: NonEmpty
    groups: SurveyGroups
    out_dir: NonEmpty
    db: NonEmpty
    host: NonEmpty
    port: Annotated[int, Field(ge=1)]
    raters: list[str] | str
    tables_dir: NonEmpty
    figures_dir: NonEmpty
    dpi: Annotated[int, Field(ge=1)]

    @model_validator(mode="after")
    def _groups_fit(self) -> SurveySettings:
        """The groups' bounds in order, and an expert plan's groups filling ``per_object``."""
        g = self.groups
        if not g.low.below < g.high.above:
            raise UserError(f"survey.groups: low.below={g.low.below} must be under "
                            f"high.above={g.high.above}")
        counts = g.high.count + g.low.count + g.middle.count
        dup = g.duplicates_per_group
        if self.kind == "expert" and counts + 3 * dup != self.per_object:
            raise UserError(f"survey.per_object={self.per_object}: the expert plan's groups add up "
                            f"to {counts} + 3 x {dup} duplicates = {counts + 3 * dup}")
        return self


def merged(section: dict | None) -> dict:
    """``section`` over the defaults of ``config/survey/default.yaml`` (nested mappings merged key
    by key): the Python API's partial sections."""
    from icrcage.config import merge_defaults, section_defaults

    return merge_defaults(section_defaults("survey"), section)


def check_section(section: dict | None) -> dict:
    """The merged section (``raters`` as a list); UserError (one line) for an impossible value."""
    s = merged(section)
    SurveySettings.check(s, "survey")
    raters = s["raters"]
    s["raters"] = [raters] if isinstance(raters, str) else list(raters)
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
