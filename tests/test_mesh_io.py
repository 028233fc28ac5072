"""load_mesh reads every format exactly, names the file in every error; PLY writing is bit-exact float64."""

from __future__ import annotations

import os
import struct

import numpy as np
import pytest

from icrcage.errors import UserError
from icrcage.mesh.io import atomic_write, check_mesh, load_mesh, ply_bytes, write_ply
from icrcage.mesh.primitives import ico_sphere


def _awkward_vertices(n=200, seed=0):
    """Coordinates float32 cannot hold, plus -0.0, a subnormal and huge/tiny magnitudes."""
    rng = np.random.default_rng(seed)
    v = rng.normal(size=(n, 3)) * 10.0 ** rng.integers(-12, 12, size=(n, 3))
    v[0] = [-0.0, 5e-324, 1e300]
    v[1] = [np.nextafter(1.0, 2.0), 1.0 / 3.0, -np.pi]
    v[2] = [0.1, 0.2, 0.3]
    return v


def _faces(n_vertices, n_faces=300, seed=1):
    rng = np.random.default_rng(seed)
    return rng.integers(0, n_vertices, size=(n_faces, 3)).astype(np.int64)


def test_ply_float64_round_trip_bit_exact(tmp_path):
    v, f = _awkward_vertices(), _faces(200)
    path = tmp_path / "a.ply"
    write_ply(path, v, f, comment="test")
    v2, f2 = load_mesh(path)
    assert v2.dtype == np.float64 and f2.dtype == np.int64
    assert v2.tobytes() == v.tobytes()  # bit-identical, -0.0 and the subnormal included
    assert np.array_equal(f2, f)  # face order and indices as written


def test_ply_header_declares_double(tmp_path):
    v, f = ico_sphere(4)
    data = ply_bytes(v, f)
    header = data[: data.index(b"end_header\n")].decode()
    assert "format binary_little_endian 1.0" in header
    for axis in "xyz":
        assert f"property double {axis}" in header
    assert f"element vertex {len(v)}" in header and f"element face {len(f)}" in header
    body = data[data.index(b"end_header\n") + len(b"end_header\n"):]
    assert len(body) == 24 * len(v) + 13 * len(f)
    assert struct.unpack("<3d", body[:24]) == tuple(v[0])


def test_ply_round_trip_through_trimesh(tmp_path):
    trimesh = pytest.importorskip("trimesh")
    v, f = ico_sphere(8)
    path = tmp_path / "s.ply"
    write_ply(path, v, f)
    mesh = trimesh.load(path, process=False)
    assert mesh.vertices.tobytes() == v.tobytes() and np.array_equal(mesh.faces, f)


def test_obj_off_exact_text_and_face_order(tmp_path):
    v, f = _awkward_vertices(50, seed=3), _faces(50, 80, seed=4)
    with open(tmp_path / "m.obj", "w") as fh:
        fh.write("# with a texture coordinate, which must not split vertices\nvt 0 0\n")
        fh.writelines("v %r %r %r\n" % tuple(x) for x in v.tolist())
        fh.writelines("f %d/1 %d/1 %d/1\n" % tuple(x + 1) for x in f)
    with open(tmp_path / "m.off", "w") as fh:
        fh.write(f"OFF\n{len(v)} {len(f)} 0\n")
        fh.writelines("%r %r %r\n" % tuple(x) for x in v.tolist())
        fh.writelines("3 %d %d %d\n" % tuple(x) for x in f)
    for name in ("m.obj", "m.off"):
        v2, f2 = load_mesh(tmp_path / name)
        assert np.array_equal(v2, v), name
        assert np.array_equal(f2, f), name


def test_stl_corners_merged_exactly_in_face_order(tmp_path):
    trimesh = pytest.importorskip("trimesh")
    v, f = ico_sphere(4)
    v = v.astype(np.float32).astype(np.float64)  # what STL can hold
    path = tmp_path / "s.stl"
    trimesh.Trimesh(v, f, process=False).export(path)
    v2, f2 = load_mesh(path)
    assert f2.shape == f.shape and len(v2) == len(v)
    assert np.array_equal(v2[f2], v[f])  # same triangles, same order, same corners


def test_glb_scene(tmp_path):
    trimesh = pytest.importorskip("trimesh")
    v, f = ico_sphere(4)
    path = tmp_path / "s.glb"
    trimesh.Trimesh(v, f, process=False).export(path)
    v2, f2 = load_mesh(path)
    assert np.array_equal(f2, f)
    assert np.abs(v2 - v).max() < 1e-7  # glTF stores float32


NAN_PLY = """ply
format ascii 1.0
element vertex 3
property double x
property double y
property double z
element face 1
property list uchar int vertex_indices
end_header
0 0 0
1 nan 0
0 1 0
3 0 1 2
"""


def _bad_files(d):
    rng = np.random.default_rng(7)
    (d / "empty.stl").write_bytes(b"")
    (d / "random.stl").write_bytes(rng.bytes(1000))
    (d / "text.ply").write_text("this is not a ply file\njust text\n")
    (d / "nan.ply").write_text(NAN_PLY)
    (d / "nan.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 inf 0\nf 1 2 3\n")
    (d / "range.ply").write_text(NAN_PLY.replace("1 nan 0", "1 0 0").replace("3 0 1 2", "3 0 1 9"))
    (d / "points.ply").write_text(
        "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
        "property float z\nend_header\n0 0 0\n1 0 0\n0 1 0\n")
    (d / "garbage.off").write_text("garbage\n")
    (d / "garbage.glb").write_bytes(b"not a glb file")
    (d / "garbage.obj").write_text("nothing here\n")
    (d / "mesh.xyz").write_text("0 0 0\n")
    (d / "folder.ply").mkdir()
    return sorted(p.name for p in d.iterdir()) + ["missing.ply"]


def test_bad_inputs_raise_usererror_naming_the_file(tmp_path):
    for name in _bad_files(tmp_path):
        path = tmp_path / name
        with pytest.raises(UserError) as info:
            load_mesh(path)
        message = str(info.value)
        assert message.startswith(f"{path}: "), message
        assert "\n" not in message and len(message) < 400, message


@pytest.mark.parametrize("name,reason", [
    ("empty.stl", "file is empty"),
    ("nan.ply", "NaN"),
    ("nan.obj", "NaN or infinite"),
    ("range.ply", "out of range"),
    ("points.ply", "no triangles"),
    ("missing.ply", "no such file"),
    ("mesh.xyz", "unsupported mesh format"),
])
def test_bad_input_reasons(tmp_path, name, reason):
    _bad_files(tmp_path)
    with pytest.raises(UserError, match=reason):
        load_mesh(tmp_path / name)


def test_check_mesh():
    v, f = check_mesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]], "x")
    assert v.dtype == np.float64 and f.dtype == np.int64
    with pytest.raises(UserError, match="^x: face indices out of range"):
        check_mesh(v, [[0, 1, -1]], "x")
    with pytest.raises(UserError, match="^x: no triangles"):
        check_mesh(v, np.zeros((0, 3), int), "x")
    with pytest.raises(UserError, match="^x: faces are not triangles"):
        check_mesh(v, [[0, 1, 2, 0]], "x")


def test_atomic_write_replaces_whole_file(tmp_path):
    path = tmp_path / "sub" / "out.txt"
    atomic_write(path, "one")
    atomic_write(path, b"two")
    assert path.read_bytes() == b"two"
    assert sorted(os.listdir(path.parent)) == ["out.txt"]  # no temp left behind
    umask = os.umask(0)
    os.umask(umask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~umask
