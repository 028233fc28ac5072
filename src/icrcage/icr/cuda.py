"""The ``cuda`` back-end of the ICR engine: the ``cpu`` algorithm on an NVIDIA GPU, through PyCUDA.

Same result as ``reference`` and ``cpu`` (levels, best ICR, saturation, per-element map), computed
on the device from start to end:

1. S^0, both halves, one thread per 64-bit word, every extreme-point pair tested with the very
   predicate of :func:`icrcage.icr._kernels.fc_elements` (``kernels/s0.cu``, built with
   ``-fmad=false``; see the exactness note there);
2. per level h (``kernels/levels.cu``): per-row partner counts and best partners, the level's pair
   count, best 3Q key and best (i, j) by atomics, the per-element map; the balls ``B_{h+1}`` by
   bitset dilation of ``B_h`` (their sizes by popcount) and the saturation test; then
   ``P_{h+1} = E (E P_h)^T`` (row erosion, bit transpose, row erosion), as the ``cpu`` back-end.

Host <-> device copies: the elements and the adjacency at the start, eight 64-bit statistics per
level, the per-element map at the end. Elements keep the caller's numbering (no reordering), so
ties are broken on the caller's indices directly.

Memory: three square bit matrices of ``64 ceil(n / 64)`` rows (pairs, balls, scratch) plus O(n);
a mesh whose matrices do not fit in the device's free memory is refused with the memory it needs
(``auto`` then runs ``cpu``).

PyCUDA is imported by the functions that need it, never by ``import icrcage``. The kernels are
compiled at run time (PyCUDA's ``SourceModule``, cached on disk by PyCUDA) when a back-end is first
used with a given element shape; compilation is never part of a run's timings.

The host code talks to a small device interface (:class:`Device`); :mod:`.cuda_emulator` implements
it on the CPU by compiling the same ``.cu`` sources with g++, which is how the orchestration and the
kernels are tested on machines without a GPU.
"""

from __future__ import annotations

import atexit
import logging
import math
import re
import shutil
import time
import warnings
from dataclasses import dataclass
from importlib import resources

import numpy as np

from ..errors import UserError
from .levels import level_record, log_level

log = logging.getLogger("icrcage.icr")

#: Kernel sources (package data in ``icrcage/icr/kernels``) and the kernels each defines.
SOURCES = {
    "s0.cu": ("s0_words",),
    "levels.cu": ("init_identity", "init_rows", "reset_stats", "scan_words", "finish_rows",
                  "pick_rows", "dilate_words", "grow_rows", "erode_words", "transpose_words"),
}

#: Parameter types of every kernel, in PyCUDA's ``prepare`` notation (struct codes):
#: ``P`` device pointer, ``q`` long long, ``d`` double. tests/test_icr_cuda.py checks them against
#: the ``.cu`` signatures.
KERNELS = {
    "s0_words": "PPPPqqqddP",       # points, normals, centres, degenerate, n, w, opening, cos2, max2, out
    "init_identity": "qqP",         # n, w, balls
    "init_rows": "qPPPPP",          # n, size_h, size_next, row_count, row_best, element_key
    "reset_stats": "P",             # stats
    "scan_words": "qqPPPP",         # n, w, pairs, size_h, row_count, row_best
    "finish_rows": "qPPPPPPP",      # n, size_h, row_count, row_best, row_key, row_ij, element_key, stats
    "pick_rows": "qPPP",            # n, row_key, row_ij, stats
    "dilate_words": "qqPPPPP",      # n, w, adj_ptr, adj_idx, src, dst, size_next
    "grow_rows": "qPPPP",           # n, row_key, size_h, size_next, stats
    "erode_words": "qqPPPP",        # n, w, adj_ptr, adj_idx, src, dst
    "transpose_words": "qPP",       # w, src, dst
}

#: nvcc options of every module: no FMA contraction (the S^0 predicate must round as the CPU does).
NVCC_OPTIONS = ("-fmad=false",)

#: Threads per block and the largest grid launched (kernels are grid-stride loops).
BLOCK = 256
MAX_GRID = 65535

#: Free device memory kept aside for the context, the modules and the driver (bytes).
RESERVE_BYTES = 256 * 2**20

