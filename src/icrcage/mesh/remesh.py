"""Isotropic remeshing to a triangle count: the thesis's MeshLab "surface resampling".

MeshLab's isotropic explicit remeshing (through pymeshlab) takes a target edge length, not a
triangle count. An equilateral triangle of edge ``L`` has area ``sqrt(3)/4 L**2``, so ``n``
triangles tile an area ``A`` at ``L = sqrt(4 A / (sqrt(3) n))``. The filter's result misses that
count by a few percent, so we rescale ``L`` by ``sqrt(got / wanted)`` and run again from the same
input until the count lands within tolerance. Each pass starts from the same mesh and the filter
is deterministic, so the result is too. Where the count jumps with ``L`` (a cube's edges hold a
whole number of segments), the search bisects between the lengths known to give too many and
too few.
"""

from __future__ import annotations

import logging
import time

import numpy as np

from icrcage.errors import UserError

__all__ = ["edge_length_for", "isotropic_remesh"]

log = logging.getLogger("icrcage.mesh")


def edge_length_for(area: float, target_faces: int) -> float:
    """Edge length of ``target_faces`` equilateral triangles covering ``area``."""
    return float(np.sqrt(4.0 * area / (np.sqrt(3.0) * target_faces)))


def _pymeshlab():
    try:
        import pymeshlab
    except ImportError as exc:
        raise UserError(
            "remeshing needs pymeshlab, which is not installed "
            f"(pip install pymeshlab): {exc}") from None
    return pymeshlab


def _one_pass(pymeshlab, vertices, faces, length, iterations, feature_angle, max_surface_dist):
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=vertices, face_matrix=faces.astype(np.int32)))
    # pymeshlab renamed PureValue to AbsoluteValue in 2023.12; accept both
    absolute = getattr(pymeshlab, "PureValue", None) or pymeshlab.AbsoluteValue
    ms.meshing_isotropic_explicit_remeshing(
        iterations=int(iterations), adaptive=False, selectedonly=False,
        targetlen=absolute(length), featuredeg=float(feature_angle), checksurfdist=True,
        maxsurfdist=absolute(max_surface_dist), splitflag=True, collapseflag=True,
        swapflag=True, smoothflag=True, reprojectflag=True)
    m = ms.current_mesh()
    return (np.asarray(m.vertex_matrix(), dtype=np.float64),
            np.asarray(m.face_matrix(), dtype=np.int64))


def isotropic_remesh(vertices: np.ndarray, faces: np.ndarray, target_faces: int, *,
                     tolerance: float = 0.02, max_passes: int = 8, iterations: int = 10,
                     feature_angle: float = 30.0,
                     label: str = "mesh") -> tuple[np.ndarray, np.ndarray, dict]:
    """Remesh to near-equilateral triangles, about ``target_faces`` of them.

    A mesh far coarser than the target (a 12-triangle box) is first split by midpoints
    (trimesh) to about the target edge length, which leaves its surface unchanged and gives the
    remesher a start it can relax in a few iterations.

    Parameters
    ----------
    vertices : (v, 3) float64
    faces : (n, 3) int64
    target_faces : int
      Wanted triangle count.
    tolerance : float
      Stop when ``|count - target| <= tolerance * target``.
    max_passes : int
      At most this many remeshing runs; the closest count wins if none lands in tolerance.
    iterations : int
      MeshLab's iterations per run.
    feature_angle : float
      Degrees; sharper dihedral edges (a cube's) are kept as creases.
    label : str
      Prefix of the log lines.

    Returns
    -------
    vertices : (u, 3) float64
    faces : (m, 3) int64
    info : dict
      ``target_faces``, ``edge_length`` (of the chosen pass), ``passes`` (list of
      {edge_length, triangles, seconds}), ``within_tolerance`` (bool).
    """
    pymeshlab = _pymeshlab()
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    tri = vertices[faces]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]),
                                axis=1).sum()
    length = edge_length_for(area, target_faces)
    if len(faces) * 4 < target_faces:
        import trimesh

        vertices, faces = trimesh.remesh.subdivide_to_size(vertices, faces, max_edge=2.0 * length)
        vertices = np.asarray(vertices, dtype=np.float64)
        faces = np.asarray(faces, dtype=np.int64)
    # a quarter of the edge length lets vertices settle without leaving the surface visibly
    max_surface_dist = 0.25 * length

    passes, best = [], None
    too_short, too_long = 0.0, np.inf  # lengths known to give too many / too few triangles
    for k in range(max_passes):
        t = time.perf_counter()
        try:
            v, f = _one_pass(pymeshlab, vertices, faces, length, iterations, feature_angle,
                             max_surface_dist)
        except pymeshlab.PyMeshLabException as exc:
            raise UserError(f"{label}: remeshing failed ({exc})") from None
        seconds = time.perf_counter() - t
        passes.append({"edge_length": length, "triangles": int(len(f)), "seconds": seconds})
        log.info("%s: remesh pass %d: edge length %.6g -> %d triangles (target %d, %.2f s)",
                 label, k + 1, length, len(f), target_faces, seconds)
        miss = abs(len(f) - target_faces)
        if best is None or miss < best[0]:
            best = (miss, v, f, length)
        if miss <= tolerance * target_faces or len(f) == 0:
            break
        if len(f) > target_faces:
            too_short = max(too_short, length)
        else:
            too_long = min(too_long, length)
        length *= float(np.sqrt(len(f) / target_faces))
        if not too_short < length < too_long:
            # the count jumps with L where features quantize (a cube's edges hold a whole
            # number of segments): bisect the bracket instead of overshooting again
            length = float(np.sqrt(too_short * too_long))
    miss, v, f, length = best
    within = miss <= tolerance * target_faces
    if not within:
        log.warning("%s: remeshing got %d triangles, %.1f%% off the target %d", label, len(f),
                    100.0 * miss / target_faces, target_faces)
    return v, f, {"target_faces": int(target_faces), "edge_length": length, "passes": passes,
                  "within_tolerance": bool(within)}
