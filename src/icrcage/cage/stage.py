"""The partial-cage stage: per object, every grasp's escape statistics and partial-cage score.

``run_object(section, name, contacts, features=...)`` loads one object of the feature table (a
known polygon or a silhouette, :func:`.sources.load_object`) and its contacts with the feature
stage's own functions (:func:`icrcage.grasp2d.contacts.contact_points`), runs both estimators on
its grasps (all 4,950, or a seeded sample of ``cage.grasps``) and writes

* ``<out_dir>/<object>.parquet``: per grasp ``object, i, j``, the fingers, the raw statistics
  (``plan_*``, ``path_*``, ``phys_*``), the components ``q_plan ... q_time`` and ``score``;
* ``<figures_dir>/fig2_cage_<object>.png`` and ``fig3_cage_<object>.png`` (:mod:`.figures`),

atomically, and logs the section, the object's timing and the figures to MLflow.
"""

from __future__ import annotations

import logging
import time
import warnings
import zlib
from pathlib import Path

import numpy as np

from icrcage.progress import Progress

from . import score as scoring
from .model import CageObject, Formation, grasp_fingers, turning
from .physics import PhysicsSettings, convex_pieces, simulate
from .planning import escape_queries
from .settings import (  # noqa: F401 - re-exported
    check_fingers, check_section, merged, object_names, output_files)

log = logging.getLogger("icrcage.cage")

def physics_settings(section: dict) -> PhysicsSettings:
    ph = section["physics"]
    return PhysicsSettings(
        trials=ph["trials"], max_steps=ph["max_steps"], dt=float(ph["dt"]),
        kick_every=ph["kick_every"], kick_speed=float(ph["kick_speed"]),
        damping=float(ph["damping"]), bias=tuple(float(b) for b in ph["bias"]),
        friction=float(ph["friction"]), elasticity=float(ph["elasticity"]),
        point_radius=float(ph["point_radius"]),
        decomposition_tolerance=float(ph["decomposition_tolerance"]))


def grasp_selection(n: int, grasps: int | None, seed: int, name: str) -> tuple[np.ndarray, np.ndarray]:
    """The grasps (i, j) of an object: all ``i < j`` in row-major order, or ``grasps`` of them
    drawn without replacement (seeded by ``seed`` and the object's name), in that order."""
    from icrcage.grasp2d.contacts import grasp_pairs

    i, j = grasp_pairs(n)
    if grasps is not None and grasps < len(i):
        rng = np.random.default_rng([seed, zlib.crc32(name.encode())])
        keep = np.sort(rng.choice(len(i), size=grasps, replace=False))
        i, j = i[keep], j[keep]
    return i.astype(np.int64), j.astype(np.int64)


def grasp_seed(seed: int, name: str, i: int, j: int) -> list[int]:
    """The seed of grasp (i, j) of object ``name``: ``[seed, crc32(name), i, j]``. Its planning
    queries and physics trials take their random numbers from it alone (:func:`evaluate_formation`),
    so a grasp scores the same in any job, sampled or full, wherever it stands in it."""
    return [int(seed), zlib.crc32(name.encode()), int(i), int(j)]


def evaluate_formation(f: Formation, section: dict, pieces, seed) -> dict:
    """Both estimators on one formation: the raw statistics (and the found paths).

    ``seed`` (int or sequence of int >= 0) seeds both: OMPL and the goal sampler
    (:func:`~.planning.escape_queries`) and the physics trials (:func:`~.physics.simulate`)."""
    p = section["planning"]
    queries = escape_queries(
        f, p["planner"], p["queries"], p["budget"], seed=seed,
        goal_bias=p["goal_bias"], prange=p["range"], prm_neighbours=p["prm_neighbours"],
        prm_goal_samples=p["prm_goal_samples"])
    found = np.array([q.found for q in queries])
    lengths = np.full(len(queries), np.nan)
    turns = np.full(len(queries), np.nan)
    states = np.full(len(queries), np.nan)
    paths = []
    for k, q in enumerate(queries):
        if not q.found:
            continue
        path = f.shortcut(q.path) if p["shortcut"] and len(q.path) > 2 else q.path
        path = f.escape_part(path)
        paths.append(path)
        lengths[k] = f.length(path)
        turns[k] = turning(path, f.rho_max)
        states[k] = len(q.path)
    ph = simulate(f, pieces, physics_settings(section), seed)
    return {
        "start_valid": bool(f.valid(0.0, 0.0, 0.0)),
        "found": found, "lengths": lengths, "turns": turns, "states": states,
        "iterations": np.array([q.iterations for q in queries], dtype=np.float64),
        "steps": ph.steps, "paths": paths, "raw_paths": [q.path for q in queries if q.found],
    }