#: stats words (see levels.cu)
ST_COUNT, ST_KEY, ST_IJ, ST_N1, ST_N2, ST_GROW = range(6)
NONE_IJ = 0xFFFFFFFFFFFFFFFF

SUGGESTION = "use --backend cpu"


# ----------------------------------------------------------------------------------------------
# sizes


@dataclass(frozen=True)
class Plan:
    """The device memory of one run.

    Attributes
    ----------
    n, w, rows : int
      Elements, 64-bit words per matrix row, matrix rows (``64 w``, the last ones padding).
    matrix_bytes : int
      One square bit matrix (``rows x w`` words); three are allocated.
    total_bytes : int
      Everything the run allocates.
    """

    n: int
    w: int
    rows: int
    matrix_bytes: int
    total_bytes: int


def plan(n: int, k: int, d: int, m: int) -> Plan:
    """Device memory of a run on ``n`` elements of ``k`` extreme points in dimension ``d`` with ``m``
    adjacency entries (CSR ``indices``)."""
    n, k, d, m = int(n), int(k), int(d), int(m)
    if n < 1:
        raise ValueError("no elements")
    w = (n + 63) >> 6
    rows = 64 * w
    matrix = rows * w * 8
    rows_arrays = 7 * n * 8  # size_h, size_next, row_count, row_best, row_key, row_ij, element_key
    inputs = n * k * d * 8 + n * d * 8 + _round8(n) + (n + 1) * 8 + max(m, 1) * 8 + 8 * 8
    return Plan(n=n, w=w, rows=rows, matrix_bytes=matrix, total_bytes=3 * matrix + rows_arrays + inputs)


def _round8(x: int) -> int:
    return (x + 7) // 8 * 8


def _gib(x: int) -> str:
    return f"{x / 2**30:.2f} GiB"


def memory_shortfall(p: Plan, free_bytes: int, device_name: str = "the GPU") -> str | None:
    """Why a run does not fit in ``free_bytes`` of device memory (one line), or None when it fits.

    A run needs its matrices and arrays plus :data:`RESERVE_BYTES` for the driver. (Processing the
    bit matrices in row tiles streamed from host memory is not implemented: the ``cpu`` back-end
    needs host memory of the same order, two of these matrices.)
    """
    need = p.total_bytes + RESERVE_BYTES
    if need <= free_bytes:
        return None
    return (f"the cuda backend needs {_gib(need)} of GPU memory for {p.n} elements (three "
            f"{p.rows} x {p.rows}-bit matrices of {_gib(p.matrix_bytes)} each, plus "
            f"{_gib(RESERVE_BYTES)} for the driver), but {device_name} has {_gib(free_bytes)} free")


def grid_for(total: int, block: int = BLOCK, max_grid: int = MAX_GRID) -> int:
    """Blocks of a grid-stride launch over ``total`` items (at least one)."""
    return int(max(1, min(max_grid, math.ceil(total / block))))


# ----------------------------------------------------------------------------------------------
# kernel sources


def source_text(name: str) -> str:
    """The text of one kernel source (``s0.cu`` or ``levels.cu``)."""
    return (resources.files("icrcage.icr") / "kernels" / name).read_text(encoding="utf-8")


def source_path(name: str):
    """A filesystem path of one file of ``icrcage/icr/kernels`` (package data)."""
    return resources.files("icrcage.icr") / "kernels" / name


def source_options(name: str, k: int, d: int) -> list[str]:
    """nvcc options of one source: :data:`NVCC_OPTIONS`, plus the element shape for ``s0.cu``."""
    options = list(NVCC_OPTIONS)
    if name == "s0.cu":
        options += [f"-DICR_K={int(k)}", f"-DICR_D={int(d)}"]
    return options


# ----------------------------------------------------------------------------------------------
# the device interface and its PyCUDA implementation


class Device:
    """What the host code needs from a device. Buffers are opaque objects with ``nbytes``."""

    name = "device"

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def prepare(self, k: int, d: int) -> None:
        """Compile (or load) the kernels for elements of ``k`` extreme points in dimension ``d``."""
        raise NotImplementedError

    def free_memory(self) -> int:
        raise NotImplementedError

    def alloc(self, nbytes: int):
        raise NotImplementedError

    def free(self, buf) -> None:
        raise NotImplementedError

    def htod(self, buf, array: np.ndarray) -> None:
        raise NotImplementedError

    def dtoh(self, array: np.ndarray, buf) -> None:
        raise NotImplementedError

    def launch(self, name: str, total: int, *args) -> None:
        """Run kernel ``name`` as a grid-stride loop over ``total`` items; buffers for ``P``."""
        raise NotImplementedError

    def synchronize(self) -> None:
        raise NotImplementedError


