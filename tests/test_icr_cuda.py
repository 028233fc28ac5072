"""The cuda back-end.

* Everywhere nvcc is on PATH: every kernel source compiles to PTX with -fmad=false, and the S^0
  predicate compiles without any fused multiply-add.
* Everywhere g++ is: the kernels, compiled for the host (icrcage.icr.cuda_emulator), run the
  back-end's whole host orchestration and give exactly the reference result on the meshes of the
  CPU equality tests (tests/test_icr_engine.py); S^0 bit for bit against numba on a jittered sphere.
* Where a GPU is usable (pycuda, driver, device, nvcc): cuda == reference on the same meshes, and
  cuda == cpu on a 20480-triangle sphere. Skipped elsewhere, with the reason.
* Here and everywhere: `--backend cuda` without a usable GPU is one line and exit 2; `--backend auto`
  runs cpu and records it; importing icrcage never imports pycuda; memory plans and refusals.
"""

import json
import math
import os
import re
import shutil
import subprocess
import sys
import types
from pathlib import Path

import numpy as np
import pytest

from icrcage import config as icfg
from icrcage.errors import UserError
from icrcage.geometry.force_closure import cos2_of
from icrcage.icr import _kernels, cuda, cuda_emulator, from_contacts, from_mesh, from_point_cloud
from icrcage.icr import run_icr
from icrcage.mesh.io import write_ply
from icrcage.mesh.primitives import ico_sphere
from test_icr_engine import assert_same_result

NVCC = shutil.which("nvcc")
needs_nvcc = pytest.mark.skipif(NVCC is None, reason="nvcc (CUDA toolkit) is not on PATH")
needs_cxx = pytest.mark.skipif(cuda_emulator.compiler() is None,
                               reason="no C++ compiler (g++) for the host emulation")

# Probed once, at collection: pycuda, the driver, a device and nvcc.
GPU_REASON = cuda.unavailable_reason()
needs_gpu = pytest.mark.skipif(GPU_REASON is not None,
                               reason=f"no usable CUDA device: {GPU_REASON}")
without_gpu = pytest.mark.skipif(GPU_REASON is None, reason="a CUDA device is usable here")

KERNEL_DIR = Path(str(cuda.source_path("s0.cu"))).parent
SHAPES = [(3, 3), (1, 2), (1, 3)]  # triangles, 2D contacts, point clouds


# ----------------------------------------------------------------------------------------------
# the meshes of the CPU equality tests (tests/test_icr_engine.py)


def sphere(grid):
    return from_mesh(*ico_sphere(grid))


def open_mesh():
    vertices, faces = ico_sphere(8)
    centres = vertices[faces].mean(axis=1)
    return from_mesh(vertices, faces[centres[:, 2] < 0.6])


def zero_area_faces():
    vertices, faces = ico_sphere(8)
    vertices = vertices.copy()
    extra = [0.5 * (vertices[f[0]] + vertices[f[1]]) for f in faces[::97]]
    base = len(vertices)
    vertices = np.vstack([vertices, extra])
    faces = faces.copy()
    faces[np.arange(0, len(faces), 97), 2] = base + np.arange(len(extra))
    el = from_mesh(vertices, faces)
    assert el.degenerate.sum() == len(extra)
    return el


def non_manifold_edge():
    vertices, faces = ico_sphere(8)
    a, b = faces[0][0], faces[0][1]
    vertices = np.vstack([vertices, 1.5 * (vertices[a] + vertices[b])])
    return from_mesh(vertices, np.vstack([faces, [a, b, len(vertices) - 1]]))


def isolated_component():
    vertices, faces = ico_sphere(4)
    pad = np.array([[5.0, 0.0, 0.0], [5.1, 0.0, 0.0], [5.0, 0.1, 0.0],
                    [5.0, 0.0, 1.0], [5.0, 0.1, 1.0], [5.1, 0.0, 1.0]])
    base = len(vertices)
    faces = np.vstack([faces, [[base, base + 2, base + 1], [base + 3, base + 5, base + 4]]])
    return from_mesh(np.vstack([vertices, pad]), faces)


def square_contacts():
    t = np.linspace(0, 4, 100, endpoint=False)
    side = np.floor(t).astype(int)
    s = t - side
    corners = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], float)
    pts = corners[side] + (corners[(side + 1) % 4] - corners[side]) * s[:, None]
    normals = np.array([[0, -1], [1, 0], [0, 1], [-1, 0]], float)[side]
    return from_contacts(pts, normals)


def point_cloud():
    v, f = ico_sphere(4)
    return from_point_cloud(v[f].mean(1), v[f].mean(1), k=6)


