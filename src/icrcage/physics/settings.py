"""The ``physics`` config section: its defaults, its checks and the simulation's own units.

:func:`check_section` raises :class:`~icrcage.errors.UserError` with one line naming the key and
the reason (cheap: no pymunk imported); :func:`icrcage.config.validate` calls it for every
composed tree, so ``snakemake`` stops before any job starts. :func:`model_settings` converts the
section (SI units, fractions of the object's radius) to the simulation's units (mm, g, ms, N).
"""

from __future__ import annotations

import math
from pathlib import Path

from icrcage.errors import UserError

#: The section's defaults (config/physics/default.yaml mirrors them).
DEFAULTS: dict = {
    "enabled": True,
    "objects": None,
    "grasps": None,
    "seed": 0,
    "trials": 16,
    "density": 0.02,
    "force": 0.5,
    "friction": None,
    "noise": 0.03,
    "tolerance": 0.05,
    "fingers": {"radius": 1.5, "clearance": 1.0, "patch_radius": 2.0, "mass_ratio": 0.5},
    "time_step": 0.001,
    "iterations": 10,
    "squeeze": {"steps": 30, "speed": 0.1, "damping": 0.8},
    "shake": {"segments": 2, "duration": 0.04, "amplitude": 10.0, "angular_amplitude": 200.0,
              "check_every": 10},
    "decomposition_tolerance": 0.01,
    "out_dir": "results/physics",
    "tables_dir": "results/tables",
    "figures_dir": "results/figures",
    "figures": {"enabled": True, "dpi": 100, "grasps": 3, "trials": 4},
    "correlations": {"bins": 10},
    "progress_every": 500,
}

#: the label's dataset name and column of the feature table
DATASET = "D_P"


def merged(section: dict | None) -> dict:
    """``section`` over :data:`DEFAULTS` (nested mappings merged key by key)."""
    from icrcage.config import merge_defaults

    return merge_defaults(DEFAULTS, section)


def _int(value, key: str, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise UserError(f"physics.{key}={value!r}: must be an integer >= {low}")
    return value


def _number(value, key: str, low: float | None = None, open_low: bool = False,
            high: float | None = None) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise UserError(f"physics.{key}={value!r}: must be a number")
    if low is not None and (value < low or (open_low and value <= low)):
        raise UserError(f"physics.{key}={value!r}: must be {'>' if open_low else '>='} {low}")
    if high is not None and value > high:
        raise UserError(f"physics.{key}={value!r}: must be <= {high}")
    return float(value)


def check_section(section: dict | None) -> dict:
    """Raise UserError (one line) for an impossible value; returns the merged section."""
    s = merged(section)
    unknown = sorted(set(s) - set(DEFAULTS))
    if unknown:
        raise UserError(f"physics: unknown key(s) {unknown}")
    if not isinstance(s["enabled"], bool):
        raise UserError(f"physics.enabled={s['enabled']!r}: must be true or false")
    objects = s["objects"]
    if objects is not None and (not isinstance(objects, (list, tuple))
                                or not all(isinstance(o, str) for o in objects)):
        raise UserError(f"physics.objects={objects!r}: expected null (the objects of the feature "
                        "table) or a list of names")
    if s["grasps"] is not None:
        _int(s["grasps"], "grasps", 1)
    _int(s["seed"], "seed", 0)
    _int(s["trials"], "trials", 1)
    _number(s["density"], "density", 0.0, open_low=True)
    _number(s["force"], "force", 0.0, open_low=True)
    if s["friction"] is not None:
        _number(s["friction"], "friction", 0.0)
    _number(s["noise"], "noise", 0.0)
    _number(s["tolerance"], "tolerance", 0.0, open_low=True)
    f = s["fingers"]
    _number(f["radius"], "fingers.radius", 0.0, open_low=True)
    _number(f["clearance"], "fingers.clearance", 0.0, open_low=True)
    _number(f["patch_radius"], "fingers.patch_radius", 0.0)
    _number(f["mass_ratio"], "fingers.mass_ratio", 0.0, open_low=True)
    _number(s["time_step"], "time_step", 0.0, open_low=True)
    _int(s["iterations"], "iterations", 1)
    _int(s["squeeze"]["steps"], "squeeze.steps", 1)
    _number(s["squeeze"]["speed"], "squeeze.speed", 0.0, open_low=True)
    _number(s["squeeze"]["damping"], "squeeze.damping", 0.0, open_low=True, high=1.0)
    sh = s["shake"]
    _int(sh["segments"], "shake.segments", 0)
    _number(sh["duration"], "shake.duration", 0.0)
    _number(sh["amplitude"], "shake.amplitude", 0.0)
    _number(sh["angular_amplitude"], "shake.angular_amplitude", 0.0)
    _int(sh["check_every"], "shake.check_every", 1)
    _number(s["decomposition_tolerance"], "decomposition_tolerance", 0.0, open_low=True)
    _int(s["figures"]["grasps"], "figures.grasps", 1)
    _int(s["figures"]["trials"], "figures.trials", 1)
    _int(s["correlations"]["bins"], "correlations.bins", 2)
    _int(s["progress_every"], "progress_every", 1)
    return s


def friction_coefficient(section: dict, theta_deg: float) -> float:
    """mu: ``physics.friction``, else tan of the features' friction angle."""
    mu = merged(section)["friction"]
    return float(mu) if mu is not None else math.tan(math.radians(float(theta_deg)))


def model_settings(section: dict, radius: float, theta_deg: float = 20.0):
    """The :class:`~icrcage.physics.simulate.Settings` of a section for an object of radius
    ``radius`` (R_O): SI to mm / g / ms / N, fractions of R_O to object units."""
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
    from icrcage.grasp2d.stage import object_names as feature_objects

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
    from icrcage.grasp2d.stage import merged as features_merged

    f = features_merged(features)
    unused = ("objects", "enabled", "tables_dir", "correlations")  # not read by an object's job
    out = icfg.to_overrides("physics", {k: v for k, v in merged(section).items()
                                        if k not in unused})
    out += icfg.to_overrides("features.contacts", f["contacts"])
    out += icfg.to_overrides("features", {"theta_deg": f["theta_deg"]})
    return out + source_overrides(name, f)
