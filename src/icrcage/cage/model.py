"""The partial-cage model of thesis §3.1.1: an object, a finger formation and their SE(2) states.

The object O is a simple counter-clockwise polygon (``(v, 2)`` float64 vertices, as
:func:`icrcage.grasp2d.objects.check_polygon` returns). The fingers F0 are ``f`` discs of radius
``r >= 0`` at fixed positions (a rigid formation). A state ``s = (x, y, theta)`` moves the
formation rigidly: turned by ``theta`` about the formation's centroid ``c``, then translated::

    F_s = R(theta) (F0 - c) + c + (x, y)            s0 = (0, 0, 0)

* **valid**: every finger centre lies outside O at a distance >= r from its boundary
  (``r_eff = max(r, eps)`` with ``eps`` = 1e-9 of the object's size, so that a point finger must
  not touch O: that keeps "a path enters O" and "a path touches O" apart numerically);
* **out of cage**: the convex hull of O and the convex hull of the fingers (discs included) do
  not intersect, i.e. the gap between hull(O) and hull(finger centres) exceeds ``r``;
* **motion** from ``s1`` to ``s2``: translation linear, rotation along the shorter arc (OMPL's
  SE(2) interpolation), cut into sub-steps along which no finger travels more than the *motion
  resolution*; each finger's chord of each sub-step is checked *exactly* against every edge of O
  (segment-to-segment distance >= r_eff). Sub-steps only approximate the arcs of a rotation, by at
  most ``resolution * dtheta / 8`` (dtheta <= resolution / rho_max: a sagitta of at most
  ``resolution**2 / (8 rho_max)``), so the resolution is derived from the thinnest part of O
  (:func:`thinnest_part`, times ``resolution_fraction``): no finger can pass through O. A
  ``thickness_floor`` (a fraction of O's radius) counts thinner parts as that thick: a
  silhouette's sharp tips and sub-pixel necks measure a few hundredths of a unit (the horse:
  0.04, 0.002 of its radius), which would cut its motions into tens of thousands of sub-steps,
  while a sagitta below 0.01 units is far below the outline's own precision (a pixel, about 0.1).

All kernels are numba-compiled and take flat float64 arrays; the classes hold what one object
(:class:`CageObject`) and one formation (:class:`Formation`) need.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

#: Relative size (of the object's radius) below which a point finger counts as touching O.
TOUCH_EPS = 1e-9


# ---------------------------------------------------------------------------------------------
# numba kernels: points, segments, polygons


@nb.njit(cache=True, inline="always")
def _point_segment_dist2(px, py, ax, ay, bx, by):
    dx, dy = bx - ax, by - ay
    ll = dx * dx + dy * dy
    t = 0.0
    if ll > 0.0:
        t = ((px - ax) * dx + (py - ay) * dy) / ll
        t = min(1.0, max(0.0, t))
    ex, ey = ax + t * dx - px, ay + t * dy - py
    return ex * ex + ey * ey


@nb.njit(cache=True, inline="always")
def _orient(ax, ay, bx, by, cx, cy):
    return (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)


@nb.njit(cache=True, inline="always")
def _segments_intersect(ax, ay, bx, by, cx, cy, dx, dy):
    """Whether closed segments ab and cd share a point."""
    d1 = _orient(cx, cy, dx, dy, ax, ay)
    d2 = _orient(cx, cy, dx, dy, bx, by)
    d3 = _orient(ax, ay, bx, by, cx, cy)
    d4 = _orient(ax, ay, bx, by, dx, dy)
    if ((d1 > 0 and d2 < 0) or (d1 < 0 and d2 > 0)) and ((d3 > 0 and d4 < 0) or (d3 < 0 and d4 > 0)):
        return True
    # collinear / touching cases
    if d1 == 0 and min(cx, dx) <= ax <= max(cx, dx) and min(cy, dy) <= ay <= max(cy, dy):
        return True
    if d2 == 0 and min(cx, dx) <= bx <= max(cx, dx) and min(cy, dy) <= by <= max(cy, dy):
        return True
    if d3 == 0 and min(ax, bx) <= cx <= max(ax, bx) and min(ay, by) <= cy <= max(ay, by):
        return True
    if d4 == 0 and min(ax, bx) <= dx <= max(ax, bx) and min(ay, by) <= dy <= max(ay, by):
        return True
    return False


@nb.njit(cache=True, inline="always")
def _segment_segment_dist2(ax, ay, bx, by, cx, cy, dx, dy):
    if _segments_intersect(ax, ay, bx, by, cx, cy, dx, dy):
        return 0.0
    return min(min(_point_segment_dist2(ax, ay, cx, cy, dx, dy),
                   _point_segment_dist2(bx, by, cx, cy, dx, dy)),
               min(_point_segment_dist2(cx, cy, ax, ay, bx, by),
                   _point_segment_dist2(dx, dy, ax, ay, bx, by)))


@nb.njit(cache=True)
def _inside(px, py, poly):
    """Crossing-number test: whether (px, py) is inside polygon ``poly`` (v, 2)."""
    n = poly.shape[0]
    inside = False
    j = n - 1
    for i in range(n):
        xi, yi = poly[i, 0], poly[i, 1]
        xj, yj = poly[j, 0], poly[j, 1]
        if (yi > py) != (yj > py):
            xc = xi + (py - yi) * (xj - xi) / (yj - yi)
            if px < xc:
                inside = not inside
        j = i
    return inside


@nb.njit(cache=True, inline="always")
def _box_pad(r2, ax, ay, bx, by):
    """How far beyond a segment's bounding box an edge must lie to be farther than sqrt(r2): the
    radius plus a margin far above rounding (1e-9 of the coordinates' size), so that skipping
    such edges never changes a result of the exact tests."""
    return math.sqrt(r2) + 1e-9 * (abs(ax) + abs(ay) + abs(bx) + abs(by) + 1.0)


@nb.njit(cache=True, inline="always")
def _edge_outside_box(px, py, qx, qy, lox, loy, hix, hiy):
    """Whether edge pq lies wholly on one side of the box [lox, hix] x [loy, hiy]."""
    return ((px < lox and qx < lox) or (px > hix and qx > hix)
            or (py < loy and qy < loy) or (py > hiy and qy > hiy))


@nb.njit(cache=True)
def _point_clear(px, py, poly, r2):
    """Whether a disc centred at (px, py) with squared radius r2 stays clear of polygon ``poly``.
    Edges outside the disc's padded bounding box are skipped (they cannot be nearer than r)."""
    if _inside(px, py, poly):
        return False
    pad = _box_pad(r2, px, py, px, py)
    lox, loy, hix, hiy = px - pad, py - pad, px + pad, py + pad
    n = poly.shape[0]
    for i in range(n):
        k = i + 1 if i + 1 < n else 0
        if _edge_outside_box(poly[i, 0], poly[i, 1], poly[k, 0], poly[k, 1], lox, loy, hix, hiy):
            continue
        if _point_segment_dist2(px, py, poly[i, 0], poly[i, 1], poly[k, 0], poly[k, 1]) < r2:
            return False
    return True


@nb.njit(cache=True)
def _segment_clear(ax, ay, bx, by, poly, r2):
    """Whether a disc of squared radius r2 swept along segment ab stays clear of ``poly`` (its
    start a is assumed clear: a swept segment then can only meet O by coming near an edge).
    Edges outside the sweep's padded bounding box are skipped (they cannot be nearer than r)."""
    if _inside(bx, by, poly):
        return False
    pad = _box_pad(r2, ax, ay, bx, by)
    lox, loy = min(ax, bx) - pad, min(ay, by) - pad
    hix, hiy = max(ax, bx) + pad, max(ay, by) + pad
    n = poly.shape[0]
    for i in range(n):
        k = i + 1 if i + 1 < n else 0
        if _edge_outside_box(poly[i, 0], poly[i, 1], poly[k, 0], poly[k, 1], lox, loy, hix, hiy):
            continue
        if _segment_segment_dist2(ax, ay, bx, by, poly[i, 0], poly[i, 1],
                                  poly[k, 0], poly[k, 1]) < r2:
            return False
    return True


@nb.njit(cache=True, inline="always")
def _wrap(a):
    """Angle in (-pi, pi]."""
    two_pi = 2.0 * math.pi
    a = (a + math.pi) - two_pi * math.floor((a + math.pi) / two_pi)  # in [0, 2 pi)
    if a == 0.0:
        a = two_pi
    return a - math.pi


@nb.njit(cache=True, inline="always")
def _place(rel, cx, cy, x, y, th, out):
    """Finger centres at state (x, y, th): out (f, 2) = R(th) rel + c + (x, y)."""
    c, s = math.cos(th), math.sin(th)
    for k in range(rel.shape[0]):
        out[k, 0] = c * rel[k, 0] - s * rel[k, 1] + cx + x
        out[k, 1] = s * rel[k, 0] + c * rel[k, 1] + cy + y


@nb.njit(cache=True)
def state_valid(x, y, th, rel, cx, cy, poly, r2):
    """Whether every finger at state (x, y, th) is clear of O."""
    c, s = math.cos(th), math.sin(th)
    for k in range(rel.shape[0]):
        px = c * rel[k, 0] - s * rel[k, 1] + cx + x
        py = s * rel[k, 0] + c * rel[k, 1] + cy + y
        if not _point_clear(px, py, poly, r2):
            return False
    return True


@nb.njit(cache=True)
def motion_steps(x1, y1, t1, x2, y2, t2, rho_max, resolution):
    """Sub-steps of the motion s1 -> s2: no finger travels more than ``resolution`` in one."""
    dt = _wrap(t2 - t1)
    travel = math.hypot(x2 - x1, y2 - y1) + rho_max * abs(dt)
    return max(1, int(math.ceil(travel / resolution)))


@nb.njit(cache=True)
def motion_valid(x1, y1, t1, x2, y2, t2, rel, cx, cy, poly, r2, rho_max, resolution):
    """Whether the motion s1 -> s2 is collision-free (s1 assumed valid); see the module docs.

    A finger's sub-step whose padded bounding box misses O's bounding box is clear without a
    look at O's edges (the same answer: every edge, and the inside of O, lie in O's box)."""
    n = motion_steps(x1, y1, t1, x2, y2, t2, rho_max, resolution)
    dt = _wrap(t2 - t1)
    f = rel.shape[0]
    a = np.empty((f, 2))
    b = np.empty((f, 2))
    olox, oloy = poly[:, 0].min(), poly[:, 1].min()
    ohix, ohiy = poly[:, 0].max(), poly[:, 1].max()
    _place(rel, cx, cy, x1, y1, t1, a)
    for i in range(1, n + 1):
        u = i / n
        _place(rel, cx, cy, x1 + u * (x2 - x1), y1 + u * (y2 - y1), t1 + u * dt, b)
        for k in range(f):
            ax, ay, bx, by = a[k, 0], a[k, 1], b[k, 0], b[k, 1]
            pad = _box_pad(r2, ax, ay, bx, by)
            if (max(ax, bx) + pad < olox or min(ax, bx) - pad > ohix
                    or max(ay, by) + pad < oloy or min(ay, by) - pad > ohiy):
                continue
            if not _segment_clear(ax, ay, bx, by, poly, r2):
                return False
        for k in range(f):
            a[k, 0] = b[k, 0]
            a[k, 1] = b[k, 1]
    return True


@nb.njit(cache=True)
def _convex_inside(px, py, hull):
    """Whether (px, py) lies in the closed counter-clockwise convex polygon ``hull`` (h >= 3)."""
    n = hull.shape[0]
    for i in range(n):
        k = i + 1 if i + 1 < n else 0
        if _orient(hull[i, 0], hull[i, 1], hull[k, 0], hull[k, 1], px, py) < 0.0:
            return False
    return True


@nb.njit(cache=True)
def hull_gap(hull, pts):
    """Distance between convex polygon ``hull`` (h >= 3, CCW) and the convex hull of ``pts``
    (m, 2), given as that hull's vertices in CCW order (m = 1: a point, m = 2: a segment);
    0 when they intersect."""
    h = hull.shape[0]
    m = pts.shape[0]
    for k in range(m):
        if _convex_inside(pts[k, 0], pts[k, 1], hull):
            return 0.0
    if m >= 3:
        for i in range(h):
            if _convex_inside(hull[i, 0], hull[i, 1], pts):
                return 0.0
    best = np.inf
    medges = m if m >= 3 else m - 1
    for i in range(h):
        i2 = i + 1 if i + 1 < h else 0
        ax, ay, bx, by = hull[i, 0], hull[i, 1], hull[i2, 0], hull[i2, 1]
        if m == 1:
            best = min(best, _point_segment_dist2(pts[0, 0], pts[0, 1], ax, ay, bx, by))
        for k in range(medges):
            k2 = k + 1 if k + 1 < m else 0
            d = _segment_segment_dist2(ax, ay, bx, by, pts[k, 0], pts[k, 1], pts[k2, 0], pts[k2, 1])
            if d == 0.0:
                return 0.0
            best = min(best, d)
    return math.sqrt(best)


@nb.njit(cache=True)
def state_gap(x, y, th, hrel, cx, cy, hull):
    """``hull_gap`` of O's hull and the finger-centre hull at state (x, y, th)."""
    pts = np.empty((hrel.shape[0], 2))
    _place(hrel, cx, cy, x, y, th, pts)
    return hull_gap(hull, pts)


@nb.njit(cache=True)
def states_valid(states, rel, cx, cy, poly, r2):
    """(n,) bool: :func:`state_valid` of every row of ``states`` (n, 3)."""
    out = np.empty(states.shape[0], dtype=np.bool_)
    for i in range(states.shape[0]):
        out[i] = state_valid(states[i, 0], states[i, 1], states[i, 2], rel, cx, cy, poly, r2)
    return out


@nb.njit(cache=True)
def states_gap(states, hrel, cx, cy, hull):
    """(n,) float64: :func:`state_gap` of every row of ``states`` (n, 3)."""
    out = np.empty(states.shape[0])
    for i in range(states.shape[0]):
        out[i] = state_gap(states[i, 0], states[i, 1], states[i, 2], hrel, cx, cy, hull)
    return out


@nb.njit(cache=True)
def first_goal_state(states, rel, hrel, cx, cy, poly, hull, r2, radius):
    """Index of the first row of ``states`` (n, 3) that is out of cage (gap > ``radius``) and
    valid, -1 if none: the goal sampler's test, validity checked only where out of cage."""
    for i in range(states.shape[0]):
        x, y, th = states[i, 0], states[i, 1], states[i, 2]
        if state_gap(x, y, th, hrel, cx, cy, hull) > radius and \
                state_valid(x, y, th, rel, cx, cy, poly, r2):
            return i
    return -1


@nb.njit(cache=True)
def path_valid_edges(path, rel, cx, cy, poly, r2, rho_max, resolution):
    """(k - 1,) bool: whether each edge of ``path`` (k, 3) is a valid motion."""
    out = np.empty(max(path.shape[0] - 1, 0), dtype=np.bool_)
    for i in range(path.shape[0] - 1):
        out[i] = motion_valid(path[i, 0], path[i, 1], path[i, 2], path[i + 1, 0], path[i + 1, 1],
                              path[i + 1, 2], rel, cx, cy, poly, r2, rho_max, resolution)
    return out


@nb.njit(cache=True)
def shortcut(path, rel, cx, cy, poly, r2, rho_max, resolution):
    """Greedy shortcutting: from each kept state jump to the farthest later state reachable by
    one valid motion. Deterministic (no random choices); returns the kept rows' indices."""
    k = path.shape[0]
    keep = np.empty(k, dtype=np.int64)
    nk = 0
    i = 0
    keep[nk] = 0
    nk += 1
    while i < k - 1:
        j = k - 1
        while j > i + 1:
            if motion_valid(path[i, 0], path[i, 1], path[i, 2], path[j, 0], path[j, 1], path[j, 2],
                            rel, cx, cy, poly, r2, rho_max, resolution):
                break
            j -= 1
        keep[nk] = j
        nk += 1
        i = j
    return keep[:nk]


@nb.njit(cache=True)
def truncate_at_escape(path, hrel, cx, cy, hull, radius, rho_max, resolution):
    """``path`` (k, 3) cut at its first out-of-cage state (searched on sub-steps of
    ``resolution`` along every edge): the escape proper, without the wandering a planner does
    out of cage before it reaches its goal sample. Returns a (k', 3) array."""
    k = path.shape[0]
    out = np.empty((k + 1, 3))
    for q in range(3):
        out[0, q] = path[0, q]
    if state_gap(path[0, 0], path[0, 1], path[0, 2], hrel, cx, cy, hull) > radius:
        return out[:1].copy()
    for i in range(k - 1):
        x1, y1, t1 = path[i, 0], path[i, 1], path[i, 2]
        x2, y2, t2 = path[i + 1, 0], path[i + 1, 1], path[i + 1, 2]
        n = motion_steps(x1, y1, t1, x2, y2, t2, rho_max, resolution)
        dt = _wrap(t2 - t1)
        for s in range(1, n + 1):
            u = s / n
            x, y, t = x1 + u * (x2 - x1), y1 + u * (y2 - y1), _wrap(t1 + u * dt)
            if state_gap(x, y, t, hrel, cx, cy, hull) > radius:
                out[i + 1, 0], out[i + 1, 1], out[i + 1, 2] = x, y, t
                return out[:i + 2].copy()
        for q in range(3):
            out[i + 1, q] = path[i + 1, q]
    return out[:k].copy()


@nb.njit(cache=True)
def trajectory_length(path, rel, cx, cy, rho_max, resolution):
    """Mean distance travelled by a finger along ``path`` (k, 3), arcs of rotations included
    (measured on sub-steps of ``resolution``)."""
    f = rel.shape[0]
    a = np.empty((f, 2))
    b = np.empty((f, 2))
    total = 0.0
    for i in range(path.shape[0] - 1):
        x1, y1, t1 = path[i, 0], path[i, 1], path[i, 2]
        x2, y2, t2 = path[i + 1, 0], path[i + 1, 1], path[i + 1, 2]
        n = motion_steps(x1, y1, t1, x2, y2, t2, rho_max, resolution)
        dt = _wrap(t2 - t1)
        _place(rel, cx, cy, x1, y1, t1, a)
        for s in range(1, n + 1):
            u = s / n
            _place(rel, cx, cy, x1 + u * (x2 - x1), y1 + u * (y2 - y1), t1 + u * dt, b)
            for q in range(f):
                total += math.hypot(b[q, 0] - a[q, 0], b[q, 1] - a[q, 1])
                a[q, 0] = b[q, 0]
                a[q, 1] = b[q, 1]
    return total / f


def turning(path: np.ndarray, rho: float) -> float:
    """Total turning (radians) of ``path`` (k, 3): the sum of the angles between consecutive edge
    directions in (x, y, rho * theta), rotation scaled by the formation's radius ``rho``."""
    p = np.asarray(path, dtype=np.float64)
    if len(p) < 3:
        return 0.0
    d = np.diff(p, axis=0)
    d[:, 2] = _wrap_np(d[:, 2]) * rho
    norm = np.linalg.norm(d, axis=1)
    d = d[norm > 0] / norm[norm > 0, None]
    if len(d) < 2:
        return 0.0
    cos = np.clip(np.einsum("ij,ij->i", d[:-1], d[1:]), -1.0, 1.0)
    return float(np.arccos(cos).sum())


def _wrap_np(a: np.ndarray) -> np.ndarray:
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def interpolate(s1: np.ndarray, s2: np.ndarray, u: np.ndarray) -> np.ndarray:
    """(n, 3) states at fractions ``u`` (n,) of the motion s1 -> s2 (the kernels' interpolation)."""
    u = np.asarray(u, dtype=np.float64)[:, None]
    s1, s2 = np.asarray(s1, dtype=np.float64), np.asarray(s2, dtype=np.float64)
    d = s2 - s1
    d[2] = _wrap_np(d[2])
    out = s1 + u * d
    out[:, 2] = _wrap_np(out[:, 2])
    return out


# ---------------------------------------------------------------------------------------------
# the object and the formation


def thinnest_part(vertices: np.ndarray, samples_per_edge: int = 9) -> float:
    """The thinnest part of polygon O: the shortest chord of O along an inward edge normal.

    From ``samples_per_edge`` points inside every edge (at fractions (k + 0.5) / samples), a ray
    along the edge's inward normal runs through O until it leaves O; the shortest such run is
    the thickness of O's thinnest part (the 2-wide stem of the glass: 2; the square: 20).

    Parameters
    ----------
    vertices : (v, 2) float64
      Counter-clockwise vertices.

    Returns
    -------
    thickness : float
    """
    import shapely

    v = np.asarray(vertices, dtype=np.float64)
    poly = shapely.Polygon(v)
    d = np.roll(v, -1, axis=0) - v
    length = np.hypot(d[:, 0], d[:, 1])
    inward = np.stack([-d[:, 1], d[:, 0]], axis=1) / length[:, None]  # left of a CCW edge
    u = (np.arange(samples_per_edge) + 0.5) / samples_per_edge
    starts = (v[:, None, :] + u[None, :, None] * d[:, None, :]).reshape(-1, 2)
    dirs = np.repeat(inward, samples_per_edge, axis=0)
    reach = 4.0 * float(np.hypot(*(v.max(0) - v.min(0)))) + 1.0
    rays = shapely.linestrings(np.stack([starts, starts + reach * dirs], axis=1))
    inter = shapely.intersection(rays, poly)
    best = np.inf
    for start, geom in zip(starts, inter):
        pieces = getattr(geom, "geoms", [geom])
        point = shapely.Point(start)
        for piece in pieces:
            if piece.is_empty or piece.geom_type != "LineString":
                continue
            if piece.distance(point) <= 1e-9 * reach:
                best = min(best, piece.length)
    if not np.isfinite(best):  # pragma: no cover - a valid polygon always has inward chords
        best = float(np.sqrt(poly.area))
    return float(best)


def convex_hull(points: np.ndarray) -> np.ndarray:
    """(h, 2) counter-clockwise convex hull vertices of ``points`` (1 or 2 points returned as is)."""
    import shapely

    p = np.asarray(points, dtype=np.float64)
    unique = np.unique(p, axis=0)
    if len(unique) <= 2:
        return np.ascontiguousarray(p if len(unique) == len(p) else unique)
    hull = shapely.convex_hull(shapely.multipoints(p))
    if hull.geom_type != "Polygon":  # collinear: the segment's two ends
        ends = np.asarray(hull.coords)
        return np.ascontiguousarray(ends[[0, -1]])
    ring = np.asarray(hull.exterior.coords)[:-1]
    if not shapely.LinearRing(ring).is_ccw:
        ring = ring[::-1]
    return np.ascontiguousarray(ring)


@dataclass(frozen=True)
class CageObject:
    """What the kernels need of one object O.

    Attributes
    ----------
    name : str
    vertices : (v, 2) float64, counter-clockwise
    hull : (h, 2) float64, its convex hull, counter-clockwise
    centroid : (2,) float64, area centroid
    radius : float, largest distance of a vertex from the centroid
    thinnest : float, :func:`thinnest_part`
    resolution : float, the motion resolution:
      ``resolution_fraction * max(thinnest, thickness_floor * radius)``
    """

    name: str
    vertices: np.ndarray
    hull: np.ndarray
    centroid: np.ndarray
    radius: float
    thinnest: float
    resolution: float

    @classmethod
    def from_vertices(cls, name: str, vertices: np.ndarray,
                      resolution_fraction: float = 0.5,
                      thickness_floor: float = 0.0) -> CageObject:
        """``thickness_floor`` (a fraction of the radius): parts thinner than that count as that
        thick for the motion resolution (module docs); 0: the thinnest part as measured."""
        import shapely

        v = np.ascontiguousarray(vertices, dtype=np.float64)
        poly = shapely.Polygon(v)
        centroid = np.array([poly.centroid.x, poly.centroid.y])
        thin = thinnest_part(v)
        radius = float(np.max(np.hypot(*(v - centroid).T)))
        thick = max(thin, float(thickness_floor) * radius)
        return cls(name=name, vertices=v, hull=convex_hull(v), centroid=centroid,
                   radius=radius, thinnest=thin, resolution=thick * float(resolution_fraction))

    @property
    def polygon(self):
        import shapely

        return shapely.Polygon(self.vertices)


@dataclass(frozen=True)
class Formation:
    """A rigid finger formation F0 around one object, with its state space bounds.

    Attributes
    ----------
    obj : CageObject
    fingers : (f, 2) float64, finger centres at s0
    radius : float, finger radius r >= 0
    centre : (2,) float64, the formation's centroid (the pivot of rotations)
    rel : (f, 2) float64, ``fingers - centre``
    hull_rel : (m, 2) float64, the finger-centre hull's vertices relative to ``centre``
    rho_max : float, largest finger distance from the centre (at least the resolution)
    bound : float, half-width of the translation box: out-of-cage states lie within it
    """

    obj: CageObject
    fingers: np.ndarray
    radius: float
    centre: np.ndarray
    rel: np.ndarray
    hull_rel: np.ndarray
    rho_max: float
    bound: float

    @classmethod
    def from_fingers(cls, obj: CageObject, fingers: np.ndarray, radius: float = 0.0,
                     margin: float = 1.25) -> Formation:
        f = np.ascontiguousarray(fingers, dtype=np.float64).reshape(-1, 2)
        centre = f.mean(axis=0)
        rel = np.ascontiguousarray(f - centre)
        rho = float(np.max(np.hypot(rel[:, 0], rel[:, 1]))) if len(f) else 0.0
        hull_rel = np.ascontiguousarray(convex_hull(f) - centre)
        # Out of cage for sure once the formation's centre is farther from O's centroid than
        # O's radius + the formation's radius + r: the box holds such states in every direction.
        reach = float(np.hypot(*(centre - obj.centroid))) + obj.radius + rho + radius
        return cls(obj=obj, fingers=f, radius=float(radius), centre=centre, rel=rel,
                   hull_rel=hull_rel, rho_max=max(rho, obj.resolution), bound=margin * reach)

    # the kernels' arguments -------------------------------------------------------------------
    @property
    def r2(self) -> float:
        r = max(self.radius, TOUCH_EPS * self.obj.radius)
        return r * r

    def valid(self, x: float, y: float, th: float) -> bool:
        return state_valid(x, y, th, self.rel, self.centre[0], self.centre[1], self.obj.vertices,
                           self.r2)

    def motion(self, s1, s2) -> bool:
        return motion_valid(s1[0], s1[1], s1[2], s2[0], s2[1], s2[2], self.rel, self.centre[0],
                            self.centre[1], self.obj.vertices, self.r2, self.rho_max,
                            self.obj.resolution)

    def gap(self, x: float, y: float, th: float) -> float:
        return state_gap(x, y, th, self.hull_rel, self.centre[0], self.centre[1], self.obj.hull)

    def out_of_cage(self, x: float, y: float, th: float) -> bool:
        return self.gap(x, y, th) > self.radius

    def states_valid(self, states: np.ndarray) -> np.ndarray:
        return states_valid(np.ascontiguousarray(states, dtype=np.float64), self.rel,
                            self.centre[0], self.centre[1], self.obj.vertices, self.r2)

    def states_out_of_cage(self, states: np.ndarray) -> np.ndarray:
        gap = states_gap(np.ascontiguousarray(states, dtype=np.float64), self.hull_rel,
                         self.centre[0], self.centre[1], self.obj.hull)
        return gap > self.radius

    def first_goal(self, states: np.ndarray) -> int:
        """Index of the first of ``states`` (n, 3) out of cage and valid, -1 if none."""
        return int(first_goal_state(np.ascontiguousarray(states, dtype=np.float64), self.rel,
                                    self.hull_rel, self.centre[0], self.centre[1],
                                    self.obj.vertices, self.obj.hull, self.r2, self.radius))

    def edges_valid(self, path: np.ndarray) -> np.ndarray:
        return path_valid_edges(np.ascontiguousarray(path, dtype=np.float64), self.rel,
                                self.centre[0], self.centre[1], self.obj.vertices, self.r2,
                                self.rho_max, self.obj.resolution)

    def shortcut(self, path: np.ndarray) -> np.ndarray:
        p = np.ascontiguousarray(path, dtype=np.float64)
        return p[shortcut(p, self.rel, self.centre[0], self.centre[1], self.obj.vertices,
                          self.r2, self.rho_max, self.obj.resolution)]

    def escape_part(self, path: np.ndarray) -> np.ndarray:
        """``path`` cut at its first out-of-cage state (:func:`truncate_at_escape`)."""
        return truncate_at_escape(np.ascontiguousarray(path, dtype=np.float64), self.hull_rel,
                                  self.centre[0], self.centre[1], self.obj.hull, self.radius,
                                  self.rho_max, self.obj.resolution)

    def length(self, path: np.ndarray) -> float:
        return float(trajectory_length(np.ascontiguousarray(path, dtype=np.float64), self.rel,
                                       self.centre[0], self.centre[1], self.rho_max,
                                       self.obj.resolution))

    def fingers_at(self, state) -> np.ndarray:
        """(f, 2) finger centres at ``state`` (x, y, theta)."""
        c, s = math.cos(state[2]), math.sin(state[2])
        rot = np.array([[c, -s], [s, c]])
        return self.rel @ rot.T + self.centre + np.asarray(state[:2], dtype=np.float64)


def grasp_fingers(points: np.ndarray, normals: np.ndarray, i: int, j: int,
                  clearance: float, radius: float) -> np.ndarray:
    """(2, 2) finger centres of grasp (i, j): the contact points backed off along their outward
    normals by ``clearance + radius`` (a disc then touches O at the clearance)."""
    back = float(clearance) + float(radius)
    return np.stack([points[i] + back * normals[i], points[j] + back * normals[j]])