CASES = [
    *[(f"sphere{g}", (lambda g=g: sphere(g)), t) for g in (4, 8) for t in (10.0, 15.0, 20.0)],
    ("open_mesh", open_mesh, 20.0),
    ("zero_area_faces", zero_area_faces, 20.0),
    ("non_manifold_edge", non_manifold_edge, 20.0),
    ("isolated_component", isolated_component, 20.0),
    ("square_contacts_2d", square_contacts, 20.0),
    ("point_cloud", point_cloud, 20.0),
]


@pytest.fixture(scope="module")
def banana_2k(tmp_path_factory):
    """banana remeshed to 2000 triangles, as in tests/test_icr_engine.py; a prepared copy is taken
    from $ICRCAGE_TEST_MESHES/banana_2000.ply when there is one (benchmarks/gpu_check.sh)."""
    from icrcage.mesh.io import load_mesh

    ready = os.environ.get("ICRCAGE_TEST_MESHES")
    if ready and (Path(ready) / "banana_2000.ply").is_file():
        return from_mesh(*load_mesh(Path(ready) / "banana_2000.ply"))
    pytest.importorskip("pymeshlab", reason="remeshing the banana needs pymeshlab")
    from icrcage.mesh.prepare import prepare_object
    from icrcage.config import section_defaults

    cfg = section_defaults("mesh")
    cfg["target_faces"] = 2000
    out = tmp_path_factory.mktemp("meshes")
    prepare_object("banana", cfg, out)
    return from_mesh(*load_mesh(out / "banana.ply"))


# ----------------------------------------------------------------------------------------------
# (a) the kernel sources compile, without FMA


def nvcc_ptx(source: Path, out: Path, k: int, d: int) -> subprocess.CompletedProcess:
    options = cuda.source_options(source.name, k, d)
    return subprocess.run([NVCC, "--ptx", *options, "-o", str(out), str(source)],
                          capture_output=True, text=True, timeout=300)


@needs_nvcc
@pytest.mark.parametrize("name", sorted(cuda.SOURCES))
def test_every_kernel_source_compiles_to_ptx(name, tmp_path):
    shapes = SHAPES if name == "s0.cu" else SHAPES[:1]
    for k, d in shapes:
        out = tmp_path / f"{name}.{k}{d}.ptx"
        proc = nvcc_ptx(KERNEL_DIR / name, out, k, d)
        assert proc.returncode == 0, proc.stderr
        ptx = out.read_text()
        for kernel in cuda.SOURCES[name]:
            assert re.search(rf"\.entry\s+{kernel}\s*\(", ptx), f"{kernel} missing from {name}"


def test_every_cu_file_is_a_listed_source():
    assert sorted(p.name for p in KERNEL_DIR.glob("*.cu")) == sorted(cuda.SOURCES)


@needs_nvcc
@pytest.mark.parametrize("shape", SHAPES)
def test_the_s0_predicate_has_no_fused_multiply_add(shape, tmp_path):
    out = tmp_path / "s0.ptx"
    proc = nvcc_ptx(KERNEL_DIR / "s0.cu", out, *shape)
    assert proc.returncode == 0, proc.stderr
    ptx = out.read_text()
    assert "mul.rn.f64" in ptx and "add.rn.f64" in ptx
    assert not re.search(r"\bfma\.", ptx), "nvcc fused a multiply-add in the S^0 predicate"
    assert "-fmad=false" in cuda.source_options("s0.cu", *shape)


def _signatures(text: str) -> dict:
    out = {}
    for name, params in re.findall(r'extern "C" __global__ void (\w+)\s*\(([^)]*)\)', text):
        codes = ""
        for param in params.split(","):
            param = " ".join(param.split())
            if "*" in param:
                codes += "P"
            elif param.startswith("double"):
                codes += "d"
            elif param.startswith("long long"):
                codes += "q"
            else:
                raise AssertionError(f"{name}: unexpected parameter {param!r}")
        out[name] = codes
    return out


def test_kernel_table_matches_the_cu_signatures():
    for name, kernels in cuda.SOURCES.items():
        found = _signatures((KERNEL_DIR / name).read_text())
        assert sorted(found) == sorted(kernels), name
        for kernel in kernels:
            assert found[kernel] == cuda.KERNELS[kernel], kernel
    assert sorted(cuda.KERNELS) == sorted(k for ks in cuda.SOURCES.values() for k in ks)


def test_kernel_sources_are_package_data():
    text = Path(__file__).parents[1].joinpath("pyproject.toml").read_text()
    assert '"**/*.cu"' in text and '"**/*.h"' in text


