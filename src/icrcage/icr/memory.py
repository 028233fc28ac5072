"""Host memory of a CPU ICR run, checked before it starts.

The ``reference`` and ``cpu`` back-ends hold bit-packed ``n x n`` pair matrices (S^0 and the
level's pairs; the cpu engine at least two of them at once), so memory grows with the square of
the triangle count: a 3-million-triangle sphere needs terabytes. :func:`check_host_memory`
refuses such a mesh up front with the memory it needs and the machine's, as the ``cuda``
back-end does for the GPU (:func:`icrcage.icr.cuda.memory_shortfall`), instead of a numpy
``MemoryError`` after the mesh was read. The bound is a lower one (two matrices, no workspace):
a mesh it refuses cannot run here; :func:`icrcage.cluster.icr_mem_mb` sizes a cluster request
generously instead.
"""

from __future__ import annotations

import os
from pathlib import Path

from icrcage.errors import UserError

__all__ = ["PAIR_MATRICES", "machine_memory_bytes", "host_memory_need", "check_host_memory"]

#: n x n bit matrices a CPU run holds at least (S^0 and the pair matrix of a level)
PAIR_MATRICES = 2
#: cgroup v2 / v1 files that cap a container's memory below the machine's
_CGROUP_LIMITS = ("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory/memory.limit_in_bytes")


def machine_memory_bytes() -> int:
    """Physical memory of this machine, or the container's memory limit when that is lower."""
    total = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    for path in _CGROUP_LIMITS:
        try:
            text = Path(path).read_text().strip()
        except OSError:
            continue
        if text.isdigit():
            total = min(total, int(text))
    return int(total)


def host_memory_need(n: int) -> int:
    """Bytes of the pair matrices of a run on ``n`` triangles (rows padded to 64-bit words)."""
    words = (int(n) + 63) // 64
    return PAIR_MATRICES * (64 * words) * words * 8


def _gib(x: float) -> str:
    return f"{x / 2**40:.2f} TiB" if x >= 2**40 else f"{x / 2**30:.2f} GiB"


def check_host_memory(n: int, backend: str, label: str) -> None:
    """Raise ``UserError("<label>: ...")`` when a ``backend`` run on ``n`` triangles cannot fit
    in this machine's memory."""
    need, have = host_memory_need(n), machine_memory_bytes()
    if need <= have:
        return
    one = need // PAIR_MATRICES
    raise UserError(f"{label}: {n} triangles need at least {_gib(need)} of memory for the "
                    f"{backend} backend ({PAIR_MATRICES} {n} x {n}-bit pair matrices of "
                    f"{_gib(one)} each), but this machine has {_gib(have)}; use a coarser mesh "
                    "(e.g. icrcage mesh with mesh.target_faces) or a machine with more memory")
