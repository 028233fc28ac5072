"""Blender-style ico-spheres: counts, closedness, outward winding, exact radius, bit-reproducibility."""

from __future__ import annotations

import hashlib
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from icrcage.mesh.primitives import box, icosahedron, ico_sphere

SRC = str(Path(__file__).resolve().parents[1] / "src")
GRIDS = {4: 320, 8: 1280, 16: 5120, 32: 20480}


def _edge_counts(faces):
    edges = np.sort(faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    return np.unique(edges, axis=0, return_counts=True)[1]


def test_icosahedron_is_regular_and_outward():
    v, f = icosahedron()
    assert v.shape == (12, 3) and f.shape == (20, 3) and v.dtype == np.float64
    assert np.allclose(np.linalg.norm(v, axis=1), 1.0, atol=1e-15)
    tri = v[f]
    lengths = np.linalg.norm(tri[:, [1, 2, 0]] - tri, axis=2)
    assert np.ptp(lengths) < 1e-14
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    assert (np.einsum("ij,ij->i", normal, tri.mean(axis=1)) > 0).all()
    assert (_edge_counts(f) == 2).all() and len(_edge_counts(f)) == 30
    # Blender's orientation: a vertex on each pole
    assert v[0].tolist() == [0.0, 0.0, -1.0] and v[11].tolist() == [0.0, 0.0, 1.0]


@pytest.mark.parametrize("grid,triangles", sorted(GRIDS.items()))
def test_sphere_counts_closed_watertight_on_unit_sphere(grid, triangles):
    v, f = ico_sphere(grid)
    assert v.dtype == np.float64 and f.dtype == np.int64
    assert f.shape == (triangles, 3)
    assert v.shape == (triangles // 2 + 2, 3)  # Euler: V - E + F = 2 with E = 3F/2
    assert f.min() == 0 and f.max() == len(v) - 1

    # every edge shared by exactly two faces, and traversed once each way: watertight
    assert (_edge_counts(f) == 2).all()
    directed = f[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    assert len(np.unique(directed, axis=0)) == len(directed)

    r = np.sqrt((v * v).sum(axis=1))
    assert np.abs(r - 1.0).max() < 1e-15
    # no two vertices at the same place: edge points were made once, not merged by tolerance
    assert len(np.unique(v, axis=0)) == len(v)

    tri = v[f]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    assert (np.einsum("ij,ij->i", normal, tri.mean(axis=1)) > 0).all()
    # closed surface: signed volume positive and close to the ball's
    volume = np.einsum("ij,ij->", tri[:, 0], normal) / 6.0
    assert 0.95 * 4 / 3 * np.pi < volume < 4 / 3 * np.pi


def test_sphere_trimesh_agrees_watertight():
    trimesh = pytest.importorskip("trimesh")
    v, f = ico_sphere(8)
    mesh = trimesh.Trimesh(v, f, process=False)
    assert mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0
    assert mesh.euler_number == 2


def test_sphere_differs_from_recursive_icosphere():
    # Blender's one-step grid is not trimesh's recursive midpoint subdivision: compare the
    # (rotation-free) sorted triangle areas. One level (grid 2) is the same construction.
    trimesh = pytest.importorskip("trimesh")

    def areas(v, f):
        return np.sort(trimesh.Trimesh(v, f, process=False).area_faces)

    rec = trimesh.creation.icosphere(subdivisions=2)
    assert np.abs(areas(*ico_sphere(4)) - areas(rec.vertices, rec.faces)).max() > 1e-3
    rec = trimesh.creation.icosphere(subdivisions=1)
    assert np.allclose(areas(*ico_sphere(2)), areas(rec.vertices, rec.faces), atol=1e-15)


def test_sphere_bit_reproducible_within_and_across_processes():
    a = ico_sphere(16)
    b = ico_sphere(16)
    assert a[0].tobytes() == b[0].tobytes() and np.array_equal(a[1], b[1])
    code = ("import hashlib, sys; from icrcage.mesh.primitives import ico_sphere; "
            "v, f = ico_sphere(16); print(hashlib.sha256(v.tobytes()).hexdigest())")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env={"PYTHONPATH": SRC, "PATH": ""}).stdout.strip()
    assert out == hashlib.sha256(a[0].tobytes()).hexdigest()


# sha256 of the vertex and face bytes: a change here changes every sphere result downstream
PINNED = {
    4: ("a63232ecc90eba36c36ecc15daee448c8537bf6ce4cfe3e1dbcceb67f9bf5582",
        "dd09e847dee970dcd32df5a0cab84155a770b9206e7d231c2c9f1ff2ca8c6005"),
    32: ("945ae4f77199b8d765a999fbff2ddcd4a8c33bb7606e4f08ce2a25832c5e6725",
         "828995743f17d89fc8a838b398b0c50e388daddea5e7e04ed51d99c9aa422b1c"),
}


@pytest.mark.parametrize("grid", sorted(PINNED))
def test_sphere_pinned_bytes(grid):
    v, f = ico_sphere(grid)
    assert hashlib.sha256(v.tobytes()).hexdigest() == PINNED[grid][0]
    assert hashlib.sha256(f.tobytes()).hexdigest() == PINNED[grid][1]


def test_shared_edge_points_identical_from_both_faces():
    # the same lattice point computed from either neighbouring face would be the same vertex
    v, f = ico_sphere(8)
    corners, ico_faces = icosahedron()
    # points on the icosahedron edge (0, 1): exactly 7 of them, all at distinct positions
    a, b = corners[0], corners[1]
    t = np.arange(1, 8)[:, None]
    expected = ((8 - t) * a + t * b) / 8
    expected /= np.sqrt((expected * expected).sum(axis=1))[:, None]
    for p in expected:
        assert (np.all(v == p, axis=1)).sum() == 1


def test_radius_and_bad_grid():
    v, _ = ico_sphere(4, radius=2.5)
    assert np.allclose(np.linalg.norm(v, axis=1), 2.5, rtol=0, atol=1e-14)
    with pytest.raises(ValueError):
        ico_sphere(0)
    with pytest.raises(ValueError):
        ico_sphere(2.5)


def test_box():
    v, f = box(2.0)
    assert v.dtype == np.float64 and f.shape == (12, 3)
    assert np.array_equal(v.min(axis=0), [-1, -1, -1]) and np.array_equal(v.max(axis=0), [1, 1, 1])
    tri = v[f]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    assert (np.einsum("ij,ij->i", normal, tri.mean(axis=1)) > 0).all()
