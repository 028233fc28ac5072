"""The physics stage: per object, every grasp's K trials and its label D_P.

``run_object(section, name, features)`` loads one object of the feature table (a known polygon
or a silhouette, with the feature stage's own functions and contacts), labels its grasps (all
4,950, or a seeded sample of ``physics.grasps``) with :func:`.labels.label_grasps` and writes

* ``<out_dir>/<object>.parquet``: per grasp ``object, i, j, trials, successes, slipped, blocked,
  dropped, lost, displacement_mean, label`` (``blocked`` counts the slipped trials whose fingers
  could not even start: on the object or inside it);
* ``<figures_dir>/fig_physics_<object>.png`` (:mod:`.figures`),

atomically, and logs the section, the object, timings and label statistics to MLflow.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path

import numpy as np

from icrcage.errors import UserError

from .labels import label_grasps, physics_object
from .settings import check_section, model_settings

log = logging.getLogger("icrcage.physics")

#: the table's columns after object, i, j
COLUMNS = ("trials", "successes", "slipped", "blocked", "dropped", "lost", "displacement_mean",
           "label")


def load_object(features: dict | None, name: str):
    """One object of the feature table by name: a known polygon (``features.known``) or a
    silhouette of ``features.silhouettes``, as the feature stage builds it
    (:func:`icrcage.cage.sources.load_object`); UserError naming the objects otherwise."""
    from icrcage.cage import sources
    from icrcage.grasp2d.stage import merged as features_merged

    f = features_merged(features)
    if name not in (f["known"] or []):
        known = sources.object_sources(f)
        if name not in known:
            raise UserError(f"physics: {name}: not an object of the feature table (objects: "
                            f"{', '.join(known) or 'none'})")
    return sources.load_object(name, f)


def compute_object(section: dict | None, name: str, features: dict | None = None,
                   grasps: tuple[np.ndarray, np.ndarray] | None = None, vertices=None,
                   keep: int = 0, progress: bool = True):
    """The physics table of one object.

    Parameters
    ----------
    section : dict, the physics section (merged and checked here)
    name : str, an object of the feature table
    features : dict, the features section (objects, contacts, theta_deg)
    grasps : (i, j) arrays, optional: these grasps instead of the selection
    vertices : (v, 2) array, optional: this polygon instead of the named object's
    keep : int, keep this many trials' placements and poses per grasp (figures)

    Returns
    -------
    table : pandas.DataFrame
    info : dict with ``object`` (PhysicsObject), ``contacts``, ``settings``, ``result`` (what
      :func:`label_grasps` returned), ``timing_s``
    """
    import pandas as pd

    from icrcage.cage.stage import grasp_selection
    from icrcage.grasp2d.contacts import contact_points
    from icrcage.grasp2d.stage import merged as features_merged

    s = check_section(section)
    f = features_merged(features)
    t0 = time.perf_counter()
    if vertices is None:
        vertices = load_object(f, name).vertices
    obj = physics_object(name, vertices, s["density"], s["decomposition_tolerance"])
    c = contact_points(obj.vertices, f["contacts"]["n"], f["contacts"]["offset"], name=name)
    i, j = grasps if grasps is not None else grasp_selection(c.n, s["grasps"], s["seed"], name)
    settings = model_settings(s, obj.radius, f["theta_deg"])
    t1 = time.perf_counter()
    r = label_grasps(obj, settings, c.arc, i, j, s["seed"], keep=keep,
                     progress_every=s["progress_every"] if progress else 0)
    elapsed = time.perf_counter() - t1
    table = pd.DataFrame({"object": np.full(len(i), name, dtype=object),
                          "i": np.asarray(i, dtype=np.int32), "j": np.asarray(j, dtype=np.int32),
                          **{k: r[k] for k in COLUMNS}})
    table["object"] = table["object"].astype(str)
    info = {"object": obj, "contacts": c, "settings": settings, "result": r,
            "timing_s": {"total": time.perf_counter() - t0, "grasps": elapsed,
                         "per_grasp": elapsed / max(len(i), 1)}}
    return table, info


def run_object(section: dict | None, name: str, features: dict | None = None,
               tracking: dict | None = None, params: dict | None = None) -> dict:
    """Compute one object's table and figure and write them (module docs); returns a summary."""
    from icrcage.grasp2d.stage import parquet_bytes
    from icrcage.outputs import atomic_write, output_set
    from icrcage.tracking import stage_run

    s = check_section(section)
    vertices = load_object(features, name).vertices  # an unknown name fails before a run opens
    with stage_run("physics", params=params or {**s, "object": name}, tracking=tracking,
                   run_name=f"physics-{name}") as run:
        table, info = compute_object(s, name, features, vertices=vertices)
        out = Path(s["out_dir"]) / f"{name}.parquet"
        figures = []
        with output_set():  # the figure and the table (last: the set's marker), or neither
            if s["figures"]["enabled"]:
                from .figures import trials_figure

                t = time.perf_counter()
                figures = [trials_figure(table, info, s, features,
                                         Path(s["figures_dir"]) / f"fig_physics_{name}.png")]
                info["timing_s"]["figures"] = time.perf_counter() - t
            atomic_write(out, parquet_bytes(table))
        n = len(table)
        k = max(int(table["trials"].sum()), 1)
        metrics = {
            "grasps": n, "timing_s": info["timing_s"],
            "grasps_per_s": n / max(info["timing_s"]["grasps"], 1e-12),
            "label_mean": float(table["label"].mean()) if n else float("nan"),
            "label_nonzero": float((table["label"] > 0).mean()) if n else float("nan"),
            **{f"share_{c}": float(table[c].sum()) / k
               for c in ("successes", "slipped", "blocked", "dropped", "lost")},
            "pymunk_steps_mean": float(info["result"]["steps"].mean()) if n else 0.0,
            "mass_g": info["object"].mass, "radius": info["object"].radius,
            "friction": info["settings"].mu,
        }
        run.log_metrics(metrics)
        run.log_artifact(out, "physics")
        for path in figures:
            run.log_artifact(path, "figures")
        log.info("physics: %s: %d grasps -> %s in %.1f s (%.0f grasps/s; D_P mean %.3f, "
                 "non-zero %.1f%%)", name, n, out, info["timing_s"]["total"],
                 metrics["grasps_per_s"], metrics["label_mean"], 100 * metrics["label_nonzero"])
    return {"rows": n, "table": str(out), "figures": [str(p) for p in figures],
            "timing_s": info["timing_s"]}
