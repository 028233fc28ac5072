"""The undirected edges of a triangle mesh and the faces on each: one grouping for every stage.

Used by the mesh stage (edge counts in ``<object>.json``, non-manifold repair) and by the ICR
contact elements (adjacency of faces sharing an edge), so that all three see the same edges.
"""

from __future__ import annotations

import numpy as np


def edge_groups(faces) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Group the edges of ``faces`` regardless of direction.

    Parameters
    ----------
    faces : (n, 3) int
      Vertex indices of each triangle.

    Returns
    -------
    edges : (e, 2) int64
      The distinct undirected edges as (low, high) vertex pairs, in lexicographic order.
    edge_of : (3n,) int64
      The edge id of face edge ``3 f + k``: face f's edges (v0, v1), (v1, v2), (v2, v0).
    counts : (e,) int64
      How many face edges fall on each edge (2 on a closed manifold, 1 on a boundary).
    """
    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    face_edges = np.sort(faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    edges, edge_of, counts = np.unique(face_edges, axis=0, return_inverse=True,
                                       return_counts=True)
    return edges, edge_of.reshape(-1).astype(np.int64), counts.astype(np.int64)
