"""Surfaces from oriented point clouds (PLY/PCD with normals), by Open3D.

The thesis leaves point clouds from depth cameras to future work; here a cloud becomes a
triangle mesh (screened Poisson or ball pivoting) and then goes through the same cleaning and
remeshing as any mesh file. Normals are required: Poisson needs their sign to know outside from
inside, and estimating them would guess it.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path

import numpy as np

from icrcage.errors import UserError

__all__ = ["CLOUD_SUFFIXES", "read_point_cloud", "reconstruct_surface"]

log = logging.getLogger("icrcage.mesh")

#: point-cloud file suffixes (lower case, with the dot)
CLOUD_SUFFIXES = (".ply", ".pcd")


def _open3d():
    try:
        import open3d
    except ImportError as exc:
        raise UserError(
            "point-cloud reconstruction needs Open3D, which is not installed "
            f"(pip install open3d-cpu; on Debian also apt-get install libusb-1.0-0): {exc}"
        ) from None
    return open3d


def read_point_cloud(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    """Read points and their normals.

    Parameters
    ----------
    path : str or path
      ``.ply`` or ``.pcd`` with per-point normals.

    Returns
    -------
    points : (p, 3) float64
    normals : (p, 3) float64
      Unit length (Open3D normalizes them).

    Raises
    ------
    UserError
      ``"<path>: <reason>"`` for a missing, empty or unreadable file, a cloud without normals,
      fewer than 4 points, NaN/inf values.
    """
    p = Path(path)
    if not p.exists():
        raise UserError(f"{path}: no such file")
    if p.is_dir():
        raise UserError(f"{path}: is a folder, not a point-cloud file")
    if p.suffix.lower() not in CLOUD_SUFFIXES:
        raise UserError(f"{path}: unsupported point-cloud format {p.suffix!r} "
                        f"(expected one of {', '.join(CLOUD_SUFFIXES)})")
    if p.stat().st_size == 0:
        raise UserError(f"{path}: file is empty")
    o3d = _open3d()
    # Open3D reports bad files on stderr and returns an empty cloud rather than raising
    cloud = o3d.io.read_point_cloud(str(p), remove_nan_points=False, remove_infinite_points=False)
    points = np.asarray(cloud.points, dtype=np.float64)
    if len(points) == 0:
        raise UserError(f"{path}: no points (unreadable or not a point cloud)")
    if not cloud.has_normals():
        raise UserError(f"{path}: the points have no normals (nx, ny, nz); they are required")
    normals = np.asarray(cloud.normals, dtype=np.float64)
    if not (np.isfinite(points).all() and np.isfinite(normals).all()):
        raise UserError(f"{path}: points or normals contain NaN or infinite values")
    if len(points) < 4:
        raise UserError(f"{path}: only {len(points)} points, too few for a surface")
    return points.copy(), normals.copy()


def reconstruct_surface(points: np.ndarray, normals: np.ndarray, *, method: str = "poisson",
                        depth: int = 8, density_quantile: float = 0.0,
                        radii: list[float] | None = None,
                        label: str = "cloud") -> tuple[np.ndarray, np.ndarray]:
    """Triangulate an oriented point cloud.

    Parameters
    ----------
    points : (p, 3) float64
    normals : (p, 3) float64
      Pointing out of the object.
    method : {"poisson", "ball_pivoting"}
      Screened Poisson gives a closed surface; ball pivoting interpolates the points and leaves
      holes where sampling is sparse.
    depth : int
      Poisson octree depth (about ``2**depth`` cells across the object).
    density_quantile : float
      Poisson only: drop vertices whose sample density is in this lowest quantile -- the
      surface Poisson invents far from any point. 0 keeps all, which keeps the surface closed.
    radii : list of float, optional
      Ball-pivoting radii; default 1, 2 and 4 times the mean nearest-neighbour distance.
    label : str
      Prefix of the log line.

    Returns
    -------
    vertices : (v, 3) float64
    faces : (n, 3) int64
    """
    o3d = _open3d()
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, np.float64)))
    cloud.normals = o3d.utility.Vector3dVector(np.asarray(normals, np.float64))
    if method == "poisson":
        # one thread: Open3D's parallel Poisson does not promise the same mesh on every run
        mesh, density = o3d.geometry.TriangleMesh.create_from_point_cloud_poisson(
            cloud, depth=int(depth), n_threads=1)
        if density_quantile > 0.0:
            density = np.asarray(density)
            mesh.remove_vertices_by_mask(density < np.quantile(density, density_quantile))
    elif method == "ball_pivoting":
        if radii is None:
            spacing = float(np.mean(cloud.compute_nearest_neighbor_distance()))
            radii = [spacing, 2.0 * spacing, 4.0 * spacing]
        mesh = o3d.geometry.TriangleMesh.create_from_point_cloud_ball_pivoting(
            cloud, o3d.utility.DoubleVector([float(r) for r in radii]))
    else:
        raise UserError(f"mesh.cloud.method: unknown method {method!r} "
                        "(expected poisson or ball_pivoting)")
    vertices = np.asarray(mesh.vertices, dtype=np.float64).copy()
    faces = np.asarray(mesh.triangles, dtype=np.int64).copy()
    log.info("%s: reconstructed %d points by %s: %d vertices, %d triangles", label,
             len(points), method, len(vertices), len(faces))
    return vertices, faces
