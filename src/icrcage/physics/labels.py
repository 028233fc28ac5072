"""D_P of every grasp of one object: K seeded trials of a pinch, a lift and a shake each.

Per grasp (i, j), a numpy generator seeded by ``(seed, crc32(object), i, j)`` draws, in this
order, the placement errors (K x 2 normal, sigma ``noise`` R_O: each contact moves along the
boundary) and the shake (segments x 3: a direction uniform on the circle, an angular acceleration
uniform in [-1, 1]). So a grasp's label never depends on the other grasps of its job, nor on the
order they run in, nor on early exits. Placement, the fingers and the start test (a finger disc
that would start inside or on the object: the trial *slips* at once, *blocked*) are computed for
all grasps at once; only grasps with a trial left go to pymunk (:mod:`.simulate`).
"""

from __future__ import annotations

import logging
import time
import zlib

import numpy as np

from icrcage.errors import UserError

from .geometry import boundary_points, closest_boundary, mass_properties
from .simulate import DROPPED, HELD, LOST, SLIPPED, PhysicsObject, Settings, simulate_grasp

log = logging.getLogger("icrcage.physics")


def physics_object(name: str, vertices: np.ndarray, density: float,
                   decomposition_tolerance: float = 0.01) -> PhysicsObject:
    """The :class:`PhysicsObject` of a polygon; a degenerate polygon is ``UserError`` naming it.

    Parameters
    ----------
    name : str, the object (named in every error)
    vertices : (v, 2) float64 polygon (either orientation)
    density : float, g per square object unit
    decomposition_tolerance : float, of the convex pieces, x R_O
    """
    from icrcage.cage.model import convex_hull
    from icrcage.cage.physics import convex_pieces
    from icrcage.grasp2d.objects import check_polygon

    v = check_polygon(name, vertices)
    area, centroid, polar = mass_properties(v)
    radius = float(np.max(np.hypot(*(v - centroid).T)))
    try:
        pieces = convex_pieces(v, decomposition_tolerance * radius)
    except Exception as exc:  # pymunk's decomposition rejects what it cannot split
        raise UserError(f"{name}: no convex decomposition of the polygon ({exc})") from None
    pieces = [np.ascontiguousarray(p - centroid) for p in pieces if len(p) >= 3]
    if not pieces:
        raise UserError(f"{name}: the polygon has no convex piece of non-zero area")
    centres = np.array([p.mean(axis=0) for p in pieces])
    radii = np.array([np.hypot(*(p - p.mean(axis=0)).T).max() for p in pieces])
    return PhysicsObject(name=name, vertices=v, pieces=pieces, piece_centres=centres + centroid,
                         piece_radii=radii,
                         hull=np.ascontiguousarray(convex_hull(v) - centroid), centroid=centroid,
                         radius=radius, area=area, mass=density * area, moment=density * polar)


def grasp_seed(seed: int, name: str, i: int, j: int) -> list[int]:
    """The generator seed of grasp (i, j) of object ``name``."""
    return [int(seed), zlib.crc32(name.encode()), int(i), int(j)]


def draw(s: Settings, seed: int, name: str, i: np.ndarray, j: np.ndarray):
    """Placement errors (g, K, 2) and shakes (g, segments, 3) of grasps (i, j), one generator
    each (module docs)."""
    g = len(i)
    noise = np.empty((g, s.trials, 2))
    shake = np.empty((g, s.shake_segments, 3))
    for k in range(g):
        rng = np.random.default_rng(grasp_seed(seed, name, i[k], j[k]))
        noise[k] = rng.normal(0.0, 1.0, (s.trials, 2))
        phi = rng.uniform(0.0, 2.0 * np.pi, s.shake_segments)
        spin = rng.uniform(-1.0, 1.0, s.shake_segments)
        shake[k, :, 0] = s.amplitude * np.cos(phi)
        shake[k, :, 1] = s.amplitude * np.sin(phi)
        shake[k, :, 2] = s.angular_amplitude * spin
    return noise * s.noise, shake


