"""Contact elements: the only input the ICR engine sees.

An element is a piece of the object's surface that a finger may touch: its extreme points (the
vertices of a triangle, or a single contact point), one outward normal, and its neighbours in an
adjacency graph. Three constructors build the same structure:

* :func:`from_mesh` -- triangles (k = 3 extreme points in d = 3), adjacency = triangles sharing an edge
  (every pair of faces on a non-manifold edge);
* :func:`from_contacts` -- contact points along a closed 2D boundary (k = 1, d = 2), a cycle graph;
* :func:`from_point_cloud` -- oriented points in 3D (k = 1, d = 3), a symmetric k-nearest-neighbour graph.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import UserError
from ..geometry.edges import edge_groups

#: A triangle whose doubled area is below this fraction of its longest edge squared has no usable
#: normal: it is counted as degenerate and never joins an ICR.
DEGENERATE_RELATIVE_AREA = 1e-12


@dataclass(frozen=True)
class Elements:
    """Contact elements with extreme points, normals and an adjacency graph.

    Attributes
    ----------
    points : (n, k, d) float64
      Extreme points of each element.
    normals : (n, d) float64
      Unit outward normal of each element (zeros where degenerate).
    indptr : (n + 1,) int64
      CSR row pointers of the adjacency graph (no self loops, symmetric).
    indices : (m,) int64
      CSR column indices, sorted within each row.
    degenerate : (n,) bool
      Elements without a usable normal (zero-area triangles); they never join an ICR.
    """

    points: np.ndarray
    normals: np.ndarray
    indptr: np.ndarray
    indices: np.ndarray
    degenerate: np.ndarray

    @property
    def n(self) -> int:
        """Number of elements."""
        return int(self.points.shape[0])

    @property
    def centres(self) -> np.ndarray:
        """(n, d) float64 centroids of the extreme points (the contact point of an element)."""
        return self.points.mean(axis=1)

    def neighbours(self, i: int) -> np.ndarray:
        """(deg,) int64 neighbours of element ``i``."""
        return self.indices[self.indptr[i] : self.indptr[i + 1]]


def _csr_from_pairs(n: int, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Symmetric CSR adjacency from undirected pairs ``(a, b)``, duplicates and self loops removed."""
    rows = np.concatenate([a, b]).astype(np.int64)
    cols = np.concatenate([b, a]).astype(np.int64)
    keep = rows != cols
    key = np.unique(rows[keep] * n + cols[keep])
    rows, cols = key // n, key % n
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.add.at(indptr, rows + 1, 1)
    return np.cumsum(indptr), cols.astype(np.int64)


def _make(points: np.ndarray, normals: np.ndarray, degenerate: np.ndarray, a, b) -> Elements:
    n = points.shape[0]
    indptr, indices = _csr_from_pairs(n, np.asarray(a), np.asarray(b))
    normals = np.where(degenerate[:, None], 0.0, normals)
    return Elements(
        points=np.ascontiguousarray(points, dtype=np.float64),
        normals=np.ascontiguousarray(normals, dtype=np.float64),
        indptr=indptr,
        indices=indices,
        degenerate=np.ascontiguousarray(degenerate, dtype=bool),
    )


def _check_finite(name: str, array: np.ndarray) -> None:
    bad = ~np.isfinite(array).all(axis=-1)
    if bad.any():
        raise UserError(f"{name} contain NaN or infinite values ({int(bad.sum())} rows)")


