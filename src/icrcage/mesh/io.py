"""Reading any triangle mesh file, and writing prepared meshes without losing a bit.

``load_mesh`` is what every stage uses to read a mesh (PLY, OBJ, STL, OFF, GLB/GLTF): it returns
plain arrays in the file's face order, coordinates exactly as stored, and turns every way a file
can be wrong into one ``UserError("<file>: <reason>")``.

``write_ply`` writes binary PLY with ``double`` coordinates: trimesh's exporter writes float32,
which would move vertices by ~1e-8 relative, and ICR results change with that.
``atomic_write`` (from :mod:`icrcage.outputs`, re-exported here) gives the stage its "no partial
outputs" rule: write next to the target, then ``os.replace``.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np

from icrcage.errors import UserError
from icrcage.outputs import atomic_write

__all__ = ["MESH_SUFFIXES", "load_mesh", "check_mesh", "ply_bytes", "read_own_ply", "write_ply",
           "atomic_write"]

#: file suffixes ``load_mesh`` reads (lower case, with the dot)
MESH_SUFFIXES = (".ply", ".obj", ".stl", ".off", ".glb", ".gltf")


def _reason(exc: BaseException) -> str:
    """A library's exception as one short line."""
    text = re.sub(r"\s+", " ", str(exc)).strip()
    text = text if len(text) <= 200 else text[:197] + "..."
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def check_mesh(vertices, faces, name: str | os.PathLike = "mesh") -> tuple[np.ndarray, np.ndarray]:
    """Validate and convert mesh arrays; raise ``UserError(f"{name}: {reason}")`` if unusable.

    Parameters
    ----------
    vertices : (v, 3) array_like of float
    faces : (n, 3) array_like of int
    name : str or path
      What the message names.

    Returns
    -------
    vertices : (v, 3) float64
    faces : (n, 3) int64
    """
    v = np.asarray(vertices)
    f = np.asarray(faces)
    if v.ndim != 2 or v.shape[1] != 3 or len(v) == 0:
        raise UserError(f"{name}: no vertices")
    if f.size == 0:
        raise UserError(f"{name}: no triangles (a point cloud? list it under mesh.clouds)")
    if f.ndim != 2 or f.shape[1] != 3:
        raise UserError(f"{name}: faces are not triangles (shape {f.shape})")
    if not np.issubdtype(v.dtype, np.floating) and not np.issubdtype(v.dtype, np.integer):
        raise UserError(f"{name}: vertex coordinates are not numbers")
    v = v.astype(np.float64, copy=False)
    if not np.isfinite(v).all():
        bad = int((~np.isfinite(v).all(axis=1)).sum())
        raise UserError(f"{name}: {bad} vertices have NaN or infinite coordinates")
    if not np.issubdtype(f.dtype, np.integer):
        if not (np.isfinite(f).all() and (f == np.round(f)).all()):
            raise UserError(f"{name}: face indices are not integers")
    f = f.astype(np.int64, copy=False)
    if f.min() < 0 or f.max() >= len(v):
        raise UserError(
            f"{name}: face indices out of range (min {f.min()}, max {f.max()}, "
            f"{len(v)} vertices)")
    return np.ascontiguousarray(v), np.ascontiguousarray(f)