def compute_object(section: dict, name: str, contacts: dict | None = None,
                   grasps: tuple[np.ndarray, np.ndarray] | None = None,
                   keep_paths: bool = False, progress: bool = True,
                   features: dict | None = None):
    """The cage table of one object of the feature table.

    Parameters
    ----------
    section : dict, the cage section (merged and checked here)
    name : str, a known object (config/objects2d/<name>.yaml) or a silhouette of ``features``
    contacts : dict, ``features.contacts`` (``n``, ``offset``); keys left out: those of
      config/features/default.yaml
    grasps : (i, j) arrays, optional: evaluate these grasps instead of the selection
    keep_paths : bool, return every grasp's paths (for the figures and tests)
    features : dict, the ``features`` section that lists the objects (default: its defaults)

    Returns
    -------
    table : pandas.DataFrame
    info : dict with ``object`` (CageObject), ``contacts``, ``paths`` ((i, j) -> list of (k, 3)
      arrays, when ``keep_paths``), ``timing_s``
    """
    import pandas as pd

    from icrcage.grasp2d.contacts import contact_points
    from icrcage.grasp2d.settings import merged as features_merged

    from .sources import load_object

    s = check_section(section)
    contacts = {**features_merged(None)["contacts"], **(contacts or {})}
    t0 = time.perf_counter()
    obj2d = load_object(name, features)
    c = contact_points(obj2d.vertices, contacts["n"], contacts["offset"], name=name)
    obj = CageObject.from_vertices(name, obj2d.vertices, s["resolution_fraction"],
                                   s["thickness_floor"])
    pieces = convex_pieces(obj.vertices, s["physics"]["decomposition_tolerance"] * obj.radius)
    i, j = grasps if grasps is not None else grasp_selection(c.n, s["grasps"], s["seed"], name)
    radius, clearance = check_fingers(s["fingers"]["radius"], s["fingers"]["clearance"])
    K, M = s["planning"]["queries"], s["physics"]["trials"]
    n = len(i)
    found = np.zeros((n, K), dtype=bool)
    lengths = np.full((n, K), np.nan)
    turns = np.full((n, K), np.nan)
    states = np.full((n, K), np.nan)
    iters = np.zeros((n, K))
    steps = np.zeros((n, M), dtype=np.int64)
    valid = np.zeros(n, dtype=bool)
    fingers = np.zeros((n, 4))
    paths = {}
    t_plan = time.perf_counter()
    # every progress_every grasps: done/total, rate and ETA
    shown = Progress(log, f"cage: {name}", n, "grasps", every_s=0)
    for g in range(n):
        fing = grasp_fingers(c.points, c.normals, int(i[g]), int(j[g]), clearance, radius)
        fingers[g] = fing.ravel()
        f = Formation.from_fingers(obj, fing, radius)
        r = evaluate_formation(f, s, pieces, grasp_seed(s["seed"], name, i[g], j[g]))
        valid[g] = r["start_valid"]
        found[g], lengths[g], turns[g], states[g], iters[g] = (
            r["found"], r["lengths"], r["turns"], r["states"], r["iterations"])
        steps[g] = r["steps"]
        if keep_paths:
            paths[(int(i[g]), int(j[g]))] = r["paths"]
        if progress and (g + 1) % s["progress_every"] == 0:
            shown.update(g + 1)
    elapsed = time.perf_counter() - t_plan
    comps = scoring.components(found, lengths, turns, steps, s["physics"]["max_steps"],
                               obj.radius)
    weights = scoring.check_weights(s["score"]["weights"])
    score = scoring.partial_cage_score(comps, weights)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # grasps without escapes: NaN means
        table = pd.DataFrame({
            "object": np.full(n, name, dtype=object), "i": i.astype(np.int32),
            "j": j.astype(np.int32),
            "fa_x": fingers[:, 0], "fa_y": fingers[:, 1], "fb_x": fingers[:, 2],
            "fb_y": fingers[:, 3], "start_valid": valid,
            "plan_queries": np.full(n, K, dtype=np.int32),
            "plan_escapes": found.sum(axis=1).astype(np.int32),
            "plan_escape_fraction": found.mean(axis=1),
            "plan_iterations_mean": iters.mean(axis=1),
            "path_states_mean": np.nanmean(states, axis=1) if K else np.nan,
            "path_length_mean": np.nanmean(lengths, axis=1),
            "path_length_min": np.nanmin(np.where(np.isnan(lengths), np.inf, lengths), axis=1),
            "path_turning_mean": np.nanmean(turns, axis=1),
            "phys_trials": np.full(n, M, dtype=np.int32),
            "phys_escapes": (steps <= s["physics"]["max_steps"]).sum(axis=1).astype(np.int32),
            "phys_escape_probability": (steps <= s["physics"]["max_steps"]).mean(axis=1),
            "phys_steps_mean": _mean_escaped(steps, s["physics"]["max_steps"]),
            **{f"q_{k}": comps[k] for k in scoring.COMPONENTS},
            "score": score,
        })
    table.loc[np.isinf(table["path_length_min"]), "path_length_min"] = np.nan
    bad = ~valid
    if bad.any():
        cols = [c for c in table.columns if c.startswith(("q_", "plan_e", "path_", "phys_e",
                                                           "phys_s")) or c == "score"]
        table.loc[bad, cols] = np.nan
    table["object"] = table["object"].astype(str)
    info = {"object": obj, "object2d": obj2d, "contacts": c, "paths": paths,
            "timing_s": {"total": time.perf_counter() - t0, "grasps": elapsed,
                         "per_grasp": elapsed / max(n, 1)}}
    return table, info


