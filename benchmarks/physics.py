"""Benchmark of the physics stage (issue 13): labelled grasps per second with the default config.

Target: every grasp of the paper's objects (13 known + 11 silhouettes = 24 x 4,950 = 118,800) in
<= 20 minutes on 2 cores, i.e. >= 99 grasps/s with 2 processes (about 50 per core).

Each repeat labels a seeded sample of ``--grasps`` grasps of every object of the feature table
(all of them with ``--full``) with the config's physics section through
:func:`icrcage.physics.stage.compute_object` (no figures, no MLflow), the objects spread over
``--processes`` worker processes as the Snakemake jobs are (one job per object); the repeat's
figure is its wall time, from the first object to the last, after a warm-up in every worker.
The median over ``--repeats`` gives grasps/s and the projected time for 118,800 grasps; the
workers' CPU time gives the same for two cores of its own (a shared machine's other load does
not inflate it). Writes ``results/benchmarks/physics.{json,md}``.

    python benchmarks/physics.py                       # 3 repeats x 24 objects x 300 grasps
    python benchmarks/physics.py --grasps 1000 --repeats 5
    python benchmarks/physics.py --full --repeats 1    # all 118,800 grasps once
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
TARGET_S = 20 * 60.0


def _section(overrides: list[str]) -> tuple[dict, dict]:
    from icrcage import config
    from icrcage.schemas import compose as compose_tree

    cfg = compose_tree(["tracking.enabled=false", *overrides])
    return cfg["physics"], cfg["features"]


def _work(args) -> tuple[str, int, float, float, int]:
    name, grasps, overrides = args
    import logging

    logging.getLogger("icrcage.physics").setLevel(logging.WARNING)
    logging.getLogger("icrcage.grasp2d").setLevel(logging.WARNING)
    from icrcage.physics.stage import compute_object

    section, features = _section(overrides)
    section = {**section, "grasps": grasps, "figures": {**section["figures"], "enabled": False}}
    t, cpu = time.perf_counter(), time.process_time()
    table, info = compute_object(section, name, features, progress=False)
    return (name, len(table), time.perf_counter() - t, time.process_time() - cpu,
            int(info["result"]["steps"].sum()))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grasps", type=int, default=300, help="grasps sampled per object")
    ap.add_argument("--full", action="store_true", help="every grasp (4,950 per object)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--processes", type=int, default=2)
    ap.add_argument("--out", type=Path, default=REPO / "results" / "benchmarks")
    ap.add_argument("overrides", nargs="*", help="Hydra overrides, e.g. physics.trials=8")
    args = ap.parse_args(argv)
    os.environ.setdefault("ICRCAGE_TRACKING", "0")
    section, features = _section(args.overrides)
    from icrcage.physics.settings import object_names

    names = object_names(section, features)
    total = len(names) * 4950
    grasps = None if args.full else args.grasps
    ctx = get_context("spawn")
    runs = []
    with ProcessPoolExecutor(args.processes, mp_context=ctx) as pool:
        # warm-up: every worker imports pymunk, shapely, the silhouettes' readers once
        list(pool.map(_work, [(names[0], 2, args.overrides)] * args.processes))
        for r in range(args.repeats):
            t = time.perf_counter()
            results = list(pool.map(_work, [(n, grasps, args.overrides) for n in names]))
            wall = time.perf_counter() - t
            count = sum(x[1] for x in results)
            cpu = sum(x[3] for x in results)
            runs.append({"wall_s": wall, "grasps": count, "grasps_per_s": count / wall,
                         "cpu_s": cpu, "grasps_per_cpu_s": count / cpu,
                         "pymunk_steps": sum(x[4] for x in results),
                         "per_object_grasps_per_cpu_s": {x[0]: x[1] / x[3] for x in results}})
            print(f"repeat {r + 1}/{args.repeats}: {count} grasps in {wall:.1f} s = "
                  f"{count / wall:.1f} grasps/s ({cpu:.1f} CPU s: {count / cpu:.1f} grasps per "
                  f"CPU second)", flush=True)
    rate = statistics.median(r["grasps_per_s"] for r in runs)
    projected = total / rate
    cpu_rate = statistics.median(r["grasps_per_cpu_s"] for r in runs)
    projected_cpu = total / (cpu_rate * args.processes)
    per_object = {n: statistics.median(r["per_object_grasps_per_cpu_s"][n] for r in runs)
                  for n in names}
    summary = {
        "machine": f"{platform.node()} {platform.processor() or platform.machine()}, "
                   f"{os.cpu_count()} CPUs",
        "load_average": os.getloadavg(), "python": sys.version.split()[0],
        "processes": args.processes, "objects": len(names), "grasps_per_object": grasps or 4950,
        "repeats": args.repeats, "overrides": args.overrides, "physics": section,
        "median_grasps_per_s": rate, "projected_s": projected, "total_grasps": total,
        "target_s": TARGET_S, "median_grasps_per_cpu_s": cpu_rate,
        "projected_s_from_cpu": projected_cpu, "meets_target": projected <= TARGET_S,
        "per_object_grasps_per_cpu_s": per_object, "runs": runs,
    }
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "physics.json").write_text(json.dumps(summary, indent=1) + "\n")
    lines = ["# Physics stage benchmark", "",
             f"{args.processes} processes, {grasps or 4950} grasps per object x {len(names)} "
             f"objects, median of {args.repeats} repeats: **{rate:.1f} grasps/s**; projected "
             f"{projected / 60:.1f} min for {total:,} grasps (target {TARGET_S / 60:.0f} min). "
             f"From CPU time: {cpu_rate:.1f} grasps per CPU second, {projected_cpu / 60:.1f} min "
             f"on {args.processes} cores of its own.", "",
             "| object | grasps per CPU second |", "|---|---:|"]
    lines += [f"| {n} | {v:.1f} |" for n, v in per_object.items()]
    (args.out / "physics.md").write_text("\n".join(lines) + "\n")
    print(f"median {rate:.1f} grasps/s with {args.processes} processes; {total:,} grasps in "
          f"{projected / 60:.1f} min (target {TARGET_S / 60:.0f} min): "
          f"{'meets' if projected <= TARGET_S else 'MISSES'} the target; from CPU time "
          f"{cpu_rate:.1f} grasps per CPU second: {projected_cpu / 60:.1f} min on "
          f"{args.processes} cores of its own")
    return 0


if __name__ == "__main__":
    sys.exit(main())