# ----------------------------------------------------------------------------------------------
# (b1) the host emulation: the same kernels and orchestration on the CPU


@pytest.fixture
def emulated(monkeypatch):
    """run_icr(..., backend="cuda") on the host emulation of the kernels."""
    dev = cuda_emulator.EmulatedDevice()
    monkeypatch.setattr(cuda, "_reason", None)
    monkeypatch.setattr(cuda, "_device", dev)
    return dev


@needs_cxx
@pytest.mark.parametrize("name,make,theta", CASES, ids=[f"{c[0]}-{c[2]:g}" for c in CASES])
def test_emulated_cuda_equals_reference(emulated, name, make, theta):
    el = make()
    ref = run_icr(el, theta, backend="reference")
    res = run_icr(el, theta, backend="cuda")
    assert res.backend == "cuda" and res.threads == 1
    assert_same_result(ref, res)
    assert ref.levels
    if name == "isolated_component":
        assert res.saturated and res.levels[-1]["h"] == 2
    # copies: the five inputs up; per level one statistics block, then the per-element map down
    assert emulated.copies == {"htod": 5 if el.indices.size else 4,
                               "dtoh": len(res.levels) + (0 if res.saturated else 1) + 1}


@needs_cxx
@pytest.mark.parametrize("theta", [10.0, 20.0])
def test_emulated_cuda_equals_reference_on_a_remeshed_ycb_object(emulated, banana_2k, theta):
    ref = run_icr(banana_2k, theta, backend="reference")
    res = run_icr(banana_2k, theta, backend="cuda")
    assert_same_result(ref, res)
    assert res.best is not None


@needs_cxx
def test_emulated_cuda_levels_limit_and_triplets(emulated):
    el = sphere(8)
    cpu = run_icr(el, 20.0, backend="cpu", threads=2, max_levels=3, triplets=True)
    res = run_icr(el, 20.0, backend="cuda", max_levels=3, triplets=True)
    assert_same_result(cpu, res)
    assert [lv["h"] for lv in res.levels] == [0, 1, 2]
    for key in ("h", "i", "j"):
        assert np.array_equal(cpu.triplets[key], res.triplets[key])


@needs_cxx
def test_emulated_s0_is_bit_for_bit_numbas_on_a_jittered_sphere():
    """Borderline pairs: vertices moved by ~3e-8 flip pairs; the kernels must agree on each."""
    vertices, faces = ico_sphere(16)
    rng = np.random.default_rng(7)
    el = from_mesh(vertices + rng.normal(scale=3e-8, size=vertices.shape), faces)
    for theta in (10.0, 20.0):
        cos2 = cos2_of(theta)
        want = _kernels.s0_reference(el.points, el.normals, el.degenerate, cos2)
        dev = cuda_emulator.EmulatedDevice(block=64, max_grid=97)
        dev.prepare(3, 3)
        p = cuda.plan(el.n, 3, 3, el.indices.size)
        bufs = [dev.alloc(a.nbytes) for a in (el.points, el.normals)]
        for buf, a in zip(bufs, (el.points, el.normals)):
            dev.htod(buf, a)
        deg = dev.alloc(el.n)
        dev.htod(deg, el.degenerate.astype(np.uint8))
        out = dev.alloc(p.matrix_bytes)
        dev.launch("s0_words", p.rows * p.w, bufs[0], bufs[1], bufs[0], deg, el.n, p.w, 0, cos2,
                   0.0, out)
        got = np.empty((p.rows, p.w), np.uint64)
        dev.dtoh(got, out)
        assert not got[el.n:].any()
        assert np.array_equal(got[: el.n], want), theta


@needs_cxx
def test_emulated_transpose_matches_numpy():
    rng = np.random.default_rng(3)
    n = 200
    w = (n + 63) // 64
    rows = 64 * w
    dense = np.zeros((rows, rows), bool)
    dense[:n, :n] = rng.random((n, n)) < 0.05
    packed = np.packbits(dense, axis=1, bitorder="little").view(np.uint64).copy()
    dev = cuda_emulator.EmulatedDevice()
    dev.prepare(3, 3)
    src, dst = dev.alloc(packed.nbytes), dev.alloc(packed.nbytes)
    dev.htod(src, packed)
    dev.launch("transpose_words", rows * w, w, src, dst)
    out = np.empty_like(packed)
    dev.dtoh(out, dst)
    back = np.unpackbits(out.view(np.uint8), axis=1, bitorder="little").astype(bool)
    assert np.array_equal(back, dense.T)


