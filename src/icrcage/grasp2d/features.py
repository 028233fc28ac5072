"""The eight grasping features of thesis §4.4, for every grasp of an object at once.

A grasp is a pair of contacts ``a = (p_a, n_a)``, ``b = (p_b, n_b)`` (outward unit normals). Every
feature lies in [0, 1]:

``f_fc``  force closure. ``f^ = min(n_a . u, n_b . (-u))``, ``u = (p_a - p_b) / |p_a - p_b|``, the
          cosine of the larger angle between a normal and the grasp line. The thesis prints the two
          cases of its formula swapped; read so that a grasp deep inside both friction cones scores
          near 1: ``f_fc = (f^ - cos t) / (1 - cos t)`` when ``f^ > cos t`` (and the pair passes
          :func:`~icrcage.geometry.force_closure.force_closure_mask`, the same strict test), else 0.
``f_hfc`` ``(f^ + 1) / 2``, the special case t = 180 degrees.
``f_lm``  linear mobility: ``N_d`` fixed directions ``r_k = (cos 2 pi k / N_d, sin 2 pi k / N_d)``.
          The object moving along ``r_k`` is blocked by contact i when the ray cast from ``p_i``
          along ``-r_k`` meets the object; with ``R_i`` the blocked directions,
          ``f_lm = 0.9 (2 / N_d) max(0, |R_1 u R_2| - N_d / 2) + 0.1 |R_1 n R_2| / N_d``.
``f_a``   approachability: ``F_ik`` = the ray from ``p_i`` along ``r_k`` misses the object (a finger
          can come from arbitrarily far in that direction);
          ``f_a = sum_i sum_k max(0, F_ik r_k . n_i) / N_d``. As printed, its maximum (two flat
          contacts, N_d = 16) is about 0.63, not 1.
``f_oc``  ``1 - D_c / D_o``: ``D_c`` the distance from the object's centre (area centroid) to the
          grasp segment, ``D_o`` the bounding-box diagonal.
``f_c``   curvature: per contact x, the contacts within ``0.2 D_o`` of it (itself included) give a
          reference line through their mean position ``p_h`` with normal ``n_h`` = their normalized
          normal sum; ``f_c(S_x) = sum_i (|n_h . (p_i - p_h) / |p_i - p_h|| + 1 - (n_h . n_i + 1) / 2)
          / (2 n)`` (a term with ``p_i = p_h`` contributes 0 to the first part); 1 where ``n_h``
          vanishes. The grasp's value is the mean over its two contacts.
``f_id``  ICR density: of the ``(2 r + 1)^2`` pairs (121 for r = 5) formed by the contacts within
          ``r`` places of a and of b along the boundary, the fraction in force closure.
``f_is``  ICR size: the largest adjacency distance ``h <= r`` at which every pair of the two regions
          is in force closure, over r (0 when even the grasp itself is not). Computed for all grasps
          at once by one run of the ICR engine on the cycle graph of the contacts, which lists
          every ICR (h, i, j) up to h = r (:func:`icr_levels`).

The hand's opening (``max_opening`` = D, object units; default None, no limit): a pair of contacts
farther apart than D never enters S^0, as in the ICR engine (:func:`icrcage.icr.run_icr`). It
counts as not in force closure in f_id and f_is (the ICR features); f_fc and f_hfc, which rate
the grasp line's angles, are unchanged.

Choices the thesis leaves open (documented in docs/grasp2d.md):

* Ray casts start at ``p + eps n`` (``eps = 1e-7 D_o``), just outside the boundary: a ray running
  along the contact's own edge (tangent) then passes the edge without touching it, so sliding along
  an edge is not blocked (the thesis's Figure 13 square: the two directions along the grasped edges
  are free) while a ray into the object, or one that meets another part of it, is.
* ``D_o``: ``bbox="oriented"`` (default) takes the diagonal of the minimum-area bounding rectangle,
  which does not change when the object turns, so that f_oc and f_c meet the thesis's own invariance
  criterion; ``bbox="axis"`` is the literal axis-aligned box (then they depend on the orientation).
* Force closure (f_id, f_is, and the f_fc guard) is Appendix A's two-finger test, the ICR engine's:
  strictly inside both friction cones *or both inverse cones*. The second case (two contacts facing
  each other across empty space, e.g. the faces of the ring's slit: an expanding grasp) counts in
  f_id and f_is; f_fc, which follows its own formula, is 0 there.
"""

