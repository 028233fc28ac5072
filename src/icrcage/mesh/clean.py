"""Mesh repair before remeshing: the "artifact removal" the thesis did in MeshLab.

Each step is a function of ``(vertices, faces)`` that returns the repaired arrays and how many
things it changed, so the stage can report exactly what was repaired. ``clean_mesh`` runs them in
order. No step moves a vertex: coordinates that survive are bit-identical to the input's, and a
mesh that needs no repair (a generated sphere) comes out unchanged, faces in the same order.

Face adjacency and connected components come from trimesh.
"""

from __future__ import annotations

import logging

import numpy as np

from icrcage.geometry.edges import edge_groups

__all__ = [
    "merge_vertices",
    "drop_degenerate_faces",
    "drop_duplicate_faces",
    "drop_nonmanifold_faces",
    "drop_small_components",
    "drop_unreferenced_vertices",
    "fix_normals",
    "clean_mesh",
]

log = logging.getLogger("icrcage.mesh")


def merge_vertices(vertices: np.ndarray, faces: np.ndarray,
                   tolerance: float = 0.0) -> tuple[np.ndarray, np.ndarray, int]:
    """Merge vertices with equal coordinates (or within ``tolerance`` per axis, on a grid).

    The first occurrence of each group is kept, and kept vertices stay in their original order,
    so merging a mesh without duplicates is the identity.

    Parameters
    ----------
    vertices : (v, 3) float64
    faces : (n, 3) int64
    tolerance : float
      0 merges only exactly equal coordinates (-0.0 equals 0.0). A positive value snaps
      coordinates to a grid of that spacing to compare them; coordinates are not moved.

    Returns
    -------
    vertices : (u, 3) float64
    faces : (n, 3) int64
      Re-indexed.
    merged : int
      ``v - u``.
    """
    if len(vertices) == 0:
        return vertices, faces, 0
    # adding 0.0 turns -0.0 into 0.0 so the two compare equal as bytes
    key = vertices + 0.0 if tolerance <= 0.0 else np.round(vertices / tolerance)
    _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    inverse = inverse.reshape(-1)
    # renumber groups by their first occurrence to keep the original order
    order = np.argsort(first, kind="stable")
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    keep = first[order]
    return vertices[keep], rank[inverse][faces], len(vertices) - len(keep)


def _triangle_cross(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    tri = vertices[faces]
    return np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])


def drop_degenerate_faces(vertices: np.ndarray,
                          faces: np.ndarray) -> tuple[np.ndarray, int]:
    """Drop faces that repeat a vertex or have exactly zero area.

    Returns
    -------
    faces : (m, 3) int64
    dropped : int
    """
    repeated = ((faces[:, 0] == faces[:, 1]) | (faces[:, 1] == faces[:, 2])
                | (faces[:, 2] == faces[:, 0]))
    flat = ~(_triangle_cross(vertices, faces) != 0.0).any(axis=1)
    bad = repeated | flat
    return faces[~bad], int(bad.sum())


def drop_duplicate_faces(faces: np.ndarray) -> tuple[np.ndarray, int]:
    """Drop faces on the same three vertices as an earlier face, whatever their winding.

    Returns
    -------
    faces : (m, 3) int64
      The first face of each group, in the original order.
    dropped : int
    """
    if len(faces) == 0:
        return faces, 0
    _, first = np.unique(np.sort(faces, axis=1), axis=0, return_index=True)
    keep = np.sort(first)
    return faces[keep], len(faces) - len(keep)


def drop_nonmanifold_faces(vertices: np.ndarray,
                           faces: np.ndarray) -> tuple[np.ndarray, int, int]:
    """Make every edge shared by at most two faces, keeping the two largest faces on each.

    Dropping the smallest faces (MeshLab's "repair non-manifold edges by removing faces") keeps
    the main surface and removes fins and slivers hanging off it.

    Returns
    -------
    faces : (m, 3) int64
    edges : int
      Non-manifold edges found (edges of more than two faces).
    dropped : int
      Faces removed.
    """
    if len(faces) == 0:
        return faces, 0, 0
    _, edge_of, count = edge_groups(faces)
    bad_edge = count > 2
    n_bad = int(bad_edge.sum())
    if n_bad == 0:
        return faces, 0, 0
    face_of = np.repeat(np.arange(len(faces)), 3)
    sel = bad_edge[edge_of]
    e, f = edge_of[sel], face_of[sel]
    area = np.linalg.norm(_triangle_cross(vertices, faces), axis=1)
    # per bad edge, faces by decreasing area (ties: lower index first); rank >= 2 goes
    order = np.lexsort((f, -area[f], e))
    e, f = e[order], f[order]
    start = np.r_[0, np.flatnonzero(np.diff(e)) + 1]
    rank = np.arange(len(e)) - np.repeat(start, np.diff(np.r_[start, len(e)]))
    drop = np.zeros(len(faces), dtype=bool)
    drop[f[rank >= 2]] = True
    return faces[~drop], n_bad, int(drop.sum())


def _face_components(faces: np.ndarray) -> np.ndarray:
    """(n,) int64 component label of each face; faces sharing an edge are connected."""
    import trimesh

    adjacency = trimesh.graph.face_adjacency(faces=faces)
    return np.asarray(
        trimesh.graph.connected_component_labels(adjacency, node_count=len(faces)),
        dtype=np.int64)


