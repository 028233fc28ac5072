"""The ``physics`` config section: its schema, its checks and the simulation's own units.

:class:`PhysicsSettings` gives every key of ``config/physics/default.yaml`` its type and range;
:func:`check_section` raises :class:`~icrcage.errors.UserError` with one line naming the key and
the reason (cheap: pydantic and the standard library, no pymunk); :mod:`icrcage.schemas` lists the
schema, so ``snakemake`` stops before any job starts. The defaults are the YAML's
(:func:`merged`), never a copy in Python. :func:`model_settings` converts the section (SI units,
fractions of the object's radius) to the simulation's units (mm, g, ms, N).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated

from pydantic import Field

from icrcage.errors import UserError
from icrcage.grasp2d.settings import PHYSICS_DATASET
from icrcage.schema import Section

#: the label's dataset name and column of the feature table
DATASET = PHYSICS_DATASET

PositiveInt = Annotated[int, Field(ge=1)]
Count = Annotated[int, Field(ge=0)]
NonNegative = Annotated[float, Field(ge=0.0, allow_inf_nan=False)]
Positive = Annotated[float, Field(gt=0.0, allow_inf_nan=False)]


class Fingers(Section):
    """``physics.fingers``: fingertip discs, their start and the soft-finger contact patch."""

    radius: Positive
    clearance: Positive
    patch_radius: NonNegative
    mass_ratio: Positive


class Squeeze(Section):
    """``physics.squeeze``: the pinch."""

    steps: PositiveInt
    speed: Positive
    damping: Annotated[float, Field(gt=0.0, le=1.0)]


class Shake(Section):
    """``physics.shake``: accelerate-then-brake segments after the lift."""

    segments: Count
    duration: NonNegative
    amplitude: NonNegative
    angular_amplitude: NonNegative
    check_every: PositiveInt


class PhysicsFigures(Section):
    """``physics.figures``: a few trials of the best, median and worst grasps per object."""

    enabled: bool
    dpi: PositiveInt
    grasps: PositiveInt
    trials: PositiveInt


class Correlations(Section):
    """``physics.correlations``: the binned figure of D_P against f_pc and f_is."""

    bins: Annotated[int, Field(ge=2)]


class PhysicsSettings(Section):
    """The ``physics`` section (issue 13): objects and grasps, trials, the physical parameters,
    the fingers, the squeeze and the shake, outputs, figures and correlations."""

    enabled: bool
    objects: list[str] | None
    grasps: PositiveInt | None
    seed: Count
    trials: PositiveInt
    density: Positive
    force: Positive
    friction: NonNegative | None
    noise: NonNegative
    tolerance: Positive
    fingers: Fingers
    time_step: Positive
    iterations: PositiveInt
    squeeze: Squeeze
    shake: Shake
    decomposition_tolerance: Positive
    out_dir: str
    tables_dir: str
    figures_dir: str
    figures: PhysicsFigures
    correlations: Correlations
    progress_every: PositiveInt


def merged(section: dict | None) -> dict:
    """``section`` over the YAML's defaults (config/physics/default.yaml; nested mappings merged
    key by key): the section the stage's Python API works on when a caller gives only some keys."""
    from icrcage.config import merge_defaults, section_defaults

    return merge_defaults(section_defaults("physics"), section)


def check_section(section: dict | None) -> dict:
    """The merged section, unchanged; UserError (one line naming the key) for an impossible
    value."""
    s = merged(section)
    PhysicsSettings.check(s, "physics")
    return s


def friction_coefficient(section: dict, theta_deg: float) -> float:
    """mu: ``physics.friction``, else tan of the features' friction angle."""
    mu = merged(section)["friction"]
    return float(mu) if mu is not None else math.tan(math.radians(float(theta_deg)))