from __future__ import annotations

import logging
import math
from dataclasses import asdict, dataclass

import numpy as np

from icrcage.config import yaml_field
from icrcage.errors import UserError
from icrcage.geometry.force_closure import force_closure_mask

from .contacts import Contacts, grasp_pairs

FEATURES = ("f_fc", "f_hfc", "f_lm", "f_a", "f_oc", "f_c", "f_is", "f_id")

#: Ray start offset outside the boundary, as a fraction of D_o.
RAY_EPSILON = 1e-7
#: A normal sum shorter than this (times the number of summed normals) counts as vanishing.
NORMAL_SUM_TOLERANCE = 1e-9
#: A neighbour closer than this (times the radius) to the reference origin has no direction.
ORIGIN_TOLERANCE = 1e-9
#: Relative margin of the f_c neighbourhood radius.
RADIUS_MARGIN = 1e-9


@dataclass(frozen=True)
class FeatureSettings:
    """The feature stage's parameters (config section ``features``). A field left out takes its
    value from config/features/default.yaml, the only place the defaults are written.

    Attributes
    ----------
    theta_deg : float
      Friction-cone half-angle of f_fc, f_id, f_is (thesis: 20).
    directions : int
      N_d, the fixed directions of f_lm and f_a (thesis: 16).
    curvature_radius : float
      Neighbourhood radius of f_c as a fraction of D_o (thesis: 0.2).
    icr_radius : int
      r, the neighbours on each side of a contact in f_id / f_is (thesis: 5, i.e. 11 x 11 = 121 pairs).
    bbox : {"oriented", "axis"}
      Which bounding box gives D_o.
    threads : int
      Threads of the ICR engine's kernels.
    max_opening : float or None
      The hand's opening D in object units (None: no limit): contact pairs farther apart are not
      in S^0 for f_id and f_is.
    """

    theta_deg: float = yaml_field("features.theta_deg")
    directions: int = yaml_field("features.directions")
    curvature_radius: float = yaml_field("features.curvature_radius")
    icr_radius: int = yaml_field("features.icr_radius")
    bbox: str = yaml_field("features.bbox")
    threads: int = yaml_field("features.threads")
    max_opening: float | None = yaml_field("features.max_opening")

    @classmethod
    def from_section(cls, section: dict) -> FeatureSettings:
        """The feature parameters of a (merged) config section ``features``, checked."""
        s = cls(
            theta_deg=section["theta_deg"], directions=section["directions"],
            curvature_radius=section["curvature_radius"], icr_radius=section["icr_radius"],
            bbox=section["bbox"], threads=section["threads"], max_opening=section["max_opening"],
        )
        s.check()
        return s

    def check(self) -> None:
        """Raise UserError (one line naming the key, ``features.theta_deg=95.0: ...``) for an
        impossible value: the section's schema (:class:`.settings.FeaturesSettings`) checks
        these values in the ``features`` section of config/features/default.yaml."""
        from .settings import check_section

        check_section(asdict(self))


# --------------------------------------------------------------------------------------------
# geometry of the object


def bbox_diagonal(polygon, bbox: str = "oriented") -> float:
    """D_o: the diagonal of the object's bounding box (minimum-area rectangle, or axis-aligned)."""
    import shapely

    if bbox == "axis":
        x0, y0, x1, y1 = polygon.bounds
        return float(math.hypot(x1 - x0, y1 - y0))
    rect = np.asarray(shapely.oriented_envelope(polygon).exterior.coords)[:4]
    return float(max(np.hypot(*(rect[2] - rect[0])), np.hypot(*(rect[3] - rect[1]))))


def unit_directions(count: int) -> np.ndarray:
    """(N_d, 2) float64: ``r_k = (cos 2 pi k / N_d, sin 2 pi k / N_d)``."""
    t = 2.0 * np.pi * np.arange(int(count)) / int(count)
    return np.stack([np.cos(t), np.sin(t)], axis=1)


