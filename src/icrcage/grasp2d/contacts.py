"""Contact points of a 2D object: n points spread evenly by arc length, with outward normals (§4.2).

Placement: with perimeter ``P`` and spacing ``P / n``, contact ``k`` lies at arc length
``(k + offset) * P / n`` from vertex 0, walking counter-clockwise (``offset`` = 0.5 by default, so
that on a polygon whose edges are whole multiples of the spacing -- the square and the diamond with
n = 100 -- no contact falls on a corner, and the contacts are symmetric on every edge).

Normals: a contact inside edge ``e`` (from vertex ``e`` to vertex ``e + 1``) gets the edge's outward
unit normal, the right-hand side of the edge direction on a counter-clockwise polygon.

Vertex rule: a contact within ``1e-9 P`` of a vertex is placed exactly on it and gets the
bisecting normal -- the normalized sum of the unit normals of the two edges that meet there (the
centre of the corner's normal cone) -- and it belongs to *both* edges: ``edges[k] = (e - 1, e)``.
A contact inside an edge has ``edges[k] = (e, e)``. "Both contacts on one edge" (the zero-score
grasps of Appendix D) means that the two contacts share an edge in these pairs.

A grasp is an unordered pair of contacts ``(i, j)``, ``i < j``: n (n - 1) / 2 of them (4,950 for
n = 100), in the row-major order of :func:`grasp_pairs`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from icrcage.errors import UserError

#: A contact this close to a vertex (as a fraction of the perimeter) is put on it.
VERTEX_TOLERANCE = 1e-9


@dataclass(frozen=True)
class Contacts:
    """Contact points along a polygon's boundary, in counter-clockwise order.

    Attributes
    ----------
    points : (n, 2) float64
      Positions.
    normals : (n, 2) float64
      Outward unit normals (bisecting at vertices).
    edges : (n, 2) int64
      The edge(s) each contact lies on: ``(e, e)`` inside edge ``e``, ``(e - 1, e)`` on vertex ``e``.
    arc : (n,) float64
      Arc length from vertex 0.
    vertex : (n,) int64
      The vertex a contact sits on, -1 for contacts inside an edge.
    """

    points: np.ndarray
    normals: np.ndarray
    edges: np.ndarray
    arc: np.ndarray
    vertex: np.ndarray

    @property
    def n(self) -> int:
        return int(self.points.shape[0])


def edge_normals(vertices: np.ndarray) -> np.ndarray:
    """(v, 2) float64 outward unit normals of the edges of a counter-clockwise polygon.

    Edge ``e`` runs from vertex ``e`` to vertex ``e + 1`` (mod v); its outward normal is the edge
    direction turned clockwise by 90 degrees.
    """
    v = np.asarray(vertices, dtype=np.float64)
    d = np.roll(v, -1, axis=0) - v
    length = np.hypot(d[:, 0], d[:, 1])
    return np.stack([d[:, 1], -d[:, 0]], axis=1) / length[:, None]


def contact_points(vertices: np.ndarray, n: int, offset: float | None = None,
                   name: str = "object") -> Contacts:
    """Spread ``n`` contacts evenly by arc length along a counter-clockwise polygon.

    Parameters
    ----------
    vertices : (v, 2) float
      Counter-clockwise vertices without repeats (as :func:`~.objects.check_polygon` returns).
    n : int
      Number of contact points (the thesis: 100).
    offset : float, optional
      Position of contact 0 after vertex 0, in units of the spacing, in [0, 1); None:
      ``features.contacts.offset`` of config/features/default.yaml.
    name : str
      The object, named in error messages.

    Returns
    -------
    contacts : Contacts
    """
    if offset is None:
        from .settings import merged

        offset = merged(None)["contacts"]["offset"]
    if not isinstance(n, (int, np.integer)) or n < 3:
        raise UserError(f"{name}: need at least 3 contact points, got {n!r}")
    if not 0.0 <= float(offset) < 1.0:
        raise UserError(f"{name}: contact offset must lie in [0, 1), got {offset!r}")
    v = np.asarray(vertices, dtype=np.float64)
    nv = v.shape[0]
    d = np.roll(v, -1, axis=0) - v
    lengths = np.hypot(d[:, 0], d[:, 1])
    cum = np.concatenate([[0.0], np.cumsum(lengths)])
    perimeter = cum[-1]
    nrm = edge_normals(v)
    s = (np.arange(n, dtype=np.float64) + float(offset)) * (perimeter / n)
    edge = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, nv - 1)
    t = (s - cum[edge]) / lengths[edge]
    points = v[edge] + t[:, None] * d[edge]
    normals = nrm[edge].copy()
    edges = np.stack([edge, edge], axis=1).astype(np.int64)
    vertex = np.full(n, -1, dtype=np.int64)

    tol = VERTEX_TOLERANCE * perimeter
    at_start = (s - cum[edge]) <= tol
    at_end = (cum[edge + 1] - s) <= tol
    on_vertex = np.where(at_start, edge, np.where(at_end, (edge + 1) % nv, -1))
    hit = on_vertex >= 0
    if hit.any():
        k = on_vertex[hit]
        prev = (k - 1) % nv
        bis = nrm[prev] + nrm[k]
        length = np.hypot(bis[:, 0], bis[:, 1])
        # Valid simple polygons have no 360-degree spikes, so the sum never vanishes.
        normals[hit] = bis / length[:, None]
        points[hit] = v[k]
        edges[hit] = np.stack([prev, k], axis=1)
        vertex[hit] = k
    return Contacts(points=np.ascontiguousarray(points), normals=np.ascontiguousarray(normals),
                    edges=edges, arc=s, vertex=vertex)


def grasp_pairs(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Every unordered pair of ``n`` contacts, ``i < j``, row-major.

    Returns
    -------
    i, j : (n (n - 1) / 2,) int64
    """
    i, j = np.triu_indices(int(n), k=1)
    return i.astype(np.int64), j.astype(np.int64)


def same_edge(edges: np.ndarray, i: np.ndarray, j: np.ndarray) -> np.ndarray:
    """(m,) bool: contacts ``i`` and ``j`` lie on one common edge (the vertex rule counts both edges).

    Parameters
    ----------
    edges : (n, 2) int64
      :attr:`Contacts.edges`.
    i, j : (m,) int
    """
    a, b = edges[i], edges[j]
    return ((a[:, :, None] == b[:, None, :]).any(axis=(1, 2)))


def on_edges(edges: np.ndarray, idx: np.ndarray, wanted) -> np.ndarray:
    """(m,) bool: contact ``idx`` lies on one of the edges ``wanted``."""
    wanted = np.asarray(list(wanted), dtype=np.int64)
    return np.isin(edges[idx], wanted).any(axis=1)