def _merge_exact(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    from icrcage.mesh.clean import merge_vertices

    vertices, faces, _ = merge_vertices(vertices, faces, 0.0)
    return vertices, faces


def load_mesh(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    """Read a triangle mesh file.

    Face order and coordinates are the file's. STL stores a triangle soup (three own corners per
    face); its exactly equal corners are merged, first occurrence first, so faces share vertices
    and edge adjacency exists. Scenes (GLB/GLTF) are flattened with their transforms applied.

    Parameters
    ----------
    path : str or path
      ``.ply``, ``.obj``, ``.stl``, ``.off``, ``.glb`` or ``.gltf``.

    Returns
    -------
    vertices : (v, 3) float64
    faces : (n, 3) int64

    Raises
    ------
    UserError
      ``"<path>: <reason>"``: missing, empty, unreadable or non-mesh file, a file without
      triangles, NaN/inf coordinates, face indices out of range.
    """
    p = Path(path)
    if not p.exists():
        raise UserError(f"{path}: no such file")
    if p.is_dir():
        raise UserError(f"{path}: is a folder, not a mesh file")
    suffix = p.suffix.lower()
    if suffix not in MESH_SUFFIXES:
        raise UserError(
            f"{path}: unsupported mesh format {suffix or '(no suffix)'!r} "
            f"(expected one of {', '.join(MESH_SUFFIXES)})")
    try:
        size = p.stat().st_size
        with open(p, "rb") as fh:
            fh.read(1)
    except OSError as exc:
        raise UserError(f"{path}: cannot read ({exc.strerror or _reason(exc)})") from None
    if size == 0:
        raise UserError(f"{path}: file is empty")
    if suffix == ".ply":
        own = read_own_ply(p)
        if own is not None:
            return check_mesh(*own, path)

    import trimesh

    kwargs = {"process": False}
    if suffix == ".obj":
        # keep the file's vertex and face order; UV seams would otherwise split vertices
        kwargs.update(maintain_order=True, skip_materials=True, group_material=False)
    try:
        loaded = trimesh.load(str(p), file_type=suffix[1:], **kwargs)
    except Exception as exc:  # trimesh raises anything from ValueError to struct.error
        raise UserError(f"{path}: not a readable {suffix[1:].upper()} mesh ({_reason(exc)})") from None

    if isinstance(loaded, trimesh.Scene):
        if len(loaded.geometry) == 0:
            raise UserError(f"{path}: no triangles found (not a {suffix[1:].upper()} mesh?)")
        meshes = [g for g in loaded.dump(concatenate=False) if isinstance(g, trimesh.Trimesh)]
        if not meshes:
            raise UserError(f"{path}: no triangles (a point cloud? list it under mesh.clouds)")
        offsets = np.cumsum([0] + [len(m.vertices) for m in meshes])
        vertices = np.concatenate([np.asarray(m.vertices, dtype=np.float64) for m in meshes])
        faces = np.concatenate([np.asarray(m.faces, dtype=np.int64) + o
                                for m, o in zip(meshes, offsets)])
    elif isinstance(loaded, trimesh.Trimesh):
        vertices, faces = loaded.vertices, loaded.faces
    elif isinstance(loaded, trimesh.PointCloud):
        raise UserError(f"{path}: no triangles (a point cloud? list it under mesh.clouds)")
    else:
        raise UserError(f"{path}: not a triangle mesh ({type(loaded).__name__})")

    vertices, faces = check_mesh(vertices, faces, path)
    if suffix == ".stl":
        vertices, faces = _merge_exact(vertices, faces)
    return vertices, faces


#: The header lines of :func:`ply_bytes` (comment lines aside), with and without face colours.
_OWN_PLY = ("ply", "format binary_little_endian 1.0", "element vertex {v}", "property double x",
            "property double y", "property double z", "element face {f}",
            "property list uchar int vertex_indices")
_OWN_PLY_RGB = ("property uchar red", "property uchar green", "property uchar blue")


def read_own_ply(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray] | None:
    """Read a PLY in exactly the layout :func:`ply_bytes` writes, with numpy alone; else None.

    The prepared meshes are such files, and every ICR job reads one: this skips importing trimesh
    (about 0.4 s, with scipy behind it). Any other header, a face that is not a triangle, or a size
    that does not match returns None, and :func:`load_mesh` reads the file with trimesh instead.

    Returns
    -------
    vertices : (v, 3) float64
    faces : (n, 3) int64
    """
    with open(path, "rb") as fh:
        head = fh.read(4096)
        end = head.find(b"end_header\n")
        if not head.startswith(b"ply\n") or end < 0:
            return None
        lines = [line for line in head[:end].decode("ascii", "replace").split("\n")
                 if line and not line.startswith("comment ")]
        try:
            v = int(lines[2].split()[-1])
            f = int(lines[6].split()[-1])
        except (IndexError, ValueError):
            return None
        expected = [line.format(v=v, f=f) for line in _OWN_PLY]
        if lines == expected:
            fields = [("n", "u1"), ("v", "<i4", (3,))]
        elif lines == expected + list(_OWN_PLY_RGB):
            fields = [("n", "u1"), ("v", "<i4", (3,)), ("rgb", "u1", (3,))]
        else:
            return None
        fh.seek(end + len(b"end_header\n"))
        data = fh.read()
    face_dtype = np.dtype(fields)
    if v < 0 or f < 0 or len(data) != 24 * v + face_dtype.itemsize * f:
        return None
    vertices = np.frombuffer(data, "<f8", count=3 * v).reshape(v, 3).astype(np.float64)
    rows = np.frombuffer(data, face_dtype, count=f, offset=24 * v)
    if not np.all(rows["n"] == 3):
        return None
    return vertices, rows["v"].astype(np.int64)


def ply_bytes(vertices: np.ndarray, faces: np.ndarray, comment: str | None = None,
              face_colors: np.ndarray | None = None) -> bytes:
    """Binary little-endian PLY with ``double x, y, z`` and ``int`` triangle indices.

    Parameters
    ----------
    vertices : (v, 3) float64
    faces : (n, 3) int64
      Must fit in int32 (PLY's ``int``).
    comment : str, optional
      One header comment line.
    face_colors : (n, 3) uint8, optional
      Per-face ``red, green, blue`` (viewers such as MeshLab show them).

    Returns
    -------
    bytes
    """
    vertices = np.ascontiguousarray(vertices, dtype="<f8")
    faces = np.asarray(faces)
    if len(faces) and (faces.min() < 0 or faces.max() >= min(len(vertices), 2**31)):
        raise ValueError("face indices out of range")
    header = ["ply", "format binary_little_endian 1.0"]
    if comment:
        header.append("comment " + " ".join(comment.split()))
    header += [f"element vertex {len(vertices)}", "property double x", "property double y",
               "property double z", f"element face {len(faces)}",
               "property list uchar int vertex_indices"]
    fields = [("n", "u1"), ("v", "<i4", (3,))]
    if face_colors is not None:
        header += ["property uchar red", "property uchar green", "property uchar blue"]
        fields.append(("rgb", "u1", (3,)))
    header.append("end_header")
    face_rows = np.empty(len(faces), dtype=fields)
    face_rows["n"] = 3
    face_rows["v"] = faces
    if face_colors is not None:
        face_rows["rgb"] = face_colors
    return ("\n".join(header) + "\n").encode("ascii") + vertices.tobytes() + face_rows.tobytes()


def write_ply(path: str | os.PathLike, vertices: np.ndarray, faces: np.ndarray,
              comment: str | None = None) -> None:
    """Write ``ply_bytes(vertices, faces, comment)`` to ``path`` atomically."""
    atomic_write(path, ply_bytes(vertices, faces, comment))