def free_rays(polygon, points: np.ndarray, normals: np.ndarray, directions: np.ndarray,
              d_o: float) -> np.ndarray:
    """Which rays cast from the contacts miss the object.

    Parameters
    ----------
    polygon : shapely.Polygon
    points, normals : (n, 2) float64
      Contacts and outward unit normals.
    directions : (k, 2) float64
      Ray directions.
    d_o : float
      Object size (sets the start offset outside the boundary).

    Returns
    -------
    free : (n, k) bool
      True where the ray from ``p + eps n`` along the direction never meets the closed polygon.
    """
    import shapely

    minx, miny, maxx, maxy = polygon.bounds
    # Every point of the object is closer than the box diagonal to any boundary point.
    length = 2.0 * math.hypot(maxx - minx, maxy - miny) + 1.0
    start = points + (RAY_EPSILON * d_o) * normals
    n, k = points.shape[0], directions.shape[0]
    a = np.broadcast_to(start[:, None, :], (n, k, 2))
    b = a + length * directions[None, :, :]
    lines = shapely.linestrings(np.stack([a, b], axis=2).reshape(n * k, 2, 2))
    shapely.prepare(polygon)
    hit = shapely.intersects(polygon, lines)
    return ~hit.reshape(n, k)


# --------------------------------------------------------------------------------------------
# ICR pair levels through the engine


def icr_levels(points: np.ndarray, normals: np.ndarray, theta_deg: float, h_max: int,
               threads: int = 1, max_opening: float | None = None) -> np.ndarray:
    """For every pair of contacts, the largest adjacency distance ``h <= h_max`` of an ICR.

    The contacts become the ICR engine's elements on their cycle graph
    (:func:`icrcage.icr.from_contacts`) and one engine run (:func:`icrcage.icr.run_icr`, levels
    0 .. h_max) lists every ICR as a triplet (h, i, j). The engine's pair (i, j) at level h means
    exactly "every pair of ``B_h(i) x B_h(j)`` is in force closure" (balls of the cycle graph: the
    2h + 1 contacts around each), the definition of f_is.

    Parameters
    ----------
    points, normals : (n, 2) float64
      Contacts in boundary order and their outward normals.
    theta_deg : float
    h_max : int
    threads : int
      Threads of the engine's ``cpu`` back-end.
    max_opening : float, optional
      The hand's opening: contacts farther apart never form an ICR (None: no limit).

    Returns
    -------
    levels : (n, n) int8
      Symmetric; -1 where even ``(i, j)`` itself is not in force closure (and on the diagonal).
    """
    from icrcage.icr import from_contacts, run_icr

    el = from_contacts(points, normals)
    icr_log = logging.getLogger("icrcage.icr")
    old = icr_log.level
    icr_log.setLevel(logging.WARNING)  # one line per level and object would drown the progress
    try:
        res = run_icr(el, float(theta_deg), backend="cpu", threads=int(threads),
                      max_levels=int(h_max) + 1, triplets=True, max_opening=max_opening)
    finally:
        icr_log.setLevel(old)
    t = res.triplets
    levels = np.full((el.n, el.n), -1, dtype=np.int8)
    # Triplets come sorted by h, so later (larger) levels overwrite earlier ones.
    levels[t["i"], t["j"]] = t["h"]
    levels[t["j"], t["i"]] = t["h"]
    return levels


def within_opening(points: np.ndarray, max_opening: float) -> np.ndarray:
    """Pairs of contacts within the hand's opening, by the ICR engine's test
    (:func:`icrcage.icr._kernels.centre_distance2`: squared differences summed in coordinate
    order, compared with ``max_opening ** 2``).

    Parameters
    ----------
    points : (n, d) float64
    max_opening : float

    Returns
    -------
    within : (n, n) bool
    """
    from icrcage.icr.engine import opening_limit2

    diff = points[:, None, :] - points[None, :, :]
    dist2 = np.zeros(diff.shape[:2])
    for c in range(points.shape[1]):  # the kernel's order of additions, not numpy's pairwise sum
        dist2 += diff[..., c] * diff[..., c]
    return ~(dist2 > opening_limit2(max_opening))