@needs_cxx
def test_grid_shape_does_not_change_the_result():
    el = sphere(8)
    cos2 = cos2_of(15.0)
    runs = []
    for block, max_grid in [(32, 1), (256, 65535), (64, 5)]:
        dev = cuda_emulator.EmulatedDevice(block=block, max_grid=max_grid)
        levels, key, saturated, _ = cuda.run_on(dev, el, cos2, math.inf)
        runs.append((levels, key.tolist(), saturated))
    assert runs[0] == runs[1] == runs[2]


# ----------------------------------------------------------------------------------------------
# (b2) on a GPU


@needs_gpu
@pytest.mark.parametrize("name,make,theta", CASES, ids=[f"{c[0]}-{c[2]:g}" for c in CASES])
def test_cuda_equals_reference(name, make, theta):
    el = make()
    ref = run_icr(el, theta, backend="reference")
    res = run_icr(el, theta, backend="cuda")
    assert res.backend == "cuda"
    assert_same_result(ref, res)


@needs_gpu
@pytest.mark.parametrize("theta", [10.0, 20.0])
def test_cuda_equals_reference_on_a_remeshed_ycb_object(banana_2k, theta):
    ref = run_icr(banana_2k, theta, backend="reference")
    assert_same_result(ref, run_icr(banana_2k, theta, backend="cuda"))


@needs_gpu
def test_cuda_equals_cpu_on_the_20k_sphere():
    el = sphere(32)
    assert el.n == 20480
    cpu = run_icr(el, 20.0, backend="cpu")
    res = run_icr(el, 20.0, backend="cuda")
    assert_same_result(cpu, res)
    assert res.timing_s["total"] < cpu.timing_s["total"]


@needs_gpu
def test_cuda_triplets_and_level_limit():
    el = sphere(8)
    cpu = run_icr(el, 20.0, backend="cpu", max_levels=3, triplets=True)
    res = run_icr(el, 20.0, backend="cuda", max_levels=3, triplets=True)
    assert_same_result(cpu, res)
    for key in ("h", "i", "j"):
        assert np.array_equal(cpu.triplets[key], res.triplets[key])


@needs_gpu
def test_auto_runs_cuda_where_it_can():
    res = run_icr(sphere(4), 20.0, backend="auto")
    assert res.backend == "cuda" and res.threads == 1


# ----------------------------------------------------------------------------------------------
# (c) errors, auto, configuration, memory plans


def icrcage(*args):
    return subprocess.run([sys.executable, "-m", "icrcage.cli", *map(str, args)],
                          capture_output=True, text=True, timeout=300)


@pytest.fixture(scope="module")
def sphere_ply(tmp_path_factory):
    path = tmp_path_factory.mktemp("mesh") / "sphere_s.ply"
    write_ply(path, *ico_sphere(4))
    return path


@without_gpu
def test_backend_cuda_without_a_gpu_is_one_line_and_exit_2(sphere_ply, tmp_path):
    out = tmp_path / "o"
    proc = icrcage("icr", sphere_ply, "--theta", 20, "--backend", "cuda", "--out", out,
                   "--no-track")
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("error: the cuda backend cannot run: ")
    assert GPU_REASON in lines[0] and lines[0].endswith("use --backend cpu")
    assert not out.exists()


def test_backend_auto_runs_what_it_can_and_records_it(sphere_ply, tmp_path):
    out = tmp_path / "o"
    proc = icrcage("icr", sphere_ply, "--theta", 20, "--backend", "auto", "--out", out,
                   "--no-track")
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["backend"] == ("cuda" if GPU_REASON is None else "cpu")
    assert (summary["best"]["h"], summary["best"]["n1"]) == (1, 4)  # Table 2, Sphere S, 20


def test_importing_icrcage_does_not_import_pycuda():
    code = ("import sys, icrcage, icrcage.icr, icrcage.icr.engine, icrcage.icr.cuda, "
            "icrcage.icr.cuda_emulator, icrcage.icr.cli; "
            "assert 'pycuda' not in sys.modules, 'pycuda imported'")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr


def test_cuda_and_auto_are_backends_everywhere():
    from icrcage.icr import BACKENDS

    assert {"cuda", "auto"} <= set(BACKENDS) and {"cuda", "auto"} <= set(icfg.BACKENDS)
    assert icfg.parse_variant("cuda-t1") == ("cuda", 1)
    assert icfg.parse_variant("auto-t2") == ("auto", 2)
    pytest.importorskip("hydra", reason="composing the config tree needs hydra-core")
    cfg = icfg.compose(["icr.backend=auto", "icr.timing.backends=[reference-t1,cpu-t2,cuda-t1]"])
    assert icfg.icr_variants(cfg["icr"]) == ["auto-t2", "reference-t1", "cpu-t2", "cuda-t1"]


