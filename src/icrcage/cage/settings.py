"""The ``cage`` config section: its schema, its checks and the defaults a partial section is
merged over (cheap: pydantic and the standard library; no numba, OMPL or pymunk).

:class:`CageSettings` gives every key of ``config/cage/default.yaml`` its type and range;
:func:`check_section` raises :class:`~icrcage.errors.UserError` with one line naming the key
(``cage.planning.budget=0: ...``). The defaults are the YAML's (:func:`merged`), never a copy in
Python. :mod:`icrcage.schemas` lists the schema; the Snakefile checks every tree with it.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Literal, get_args

from pydantic import Field, field_validator, model_validator

from icrcage.errors import UserError
from icrcage.schema import Section

#: a planner the stage can run; the thesis used PRM, SBL and RRT (SBL is not in the bindings)
Planner = Literal["RRT", "RRTConnect", "PRM"]
#: Planners the stage can run.
PLANNERS = get_args(Planner)

PositiveInt = Annotated[int, Field(ge=1)]
Count = Annotated[int, Field(ge=0)]
Number = Annotated[float, Field(allow_inf_nan=False)]
NonNegative = Annotated[float, Field(ge=0.0, allow_inf_nan=False)]
Positive = Annotated[float, Field(gt=0.0, allow_inf_nan=False)]
Fraction = Annotated[float, Field(ge=0.0, le=1.0)]

#: why a clearance of 0 is refused
CLEARANCE_REASON = ("must be > 0 (fingers with no clearance touch the object at s0, neither "
                    "valid nor invalid)")


def check_fingers(radius, clearance, key: str = "cage.fingers") -> tuple[float, float]:
    """Check the finger radius and clearance; returns them as floats."""
    for name, value in (("radius", radius), ("clearance", clearance)):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
                or value < 0:
            raise UserError(f"{key}.{name}={value!r}: must be a number >= 0")
    if not clearance > 0:
        raise UserError(f"{key}.clearance={clearance!r}: {CLEARANCE_REASON}")
    return float(radius), float(clearance)


class Fingers(Section):
    """``cage.fingers``: finger discs (0: points) backed off along the contact normals."""

    radius: NonNegative
    clearance: NonNegative

    @field_validator("clearance")
    @classmethod
    def _clearance(cls, value: float) -> float:
        if not value > 0:
            raise ValueError(CLEARANCE_REASON)
        return value


class Planning(Section):
    """``cage.planning``: OMPL's planner, queries per grasp and its budget."""

    planner: Planner
    queries: PositiveInt
    budget: PositiveInt
    goal_bias: Fraction | None
    range: Positive | None
    shortcut: bool
    prm_neighbours: PositiveInt
    prm_goal_samples: Count


class CagePhysics(Section):
    """``cage.physics``: the pymunk trials of the hold and time components."""

    trials: PositiveInt
    max_steps: PositiveInt
    dt: Positive
    kick_every: PositiveInt
    kick_speed: NonNegative
    damping: Annotated[float, Field(gt=0.0, le=1.0)]
    bias: list[Number]
    friction: NonNegative
    elasticity: NonNegative
    point_radius: Positive
    decomposition_tolerance: Positive

    @field_validator("bias")
    @classmethod
    def _bias(cls, value: list[float]) -> list[float]:
        if len(value) != 2:
            raise ValueError("expected [ax, ay] (object radii per unit time squared)")
        return value


class Weights(Section):
    """``cage.score.weights``: one weight >= 0 per score component (:data:`.score.COMPONENTS`)."""

    plan: NonNegative
    length: NonNegative
    turning: NonNegative
    hold: NonNegative
    time: NonNegative

    @model_validator(mode="after")
    def _not_all_zero(self) -> Weights:
        if sum(self.model_dump().values()) <= 0:
            raise ValueError("the weights sum to 0")
        return self


class Score(Section):
    """``cage.score``."""

    weights: Weights


class CageFigures(Section):
    """``cage.figures``: Figures 2 and 3 per object."""

    enabled: bool
    dpi: PositiveInt
    paths: Count


class CageSettings(Section):
    """The ``cage`` section (thesis §3.1, its reference [51]): which objects and grasps, the
    fingers, OMPL's queries, pymunk's trials, the score's weights, outputs and figures."""

    enabled: bool
    objects: list[str] | None
    grasps: PositiveInt | None
    seed: Count
    fingers: Fingers
    resolution_fraction: Annotated[float, Field(gt=0.0, le=1.0)]
    thickness_floor: Fraction
    planning: Planning
    physics: CagePhysics
    score: Score
    out_dir: str
    figures_dir: str
    figures: CageFigures
    progress_every: PositiveInt


def merged(section: dict | None) -> dict:
    """``section`` over the YAML's defaults (config/cage/default.yaml; nested mappings merged key
    by key): the section the stage's Python API works on when a caller gives only some keys."""
    from icrcage.config import merge_defaults, section_defaults

    return merge_defaults(section_defaults("cage"), section)


def check_section(section: dict | None) -> dict:
    """The merged section, unchanged; UserError (one line naming the key) for an impossible
    value."""
    s = merged(section)
    CageSettings.check(s, "cage")
    return s


def object_names(section: dict | None, features: dict | None = None) -> list[str]:
    """The objects of the stage: ``cage.objects``, else every object of the feature table (known
    polygons and silhouettes, :func:`~.sources.object_sources`). UserError (one line) for a name
    of ``cage.objects`` that the feature table does not hold."""
    from .sources import check_objects, object_sources

    s = merged(section)
    if s["objects"] is not None:
        names = [str(o) for o in s["objects"]]
        check_objects(names, features)
        return names
    return list(object_sources(features))


def output_files(section: dict | None, features: dict | None = None) -> dict[str, list[str]]:
    """Every file the stage writes, by role: ``tables`` (per object) and ``figures``."""
    s = merged(section)
    names = object_names(s, features) if s["enabled"] else []
    out = Path(s["out_dir"])
    figs = Path(s["figures_dir"])
    figures = []
    if s["figures"]["enabled"]:
        figures = [str(figs / f"fig{n}_cage_{name}.png") for name in names for n in (2, 3)]
    return {"tables": [str(out / f"{n}.parquet") for n in names], "figures": figures}