class _Buffer:
    __slots__ = ("alloc", "nbytes")

    def __init__(self, alloc, nbytes):
        self.alloc = alloc
        self.nbytes = nbytes


class PyCudaDevice(Device):
    """Device 0 through PyCUDA, in its primary context (pushed for the duration of a ``with``)."""

    def __init__(self):
        import pycuda.driver as drv

        drv.init()
        self.drv = drv
        self.device = drv.Device(0)
        self.name = self.device.name()
        self.ctx = self.device.retain_primary_context()
        self._levels = None
        self._s0 = {}
        self._depth = 0
        atexit.register(self.close)

    def __enter__(self):
        self.ctx.push()
        self._depth += 1
        return self

    def __exit__(self, *exc):
        self._depth -= 1
        self.drv.Context.pop()
        return False

    def _compile(self, name: str, k: int, d: int) -> dict:
        from pycuda.compiler import SourceModule

        try:
            module = SourceModule(source_text(name), options=source_options(name, k, d),
                                  no_extern_c=True)
        except self.drv.CompileError as exc:
            first = next((line for line in (exc.stderr or "").splitlines() if "error" in line),
                         exc.msg)
            raise UserError(f"the cuda backend cannot run: nvcc could not compile {name} "
                            f"({first.strip()}); {SUGGESTION}") from None
        functions = {}
        for kernel in SOURCES[name]:
            functions[kernel] = module.get_function(kernel).prepare(KERNELS[kernel])
        return {"module": module, "functions": functions}

    def prepare(self, k: int, d: int) -> None:
        if self._levels is None:
            self._levels = self._compile("levels.cu", k, d)
        if (k, d) not in self._s0:
            self._s0[(k, d)] = self._compile("s0.cu", k, d)
        self._shape = (k, d)

    def _function(self, name: str):
        if name in self._levels["functions"]:
            return self._levels["functions"][name]
        return self._s0[self._shape]["functions"][name]

    def free_memory(self) -> int:
        free, _total = self.drv.mem_get_info()
        return int(free)

    def alloc(self, nbytes: int):
        nbytes = max(int(nbytes), 8)
        return _Buffer(self.drv.mem_alloc(nbytes), nbytes)

    def free(self, buf) -> None:
        buf.alloc.free()

    def htod(self, buf, array: np.ndarray) -> None:
        array = np.ascontiguousarray(array)
        assert array.nbytes <= buf.nbytes
        self.drv.memcpy_htod(buf.alloc, array)

    def dtoh(self, array: np.ndarray, buf) -> None:
        assert array.flags.c_contiguous and array.nbytes <= buf.nbytes
        self.drv.memcpy_dtoh(array, buf.alloc)

    def launch(self, name: str, total: int, *args) -> None:
        fmt = KERNELS[name]
        assert len(args) == len(fmt), (name, len(args))
        values = [int(a.alloc) if code == "P" else (float(a) if code == "d" else int(a))
                  for code, a in zip(fmt, args)]
        self._function(name).prepared_call((grid_for(total), 1), (BLOCK, 1, 1), *values)

    def synchronize(self) -> None:
        self.drv.Context.synchronize()

    def close(self) -> None:
        """Drop the modules and release the primary context (at exit)."""
        try:
            self.ctx.push()
            try:
                self._levels = None
                self._s0.clear()
                import gc

                gc.collect()
            finally:
                self.drv.Context.pop()
            self.ctx.detach()
        except Exception:  # pragma: no cover - best effort at interpreter exit
            pass


# ----------------------------------------------------------------------------------------------
# availability


_UNSET = object()
_reason = _UNSET
_device: PyCudaDevice | None = None
_logged_fallback = False


def _one_line(text) -> str:
    return re.sub(r"\s+", " ", str(text)).strip()


