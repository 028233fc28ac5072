"""icrcage.geometry.edges.edge_groups: the one edge grouping of the mesh and ICR stages."""

import numpy as np

from icrcage.geometry.edges import edge_groups


def _by_hand(faces):
    """Undirected edge -> list of face-edge slots (3 f + k), by a plain dictionary."""
    groups = {}
    for f, face in enumerate(faces.tolist()):
        for k, (u, v) in enumerate(((face[0], face[1]), (face[1], face[2]), (face[2], face[0]))):
            groups.setdefault((min(u, v), max(u, v)), []).append(3 * f + k)
    return groups


def test_groups_match_a_plain_dictionary_on_a_non_manifold_mesh():
    # a tetrahedron (closed) plus a fin on edge (0, 1) and a loose triangle sharing nothing
    faces = np.array([[0, 1, 2], [0, 3, 1], [1, 3, 2], [0, 2, 3], [1, 0, 4], [5, 6, 7]])
    edges, edge_of, counts = edge_groups(faces)
    assert edges.dtype == edge_of.dtype == counts.dtype == np.int64
    assert edges.shape == (len(_by_hand(faces)), 2) and edge_of.shape == (18,)
    assert (np.diff(edges[:, 0] * 100 + edges[:, 1]) > 0).all()  # sorted, distinct
    got = {tuple(e): sorted(np.flatnonzero(edge_of == i).tolist()) for i, e in enumerate(edges)}
    assert got == _by_hand(faces)
    assert dict(zip(map(tuple, edges.tolist()), counts.tolist()))[(0, 1)] == 3
    assert counts.sum() == 18


def test_random_mesh_and_empty():
    rng = np.random.default_rng(3)
    faces = rng.integers(0, 12, size=(200, 3))
    edges, edge_of, counts = edge_groups(faces)
    hand = _by_hand(faces)
    assert {tuple(e): c for e, c in zip(edges.tolist(), counts.tolist())} == \
        {e: len(v) for e, v in hand.items()}
    assert (edges[edge_of] == np.sort(faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)).all()
    edges, edge_of, counts = edge_groups(np.zeros((0, 3), np.int64))
    assert edges.shape == (0, 2) and edge_of.shape == (0,) and counts.shape == (0,)