def window_counts(mask: np.ndarray, r: int) -> np.ndarray:
    """Circular box sums: ``out[i, j] = sum of mask[i + u, j + v]`` for ``|u|, |v| <= r`` (mod n).

    Parameters
    ----------
    mask : (n, n) bool
    r : int

    Returns
    -------
    counts : (n, n) int64
    """
    padded = np.pad(mask.astype(np.int64), r, mode="wrap")
    c = np.zeros((padded.shape[0] + 1, padded.shape[1] + 1), dtype=np.int64)
    c[1:, 1:] = padded.cumsum(axis=0).cumsum(axis=1)
    w = 2 * r + 1
    n = mask.shape[0]
    return c[w:w + n, w:w + n] - c[:n, w:w + n] - c[w:w + n, :n] + c[:n, :n]


# --------------------------------------------------------------------------------------------
# the features


def curvature_scores(points: np.ndarray, normals: np.ndarray, radius: float) -> np.ndarray:
    """Per-contact curviness ``f_c(S_x)`` with neighbourhoods of ``radius`` (itself included).

    Returns
    -------
    scores : (n,) float64 in [0, 1]
    """
    diff = points[:, None, :] - points[None, :, :]
    # Designed shapes put contacts at exactly 0.2 D_o from each other (the driller does):
    # a relative margin keeps rounding from deciding whether they are neighbours.
    near = np.hypot(diff[..., 0], diff[..., 1]) <= radius * (1.0 + RADIUS_MARGIN)  # (x, i)
    count = near.sum(axis=1).astype(np.float64)
    p_h = (near[..., None] * points[None, :, :]).sum(axis=1) / count[:, None]
    n_sum = (near[..., None] * normals[None, :, :]).sum(axis=1)
    n_len = np.hypot(n_sum[:, 0], n_sum[:, 1])
    vanish = n_len <= NORMAL_SUM_TOLERANCE * count
    n_h = n_sum / np.where(vanish, 1.0, n_len)[:, None]
    rel = points[None, :, :] - p_h[:, None, :]                       # p_i - p_h
    rel_len = np.hypot(rel[..., 0], rel[..., 1])
    dot_rel = (rel * n_h[:, None, :]).sum(axis=2)
    # A neighbour at the reference origin itself has no direction: its first term is 0. "At"
    # has a tolerance: the middle contact of a symmetric neighbourhood sits 1e-15 off p_h after
    # rounding, and the direction of that rounding error is arbitrary.
    away = rel_len > ORIGIN_TOLERANCE * radius
    term1 = np.where(away, np.abs(dot_rel) / np.where(away, rel_len, 1.0), 0.0)
    term2 = 1.0 - ((normals[None, :, :] * n_h[:, None, :]).sum(axis=2) + 1.0) / 2.0
    score = np.where(near, term1 + term2, 0.0).sum(axis=1) / (2.0 * count)
    return np.where(vanish, 1.0, np.clip(score, 0.0, 1.0))