def _probe() -> str | None:
    """Why the cuda back-end cannot run here (one line), or None when pycuda, the driver, a device
    and nvcc are all there. Creates the device object (the primary context) on success."""
    global _device
    try:
        import pycuda  # noqa: F401
    except ImportError:
        return "pycuda is not installed (make gpu installs it; see README, GPU back-end)"
    try:
        with warnings.catch_warnings():  # pycuda warns before it raises: one line is enough
            warnings.simplefilter("ignore")
            import pycuda.driver as drv
    except ImportError as exc:
        return f"pycuda cannot load the NVIDIA driver library libcuda ({_one_line(exc)})"
    try:
        drv.init()
        count = drv.Device.count()
    except drv.Error as exc:
        return f"the CUDA driver did not start ({_one_line(exc)})"
    if count < 1:
        return "no CUDA device is visible"
    if shutil.which("nvcc") is None:
        return "nvcc (the CUDA toolkit's compiler, which builds the kernels) is not on PATH"
    try:
        _device = PyCudaDevice()
    except drv.Error as exc:
        return f"the CUDA device could not be opened ({_one_line(exc)})"
    return None


def unavailable_reason() -> str | None:
    """Why ``--backend cuda`` cannot run in this process (one line), or None; probed once."""
    global _reason
    if _reason is _UNSET:
        _reason = _probe()
    return _reason


def device() -> Device:
    """The process's CUDA device; UserError (one line) when there is none."""
    reason = unavailable_reason()
    if reason is not None:
        raise UserError(f"the cuda backend cannot run: {reason}; {SUGGESTION}")
    return _device


def resolve_backend(backend: str, elements) -> str:
    """``cuda`` or ``auto`` -> the back-end that runs: ``cuda`` when it can, else (``auto`` only)
    ``cpu``. Checks the device memory and compiles the kernels for the elements' shape, so that a
    ``cuda`` run cannot fail later for want of either."""
    global _logged_fallback
    assert backend in ("cuda", "auto")
    reason = unavailable_reason()
    if reason is None:
        dev = _device
        p = plan(elements.n, elements.points.shape[1], elements.points.shape[2],
                 elements.indices.size)
        with dev:
            reason = memory_shortfall(p, dev.free_memory(), dev.name)
            if reason is None:
                try:
                    dev.prepare(elements.points.shape[1], elements.points.shape[2])
                except UserError as exc:
                    if backend == "cuda":
                        raise
                    reason = str(exc)
        if reason is None:
            return "cuda"
        if backend == "cuda":
            raise UserError(f"{reason}; {SUGGESTION}")
        log.warning("backend auto: %s; running cpu", reason)
        return "cpu"
    if backend == "cuda":
        raise UserError(f"the cuda backend cannot run: {reason}; {SUGGESTION}")
    if not _logged_fallback:
        log.info("backend auto: cuda unavailable (%s); running cpu", reason)
        _logged_fallback = True
    return "cpu"


def check_threads(threads) -> int:
    """The cuda back-end runs on one host thread: ``threads`` must be None or >= 1; returns 1."""
    if threads is not None and int(threads) < 1:
        raise UserError(f"threads must be at least 1, got {int(threads)}")
    return 1


# ----------------------------------------------------------------------------------------------
# the run


def run(el, theta_deg, cos2, threads, limit, found=None, max2=math.inf):
    """Engine entry point (same contract as ``engine._run_cpu``): on this process's device."""
    dev = device()
    with dev:
        return run_on(dev, el, cos2, limit, found, max2)