def test_unavailable_cuda_is_a_user_error_and_auto_falls_back(monkeypatch):
    monkeypatch.setattr(cuda, "_reason", "no CUDA device is visible")
    el = sphere(4)
    with pytest.raises(UserError, match=r"^the cuda backend cannot run: no CUDA device is visible; "
                                        r"use --backend cpu$"):
        run_icr(el, 20.0, backend="cuda")
    res = run_icr(el, 20.0, backend="auto", threads=1)
    assert res.backend == "cpu" and res.threads == 1
    with pytest.raises(UserError, match="threads"):
        run_icr(el, 20.0, backend="auto", threads=0)


@needs_cxx
def test_a_mesh_too_large_for_the_gpu_is_refused_with_the_memory_it_needs(monkeypatch):
    dev = cuda_emulator.EmulatedDevice(free_bytes=100 * 2**20)
    monkeypatch.setattr(cuda, "_reason", None)
    monkeypatch.setattr(cuda, "_device", dev)
    el = sphere(8)
    with pytest.raises(UserError) as err:
        run_icr(el, 20.0, backend="cuda")
    msg = str(err.value)
    assert "\n" not in msg and msg.endswith("use --backend cpu")
    assert "GiB of GPU memory for 1280 elements" in msg and "0.10 GiB free" in msg
    res = run_icr(el, 20.0, backend="auto", threads=1)  # auto: cpu instead
    assert res.backend == "cpu"
    assert not dev.launches


def test_memory_plan():
    p = cuda.plan(20480, 3, 3, 61440)
    assert (p.w, p.rows, p.matrix_bytes) == (320, 20480, 20480 * 320 * 8)
    assert p.total_bytes == (3 * p.matrix_bytes + 7 * 20480 * 8 + 20480 * 9 * 8 + 20480 * 3 * 8
                             + 20480 + 20481 * 8 + 61440 * 8 + 64)
    assert cuda.plan(1, 1, 2, 0).rows == 64
    assert cuda.memory_shortfall(p, 2**30) is None
    big = cuda.plan(1_000_001, 3, 3, 3_000_000)  # rows padded to 64 x 15626
    msg = cuda.memory_shortfall(big, 80 * 2**30, "NVIDIA H100")
    assert msg == ("the cuda backend needs 349.71 GiB of GPU memory for 1000001 elements (three "
                   "1000064 x 1000064-bit matrices of 116.43 GiB each, plus 0.25 GiB for the "
                   "driver), but NVIDIA H100 has 80.00 GiB free")


def test_grid_for():
    assert cuda.grid_for(0) == 1 and cuda.grid_for(1) == 1
    assert cuda.grid_for(cuda.BLOCK + 1) == 2
    assert cuda.grid_for(10**12) == cuda.MAX_GRID
    assert cuda.check_threads(None) == 1 and cuda.check_threads(4) == 1
    with pytest.raises(UserError, match="threads"):
        cuda.check_threads(0)


def _fake_pycuda(monkeypatch, driver):
    pkg = types.ModuleType("pycuda")
    pkg.__path__ = []
    monkeypatch.setitem(sys.modules, "pycuda", pkg)
    monkeypatch.setitem(sys.modules, "pycuda.driver", driver)
    if driver is not None:
        pkg.driver = driver


class _FakeError(Exception):
    pass


def _fake_driver(init=None, count=1):
    drv = types.ModuleType("pycuda.driver")
    drv.Error = _FakeError
    drv.init = init or (lambda: None)
    drv.Device = types.SimpleNamespace(count=lambda: count)
    return drv


def test_probe_names_what_is_missing(monkeypatch):
    monkeypatch.setitem(sys.modules, "pycuda", None)
    assert cuda._probe().startswith("pycuda is not installed (make gpu")
    _fake_pycuda(monkeypatch, None)
    assert cuda._probe().startswith("pycuda cannot load the NVIDIA driver library libcuda")

    def no_device():
        raise _FakeError("cuInit failed:\n no CUDA-capable device is detected")

    _fake_pycuda(monkeypatch, _fake_driver(init=no_device))
    assert cuda._probe() == ("the CUDA driver did not start (cuInit failed: no CUDA-capable "
                             "device is detected)")
    _fake_pycuda(monkeypatch, _fake_driver(count=0))
    assert cuda._probe() == "no CUDA device is visible"
    _fake_pycuda(monkeypatch, _fake_driver())
    monkeypatch.setattr(cuda.shutil, "which", lambda name: None)
    assert cuda._probe().startswith("nvcc (the CUDA toolkit's compiler")
