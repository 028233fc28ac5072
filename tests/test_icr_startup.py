"""What an ICR job does before its work: the prepared PLY is read without trimesh (same arrays),
and any other PLY still goes through trimesh."""

import subprocess
import sys

import numpy as np
import pytest
import trimesh

from icrcage.errors import UserError
from icrcage.mesh.io import load_mesh, ply_bytes, read_own_ply, write_ply
from icrcage.mesh.primitives import ico_sphere


@pytest.mark.parametrize("comment,colours", [(None, False), ("best ICR h=1", True),
                                             ("a comment", False)])
def test_own_ply_reads_as_trimesh_does(tmp_path, comment, colours):
    vertices, faces = ico_sphere(4)
    vertices = vertices + 1e-9 * np.arange(vertices.size).reshape(vertices.shape)  # all 53 bits
    colour = np.full((len(faces), 3), 7, np.uint8) if colours else None
    path = tmp_path / "m.ply"
    path.write_bytes(ply_bytes(vertices, faces, comment, face_colors=colour))
    own = read_own_ply(path)
    assert own is not None
    ref = trimesh.load(str(path), process=False)
    assert np.array_equal(own[0], ref.vertices) and np.array_equal(own[1], ref.faces)
    assert own[0].dtype == np.float64 and own[1].dtype == np.int64
    v, f = load_mesh(path)
    assert np.array_equal(v, vertices) and np.array_equal(f, faces)


def test_other_plys_go_through_trimesh(tmp_path):
    vertices, faces = ico_sphere(4)
    mesh = trimesh.Trimesh(vertices, faces, process=False)
    ascii_ply = tmp_path / "ascii.ply"
    ascii_ply.write_bytes(trimesh.exchange.ply.export_ply(mesh, encoding="ascii"))
    float_ply = tmp_path / "float.ply"
    float_ply.write_bytes(trimesh.exchange.ply.export_ply(mesh))  # float32 coordinates
    for path in (ascii_ply, float_ply):
        assert read_own_ply(path) is None
        v, f = load_mesh(path)
        assert np.array_equal(f, faces) and np.allclose(v, vertices, atol=1e-6)


def test_a_truncated_own_ply_is_a_user_error(tmp_path):
    path = tmp_path / "cut.ply"
    write_ply(path, *ico_sphere(4))
    path.write_bytes(path.read_bytes()[:-10])
    assert read_own_ply(path) is None
    with pytest.raises(UserError, match=str(path)):
        load_mesh(path)


def test_an_icr_job_does_not_import_trimesh(tmp_path):
    mesh = tmp_path / "s.ply"
    write_ply(mesh, *ico_sphere(4))
    code = ("import sys; from icrcage.icr.cli import run; "
            f"run({str(mesh)!r}, 20.0, 'cpu', 1, {str(tmp_path / 'out')!r}, 1, track=False); "
            "print('trimesh' in sys.modules)")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "False"
    assert (tmp_path / "out" / "summary.json").exists()