def drop_small_components(vertices: np.ndarray, faces: np.ndarray,
                          min_fraction: float) -> tuple[np.ndarray, int]:
    """Drop connected pieces whose area is below ``min_fraction`` of the whole area.

    Returns
    -------
    faces : (m, 3) int64
    dropped : int
      Components removed.
    """
    if len(faces) == 0 or min_fraction <= 0.0:
        return faces, 0
    labels = _face_components(faces)
    area = np.linalg.norm(_triangle_cross(vertices, faces), axis=1)
    part = np.bincount(labels, weights=area)
    small = part < min_fraction * part.sum()
    return faces[~small[labels]], int(small.sum())


def drop_unreferenced_vertices(vertices: np.ndarray,
                               faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """Remove vertices no face uses, keeping the order of the others.

    Returns
    -------
    vertices : (u, 3) float64
    faces : (n, 3) int64
    removed : int
    """
    used = np.zeros(len(vertices), dtype=bool)
    used[faces.reshape(-1)] = True
    if used.all():
        return vertices, faces, 0
    new_index = np.cumsum(used) - 1
    return vertices[used], new_index[faces], int((~used).sum())


def fix_normals(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, int]:
    """Wind every face consistently with its neighbours, and each piece outward.

    Orientation propagates from the lowest-index face of each connected piece along a
    breadth-first tree of shared edges; the piece is then reversed where its signed volume
    (about its own centroid, so open pieces get a sensible answer too) is negative.

    Returns
    -------
    faces : (n, 3) int64
      Reversed faces are ``[c, b, a]`` for ``[a, b, c]``.
    flipped : int
      Faces whose winding differs from the input's.
    """
    import scipy.sparse
    import scipy.sparse.csgraph
    import trimesh

    n = len(faces)
    if n == 0:
        return faces, 0
    pairs, shared = trimesh.graph.face_adjacency(faces=faces, return_edges=True)
    # a shared edge (u, v) is consistent when exactly one of the two faces runs u -> v
    def runs(face_index):
        f = faces[face_index]
        u, v = shared[:, 0:1], shared[:, 1:2]
        return ((f == u) & (np.roll(f, -1, axis=1) == v)).any(axis=1)

    inconsistent = runs(pairs[:, 0]) == runs(pairs[:, 1])
    lo, hi = pairs.min(axis=1), pairs.max(axis=1)
    pair_key = lo * n + hi
    by_key = np.argsort(pair_key)
    graph = scipy.sparse.coo_matrix(
        (np.ones(len(pairs), dtype=np.int8), (lo, hi)), shape=(n, n)).tocsr()
    n_comp, labels = scipy.sparse.csgraph.connected_components(graph, directed=False)
    flip = np.zeros(n, dtype=bool)
    for root in np.unique(labels, return_index=True)[1]:
        order, pred = scipy.sparse.csgraph.breadth_first_order(
            graph, int(root), directed=False, return_predecessors=True)
        child = order[1:]
        parent = pred[child]
        key = np.minimum(child, parent) * n + np.maximum(child, parent)
        inc = inconsistent[by_key[np.searchsorted(pair_key, key, sorter=by_key)]].tolist()
        # in BFS order each face's parent is settled before the face
        state = dict.fromkeys([int(root)], False)
        for c, p, x in zip(child.tolist(), parent.tolist(), inc):
            state[c] = state[p] ^ x
        flip[list(state)] = list(state.values())
    oriented = faces.copy()
    oriented[flip] = oriented[flip][:, ::-1]

    tri = vertices[oriented]
    centroid = np.zeros((n_comp, 3))
    np.add.at(centroid, labels, tri.mean(axis=1))
    centroid /= np.bincount(labels, minlength=n_comp)[:, None]
    rel = tri - centroid[labels][:, None, :]
    signed = np.einsum("ij,ij->i", rel[:, 0], np.cross(rel[:, 1], rel[:, 2]))
    inward = np.bincount(labels, weights=signed, minlength=n_comp) < 0.0
    flip ^= inward[labels]
    out = faces.copy()
    out[flip] = out[flip][:, ::-1]
    return out, int(flip.sum())


def clean_mesh(vertices: np.ndarray, faces: np.ndarray, *, merge_tolerance: float = 0.0,
               min_component_fraction: float = 0.001,
               label: str = "mesh") -> tuple[np.ndarray, np.ndarray, dict]:
    """Run every repair step, in order, and count what each changed.

    Parameters
    ----------
    vertices : (v, 3) float64
    faces : (n, 3) int64
    merge_tolerance : float
      See ``merge_vertices``.
    min_component_fraction : float
      See ``drop_small_components``.
    label : str
      Prefix of the log line.

    Returns
    -------
    vertices : (u, 3) float64
    faces : (m, 3) int64
    repairs : dict
      ``merged_vertices``, ``degenerate_faces``, ``duplicate_faces``, ``nonmanifold_edges``,
      ``nonmanifold_faces``, ``components_dropped``, ``unreferenced_vertices``,
      ``normals_flipped`` (all int).
    """
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    repairs = {}
    vertices, faces, repairs["merged_vertices"] = merge_vertices(vertices, faces, merge_tolerance)
    faces, repairs["degenerate_faces"] = drop_degenerate_faces(vertices, faces)
    faces, repairs["duplicate_faces"] = drop_duplicate_faces(faces)
    faces, repairs["nonmanifold_edges"], repairs["nonmanifold_faces"] = drop_nonmanifold_faces(
        vertices, faces)
    faces, repairs["components_dropped"] = drop_small_components(
        vertices, faces, min_component_fraction)
    vertices, faces, repairs["unreferenced_vertices"] = drop_unreferenced_vertices(
        vertices, faces)
    faces, repairs["normals_flipped"] = fix_normals(vertices, faces)
    done = ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in repairs.items() if v) or "nothing"
    log.info("%s: cleaned (%s repaired): %d vertices, %d triangles", label, done,
             len(vertices), len(faces))
    return vertices, faces, repairs
