"""prepare_object: float64 PLY + json stats per object, warnings for open meshes, nothing on errors."""

from __future__ import annotations

import json
import logging

import numpy as np
import pytest

from icrcage.errors import UserError
from icrcage.mesh.io import load_mesh, write_ply
from icrcage.mesh.prepare import prepare_object, run_mesh_stage
from icrcage.mesh.primitives import ico_sphere

JSON_KEYS = {"object", "source", "triangles", "vertices", "watertight", "edge_ratio", "area",
             "bbox", "repairs", "remesh", "timing_s", "input", "warnings"}
REPAIR_KEYS = {"merged_vertices", "degenerate_faces", "duplicate_faces", "nonmanifold_edges",
               "nonmanifold_faces", "components_dropped", "unreferenced_vertices",
               "normals_flipped"}


def test_sphere_written_as_built(tmp_path):
    stats = prepare_object("sphere_s", {}, tmp_path)
    v, f = load_mesh(tmp_path / "sphere_s.ply")
    v0, f0 = ico_sphere(4)
    assert v.tobytes() == v0.tobytes() and np.array_equal(f, f0)  # not remeshed, not moved
    on_disk = json.loads((tmp_path / "sphere_s.json").read_text())
    assert on_disk == json.loads(json.dumps(stats))
    assert JSON_KEYS <= set(on_disk)
    assert on_disk["triangles"] == 320 and on_disk["watertight"] is True
    assert on_disk["remesh"] is None and on_disk["source"]["kind"] == "icosphere"
    assert set(on_disk["repairs"]) == REPAIR_KEYS and not any(on_disk["repairs"].values())
    assert set(on_disk["edge_ratio"]) == {"min", "q05", "q50", "q95", "max"}
    assert set(on_disk["bbox"]) == {"min", "max", "extents"}
    assert {"load", "clean", "total"} <= set(on_disk["timing_s"])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sphere_s.json", "sphere_s.ply"]


def test_user_file_repaired_and_remeshed(tmp_path):
    pytest.importorskip("pymeshlab")
    scans = tmp_path / "scans"
    v, f = ico_sphere(8)
    f = f.copy()
    f[:10] = f[:10, ::-1]  # some faces wound inward
    write_ply(scans / "ball.ply", v * 0.05, f)
    cfg = {"objects": {}, "folders": [str(scans)], "target_faces": 800}
    out = tmp_path / "out"
    stats = prepare_object("ball", cfg, out)
    assert stats["repairs"]["normals_flipped"] == 10
    assert abs(stats["triangles"] - 800) <= 0.05 * 800 and stats["watertight"]
    assert stats["remesh"]["target_faces"] == 800 and stats["source"]["path"] == str(scans / "ball.ply")
    v2, f2 = load_mesh(out / "ball.ply")
    assert len(f2) == stats["triangles"] and v2.dtype == np.float64


def test_open_mesh_goes_on_with_warning(tmp_path, caplog):
    v, f = ico_sphere(8)
    cap = f[v[f].mean(axis=1)[:, 2] > 0.0]
    write_ply(tmp_path / "in" / "bowl.ply", v, cap)
    cfg = {"objects": {"bowl": {"source": "file", "path": str(tmp_path / "in" / "bowl.ply"),
                                "remesh": False}}}
    with caplog.at_level(logging.WARNING, logger="icrcage.mesh"):
        stats = prepare_object("bowl", cfg, tmp_path / "out")
    assert stats["watertight"] is False and stats["boundary_edges"] > 0
    assert json.loads((tmp_path / "out" / "bowl.json").read_text())["watertight"] is False
    assert any("open" in r.getMessage() and r.levelno == logging.WARNING for r in caplog.records)
    assert stats["warnings"]


def test_bad_file_writes_nothing(tmp_path):
    (tmp_path / "in").mkdir()
    (tmp_path / "in" / "broken.stl").write_bytes(b"")
    cfg = {"objects": {}, "folders": [str(tmp_path / "in")]}
    out = tmp_path / "out"
    with pytest.raises(UserError, match=r"broken\.stl: file is empty"):
        prepare_object("broken", cfg, out)
    assert not out.exists() or not any(out.iterdir())


def test_run_mesh_stage_keeps_going(tmp_path):
    (tmp_path / "in").mkdir()
    (tmp_path / "in" / "broken.ply").write_text("not a mesh\n")
    cfg = {"objects": {"sphere_s": {"source": "icosphere", "grid": 4}},
           "folders": [str(tmp_path / "in")]}
    done, failed = run_mesh_stage(cfg, tmp_path / "out")
    assert list(done) == ["sphere_s"] and list(failed) == ["broken"]
    assert str(failed["broken"]).startswith(str(tmp_path / "in" / "broken.ply") + ": ")
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["sphere_s.json",
                                                                    "sphere_s.ply"]
    with pytest.raises(UserError, match="unknown object"):
        run_mesh_stage(cfg, tmp_path / "out", ["nope"])


def test_point_cloud_object(tmp_path):
    o3d = pytest.importorskip("open3d")
    pytest.importorskip("pymeshlab")
    n = 1500
    i = np.arange(n) + 0.5
    polar, azimuth = np.arccos(1 - 2 * i / n), np.pi * (1 + 5 ** 0.5) * i
    p = np.c_[np.cos(azimuth) * np.sin(polar), np.sin(azimuth) * np.sin(polar), np.cos(polar)]
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(p))
    cloud.normals = o3d.utility.Vector3dVector(p)
    o3d.io.write_point_cloud(str(tmp_path / "scan.ply"), cloud)
    cfg = {"objects": {}, "clouds": [str(tmp_path / "scan.ply")], "target_faces": 600,
           "cloud": {"method": "poisson", "depth": 6}}
    stats = prepare_object("scan", cfg, tmp_path / "out")
    assert stats["source"]["kind"] == "cloud" and stats["source"]["points"] == n
    assert abs(stats["triangles"] - 600) <= 0.05 * 600
    assert stats["watertight"]


def test_bad_values(tmp_path):
    with pytest.raises(UserError, match="mesh.target_faces"):
        prepare_object("cube", {"target_faces": "lots"}, tmp_path)
    with pytest.raises(UserError, match="mesh.cloud: unknown keys"):
        (tmp_path / "c.ply").write_text("x")
        prepare_object("c", {"objects": {}, "clouds": [str(tmp_path / "c.ply")],
                             "cloud": {"colour": 1}}, tmp_path)
