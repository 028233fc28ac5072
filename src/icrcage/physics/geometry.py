"""Polygon geometry the physics labels need, vectorised over many points at once.

* :func:`mass_properties`: area, centroid and polar moment of a polygon (closed-form sums);
* :func:`boundary_points`: points and outward normals at arc lengths along the boundary (the
  placement error moves a contact along the boundary);
* :func:`closest_boundary`: the nearest boundary point of many query points, with the distance and
  whether the query lies inside (finger discs against the object).

Polygons are counter-clockwise ``(v, 2)`` float64 arrays as
:func:`icrcage.grasp2d.objects.check_polygon` returns them.
"""

from __future__ import annotations

import numpy as np

from icrcage.grasp2d.contacts import edge_normals


def mass_properties(vertices: np.ndarray) -> tuple[float, np.ndarray, float]:
    """Area, area centroid and polar second moment of area about the centroid of a polygon.

    Parameters
    ----------
    vertices : (v, 2) float64, counter-clockwise

    Returns
    -------
    area : float (> 0 for a counter-clockwise polygon)
    centroid : (2,) float64
    polar : float, the integral of |x - centroid|^2 over the polygon (mass moment = density * polar)
    """
    v = np.asarray(vertices, dtype=np.float64)
    x, y = v[:, 0], v[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cross = x * yn - xn * y
    area = 0.5 * cross.sum()
    cx = ((x + xn) * cross).sum() / (6.0 * area)
    cy = ((y + yn) * cross).sum() / (6.0 * area)
    # second moments about the origin, then moved to the centroid (parallel axis)
    ixx = ((y * y + y * yn + yn * yn) * cross).sum() / 12.0
    iyy = ((x * x + x * xn + xn * xn) * cross).sum() / 12.0
    polar = ixx + iyy - area * (cx * cx + cy * cy)
    return float(area), np.array([cx, cy]), float(polar)


def boundary_arc(vertices: np.ndarray) -> np.ndarray:
    """(v + 1,) float64 cumulative arc length at each vertex (0 at vertex 0, the perimeter last)."""
    v = np.asarray(vertices, dtype=np.float64)
    d = np.roll(v, -1, axis=0) - v
    return np.concatenate([[0.0], np.cumsum(np.hypot(d[:, 0], d[:, 1]))])


def boundary_points(vertices: np.ndarray, arc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Points and outward unit normals at arc lengths ``arc`` (any shape, wrapped modulo the
    perimeter) along the boundary from vertex 0.

    Returns
    -------
    points : (*arc.shape, 2) float64
    normals : (*arc.shape, 2) float64, the normal of the edge the point lies in
    """
    v = np.asarray(vertices, dtype=np.float64)
    cum = boundary_arc(v)
    s = np.mod(np.asarray(arc, dtype=np.float64), cum[-1])
    edge = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(v) - 1)
    d = np.roll(v, -1, axis=0) - v
    t = (s - cum[edge]) / (cum[edge + 1] - cum[edge])
    points = v[edge] + t[..., None] * d[edge]
    return points, edge_normals(v)[edge]


def closest_boundary(vertices: np.ndarray, points: np.ndarray,
                     chunk: int = 4096) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Nearest boundary point of every query point.

    Parameters
    ----------
    vertices : (v, 2) float64, counter-clockwise polygon
    points : (m, 2) float64 query points
    chunk : int, queries per block (memory: chunk x v)

    Returns
    -------
    nearest : (m, 2) float64, the closest point of the boundary
    distance : (m,) float64, distance to it (>= 0)
    inside : (m,) bool, whether the query lies inside the polygon (crossing number)
    """
    v = np.asarray(vertices, dtype=np.float64)
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    a = v
    d = np.roll(v, -1, axis=0) - v
    ll = (d * d).sum(axis=1)
    nearest = np.empty_like(p)
    dist = np.empty(len(p))
    inside = np.empty(len(p), dtype=bool)
    for lo in range(0, len(p), chunk):
        q = p[lo:lo + chunk, None, :]                                  # (c, 1, 2)
        t = np.clip(((q - a) * d).sum(axis=2) / ll, 0.0, 1.0)          # (c, v)
        foot = a + t[..., None] * d                                    # (c, v, 2)
        dd = ((foot - q) ** 2).sum(axis=2)
        k = np.argmin(dd, axis=1)
        rows = np.arange(len(k))
        nearest[lo:lo + chunk] = foot[rows, k]
        dist[lo:lo + chunk] = np.sqrt(dd[rows, k])
        # crossing number: edges that straddle the query's horizontal line, crossed to its right
        y0, y1 = a[:, 1], a[:, 1] + d[:, 1]
        qy, qx = q[:, :, 1], q[:, :, 0]
        straddle = (y0 > qy) != (y1 > qy)
        with np.errstate(divide="ignore", invalid="ignore"):
            xc = a[:, 0] + (qy - y0) * d[:, 0] / d[:, 1]
        inside[lo:lo + chunk] = (straddle & (qx < xc)).sum(axis=1) % 2 == 1
    return nearest, dist, inside
