"""The learning stage's settings: the typed schema of the ``learn`` section and the names of its
result files.

:class:`LearnSettings` is the section's schema (:mod:`icrcage.schema`): types, ranges and the
checks across keys, never a default — the defaults are ``config/learn/default.yaml``, which
:func:`merged` lays under what a caller of the Python API leaves out
(:func:`icrcage.config.section_defaults`). The path functions (:func:`cv_dir`,
:func:`table_files`, :func:`figure_files`, ...) are cheap: the Snakefile calls them to name each
job's outputs. Importing it loads neither numpy nor torch (:mod:`icrcage.schemas` imports it).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Literal

from pydantic import Field, ValidationInfo, field_validator

from icrcage.schema import Section

from .networks import structure

#: the partial-cage feature, ablated when the cage stage runs
PARTIAL_CAGE = "f_pc"
#: the files of one CV job, cv.json last (the output set's marker)
CV_FILES = ("cv.json", "oof.parquet", "models.pt")

NonNegativeInt = Annotated[int, Field(ge=0)]
PositiveInt = Annotated[int, Field(ge=1)]


class TrainSection(Section):
    """``learn.train``: the evolutionary initialisation and the L-BFGS run of one fit."""

    generations: NonNegativeInt
    population: Annotated[int, Field(ge=2)]
    elite: NonNegativeInt
    tournament: PositiveInt
    mutation_rate: Annotated[float, Field(ge=0, le=1)] | None  # None: 1 / number of weights
    mutation_std: Annotated[float, Field(ge=0)]
    fitness_rows: PositiveInt
    iterations: NonNegativeInt
    history_size: PositiveInt
    dtype: Literal["float32", "float64"]

    @field_validator("mutation_std")
    @classmethod
    def _finite(cls, v: float) -> float:
        if not math.isfinite(v):
            raise ValueError("must be a finite number >= 0")
        return v

    @field_validator("elite")
    @classmethod
    def _elite_below_population(cls, v: int, info: ValidationInfo) -> int:
        population = info.data.get("population")
        if population is not None and v >= population:
            raise ValueError(f"must be smaller than population={population}")
        return v


class AblationSection(Section):
    """``learn.ablation``: Table 11, the best structure without one feature at a time."""

    enabled: bool
    features: list[str] | None  # None: the eight thesis features, and f_pc with the cage stage

    @field_validator("features")
    @classmethod
    def _feature_names(cls, v: list[str] | None) -> list[str] | None:
        if v is not None and not all(f.startswith("f_") for f in v):
            raise ValueError("expected null or a list of f_* names")
        return v


class PredictSection(Section):
    """``learn.predict``: how grasps lacking a feature of the network are rated."""

    fallback: bool


class BestGraspsSection(Section):
    """``learn.best_grasps``: the grasps drawn per panel of a best-grasp figure."""

    k: PositiveInt


class CompareSection(Section):
    """``learn.compare``: the datasets compared with their out-of-fold predictions (None: all)."""

    datasets: list[str] | None


class FiguresSection(Section):
    """``learn.figures``: whether the stage draws its figures, and at which resolution."""

    enabled: bool
    dpi: PositiveInt


class LearnSettings(Section):
    """The ``learn`` section (config/learn/default.yaml, docs/learn.md)."""

    enabled: bool
    structures: Annotated[list[str], Field(min_length=1)]
    best: str
    datasets: list[str] | None
    combinations: bool
    folds: Annotated[int, Field(ge=2)]
    seed: NonNegativeInt
    threads: PositiveInt
    train: TrainSection
    ablation: AblationSection
    predict: PredictSection
    best_grasps: BestGraspsSection
    compare: CompareSection
    out_dir: str
    tables_dir: str
    figures_dir: str
    figures: FiguresSection

    @field_validator("structures")
    @classmethod
    def _known_structures(cls, v: list[str]) -> list[str]:
        for name in v:
            _structure_name(name)
        if len(set(v)) != len(v):
            raise ValueError("a structure is listed twice")
        return v

    @field_validator("best")
    @classmethod
    def _best_among_structures(cls, v: str, info: ValidationInfo) -> str:
        _structure_name(v)
        structures = info.data.get("structures")
        if structures is not None and v not in structures:
            raise ValueError(f"must be one of learn.structures={list(structures)}")
        return v


def _structure_name(name: str) -> str:
    """``name`` when it is one of the 14 structures; ValueError (for the schema) otherwise."""
    from icrcage.errors import UserError

    try:
        structure(name)
    except UserError as exc:
        raise ValueError(str(exc)) from None
    return name


def merged(section: dict | None) -> dict:
    """``section`` over the defaults of config/learn/default.yaml (nested mappings merged key by
    key; :func:`icrcage.config.section_defaults`, the one source of the section's defaults)."""
    from icrcage.config import merge_defaults, section_defaults

    return merge_defaults(section_defaults("learn"), section)


def check_section(section: dict | None) -> dict:
    """The section over its defaults (:func:`merged`), checked by :class:`LearnSettings`;
    UserError (one line naming the key) for an impossible value."""
    s = merged(section)
    LearnSettings.check(s, "learn")
    return s


# --------------------------------------------------------------------------------------------
# file names (cheap: the Snakefile calls these)


def cv_dir(section: dict, dataset: str, structure_name: str, drop: str | None = None) -> Path:
    """``<out_dir>/cv/<dataset>/<structure>`` or ``<out_dir>/ablation/<dataset>/without_<f>``."""
    out = Path(merged(section)["out_dir"])
    if drop:
        return out / "ablation" / dataset / f"without_{drop}"
    return out / "cv" / dataset / structure_name


def prediction_files(section: dict, dataset: str) -> tuple[Path, Path]:
    """``<out_dir>/predictions/<dataset>.parquet`` and ``<out_dir>/models/<dataset>.pt``."""
    out = Path(merged(section)["out_dir"])
    return out / "predictions" / f"{dataset}.parquet", out / "models" / f"{dataset}.pt"


def ablation_features(section: dict, cage_enabled: bool) -> list[str]:
    """The features Table 11 removes one at a time: ``learn.ablation.features``, or the eight
    thesis features plus f_pc when the cage stage runs."""
    from . import datasets as ds  # numpy: not at import time (icrcage.schemas loads this module)

    s = merged(section)
    if not s["ablation"]["enabled"]:
        return []
    if s["ablation"]["features"] is not None:
        return list(s["ablation"]["features"])
    return [*ds.THESIS_FEATURES, *([PARTIAL_CAGE] if cage_enabled else [])]


def table_files(section: dict, features: dict) -> list[str]:
    """The tables the ``tables`` step writes (CSV and Markdown)."""
    s = merged(section)
    out = Path(s["tables_dir"])
    names = ["table6", "table7"]
    if s["ablation"]["enabled"]:
        names.append("table11")
    names += comparison_stems(s, features)
    return [str(out / f"{n}.{ext}") for n in names for ext in ("csv", "md")]


def figure_files(section: dict, objects: list[str]) -> dict[str, list[str]]:
    """What the ``figures`` step draws: ``summary``, Figures 17 (classes) and 18 (training loss);
    ``best``, the best-grasp figure of each object (Figures 19-40)."""
    s = merged(section)
    if not s["figures"]["enabled"]:
        return {"summary": [], "best": []}
    out = Path(s["figures_dir"])
    return {"summary": [str(out / "fig17_class_histogram.png"), str(out / "fig18_training_loss.png")],
            "best": [str(out / f"fig_best_grasps_{o}.png") for o in objects]}


def comparison_stems(section: dict, features: dict) -> list[str]:
    """``compare_<a>_vs_<b>`` for every pair of label sources (the plain ones: D_S and each user
    file), and ``compare_<d>_vs_P_<d>`` (labels against out-of-fold predictions) per dataset."""
    from . import datasets as ds

    s = merged(section)
    sets = ds.dataset_list(features, s)
    plain = [d.name for d in ds.dataset_list(features, {**s, "datasets": None, "combinations": False})]
    stems = [f"compare_{a}_vs_{b}" for k, a in enumerate(plain) for b in plain[k + 1:]]
    wanted = s["compare"]["datasets"]
    stems += [f"compare_{d.name}_vs_P_{d.name}" for d in sets if wanted is None or d.name in wanted]
    return stems
