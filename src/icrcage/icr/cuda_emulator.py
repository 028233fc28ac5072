"""The cuda back-end's kernels run on the CPU: a :class:`~icrcage.icr.cuda.Device` for machines
without a GPU (the tests, debugging).

g++ compiles the very ``.cu`` sources of ``icrcage/icr/kernels`` with ``kernels/host_emulation.h``,
which defines the CUDA built-ins they use (thread indices, popcount, atomics, the round-to-nearest
double intrinsics), and ``-ffp-contract=off``. A launch runs every thread of the grid one after the
other; the kernels are grid-stride loops whose threads communicate through atomics only, so that
gives the GPU's result. The grid is kept small (:data:`MAX_GRID` blocks of :data:`BLOCK` threads)
so that the grid-stride loops do wrap. Fresh buffers are filled with a garbage byte, as device
memory is not zeroed either.

What this checks: the host orchestration of :func:`icrcage.icr.cuda.run_on`, the kernels' logic and
their float64 arithmetic (the S^0 predicate against numba's). What it cannot check: PyCUDA, the
driver, nvcc's code generation, and the kernels' speed.

    from icrcage.icr import cuda, cuda_emulator
    levels, element_key, saturated, t_s0 = cuda.run_on(cuda_emulator.EmulatedDevice(), el, cos2, inf)
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from . import cuda

BLOCK = 32
MAX_GRID = 7
GARBAGE = 0xA5
CXXFLAGS = ("-O2", "-std=c++17", "-ffp-contract=off", "-fno-fast-math", "-fPIC", "-shared")

_C_TYPES = {"P": ctypes.c_void_p, "q": ctypes.c_longlong, "d": ctypes.c_double}
_LIBS: dict = {}


def compiler() -> str | None:
    """The C++ compiler the emulation uses ($CXX, else g++), or None when there is none."""
    cxx = os.environ.get("CXX") or "g++"
    return shutil.which(cxx)


def _cache_dir() -> Path:
    return Path(tempfile.gettempdir()) / f"icrcage-cuda-emulator-{os.getuid()}"


def build(k: int, d: int) -> Path:
    """Compile the kernels for elements of ``k`` extreme points in dimension ``d``; returns the .so."""
    cxx = compiler()
    if cxx is None:
        raise RuntimeError("the CUDA host emulation needs a C++ compiler (g++ or $CXX)")
    kernels = Path(str(cuda.source_path("s0.cu"))).parent
    lines = ['#include "host_emulation.h"']
    lines += [f'#include "{name}"' for name in cuda.SOURCES]
    lines += [f"ICR_EMULATE({kernel})" for names in cuda.SOURCES.values() for kernel in names]
    wrapper = "\n".join(lines) + "\n"
    flags = [*CXXFLAGS, f"-DICR_K={int(k)}", f"-DICR_D={int(d)}"]
    digest = hashlib.sha256()
    for part in [wrapper, *flags, cxx]:
        digest.update(part.encode())
    for name in ["host_emulation.h", *cuda.SOURCES]:
        digest.update((kernels / name).read_bytes())
    out_dir = _cache_dir()
    out_dir.mkdir(parents=True, exist_ok=True)
    lib = out_dir / f"kernels-{digest.hexdigest()[:20]}.so"
    if lib.exists():
        return lib
    with tempfile.TemporaryDirectory(dir=out_dir) as tmp:
        src = Path(tmp) / "emulation.cpp"
        src.write_text(wrapper)
        tmp_lib = Path(tmp) / lib.name
        proc = subprocess.run([cxx, *flags, "-I", str(kernels), str(src), "-o", str(tmp_lib)],
                              capture_output=True, text=True)
        if proc.returncode != 0:
            raise RuntimeError(f"g++ could not compile the kernels for the host:\n{proc.stderr}")
        os.replace(tmp_lib, lib)
    return lib


class _HostBuffer:
    __slots__ = ("array", "nbytes", "ptr")

    def __init__(self, nbytes: int):
        self.nbytes = max(int(nbytes), 8)
        self.array = np.full(self.nbytes, GARBAGE, np.uint8)
        self.ptr = self.array.ctypes.data


class EmulatedDevice(cuda.Device):
    """The kernels on the host. ``free_bytes`` is what :meth:`free_memory` reports."""

    name = "host emulation"

    def __init__(self, block: int = BLOCK, max_grid: int = MAX_GRID, free_bytes: int = 2**40):
        self.block = int(block)
        self.max_grid = int(max_grid)
        self.free_bytes = int(free_bytes)
        self.launches: list[str] = []
        self.copies = {"htod": 0, "dtoh": 0}
        self._lib = None

    def prepare(self, k: int, d: int) -> None:
        key = (int(k), int(d))
        if key not in _LIBS:
            _LIBS[key] = ctypes.CDLL(str(build(*key)))
        self._lib = _LIBS[key]

    def free_memory(self) -> int:
        return self.free_bytes

    def alloc(self, nbytes: int):
        return _HostBuffer(nbytes)

    def free(self, buf) -> None:
        buf.array = None

    def htod(self, buf, array: np.ndarray) -> None:
        raw = np.ascontiguousarray(array).view(np.uint8).ravel()
        assert raw.size <= buf.nbytes
        buf.array[: raw.size] = raw
        self.copies["htod"] += 1

    def dtoh(self, array: np.ndarray, buf) -> None:
        assert array.flags.c_contiguous and array.nbytes <= buf.nbytes
        array.reshape(-1).view(np.uint8)[:] = buf.array[: array.nbytes]
        self.copies["dtoh"] += 1

    def launch(self, name: str, total: int, *args) -> None:
        fmt = cuda.KERNELS[name]
        assert len(args) == len(fmt), (name, len(args))
        values = []
        for code, arg in zip(fmt, args):
            if code == "P":
                assert isinstance(arg, _HostBuffer) and arg.array is not None, name
                values.append(ctypes.c_void_p(arg.ptr))
            else:
                values.append(_C_TYPES[code](arg))
        argv = (ctypes.c_void_p * len(values))(*[ctypes.addressof(v) for v in values])
        grid = cuda.grid_for(total, self.block, self.max_grid)
        getattr(self._lib, f"emulate_{name}")(ctypes.c_uint(grid), ctypes.c_uint(self.block), argv)
        self.launches.append(name)

    def synchronize(self) -> None:
        pass
