"""The ``report`` section of the config (``config/report/default.yaml``): its schema.

:class:`ReportSettings` gives the types and ranges of Tables 1-2 and Figures 8-9's settings: which
variant folder plays which role, the tables' titles and objects, the published analogue of each
object, the figures' size and look; and the folder of the paper's index (``icrcage report``). The values stay in the YAML. Cheap to import (pydantic, stdlib).
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field

from icrcage.icr.settings import Variant
from icrcage.schema import Section

Pixels = Annotated[int, Field(ge=1)]
Alpha = Annotated[float, Field(ge=0, le=1)]


class ReportVariants(Section):
    """``report.variants``: role -> variant folder under ``results/icr/<object>/theta<theta>/``
    (null: no such column)."""

    reference: Variant | None
    cpu_t1: Variant | None
    cpu_t2: Variant | None
    cuda: Variant | None


class ReportTable(Section):
    """``report.tables.<table>``: its title and objects (``"*"``: every object no other names)."""

    title: str | None
    objects: Literal["*"] | list[str]


class Analogue(Section):
    """``report.analogues.<object>``: the published object printed beside ours."""

    published: Annotated[str, Field(min_length=1)]
    same_object: bool
    origin: str | None


class ReportFigures(Section):
    """``report.figures``: Figures 8 and 9."""

    objects: list[str] | None
    width_px: Pixels
    height_px: Pixels
    dpi: Pixels
    mesh_alpha: Alpha
    region_alpha: Alpha
    elev_deg: float
    azim_offset_deg: float


class ReportSettings(Section):
    """``report``: Tables 1 and 2, Figures 8 and 9, and where the paper's index goes."""

    variants: ReportVariants
    tables: dict[str, ReportTable]
    analogues: dict[str, Analogue | None]
    figures: ReportFigures
    tables_dir: Annotated[str, Field(min_length=1)]
    figures_dir: Annotated[str, Field(min_length=1)]
    paper_dir: Annotated[str, Field(min_length=1)]
