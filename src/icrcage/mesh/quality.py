"""Numbers that describe a prepared mesh: size, closedness, triangle shape, extent.

They go into ``<object>.json`` beside the mesh so a reader can tell, without opening the mesh,
whether an object is closed and how close to equilateral its triangles are (the thesis
resampled every object to "relatively equilateral" triangles).
"""

from __future__ import annotations

import numpy as np

from icrcage.geometry.edges import edge_groups

__all__ = ["edge_lengths", "edge_ratio", "topology", "mesh_stats"]


def edge_lengths(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Lengths of the three edges of every triangle.

    Parameters
    ----------
    vertices : (v, 3) float64
    faces : (n, 3) int64

    Returns
    -------
    lengths : (n, 3) float64
      Edge k runs from corner k to corner k+1 (mod 3).
    """
    tri = vertices[faces]
    return np.linalg.norm(tri[:, [1, 2, 0]] - tri, axis=2)


def edge_ratio(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Longest over shortest edge of every triangle: 1 for equilateral, inf for degenerate.

    Returns
    -------
    ratio : (n,) float64
    """
    lengths = edge_lengths(vertices, faces)
    with np.errstate(divide="ignore", invalid="ignore"):
        return lengths.max(axis=1) / lengths.min(axis=1)


def topology(faces: np.ndarray) -> dict:
    """Edge-use counts of a triangle mesh.

    Parameters
    ----------
    faces : (n, 3) int64

    Returns
    -------
    dict
      ``edges``, ``boundary_edges`` (used by one face), ``nonmanifold_edges`` (more than two),
      ``winding_consistent`` (no directed edge used twice), ``closed`` (every edge used by
      exactly two faces), ``watertight`` (closed and consistently wound).
    """
    directed = faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    _, _, count = edge_groups(faces)
    n_directed_unique = len(np.unique(directed, axis=0)) if len(directed) else 0
    closed = bool(len(count) > 0 and (count == 2).all())
    consistent = n_directed_unique == len(directed)
    return {
        "edges": int(len(count)),
        "boundary_edges": int((count == 1).sum()),
        "nonmanifold_edges": int((count > 2).sum()),
        "winding_consistent": bool(consistent),
        "closed": closed,
        "watertight": bool(closed and consistent),
    }


def mesh_stats(vertices: np.ndarray, faces: np.ndarray) -> dict:
    """Everything ``<object>.json`` says about the mesh itself.

    Parameters
    ----------
    vertices : (v, 3) float64
    faces : (n, 3) int64

    Returns
    -------
    dict
      ``triangles``, ``vertices``, ``watertight`` and the rest of ``topology``, ``euler_number``,
      ``edge_ratio`` {min, q05, q50, q95, max}, ``edge_length`` {min, mean, max}, ``area``,
      ``volume`` (signed, only meaningful when watertight, else None), ``bbox`` {min, max,
      extents} -- builtin types only, ready for json.
    """
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    topo = topology(faces)
    ratio = edge_ratio(vertices, faces)
    lengths = edge_lengths(vertices, faces)
    tri = vertices[faces]
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    area = 0.5 * np.linalg.norm(cross, axis=1).sum()
    volume = float(np.einsum("ij,ij->", tri[:, 0], cross) / 6.0) if topo["watertight"] else None
    q = np.quantile(ratio, [0.0, 0.05, 0.5, 0.95, 1.0])
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    return {
        "triangles": int(len(faces)),
        "vertices": int(len(vertices)),
        **topo,
        "euler_number": int(len(vertices) - topo["edges"] + len(faces)),
        "edge_ratio": dict(zip(["min", "q05", "q50", "q95", "max"], map(float, q))),
        "edge_length": {"min": float(lengths.min()), "mean": float(lengths.mean()),
                        "max": float(lengths.max())},
        "area": float(area),
        "volume": volume,
        "bbox": {"min": lo.tolist(), "max": hi.tolist(), "extents": (hi - lo).tolist()},
    }
