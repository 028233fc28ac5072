"""The ``cage`` config section: its defaults and its checks (cheap: no numba, OMPL or pymunk).

:func:`check_section` raises :class:`~icrcage.errors.UserError` with one line naming the key and
the reason; :func:`icrcage.config.validate` calls it for every composed tree.
"""

from __future__ import annotations

import math
from pathlib import Path

from icrcage.errors import UserError

from .score import check_weights

#: Planners the stage can run; the thesis used PRM, SBL and RRT (SBL is not in the bindings).
PLANNERS = ("RRT", "RRTConnect", "PRM")


def check_fingers(radius, clearance, key: str = "cage.fingers") -> tuple[float, float]:
    """Check the finger radius and clearance; returns them as floats."""
    for name, value in (("radius", radius), ("clearance", clearance)):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
                or value < 0:
            raise UserError(f"{key}.{name}={value!r}: must be a number >= 0")
    if not clearance > 0:
        raise UserError(f"{key}.clearance={clearance!r}: must be > 0 (fingers with no clearance "
                        "touch the object at s0, neither valid nor invalid)")
    return float(radius), float(clearance)


#: The section's defaults (config/cage/default.yaml mirrors them).
DEFAULTS: dict = {
    "enabled": True,
    "objects": None,
    "grasps": None,
    "seed": 0,
    "fingers": {"radius": 0.0, "clearance": 0.5},
    "resolution_fraction": 0.5,
    "thickness_floor": 0.05,
    "planning": {
        "planner": "RRT", "queries": 4, "budget": 300, "goal_bias": 0.05, "range": None,
        "shortcut": True, "prm_neighbours": 10, "prm_goal_samples": 4,
    },
    "physics": {
        "trials": 8, "max_steps": 400, "dt": 0.02, "kick_every": 10, "kick_speed": 0.5,
        "damping": 0.9, "bias": [0.0, 0.0], "friction": 0.5, "elasticity": 0.2,
        "point_radius": 0.02, "decomposition_tolerance": 0.01,
    },
    "score": {"weights": {"plan": 0.3, "length": 0.1, "turning": 0.1, "hold": 0.3, "time": 0.2}},
    "out_dir": "results/cage",
    "figures_dir": "results/figures",
    "figures": {"enabled": True, "dpi": 100, "paths": 3},
    "progress_every": 500,
}


def merged(section: dict | None) -> dict:
    """``section`` over :data:`DEFAULTS` (nested mappings merged key by key)."""
    from icrcage.config import merge_defaults

    return merge_defaults(DEFAULTS, section)


def _int(value, key: str, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise UserError(f"cage.{key}={value!r}: must be an integer >= {low}")
    return value


def _number(value, key: str, low: float | None = None, high: float | None = None,
            open_low: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise UserError(f"cage.{key}={value!r}: must be a number")
    if low is not None and (value < low or (open_low and value <= low)):
        raise UserError(f"cage.{key}={value!r}: must be {'>' if open_low else '>='} {low}")
    if high is not None and value > high:
        raise UserError(f"cage.{key}={value!r}: must be <= {high}")
    return float(value)


def check_section(section: dict) -> dict:
    """Raise UserError (one line) for an impossible value; returns the merged section."""
    s = merged(section)
    unknown = sorted(set(s) - set(DEFAULTS))
    if unknown:
        raise UserError(f"cage: unknown key(s) {unknown}")
    objects = s["objects"]
    if objects is not None and (not isinstance(objects, (list, tuple))
                                or not all(isinstance(o, str) for o in objects)):
        raise UserError(f"cage.objects={objects!r}: expected null (the known objects of the "
                        "feature table) or a list of names")
    if s["grasps"] is not None:
        _int(s["grasps"], "grasps", 1)
    _int(s["seed"], "seed", 0)
    check_fingers(s["fingers"]["radius"], s["fingers"]["clearance"])
    _number(s["resolution_fraction"], "resolution_fraction", 0.0, 1.0, open_low=True)
    _number(s["thickness_floor"], "thickness_floor", 0.0, 1.0)
    p = s["planning"]
    if p["planner"] not in PLANNERS:
        raise UserError(f"cage.planning.planner={p['planner']!r}: unknown planner (choose from: "
                        f"{', '.join(PLANNERS)})")
    _int(p["queries"], "planning.queries", 1)
    _int(p["budget"], "planning.budget", 1)
    if p["goal_bias"] is not None:
        _number(p["goal_bias"], "planning.goal_bias", 0.0, 1.0)
    if p["range"] is not None:
        _number(p["range"], "planning.range", 0.0, open_low=True)
    if not isinstance(p["shortcut"], bool):
        raise UserError(f"cage.planning.shortcut={p['shortcut']!r}: must be true or false")
    _int(p["prm_neighbours"], "planning.prm_neighbours", 1)
    _int(p["prm_goal_samples"], "planning.prm_goal_samples", 0)
    ph = s["physics"]
    _int(ph["trials"], "physics.trials", 1)
    _int(ph["max_steps"], "physics.max_steps", 1)
    _int(ph["kick_every"], "physics.kick_every", 1)
    _number(ph["dt"], "physics.dt", 0.0, open_low=True)
    _number(ph["kick_speed"], "physics.kick_speed", 0.0)
    _number(ph["damping"], "physics.damping", 0.0, 1.0, open_low=True)
    for key in ("friction", "elasticity"):
        _number(ph[key], f"physics.{key}", 0.0)
    _number(ph["point_radius"], "physics.point_radius", 0.0, open_low=True)
    _number(ph["decomposition_tolerance"], "physics.decomposition_tolerance", 0.0, open_low=True)
    bias = ph["bias"]
    if not isinstance(bias, (list, tuple)) or len(bias) != 2:
        raise UserError(f"cage.physics.bias={bias!r}: expected [ax, ay] (object radii per unit "
                        "time squared)")
    for b in bias:
        _number(b, "physics.bias")
    check_weights(s["score"]["weights"])
    _int(s["figures"]["paths"], "figures.paths", 0)
    _int(s["progress_every"], "progress_every", 1)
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