def face_adjacency_pairs(faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pairs of faces that share an edge; on a non-manifold edge every pair of its faces.

    trimesh's ``face_adjacency`` keeps only edges with exactly two faces, which would cut a
    non-manifold mesh apart, so the edge groups are formed here.

    Parameters
    ----------
    faces : (n, 3) int
      Vertex indices of each triangle.

    Returns
    -------
    a, b : (m,) int64
      Face index pairs with ``a < b``.
    """
    faces = np.asarray(faces, dtype=np.int64)
    n = faces.shape[0]
    owner = np.repeat(np.arange(n, dtype=np.int64), 3)
    _, edge_id, _ = edge_groups(faces)
    order = np.lexsort((owner, edge_id))
    edge_id, owner = edge_id[order], owner[order]
    starts = np.flatnonzero(np.r_[True, edge_id[1:] != edge_id[:-1]])
    counts = np.diff(np.r_[starts, edge_id.size])
    pairs_a, pairs_b = [], []
    # Edges are shared by few faces (2 on a manifold), so one vectorized pass per group size.
    for size in np.unique(counts[counts >= 2]):
        group = starts[counts == size][:, None] + np.arange(size)[None, :]
        members = owner[group]
        ia, ib = np.triu_indices(int(size), k=1)
        pairs_a.append(members[:, ia].ravel())
        pairs_b.append(members[:, ib].ravel())
    if not pairs_a:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    a, b = np.concatenate(pairs_a), np.concatenate(pairs_b)
    return np.minimum(a, b), np.maximum(a, b)


def from_mesh(vertices: np.ndarray, faces: np.ndarray) -> Elements:
    """Triangles of a mesh as contact elements, in the mesh's face order.

    Parameters
    ----------
    vertices : (v, 3) float
      Vertex coordinates (used as float64, never rounded).
    faces : (n, 3) int
      Vertex indices; the winding gives the normal direction (counter-clockwise = outward).

    Returns
    -------
    elements : Elements
      ``points`` (n, 3, 3), face normals, edge adjacency, zero-area faces marked degenerate.
    """
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    if vertices.ndim != 2 or vertices.shape[1] != 3 or faces.ndim != 2 or faces.shape[1] != 3:
        raise UserError("a mesh needs (v, 3) vertices and (n, 3) triangular faces")
    if faces.shape[0] == 0:
        raise UserError("the mesh has no faces")
    if faces.min() < 0 or faces.max() >= vertices.shape[0]:
        raise UserError("faces index vertices that do not exist")
    _check_finite("vertex coordinates", vertices)
    points = vertices[faces]
    e1 = points[:, 1] - points[:, 0]
    e2 = points[:, 2] - points[:, 0]
    cross = np.cross(e1, e2)
    norm = np.sqrt((cross * cross).sum(axis=1))
    longest2 = np.max(
        np.stack([(e1 * e1).sum(1), (e2 * e2).sum(1), ((e2 - e1) ** 2).sum(1)]), axis=0
    )
    degenerate = ~(norm > DEGENERATE_RELATIVE_AREA * longest2)
    normals = cross / np.where(degenerate, 1.0, norm)[:, None]
    a, b = face_adjacency_pairs(faces)
    return _make(points, normals, degenerate, a, b)


def from_contacts(points: np.ndarray, normals: np.ndarray) -> Elements:
    """Contact points along a closed 2D boundary, in boundary order, as elements on a cycle graph.

    Parameters
    ----------
    points : (n, 2) float
      Contact points, consecutive along the boundary.
    normals : (n, 2) float
      Outward normals (normalized here; zero vectors mark degenerate contacts).
    """
    points = np.asarray(points, dtype=np.float64)
    normals = np.asarray(normals, dtype=np.float64)
    if points.ndim != 2 or points.shape != normals.shape or points.shape[0] < 3:
        raise UserError("contacts need matching (n, 2) points and normals with n >= 3")
    _check_finite("contact points", points)
    _check_finite("contact normals", normals)
    n = points.shape[0]
    length = np.sqrt((normals * normals).sum(axis=1))
    degenerate = ~(length > 0)
    normals = normals / np.where(degenerate, 1.0, length)[:, None]
    i = np.arange(n)
    return _make(points[:, None, :], normals, degenerate, i, (i + 1) % n)


def from_point_cloud(points: np.ndarray, normals: np.ndarray, k: int = 8) -> Elements:
    """Oriented 3D points as elements on a symmetric k-nearest-neighbour graph.

    Parameters
    ----------
    points : (n, 3) float
      Sample positions.
    normals : (n, 3) float
      Outward normals (normalized here).
    k : int
      Neighbours per point; an edge joins i and j when either is among the other's k nearest.
    """
    from scipy.spatial import cKDTree

    points = np.asarray(points, dtype=np.float64)
    normals = np.asarray(normals, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3 or points.shape != normals.shape:
        raise UserError("a point cloud needs matching (n, 3) points and normals")
    if k < 1 or k >= points.shape[0]:
        raise UserError(f"k-NN graph needs 1 <= k < n, got k={k} for n={points.shape[0]}")
    _check_finite("point coordinates", points)
    _check_finite("point normals", normals)
    _, nn = cKDTree(points).query(points, k=k + 1)
    a = np.repeat(np.arange(points.shape[0]), k)
    b = nn[:, 1:].ravel()
    length = np.sqrt((normals * normals).sum(axis=1))
    degenerate = ~(length > 0)
    normals = normals / np.where(degenerate, 1.0, length)[:, None]
    return _make(points[:, None, :], normals, degenerate, a, b)
