"""Typed config sections: the base class of every stage's schema and its one-line errors.

Each stage's package defines one pydantic model of its section of the Hydra tree (for example
``icrcage.cage.settings.CageSettings``); :mod:`icrcage.schemas` lists them and
:func:`icrcage.config.compose` checks a composed tree against the ones it is given.

The YAML under ``config/`` is the one place of defaults. A schema holds types, ranges and checks,
never a default: every field is required, so a key that a ``default.yaml`` lacks is an error
instead of a second value living in Python (``tests/test_schemas.py`` checks both directions).

Types are strict: Hydra and YAML give real ints, floats, bools and lists, so ``"3"`` for an
integer or ``true`` for a number is a mistake worth a message (an int is accepted for a float).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Self

from pydantic import BaseModel, ConfigDict, ValidationError

from icrcage.errors import UserError


class Section(BaseModel):
    """A config section or sub-section: unknown keys rejected, strict types, immutable.

    Subclasses declare fields with annotations (``budget: int = Field(ge=1)`` is not allowed: no
    defaults; write ``budget: Annotated[int, Field(ge=1)]``) and cross-key checks as pydantic
    ``model_validator(mode="after")`` methods raising ``ValueError`` with a short reason.
    """

    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)

    @classmethod
    def check(cls, section: Any, key: str) -> Self:
        """Validate ``section`` (the mapping at ``key`` of the tree); UserError (one line) if not."""
        if not isinstance(section, Mapping):
            raise UserError(f"{key}={section!r}: expected a mapping (config section {key!r})")
        try:
            return cls.model_validate(dict(section))
        except ValidationError as exc:
            raise UserError(error_line(exc, key)) from None


def error_line(exc: ValidationError, key: str) -> str:
    """``cage.planning.budget=0: must be >= 1``-style line for the first error of ``exc``."""
    err = exc.errors(include_url=False)[0]
    path = ".".join([key, *(str(p) for p in err["loc"] if not _is_type_tag(p))])
    kind, message = err["type"], err["msg"]
    if kind == "missing":
        return f"{path}: missing (every key of the section must be set in config/<stage>/default.yaml)"
    if kind == "extra_forbidden":
        return f"{path}: unknown key"
    for prefix in ("Value error, ", "Assertion failed, "):
        if message.startswith(prefix):
            message = message[len(prefix):]
    message = message[:1].lower() + message[1:]
    return f"{path}={err.get('input')!r}: {message}" if "input" in err else f"{path}: {message}"


#: the names pydantic gives the members of a union in an error's location
_TYPE_TAGS = {"str", "int", "float", "bool", "none", "list", "dict", "tuple", "literal", "[key]"}


def _is_type_tag(part: object) -> bool:
    """Whether ``part`` of an error's location is pydantic's label of a union member or of a
    mapping's key (``list[str]``, ``function-after[_theta(), float]``, ``[key]``), not a key."""
    if not isinstance(part, str):
        return False
    return part in _TYPE_TAGS or ("[" in part and part.endswith("]")) or part.startswith("function-")


def required_fields(schema: type[BaseModel], prefix: str = "") -> list[str]:
    """Every field path of ``schema`` and its nested sections; raises ValueError for a field that
    has a Python default (a second copy of a YAML default)."""
    out: list[str] = []
    for name, field in schema.model_fields.items():
        path = f"{prefix}{name}"
        if not field.is_required():
            raise ValueError(f"{schema.__name__}.{name} has a Python default; defaults live in YAML")
        out.append(path)
        for sub in _sections_in(field.annotation):
            out.extend(required_fields(sub, f"{path}."))
    return out


def _sections_in(annotation: Any) -> list[type[BaseModel]]:
    """The Section subclasses an annotation holds (``X``, ``X | None``, ``dict[str, X]``, ...)."""
    from typing import get_args

    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    found: list[type[BaseModel]] = []
    for arg in get_args(annotation):
        found.extend(_sections_in(arg))
    return found