def model_settings(section: dict, radius: float, theta_deg: float):
    """The :class:`~icrcage.physics.simulate.Settings` of a section for an object of radius
    ``radius`` (R_O): SI to mm / g / ms / N, fractions of R_O to object units; ``theta_deg``:
    ``features.theta_deg``, whose tangent is mu where ``physics.friction`` is null."""
    from .simulate import Settings

    s = check_section(section)
    dt_ms = 1000.0 * s["time_step"]
    sh = s["shake"]
    half_steps = int(round(0.5 * 1000.0 * sh["duration"] / dt_ms))
    segments = sh["segments"] if half_steps > 0 else 0
    f = s["fingers"]
    return Settings(
        trials=s["trials"], radius=float(f["radius"]), clearance=float(f["clearance"]),
        finger_mass_ratio=float(f["mass_ratio"]), force=float(s["force"]),
        mu=friction_coefficient(s, theta_deg), torsion_arm=2.0 / 3.0 * float(f["patch_radius"]),
        noise=float(s["noise"]) * radius, tolerance=float(s["tolerance"]) * radius, dt=dt_ms,
        iterations=s["iterations"], squeeze_steps=s["squeeze"]["steps"],
        speed=float(s["squeeze"]["speed"]),
        squeeze_damping=float(s["squeeze"]["damping"]), shake_steps=max(half_steps, 1),
        shake_segments=segments, amplitude=float(sh["amplitude"]) * 1e-3,
        angular_amplitude=float(sh["angular_amplitude"]) * 1e-6,
        check_every=sh["check_every"])


def object_names(section: dict | None, features: dict | None = None) -> list[str]:
    """The objects of the stage: ``physics.objects``, else every object of the feature table."""
    from icrcage.grasp2d.settings import object_names as feature_objects

    s = merged(section)
    if s["objects"] is not None:
        return [str(o) for o in s["objects"]]
    return feature_objects(features)


def output_files(section: dict | None, features: dict | None = None) -> dict[str, list[str]]:
    """Every file the stage writes, by role: ``tables`` (per object) and ``figures``."""
    s = merged(section)
    names = object_names(s, features) if s["enabled"] else []
    out, figs = Path(s["out_dir"]), Path(s["figures_dir"])
    figures = [str(figs / f"fig_physics_{n}.png") for n in names] if s["figures"]["enabled"] else []
    return {"tables": [str(out / f"{n}.parquet") for n in names], "figures": figures}


def check_objects(section: dict | None, features: dict | None) -> None:
    """UserError (one line) naming every object of ``physics.objects`` that the feature table
    does not hold (cheap: no image is read)."""
    from icrcage.cage.sources import object_sources

    s = merged(section)
    if s["objects"] is None:
        return
    sources = object_sources(features)
    missing = [n for n in s["objects"] if n not in sources]
    if missing:
        raise UserError(f"physics.objects: {', '.join(missing)} not among the known 2D objects or "
                        f"silhouettes of the feature table ({', '.join(sources) or 'none'})")


def correlation_files(section: dict | None) -> list[str]:
    """The correlation table (CSV, Markdown) and its two figures (``physics correlations``)."""
    s = merged(section)
    tables = [str(Path(s["tables_dir"]) / f"physics_correlations.{e}") for e in ("csv", "md")]
    figs = Path(s["figures_dir"])
    figures = [str(figs / "fig_dp_correlations.png"), str(figs / "fig_dp_binned.png")]
    return tables + (figures if s["figures"]["enabled"] else [])


def job_overrides(section: dict, features: dict | None, name: str) -> list[str]:
    """The command line of the physics job of ``name`` (Hydra overrides): the physics section
    but its object list, and of the features section only what the job depends on — the
    contacts, the friction angle and where the object comes from (the known object alone, or
    the silhouettes' section), so that Snakemake reruns exactly the jobs a change concerns."""
    from icrcage import config as icfg
    from icrcage.cage.sources import source_overrides
    from icrcage.grasp2d.settings import merged as features_merged

    f = features_merged(features)
    unused = ("objects", "enabled", "tables_dir", "correlations")  # not read by an object's job
    out = icfg.to_overrides("physics", {k: v for k, v in merged(section).items()
                                        if k not in unused})
    out += icfg.to_overrides("features.contacts", f["contacts"])
    out += icfg.to_overrides("features", {"theta_deg": f["theta_deg"]})
    return out + source_overrides(name, f)