def compute_features(polygon, contacts: Contacts, settings: FeatureSettings | None = None,
                     pairs: tuple[np.ndarray, np.ndarray] | None = None) -> dict:
    """The eight features of every grasp of one object.

    Parameters
    ----------
    polygon : shapely.Polygon
      The object (counter-clockwise, valid).
    contacts : Contacts
      Its contact points (:func:`~.contacts.contact_points`).
    settings : FeatureSettings
    pairs : (i, j), optional
      (m,) int64 grasps; default every ``i < j`` (:func:`~.contacts.grasp_pairs`).

    Returns
    -------
    table : dict
      ``i``, ``j`` (m,) int64 and the eight features ``f_*`` (m,) float64.
    """
    import shapely

    s = settings or FeatureSettings()
    s.check()
    n = contacts.n
    if n < 2 * s.icr_radius + 1:
        raise UserError(f"{n} contact points are too few for features.icr_radius={s.icr_radius} "
                        f"(need at least {2 * s.icr_radius + 1})")
    i, j = grasp_pairs(n) if pairs is None else (np.asarray(pairs[0]), np.asarray(pairs[1]))
    P, N = contacts.points, contacts.normals
    d_o = bbox_diagonal(polygon, s.bbox)

    # f_fc, f_hfc on the (n, n) matrices, then gathered: no loop over grasps.
    diff = P[:, None, :] - P[None, :, :]                         # p_a - p_b
    dist = np.hypot(diff[..., 0], diff[..., 1])
    safe = np.where(dist > 0, dist, 1.0)
    cos_a = (N[:, None, :] * diff).sum(axis=2) / safe            # n_a . (p_a - p_b) / |.|
    fhat_m = np.minimum(cos_a, cos_a.T)
    fhat_m = np.where(dist > 0, fhat_m, -1.0)
    fc_m = force_closure_mask(P[:, None, :], N[:, None, :], P[None, :, :], N[None, :, :],
                              s.theta_deg)
    # S^0 of the ICR features: force closure within the hand's opening (the engine's test)
    s0_m = fc_m if s.max_opening is None else fc_m & within_opening(P, s.max_opening)
    cos_t = math.cos(math.radians(s.theta_deg))
    fhat = fhat_m[i, j]
    f_fc = np.where((fhat > cos_t) & fc_m[i, j], (fhat - cos_t) / (1.0 - cos_t), 0.0)
    f_hfc = (fhat + 1.0) / 2.0

    # f_lm, f_a from one set of ray casts per contact (n x 2 N_d rays, not per grasp).
    R = unit_directions(s.directions)
    free_pos = free_rays(polygon, P, N, R, d_o)                 # along r_k: approach from r_k
    free_neg = free_rays(polygon, P, N, -R, d_o)                # along -r_k
    blocked = ~free_neg                                         # object moving along r_k is blocked
    f_lm = linear_mobility((blocked[i] | blocked[j]).sum(axis=1),
                           (blocked[i] & blocked[j]).sum(axis=1), s.directions)
    nd = float(s.directions)
    approach = np.maximum(0.0, free_pos * (N @ R.T)).sum(axis=1)  # (n,)
    f_a = (approach[i] + approach[j]) / nd

    # f_oc: shapely distances from the centre to every grasp segment at once.
    centre = polygon.centroid
    segments = shapely.linestrings(np.stack([P[i], P[j]], axis=1))
    d_c = shapely.distance(centre, segments)
    f_oc = np.clip(1.0 - d_c / d_o, 0.0, 1.0)

    fc_point = curvature_scores(P, N, s.curvature_radius * d_o)
    f_c = (fc_point[i] + fc_point[j]) / 2.0

    r = s.icr_radius
    f_id = window_counts(s0_m, r)[i, j] / float((2 * r + 1) ** 2)
    levels = icr_levels(P, N, s.theta_deg, r, threads=s.threads, max_opening=s.max_opening)
    f_is = np.maximum(levels[i, j], 0).astype(np.float64) / r

    out = {"f_fc": f_fc, "f_hfc": f_hfc, "f_lm": f_lm, "f_a": f_a, "f_oc": f_oc, "f_c": f_c,
           "f_is": f_is, "f_id": f_id}
    # Rounding can put a perfect grasp at 1 + 1e-16: every feature is clipped to [0, 1].
    return {"i": i, "j": j, **{k: np.clip(v, 0.0, 1.0) for k, v in out.items()}}


def linear_mobility(union, inter, directions: int):
    """f_lm from the blocked-direction counts of grasps (§4.4).

    Parameters
    ----------
    union, inter : (m,) int (or scalars)
      Directions blocked by either contact, by both.
    directions : int
      N_d.

    Returns
    -------
    f_lm : (m,) float64
      ``0.9 (2 / N_d) max(0, |R_1 u R_2| - N_d / 2) + 0.1 |R_1 n R_2| / N_d``.
    """
    nd = float(directions)
    union = np.asarray(union, dtype=np.float64)
    inter = np.asarray(inter, dtype=np.float64)
    return 0.9 * (2.0 / nd) * np.maximum(0.0, union - nd / 2.0) + 0.1 * inter / nd


def linear_mobility_sets(polygon, contacts: Contacts, settings: FeatureSettings,
                         a: int, b: int) -> np.ndarray:
    """Per direction, how many of the grasp's two contacts block the object (Figure 13).

    Returns
    -------
    blocked_by : (N_d,) int64 in {0, 1, 2}
    """
    R = unit_directions(settings.directions)
    d_o = bbox_diagonal(polygon, settings.bbox)
    idx = np.array([a, b])
    blocked = ~free_rays(polygon, contacts.points[idx], contacts.normals[idx], -R, d_o)
    return blocked.sum(axis=0).astype(np.int64)
