"""The ``features`` config section: its schema and the defaults a partial section is merged over.

:class:`FeaturesSettings` gives every key of ``config/features/default.yaml`` its type and range;
:func:`check_section` raises :class:`~icrcage.errors.UserError` with one line naming the key
(``features.contacts.n=2: ...``). The defaults are the YAML's (:func:`merged`), never a copy in
Python. Cheap to import (pydantic and the standard library): :mod:`icrcage.schemas` lists it and
the Snakefile validates every tree with it before any job.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import AfterValidator, BeforeValidator, Field
from typing_extensions import NotRequired, TypedDict

from icrcage.errors import UserError
from icrcage.schema import Section

#: The label dataset of the physics stage (its tables' ``label`` -> column ``label_D_P``).
PHYSICS_DATASET = "D_P"

PositiveInt = Annotated[int, Field(ge=1)]
Count = Annotated[int, Field(ge=0)]
Fraction = Annotated[float, Field(ge=0.0, le=1.0, allow_inf_nan=False)]
NonNegative = Annotated[float, Field(ge=0.0, allow_inf_nan=False)]
Positive = Annotated[float, Field(gt=0.0, allow_inf_nan=False)]
#: an image size limit (pixels); smaller images than 16 pixels give no usable contour
ImageLimit = Annotated[int, Field(ge=16)]


class SilhouetteFolder(TypedDict):
    """One folder of binary images: ``path``, and either the ``first`` files sorted by name or the
    ``files`` listed; ``required`` (true unless given): a missing folder is an error."""

    __pydantic_config__ = {"extra": "forbid", "strict": True}  # type: ignore[misc]

    path: str
    first: NotRequired[PositiveInt | None]
    files: NotRequired[list[str] | None]
    required: NotRequired[bool]


def _opening(value: float | None) -> float | None:
    # the message of icrcage.icr.settings.check_max_opening, which the engine applies again
    if value is not None and not value > 0:
        raise ValueError("must be a number > 0 (object units), or null for no limit")
    return value


def _folder_entry(entry):
    """``"data/x"`` -> ``{"path": "data/x"}`` for validation only (the section passes on as is)."""
    return {"path": entry} if isinstance(entry, str) else entry


class Smoothing(Section):
    """Against the zig-zag of pixel contours: resample, Gaussian along the contour, simplify."""

    enabled: bool
    resample_px: Positive
    sigma_px: NonNegative
    simplify_px: NonNegative


class Silhouettes(Section):
    """The unknown objects: silhouettes of scikit-image's bundled images and of image folders."""

    skimage: list[str]
    #: a bare string is a folder's path
    folders: list[Annotated[SilhouetteFolder, BeforeValidator(_folder_entry)]]
    threshold: Fraction
    size: Positive
    smoothing: Smoothing
    max_side: ImageLimit
    max_pixels: ImageLimit


class Contacts(Section):
    """Contact points per object and where the first one lies."""

    n: Annotated[int, Field(ge=3)]
    offset: Annotated[float, Field(ge=0.0, lt=1.0)]


class Labels(Section):
    """The label sources: D_S, the user's label files, the physics stage's tables."""

    synthetic: bool
    files: list[str]
    physics: str | None


class Mobility(Section):
    """One panel of Figure 13: a grasp (contact indices) and a turn of the object."""

    object: str
    i: Count
    j: Count
    rotate_deg: Annotated[float, Field(allow_inf_nan=False)]


class Figures(Section):
    """The stage's figures."""

    enabled: bool
    dpi: PositiveInt
    contacts_objects: list[str] | None
    mobility: list[Mobility]
    ds_grasps_per_object: Count
    smoothing_objects: Count
    seed: Count


class FeaturesSettings(Section):
    """The ``features`` section (thesis §4.2-4.4): objects, contacts, feature parameters, labels,
    where the partial-cage scores are read, the output folders and the figures."""

    known: list[str]
    silhouettes: Silhouettes
    contacts: Contacts
    theta_deg: Annotated[float, Field(gt=0.0, lt=90.0)]
    directions: Annotated[int, Field(ge=2)]
    curvature_radius: Positive
    icr_radius: PositiveInt
    bbox: Literal["oriented", "axis"]
    threads: PositiveInt
    #: the hand's opening (object units); null or inf: no limit
    max_opening: Annotated[float | None, AfterValidator(_opening)]
    labels: Labels
    cage_dir: str | None
    out_dir: str
    objects_dir: str
    figures_dir: str
    figures: Figures


def merged(section: dict | None) -> dict:
    """``section`` over the YAML's defaults (nested mappings merged key by key): the section a
    stage's Python API works on when a caller gives only some keys."""
    from icrcage.config import merge_defaults, section_defaults

    return merge_defaults(section_defaults("features"), section)


def check_section(section: dict | None) -> dict:
    """The merged section, unchanged; UserError (one line naming the key) for an impossible value.

    Objects, images and label files are checked when the stage reads them.
    """
    s = merged(section)
    FeaturesSettings.check(s, "features")
    return s


def object_names(section: dict | None) -> list[str]:
    """Every object of the table, known then unknown, without reading any image (cheap; here,
    not in :mod:`.stage`, so that the other stages' settings list the objects without importing
    the stage)."""
    from icrcage.names import check_object_name

    from .silhouettes import silhouette_sources

    section = merged(section)
    names = [check_object_name(str(n), "features.known") for n in section["known"] or []]
    names += [check_object_name(name, source)
              for name, source, _ in silhouette_sources(section["silhouettes"])]
    check_unique(names)
    return names


def check_unique(names: list[str]) -> None:
    """UserError naming the first object name given twice."""
    seen = set()
    for name in names:
        if name in seen:
            raise UserError(f"{name}: two objects have this name (rename a silhouette file)")
        seen.add(name)
