"""Oriented point clouds become closed surfaces (Open3D), and bad clouds are one-line errors."""

from __future__ import annotations

import numpy as np
import pytest

o3d = pytest.importorskip("open3d")

from icrcage.errors import UserError  # noqa: E402
from icrcage.mesh.clean import clean_mesh  # noqa: E402
from icrcage.mesh.quality import mesh_stats  # noqa: E402
from icrcage.mesh.reconstruct import read_point_cloud, reconstruct_surface  # noqa: E402


def fibonacci_sphere(n):
    """(n, 3) evenly spread unit vectors: points of the unit sphere and their outward normals."""
    i = np.arange(n) + 0.5
    polar = np.arccos(1.0 - 2.0 * i / n)
    azimuth = np.pi * (1.0 + 5.0 ** 0.5) * i
    return np.c_[np.cos(azimuth) * np.sin(polar), np.sin(azimuth) * np.sin(polar), np.cos(polar)]


def write_cloud(path, points, normals=None):
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    if normals is not None:
        cloud.normals = o3d.utility.Vector3dVector(normals)
    assert o3d.io.write_point_cloud(str(path), cloud)
    return path


@pytest.fixture(scope="module")
def sphere_cloud(tmp_path_factory):
    p = fibonacci_sphere(2000)
    return write_cloud(tmp_path_factory.mktemp("cloud") / "ball.ply", p, p)


def test_read_point_cloud_ply_and_pcd(sphere_cloud, tmp_path):
    points, normals = read_point_cloud(sphere_cloud)
    assert points.shape == normals.shape == (2000, 3) and points.dtype == np.float64
    assert np.array_equal(points, fibonacci_sphere(2000))
    pcd = write_cloud(tmp_path / "ball.pcd", points, normals)
    p2, n2 = read_point_cloud(pcd)
    assert np.abs(p2 - points).max() < 1e-6  # Open3D writes PCD as float32


@pytest.mark.parametrize("method", ["poisson", "ball_pivoting"])
def test_sphere_reconstruction_is_closed_ish(sphere_cloud, method):
    points, normals = read_point_cloud(sphere_cloud)
    v, f = reconstruct_surface(points, normals, method=method, depth=6)
    v, f, _ = clean_mesh(v, f)
    stats = mesh_stats(v, f)
    assert stats["triangles"] > 1000
    assert stats["boundary_edges"] <= 0.01 * stats["edges"]
    if method == "poisson":
        assert stats["watertight"] and stats["volume"] > 0
    r = np.linalg.norm(v, axis=1)
    assert np.abs(r - 1.0).max() < 0.05
    assert stats["area"] == pytest.approx(4 * np.pi, rel=0.05)


def test_reconstruction_deterministic(sphere_cloud):
    points, normals = read_point_cloud(sphere_cloud)
    a = reconstruct_surface(points, normals, depth=6)
    b = reconstruct_surface(points, normals, depth=6)
    assert a[0].tobytes() == b[0].tobytes() and np.array_equal(a[1], b[1])


def test_bad_clouds(tmp_path):
    p = fibonacci_sphere(100)
    no_normals = write_cloud(tmp_path / "bare.ply", p)
    (tmp_path / "empty.pcd").write_bytes(b"")
    (tmp_path / "text.ply").write_text("not a point cloud\n")
    cases = {no_normals: "no normals", tmp_path / "empty.pcd": "file is empty",
             tmp_path / "text.ply": "no points", tmp_path / "missing.ply": "no such file",
             tmp_path / "x.xyz": "unsupported"}
    (tmp_path / "x.xyz").write_text("0 0 0\n")
    for path, reason in cases.items():
        with pytest.raises(UserError, match=reason) as info:
            read_point_cloud(path)
        assert str(info.value).startswith(f"{path}: ")
    with pytest.raises(UserError, match="unknown method"):
        reconstruct_surface(p, p, method="marching")