def run_on(dev: Device, el, cos2: float, limit, found: list | None = None, max2: float = math.inf):
    """The whole ICR on ``dev``.

    ``found``, when a list, receives each level's ICRs as arrays (i, j), i < j, as the engine's
    ``triplets`` option asks: that copies the level's pair matrix to the host, once per level.
    ``max2``: the hand's opening squared (``inf``: no limit); with one, the element centres are
    uploaded too (the host's :attr:`Elements.centres`, so that every back-end tests the same
    numbers).

    Returns
    -------
    levels, element_key, saturated, t_s0
      As the engine's other back-ends: level records, (n,) int64 best 3Q per element (-1: none),
      whether the run stopped at the fixpoint, and the seconds until S^0 was complete.
    """
    n, k, d = el.points.shape
    p = plan(n, k, d, el.indices.size)
    w, rows = p.w, p.rows
    dev.prepare(k, d)

    t0 = time.perf_counter()
    buffers = []

    def alloc(nbytes):
        buf = dev.alloc(nbytes)
        buffers.append(buf)
        return buf

    def upload(array):
        array = np.ascontiguousarray(array)
        buf = alloc(array.nbytes)
        if array.nbytes:
            dev.htod(buf, array)
        return buf

    try:
        points = upload(el.points.astype(np.float64, copy=False))
        normals = upload(el.normals.astype(np.float64, copy=False))
        opening = not math.isinf(max2)
        # without an opening the kernel never reads the centres: any buffer will do
        centres = upload(el.centres) if opening else points
        degenerate = upload(el.degenerate.astype(np.uint8))
        adj_ptr = upload(el.indptr.astype(np.int64, copy=False))
        adj_idx = upload(el.indices.astype(np.int64, copy=False))
        pairs, balls, spare = (alloc(p.matrix_bytes) for _ in range(3))
        size_h, size_next = alloc(8 * n), alloc(8 * n)
        row_count, row_best, row_key, row_ij = (alloc(8 * n) for _ in range(4))
        element_key_d = alloc(8 * n)
        stats_d = alloc(8 * 8)
        words = rows * w

        dev.launch("s0_words", words, points, normals, centres, degenerate, n, w, int(opening),
                   float(cos2), float(max2) if opening else 0.0, pairs)
        dev.synchronize()
        t_s0 = time.perf_counter() - t0

        dev.launch("init_identity", words, n, w, balls)
        dev.launch("init_rows", n, n, size_h, size_next, row_count, row_best, element_key_d)
        stats = np.zeros(8, np.uint64)
        levels, saturated, h = [], False, 0
        while h < limit:
            dev.launch("reset_stats", 1, stats_d)
            dev.launch("scan_words", n * w, n, w, pairs, size_h, row_count, row_best)
            dev.launch("finish_rows", n, n, size_h, row_count, row_best, row_key, row_ij,
                       element_key_d, stats_d)
            dev.launch("pick_rows", n, n, row_key, row_ij, stats_d)
            dev.launch("dilate_words", words, n, w, adj_ptr, adj_idx, balls, spare, size_next)
            dev.launch("grow_rows", n, n, row_key, size_h, size_next, stats_d)
            dev.dtoh(stats, stats_d)
            count = int(stats[ST_COUNT]) // 2
            if count == 0:
                break
            key = int(stats[ST_KEY])
            ij = int(stats[ST_IJ])
            i, j = ij >> 32, ij & 0xFFFFFFFF
            log_level(h, count, key, time.perf_counter() - t0)
            levels.append(level_record(h, count, key, i, j, int(stats[ST_N1]), int(stats[ST_N2])))
            if found is not None:
                found.append(_collect(dev, pairs, n, w, rows, count))
            if int(stats[ST_GROW]) == 0:
                saturated = True
                break
            # balls: B_{h+1} is in `spare`; the old balls' buffer becomes the erosion's scratch.
            scratch = balls
            dev.launch("erode_words", words, n, w, adj_ptr, adj_idx, pairs, scratch)
            dev.launch("transpose_words", words, w, scratch, pairs)
            dev.launch("erode_words", words, n, w, adj_ptr, adj_idx, pairs, scratch)
            pairs, balls, spare = scratch, spare, pairs
            size_h, size_next = size_next, size_h  # grow_rows cleared size_h
            h += 1
        element_key = np.empty(n, np.int64)
        dev.dtoh(element_key, element_key_d)
    finally:
        for buf in buffers:
            dev.free(buf)
    return levels, element_key, saturated, t_s0


def _collect(dev: Device, pairs, n: int, w: int, rows: int, count: int):
    """The level's pairs i < j, from a host copy of the pair matrix (the ``triplets`` option)."""
    from . import _kernels

    host = np.empty((rows, w), np.uint64)
    dev.dtoh(host, pairs)
    ids = np.arange(n, dtype=np.int64)
    mask = np.zeros(_kernels.mask_shape(n), np.uint64)
    _kernels.row_masks(host[:n], mask, 1)
    return _kernels.collect_pairs(host[:n], mask, ids, count)