def placements(obj: PhysicsObject, s: Settings, arc: np.ndarray, i: np.ndarray, j: np.ndarray,
               noise: np.ndarray) -> dict:
    """Perturbed contacts and finger starts of every trial, and which trials are blocked.

    Parameters
    ----------
    arc : (n,) float64 arc length of each contact (``Contacts.arc``)
    i, j : (g,) int contact indices
    noise : (g, K, 2) float64 arc-length errors of the two contacts

    Returns
    -------
    dict of ``qa, qb, fa, fb`` (g, K, 2) float64 and ``blocked`` (g, K) bool
    """
    qa, _ = boundary_points(obj.vertices, arc[i][:, None] + noise[:, :, 0])
    qb, _ = boundary_points(obj.vertices, arc[j][:, None] + noise[:, :, 1])
    axis = qb - qa
    length = np.hypot(axis[..., 0], axis[..., 1])
    with np.errstate(invalid="ignore", divide="ignore"):
        u = axis / length[..., None]
    back = s.radius + s.clearance
    fa = qa - back * u
    fb = qb + back * u
    starts = np.concatenate([fa, fb], axis=1).reshape(-1, 2)
    _, dist, inside = closest_boundary(obj.vertices, np.nan_to_num(starts))
    clear = ((dist >= 0.999 * s.radius) & ~inside).reshape(len(i), 2, s.trials)
    blocked = ~(clear[:, 0] & clear[:, 1]) | ~(length > 1e-9 * obj.radius)
    return {"qa": qa, "qb": qb, "fa": fa, "fb": fb, "blocked": blocked}


def label_grasps(obj: PhysicsObject, s: Settings, arc: np.ndarray, i: np.ndarray, j: np.ndarray,
                 seed: int, keep: int = 0, progress_every: int = 0) -> dict:
    """The trials of grasps (i, j) and their label D_P.

    Parameters
    ----------
    obj : PhysicsObject
    s : Settings
    arc : (n,) float64, the contacts' arc lengths
    i, j : (g,) int64
    seed : int, ``physics.seed``
    keep : int, keep the placements and poses of the first ``keep`` trials of every grasp
    progress_every : int, a log line every this many grasps (0: none)

    Returns
    -------
    dict of (g,) arrays: ``trials, successes, slipped, blocked, dropped, lost`` int32,
    ``displacement_mean`` float64 (NaN where no trial reached the shake), ``label`` float64;
    ``outcome`` (g, K) int8; ``steps`` (g,) int64 pymunk steps; with ``keep``: ``placements``
    and ``poses`` (g, keep, 2, 3)
    """
    i = np.asarray(i, dtype=np.int64)
    j = np.asarray(j, dtype=np.int64)
    g = len(i)
    noise, shake = draw(s, seed, obj.name, i, j)
    place = placements(obj, s, arc, i, j, noise)
    outcome = np.full((g, s.trials), SLIPPED, dtype=np.int8)
    disp = np.full((g, s.trials), np.nan)
    steps = np.zeros(g, dtype=np.int64)
    poses = np.full((g, s.trials, 2, 3), np.nan) if keep else None
    t0 = time.perf_counter()
    for k in np.flatnonzero(~place["blocked"].all(axis=1)):
        r = simulate_grasp(obj, s, place["fa"][k], place["fb"][k], place["qa"][k],
                           place["qb"][k], place["blocked"][k], shake[k])
        outcome[k], disp[k], steps[k] = r.outcome, r.displacement, r.steps
        if keep:
            poses[k] = r.poses
        if progress_every and (k + 1) % progress_every == 0:
            el = time.perf_counter() - t0
            log.info("physics: %s: %d/%d grasps in %.1f s", obj.name, k + 1, g, el)
    with np.errstate(invalid="ignore"):
        shaken = np.isfinite(disp)
        total = np.where(shaken, disp, 0.0).sum(axis=1)
        mean_disp = np.where(shaken.any(axis=1), total / np.maximum(shaken.sum(axis=1), 1), np.nan)
    successes = (outcome == HELD).sum(axis=1)
    out = {
        "trials": np.full(g, s.trials, dtype=np.int32),
        "successes": successes.astype(np.int32),
        "slipped": (outcome == SLIPPED).sum(axis=1).astype(np.int32),
        "blocked": place["blocked"].sum(axis=1).astype(np.int32),
        "dropped": (outcome == DROPPED).sum(axis=1).astype(np.int32),
        "lost": (outcome == LOST).sum(axis=1).astype(np.int32),
        "displacement_mean": mean_disp,
        "label": successes / float(s.trials),
        "outcome": outcome, "steps": steps,
    }
    if keep:
        out["placements"] = {k: v[:, :keep] for k, v in place.items()}
        out["poses"] = poses[:, :keep]
    return out
