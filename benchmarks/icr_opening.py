"""The hand's opening as a constraint (icr.max_opening): pairs kept and time saved, per object and D.

For every object and opening D (mesh units; the YCB scans are in metres) at theta = 20, the
``cpu`` back-end with 2 threads runs ``--repeats`` times with D and without it, taking turns; the
table gives the S^0 pairs kept (level h = 0), the best ICR and the median times side by side.

    python benchmarks/icr_opening.py                                  # banana mug power_drill cup
    python benchmarks/icr_opening.py --objects banana --openings 0.04 0.08 --repeats 5

Writes ``results/benchmarks/icr_opening.{csv,md,json}``.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import statistics
import sys
import time
from pathlib import Path

import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parent))

from icr_backends import machine, mesh_path, time_variants  # noqa: E402

from icrcage.icr import from_mesh  # noqa: E402
from icrcage.icr.engine import warm_up  # noqa: E402
from icrcage.mesh.io import load_mesh  # noqa: E402

OBJECTS = ["banana", "mug", "power_drill", "cup"]
OPENINGS = [0.04, 0.06, 0.08, 0.10]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--objects", nargs="+", default=OBJECTS)
    p.add_argument("--openings", nargs="+", type=float, default=OPENINGS)
    p.add_argument("--theta", type=float, default=20.0)
    p.add_argument("--variant", default="cpu-t2")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--meshes", type=Path, default=Path("results/meshes"))
    p.add_argument("--out", type=Path, default=Path("results/benchmarks"))
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(message)s")
    backend, threads = args.variant.rsplit("-t", 1)
    warm_up(backend, int(threads))
    rows = []
    for name in args.objects:
        el = from_mesh(*load_mesh(mesh_path(name, args.meshes)))
        free_times, free = time_variants(el, args.theta, [args.variant],
                                         {args.variant: args.repeats})[args.variant]
        free_ms = 1000 * statistics.median(t["total"] for t in free_times)
        free_pairs = free.levels[0]["pairs"] if free.levels else 0
        for d in [None, *args.openings]:
            if d is None:
                times, res = free_times, free
            else:
                times, res = time_variants(el, args.theta, [args.variant],
                                           {args.variant: args.repeats}, max_opening=d)[
                    args.variant]
            ms = 1000 * statistics.median(t["total"] for t in times)
            pairs = res.levels[0]["pairs"] if res.levels else 0
            best = res.best or {}
            row = {"object": name, "triangles": el.n, "max_opening": d, "s0_pairs": pairs,
                   "kept": pairs / free_pairs if free_pairs else float("nan"),
                   "best_h": best.get("h"), "best_n1": best.get("n1"), "best_n2": best.get("n2"),
                   "levels": len(res.levels), f"{args.variant}_ms": ms,
                   "saved": 1.0 - ms / free_ms, "load": os.getloadavg()[0],
                   "runs_ms": [round(1000 * t["total"], 1) for t in times]}
            print(json.dumps({k: v for k, v in row.items() if k != "runs_ms"}), flush=True)
            rows.append(row)
    table = pd.DataFrame(rows)
    summary = {"machine": machine(), "command": " ".join([sys.executable, *sys.argv]),
               "theta_deg": args.theta, "variant": args.variant, "repeats": args.repeats,
               "date": time.strftime("%Y-%m-%d %H:%M:%S")}
    args.out.mkdir(parents=True, exist_ok=True)
    table.to_csv(args.out / "icr_opening.csv", index=False)
    shown = table.drop(columns=["runs_ms"])
    (args.out / "icr_opening.md").write_text(shown.to_markdown(index=False, floatfmt=".3g") + "\n")
    (args.out / "icr_opening.json").write_text(json.dumps(
        {"summary": summary, "rows": rows}, indent=2, default=float) + "\n")
    print(shown.to_markdown(index=False, floatfmt=".3g"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
