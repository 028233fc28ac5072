"""Inputs too large for the machine: one line up front (ICR), progress lines (mesh stage)."""

import logging

import numpy as np

import pytest

from icrcage.cli import main as icrcage_main
from icrcage.icr import memory
from icrcage.mesh.io import write_ply
from icrcage.mesh.primitives import ico_sphere

#: the issue's sphere: ICR on it asked numpy for 1.03 TiB per pair matrix
HUGE = 3_006_752


def errors(err: str) -> list[str]:
    return [ln for ln in err.splitlines() if "error" in ln.lower() or "Traceback" in ln]


def test_memory_need_grows_with_the_square():
    assert memory.host_memory_need(64) == memory.PAIR_MATRICES * 64 * 8
    assert memory.host_memory_need(HUGE) > 2 * 2**40  # two matrices of 1.03 TiB
    assert 0 < memory.machine_memory_bytes() < 2**50


@pytest.mark.parametrize("backend", ["cpu", "reference"])
def test_icr_refuses_a_huge_mesh_before_reading_it(tmp_path, capsys, backend):
    """A PLY header declaring 3 million triangles (no body): refused from the header alone."""
    mesh = tmp_path / "huge.ply"
    mesh.write_text("ply\nformat binary_little_endian 1.0\nelement vertex 1503378\n"
                    "property double x\nproperty double y\nproperty double z\n"
                    f"element face {HUGE}\n"
                    "property list uchar int vertex_indices\nend_header\n")
    out = tmp_path / "out"
    code = icrcage_main(["icr", str(mesh), "--theta", "20", "--backend", backend, "--out",
                         str(out), "--no-track"])
    lines = errors(capsys.readouterr().err)
    assert code == 2
    have = memory._gib(memory.machine_memory_bytes())
    assert lines == [f"error: {mesh}: {HUGE} triangles need at least 2.06 TiB of memory for the "
                     f"{backend} backend (2 {HUGE} x {HUGE}-bit pair matrices of 1.03 TiB each), "
                     f"but this machine has {have}; use a coarser mesh (e.g. icrcage mesh with "
                     "mesh.target_faces) or a machine with more memory"]
    assert not out.exists()


def test_icr_checks_a_loaded_mesh_too(tmp_path, capsys, monkeypatch):
    """Formats without a count in a header (OBJ) are checked once loaded, before the engine."""
    import trimesh

    mesh = tmp_path / "s320.obj"
    trimesh.Trimesh(*ico_sphere(4), process=False).export(mesh)
    monkeypatch.setattr(memory, "machine_memory_bytes", lambda: 10_000)
    code = icrcage_main(["icr", str(mesh), "--theta", "20", "--out", str(tmp_path / "o"),
                         "--no-track"])
    lines = errors(capsys.readouterr().err)
    assert code == 2 and len(lines) == 1
    assert lines[0].startswith(f"error: {mesh}: 320 triangles need at least")
    assert "but this machine has 0.00 GiB" in lines[0]


def test_mesh_stage_logs_each_slow_step(tmp_path, caplog):
    """A large scan spends minutes in cleaning and remeshing: each step has its line first."""
    from icrcage.mesh.prepare import prepare_object

    write_ply(tmp_path / "scan.ply", *ico_sphere(6))
    cfg = {"objects": {}, "folders": [str(tmp_path)], "target_faces": 300, "remesh_passes": 1}
    with caplog.at_level(logging.INFO, logger="icrcage.mesh"):
        prepare_object("scan", cfg, tmp_path / "out")
    lines = [r.getMessage() for r in caplog.records if r.name == "icrcage.mesh"]
    steps = ["scan: loading", "scan: cleaning 720 triangles", "scan: remeshing 720 triangles",
             "scan: measuring", "scan: wrote"]
    first = [next((k for k, ln in enumerate(lines) if ln.startswith(s)), None) for s in steps]
    assert None not in first and first == sorted(first), lines


# ---- silhouettes: huge images --------------------------------------------------------------


def png_header_only(path, width, height):
    """A PNG whose header says width x height (8-bit gray) and that has no pixel data."""
    import struct
    import zlib

    def chunk(kind, data):
        return (struct.pack(">I", len(data)) + kind + data
                + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF))

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IEND", b""))
    return path


def test_a_huge_silhouette_is_refused_from_its_header(tmp_path):
    from icrcage.errors import UserError
    from icrcage.grasp2d.silhouettes import load_silhouettes

    image = png_header_only(tmp_path / "huge.png", 30000, 30000)
    cfg = {"skimage": [], "folders": [str(tmp_path)]}
    with pytest.raises(UserError, match=rf"^{image}: 30000 x 30000 pixels, more than "
                                        r"features.silhouettes.max_pixels=400000000"):
        load_silhouettes(cfg)


def test_a_large_silhouette_is_downscaled_before_its_contour(tmp_path):
    """A 4000 x 4000 disk: traced from a 1000-pixel image; numpy's peak stays below two bytes a
    pixel of the file's image (a float64 copy of the full image alone would be eight)."""
    import tracemalloc

    import cv2

    from icrcage.grasp2d.silhouettes import load_silhouettes

    side = 4000
    pixels = np.zeros((side, side), np.uint8)
    cv2.circle(pixels, (side // 2, side // 2), side // 3, 255, -1)
    cv2.imwrite(str(tmp_path / "disk.png"), pixels)
    del pixels
    cfg = {"skimage": [], "folders": [str(tmp_path)], "max_side": 1000}
    tracemalloc.start()
    try:
        (disk,) = load_silhouettes(cfg)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert disk.extra["contour_image_shape"] == [1000, 1000]
    assert peak < 2 * side * side, f"peak {peak / 2**20:.0f} MiB"
    v = np.asarray(disk.vertices)
    area = 0.5 * abs(np.dot(v[:, 0], np.roll(v[:, 1], 1)) - np.dot(v[:, 1], np.roll(v[:, 0], 1)))
    assert area == pytest.approx(np.pi * 20.0**2, rel=0.01)  # a disk of diameter size=40


def test_bad_limits_are_one_line():
    from icrcage.errors import UserError
    from icrcage.grasp2d.silhouettes import silhouette_sources

    with pytest.raises(UserError, match=r"features.silhouettes.max_side=0: expected an integer"):
        silhouette_sources({"skimage": ["horse"], "max_side": 0})
