"""Cleaning repairs a hand-made dirty mesh back to the clean one, and counts each repair."""

from __future__ import annotations

import numpy as np
import pytest

from icrcage.mesh import clean
from icrcage.mesh.primitives import ico_sphere
from icrcage.mesh.quality import edge_ratio, mesh_stats, topology


def _outward(v, f):
    tri = v[f]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    return np.einsum("ij,ij->i", normal, tri.mean(axis=1)) > 0


def dirty_sphere():
    """Sphere S with every kind of damage, and the counts a correct cleaning reports."""
    v, f = ico_sphere(4)
    n = len(v)
    v = list(v)
    f = f.copy()

    # 5 duplicate vertices: copies of vertices 0..4, used by the first face that uses each
    for k in range(5):
        v.append(v[k].copy())
        face = np.flatnonzero((f == k).any(axis=1))[0]
        f[face][f[face] == k] = n + k
    # 5 faces wound the wrong way
    f[20:25] = f[20:25, ::-1]

    extra = []
    # a degenerate face repeating a vertex, and one on three collinear points of its own
    extra.append([7, 7, 8])
    base = len(v)
    v += [np.array([5.0, 5.0, 5.0]), np.array([6.0, 6.0, 6.0]), np.array([7.0, 7.0, 7.0])]
    extra.append([base, base + 1, base + 2])
    # a duplicate of face 10, wound the other way
    extra.append(list(f[10][::-1]))
    # a tiny tetrahedron far away: one small component of 4 faces
    base = len(v)
    tet = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float) * 0.01 + [3.0, 0, 0]
    v += list(tet)
    extra += [[base + 0, base + 2, base + 1], [base + 0, base + 1, base + 3],
              [base + 0, base + 3, base + 2], [base + 1, base + 2, base + 3]]
    # a small fin on the sphere edge (a, b): that edge then has three faces
    a, b = int(f[100, 0]), int(f[100, 1])
    base = len(v)
    v.append((v[a] + v[b]) / 2 * 1.001)
    extra.append([a, b, base])

    vertices = np.array(v, dtype=np.float64)
    faces = np.concatenate([f, np.array(extra, dtype=np.int64)])
    expected = {
        "merged_vertices": 5,
        "degenerate_faces": 2,
        "duplicate_faces": 1,
        "nonmanifold_edges": 1,
        "nonmanifold_faces": 1,
        "components_dropped": 1,
        "unreferenced_vertices": 3 + 4 + 1,
        "normals_flipped": 5,
    }
    return vertices, faces, expected


def test_dirty_mesh_repairs_counted_and_result_is_the_clean_sphere():
    v0, f0 = ico_sphere(4)
    v, f, expected = dirty_sphere()
    assert not topology(f)["watertight"]
    v2, f2, repairs = clean.clean_mesh(v, f, min_component_fraction=0.001)
    assert repairs == expected
    # vertices are never moved, and the survivors keep their order: the original sphere again
    assert v2.tobytes() == v0.tobytes()
    assert np.array_equal(f2, f0)
    assert mesh_stats(v2, f2)["watertight"]


def test_clean_mesh_is_identity_on_a_clean_mesh():
    v, f = ico_sphere(8)
    v2, f2, repairs = clean.clean_mesh(v, f)
    assert v2.tobytes() == v.tobytes() and np.array_equal(f2, f)
    assert not any(repairs.values())


def test_merge_vertices_exact_and_tolerance():
    v = np.array([[0.0, 0, 0], [1, 0, 0], [-0.0, 0, 0], [1 + 1e-12, 0, 0], [0, 1, 0]])
    f = np.array([[0, 1, 4], [2, 3, 4]])
    v2, f2, merged = clean.merge_vertices(v, f)
    assert merged == 1 and len(v2) == 4  # -0.0 equals 0.0; 1 + 1e-12 is another point
    assert np.array_equal(f2, [[0, 1, 3], [0, 2, 3]])
    assert v2.tobytes() == v[[0, 1, 3, 4]].tobytes()
    v3, f3, merged = clean.merge_vertices(v, f, tolerance=1e-9)
    assert merged == 2 and np.array_equal(f3, [[0, 1, 2], [0, 1, 2]])


def test_nonmanifold_keeps_two_largest():
    v = np.array([[0.0, 0, 0], [1, 0, 0], [0.5, 1, 0], [0.5, -1, 0], [0.5, 0, 0.1]])
    f = np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4]])  # the last one is the smallest fin
    f2, edges, dropped = clean.drop_nonmanifold_faces(v, f)
    assert (edges, dropped) == (1, 1) and np.array_equal(f2, f[:2])


def test_small_components_by_area_fraction():
    v, f = ico_sphere(4)
    far = v * 0.05 + [4.0, 0, 0]  # area 0.25 % of the big one
    vv = np.concatenate([v, far])
    ff = np.concatenate([f, f + len(v)])
    assert clean.drop_small_components(vv, ff, 0.001)[1] == 0
    kept, dropped = clean.drop_small_components(vv, ff, 0.01)
    assert dropped == 1 and np.array_equal(kept, f)
    assert clean.drop_small_components(vv, ff, 0.0)[1] == 0


def test_fix_normals_inside_out_closed_and_open():
    v, f = ico_sphere(8)
    fixed, flipped = clean.fix_normals(v, f[:, ::-1])
    assert flipped == len(f) and np.array_equal(fixed, f)
    # an open cap wound inward turns outward too (signed volume about its centroid)
    cap = f[v[f].mean(axis=1)[:, 2] > 0.3]
    rng = np.random.default_rng(0)
    scrambled = cap[:, ::-1].copy()
    some = rng.random(len(cap)) < 0.3
    scrambled[some] = scrambled[some][:, ::-1]
    fixed, flipped = clean.fix_normals(v, scrambled)
    assert _outward(v, fixed).all()
    assert flipped == int((~some).sum())
    assert topology(fixed)["winding_consistent"] and not topology(fixed)["closed"]


def test_fix_normals_per_component():
    v, f = ico_sphere(4)
    vv = np.concatenate([v, v + [3.0, 0, 0]])
    ff = np.concatenate([f, (f + len(v))[:, ::-1]])
    fixed, flipped = clean.fix_normals(vv, ff)
    assert flipped == len(f) and np.array_equal(fixed, np.concatenate([f, f + len(v)]))


def test_quality_stats_of_sphere():
    v, f = ico_sphere(4)
    s = mesh_stats(v, f)
    assert s["triangles"] == 320 and s["vertices"] == 162 and s["watertight"]
    assert s["euler_number"] == 2 and s["boundary_edges"] == 0
    er = s["edge_ratio"]
    assert 1.0 <= er["min"] <= er["q05"] <= er["q50"] <= er["q95"] <= er["max"] < 1.3
    assert er["max"] == pytest.approx(edge_ratio(v, f).max())
    assert s["area"] == pytest.approx(4 * np.pi, rel=0.03)
    assert s["volume"] == pytest.approx(4 / 3 * np.pi, rel=0.05)
    assert s["bbox"]["min"] == [-1.0, pytest.approx(-1.0, abs=0.02), -1.0]
    cap = f[v[f].mean(axis=1)[:, 2] > 0.3]
    open_stats = mesh_stats(v, cap)
    assert not open_stats["watertight"] and open_stats["boundary_edges"] > 0
    assert open_stats["volume"] is None
