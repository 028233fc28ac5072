"""Where a ``cpu`` ICR run spends its time: every compiled kernel of the engine, timed from Python.

Each kernel that :func:`icrcage.icr.engine._run_cpu` calls (S^0, the per-level pass with its
erosion, the transpose with its erosion, the small ones) is wrapped in a timer, the run
repeated, and the median of each kernel's time summed over the run printed, with the run's
total; what the kernels leave out is the Python between them (the element order, the bounds of S^0, a few numpy lines per
level). With ``--threads 1`` the timer is the process's CPU time (``time.process_time``), which
a loaded machine inflates far less than wall time; with more threads it is wall time.

    python benchmarks/icr_profile.py --objects banana sphere --threads 1
    python benchmarks/icr_profile.py --objects banana --threads 2 --repeats 5

Meshes as in ``benchmarks/icr_backends.py`` (``results/meshes/<object>.ply``, prepared when
missing; ``--meshes`` another folder).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

from icr_backends import mesh_path  # the script's folder is on sys.path

from icrcage.icr import _kernels, from_mesh, run_icr
from icrcage.icr.engine import warm_up
from icrcage.mesh.io import load_mesh

KERNELS = ("s0_upper_pruned", "transpose_bits", "level_rows", "word_best",
           "best_partner", "collect_pairs")


def profile(el, theta: float, threads: int, repeats: int) -> dict:
    """Median seconds per kernel (summed over one run) and of the whole run."""
    clock = time.process_time if threads == 1 else time.perf_counter
    spent: dict = {}
    originals = {name: getattr(_kernels, name) for name in KERNELS}

    def timed(name, kernel):
        def call(*args, **kwargs):
            t = clock()
            out = kernel(*args, **kwargs)
            spent[name] = spent.get(name, 0.0) + clock() - t
            return out
        return call

    runs = []
    try:
        for name, kernel in originals.items():
            setattr(_kernels, name, timed(name, kernel))
        for _ in range(repeats):
            spent.clear()
            t = clock()
            res = run_icr(el, theta, backend="cpu", threads=threads)
            runs.append({**spent, "total": clock() - t})
    finally:
        for name, kernel in originals.items():
            setattr(_kernels, name, kernel)
    keys = [k for k in (*KERNELS, "total") if any(k in r for r in runs)]
    out = {k: statistics.median(r.get(k, 0.0) for r in runs) for k in keys}
    out["python and the rest"] = out["total"] - sum(v for k, v in out.items() if k != "total")
    out["levels"] = len(res.levels)
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--objects", nargs="+", default=["banana", "sphere"])
    p.add_argument("--theta", type=float, default=20.0)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--meshes", type=Path, default=Path("results/meshes"))
    args = p.parse_args(argv)
    warm_up("cpu", args.threads)
    for name in args.objects:
        el = from_mesh(*load_mesh(mesh_path(name, args.meshes)))
        load = os.getloadavg()[0]
        times = profile(el, args.theta, args.threads, args.repeats)
        row = {"object": name, "triangles": el.n, "threads": args.threads,
               "clock": "cpu" if args.threads == 1 else "wall", "load": round(load, 1),
               "levels": times.pop("levels"),
               **{f"{k}_ms": round(1000 * v, 1) for k, v in times.items()}}
        print(json.dumps(row), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
