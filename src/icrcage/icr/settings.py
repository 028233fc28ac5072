"""The ``icr`` section of the config (``config/icr/default.yaml``): its schema and the opening check.

:class:`IcrSettings` gives the section's types and ranges (thetas in (0, 90) degrees, variants
``<backend>-t<threads>``, repeats >= 1, the hand's opening > 0 or null); the values stay in the YAML.
:func:`check_max_opening` is the one check of the opening, used by the schema, the engine
(:func:`icrcage.icr.engine.run_icr`) and the single-mesh CLI. Cheap to import (pydantic, stdlib).
"""

from __future__ import annotations

import math
import numbers
from typing import Annotated, Literal

from pydantic import AfterValidator, Field, field_validator

from icrcage import config
from icrcage.errors import UserError
from icrcage.schema import Section

#: why an opening is refused (the schema's and :func:`check_max_opening`'s message)
MAX_OPENING_REASON = "must be a number > 0 (mesh units), or null for no limit"


def check_max_opening(value, name: str = "max_opening") -> float | None:
    """The hand's opening as a float, or None (no limit); UserError unless None or a number > 0.

    ``inf`` is accepted and means no limit as well; numpy scalars are numbers too.
    """
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise UserError(f"{name}={value!r}: {MAX_OPENING_REASON}")
    value = float(value)
    if not value > 0:
        raise UserError(f"{name}={value!r}: {MAX_OPENING_REASON}")
    return None if math.isinf(value) else value


def _theta(theta: float) -> float:
    if not 0 < theta < 90:
        raise ValueError("outside (0, 90) degrees")
    return theta


def _variant(variant: str) -> str:
    try:
        config.parse_variant(variant)
    except UserError as exc:
        raise ValueError(str(exc)) from None
    return variant


def _opening(value: float | None) -> float | None:
    if value is not None and not value > 0:
        raise ValueError(MAX_OPENING_REASON)
    return value


#: a friction-cone half angle in degrees, in (0, 90)
Theta = Annotated[float, AfterValidator(_theta)]
#: an ICR variant ``<backend>-t<threads>`` (``cpu-t2``)
Variant = Annotated[str, AfterValidator(_variant)]
Count = Annotated[int, Field(ge=1)]


class IcrTiming(Section):
    """``icr.timing``: the variants timed for the tables and how often each runs."""

    backends: list[Variant]
    repeats: Count
    exclusive: bool
    repeats_by_variant: dict[Variant, Count] | None


class IcrSettings(Section):
    """``icr``: the angles, the main variant, the objects, the timing runs, figure theta, opening.

    Cross-key checks that a job's partial tree would trip (``figure_theta`` among ``thetas``) are
    the DAG's: :func:`icrcage.config.validate_dag`.
    """

    thetas: Annotated[list[Theta], Field(min_length=1)]
    backend: Literal[config.BACKENDS]  # type: ignore[valid-type]
    threads: Count
    objects: list[str] | None
    timing: IcrTiming
    figure_theta: Theta
    max_opening: Annotated[float | None, AfterValidator(_opening)]
    out_dir: Annotated[str, Field(min_length=1)]

    @field_validator("thetas")
    @classmethod
    def _distinct(cls, thetas: list[float]) -> list[float]:
        if len({config.theta_label(t) for t in thetas}) != len(thetas):
            raise ValueError("an angle is listed twice")
        return thetas