def _mean_escaped(steps: np.ndarray, max_steps: int) -> np.ndarray:
    esc = steps <= max_steps
    total = np.where(esc, steps, 0).sum(axis=1).astype(np.float64)
    count = esc.sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(count > 0, total / np.maximum(count, 1), np.nan)


def run_object(section: dict | None, name: str, contacts: dict | None = None,
               tracking: dict | None = None, params: dict | None = None,
               features: dict | None = None) -> dict:
    """Compute one object's table and figures and write them (module docs); returns a summary.

    ``features`` (the ``features`` section) says which objects there are: the known polygons and
    the silhouettes (default: the section's defaults)."""
    from icrcage.grasp2d.stage import parquet_bytes
    from icrcage.outputs import atomic_write, output_set
    from icrcage.tracking import stage_run

    from .sources import require_object

    s = check_section(section)
    require_object(name, features)  # before an MLflow run or a file is made
    with stage_run("cage", params=params or {**s, "object": name, "contacts": contacts},
                   tracking=tracking, run_name=f"cage-{name}") as run:
        table, info = compute_object(s, name, contacts, keep_paths=s["figures"]["enabled"],
                                     features=features)
        out = Path(s["out_dir"]) / f"{name}.parquet"
        with output_set():  # the table and its figures, or none; the table last
            figures = []
            if s["figures"]["enabled"]:
                from .figures import draw_object

                t = time.perf_counter()
                figures = draw_object(table, info, s)
                info["timing_s"]["figures"] = time.perf_counter() - t
            atomic_write(out, parquet_bytes(table))
        n = len(table)
        metrics = {
            "grasps": n,
            "timing_s": info["timing_s"],
            "grasps_per_s": n / max(info["timing_s"]["grasps"], 1e-12),
            "score_mean": float(np.nanmean(table["score"])) if n else float("nan"),
            "plan_escape_fraction_mean": float(np.nanmean(table["plan_escape_fraction"])),
            "phys_escape_probability_mean": float(np.nanmean(table["phys_escape_probability"])),
            "start_invalid": int((~table["start_valid"]).sum()),
            "thinnest_part": info["object"].thinnest,
            "motion_resolution": info["object"].resolution,
        }
        run.log_metrics(metrics)
        for path in figures:
            run.log_artifact(path, "figures")
        run.log_artifact(out, "cage")
        log.info("cage: %s: %d grasps -> %s in %.1f s (%.1f grasps/s; thinnest part %.3g, "
                 "motion resolution %.3g)", name, n, out, info["timing_s"]["total"],
                 metrics["grasps_per_s"], info["object"].thinnest, info["object"].resolution)
    return {"rows": n, "table": str(out), "figures": [str(p) for p in figures],
            "timing_s": info["timing_s"]}


def score_fingers(section: dict | None, name: str, vertices: np.ndarray, fingers: np.ndarray,
                  seed=0) -> dict:
    """Both estimators and the score for one arbitrary formation (Figure 3's comparisons).

    Parameters
    ----------
    section : dict, the cage section
    name : str, the object's name (messages)
    vertices : (v, 2) float64 counter-clockwise polygon
    fingers : (f, 2) float64 finger centres at s0
    seed : int or sequence of int, the physics and goal-sampler seed

    Returns
    -------
    dict: ``score``, ``components`` (name -> float) and the raw statistics of
    :func:`evaluate_formation`
    """
    s = check_section(section)
    obj = CageObject.from_vertices(name, vertices, s["resolution_fraction"],
                                   s["thickness_floor"])
    pieces = convex_pieces(obj.vertices, s["physics"]["decomposition_tolerance"] * obj.radius)
    f = Formation.from_fingers(obj, fingers, float(s["fingers"]["radius"]))
    r = evaluate_formation(f, s, pieces, seed)
    comps = scoring.components(r["found"][None], r["lengths"][None], r["turns"][None],
                               r["steps"][None], s["physics"]["max_steps"], obj.radius)
    weights = scoring.check_weights(s["score"]["weights"])
    r["components"] = {k: float(v[0]) for k, v in comps.items()}
    r["score"] = float(scoring.partial_cage_score(comps, weights)[0])
    r["formation"] = f
    return r
