"""Benchmark of the partial-cage stage (thesis §3.1): grasps per second with the default budget.

Targets: every grasp of the 13 known objects (13 x 4,950 = 64,350) in <= 20 minutes on 2 cores
(issue 5); >= 300 grasps/s on 2 cores at the default budget (issue 15). The objects are the stage's
(every object of the feature table: the known ones and the silhouettes, or ``cage.objects``).

Each repeat evaluates a seeded sample of ``--grasps`` grasps of every known object (all of them
with ``--full``) with the config's cage section (default budget) through
:func:`icrcage.cage.stage.compute_object`, the objects spread over ``--processes`` worker
processes as the Snakemake jobs are (one job per object); the repeat's figure is its wall time,
from the first object to the last, after a warm-up that loads the compiled kernels in every
worker. The median over ``--repeats`` gives grasps/s and the projected time for all the objects' grasps;
the workers' CPU time gives the same for two cores of its own (on a shared machine the wall time
also counts what other programs take).
Writes ``results/benchmarks/cage.{json,md}``.

    python benchmarks/cage.py                         # 3 repeats x every object x 300 grasps, 2 processes
    python benchmarks/cage.py "cage.objects=[circle,square]"   # some objects only
    python benchmarks/cage.py --grasps 1000 --repeats 5
    python benchmarks/cage.py --full --repeats 1      # every grasp of every object once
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
GRASPS_PER_OBJECT = 4950
TARGET_RATE = 300.0  # grasps/s on 2 cores (issue 15)


def _section(overrides: list[str]) -> tuple[dict, dict]:
    from icrcage import config
    from icrcage.schemas import compose as compose_tree

    cfg = compose_tree(["tracking.enabled=false", *overrides])
    return cfg["cage"], cfg["features"]


def _work(args) -> tuple[str, int, float, float]:
    name, grasps, overrides = args
    import logging

    logging.getLogger("icrcage.cage").setLevel(logging.WARNING)
    from icrcage.cage.stage import compute_object

    section, features = _section(overrides)
    section = {**section, "grasps": grasps, "figures": {**section["figures"], "enabled": False}}
    t, cpu = time.perf_counter(), time.process_time()
    table, _ = compute_object(section, name, features["contacts"], progress=False,
                              features=features)
    return name, len(table), time.perf_counter() - t, time.process_time() - cpu


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grasps", type=int, default=300, help="grasps sampled per object")
    ap.add_argument("--full", action="store_true", help="every grasp (4,950 per object)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--processes", type=int, default=2)
    ap.add_argument("--out", type=Path, default=REPO / "results" / "benchmarks")
    ap.add_argument("overrides", nargs="*", help="Hydra overrides, e.g. cage.planning.budget=500")
    args = ap.parse_args(argv)
    os.environ.setdefault("ICRCAGE_TRACKING", "0")
    section, features = _section(args.overrides)
    from icrcage.cage.settings import object_names

    names = object_names(section, features)
    grasps = None if args.full else args.grasps
    ctx = get_context("spawn")
    runs = []
    with ProcessPoolExecutor(args.processes, mp_context=ctx) as pool:
        # warm-up: every worker loads numba's cached kernels, OMPL and pymunk once
        list(pool.map(_work, [(names[0], 2, args.overrides)] * args.processes))
        for r in range(args.repeats):
            t = time.perf_counter()
            jobs = [(n, grasps, args.overrides) for n in names]
            results = list(pool.map(_work, jobs))
            wall = time.perf_counter() - t
            count = sum(n for _, n, _, _ in results)
            cpu = sum(c for _, _, _, c in results)
            runs.append({"wall_s": wall, "grasps": count, "grasps_per_s": count / wall,
                         "cpu_s": cpu, "grasps_per_cpu_s": count / cpu,
                         "per_object_s": {name: s for name, _, s, _ in results},
                         "per_object_cpu_s": {name: c for name, _, _, c in results},
                         "per_object_grasps_per_s": {name: n / c for name, n, _, c in results}})
            print(f"repeat {r + 1}/{args.repeats}: {count} grasps in {wall:.1f} s = "
                  f"{count / wall:.1f} grasps/s ({cpu:.1f} CPU s: {count / cpu:.1f} grasps per "
                  f"CPU second)", flush=True)
    total_grasps = GRASPS_PER_OBJECT * len(names)
    rate = statistics.median(r["grasps_per_s"] for r in runs)
    projected = total_grasps / rate
    # CPU time does not count what other programs on a shared machine take from the workers:
    # the projection for two cores of its own
    cpu_rate = statistics.median(r["grasps_per_cpu_s"] for r in runs)
    projected_cpu = total_grasps / (cpu_rate * args.processes)
    per_object = {n: statistics.median(r["per_object_grasps_per_s"][n] for r in runs)
                  for n in names}
    summary = {
        "machine": f"{platform.node()} {platform.processor() or platform.machine()}, "
                   f"{os.cpu_count()} CPUs",
        "python": sys.version.split()[0], "processes": args.processes,
        "grasps_per_object": grasps or 4950, "repeats": args.repeats,
        "overrides": args.overrides,
        "planning": section["planning"], "physics": section["physics"],
        "objects": names, "all_grasps": total_grasps,
        "median_grasps_per_s": rate, "projected_s_all": projected, "target_rate": TARGET_RATE,
        "median_grasps_per_cpu_s": cpu_rate, "projected_s_all_from_cpu": projected_cpu,
        "meets_target": rate >= TARGET_RATE,
        "meets_target_from_cpu": cpu_rate * args.processes >= TARGET_RATE,
        "per_object_grasps_per_cpu_s": per_object,
        "runs": runs,
    }
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "cage.json").write_text(json.dumps(summary, indent=1) + "\n")
    lines = ["# Partial-cage stage benchmark", "",
             f"{args.processes} processes, {grasps or 4950} grasps per object x {len(names)} "
             f"objects, median of {args.repeats} repeats: **{rate:.1f} grasps/s** (target "
             f"{TARGET_RATE:.0f}); projected {projected / 60:.1f} min for all {total_grasps:,} "
             f"grasps. From CPU time: {cpu_rate:.1f} grasps per CPU second, "
             f"{cpu_rate * args.processes:.1f} grasps/s and {projected_cpu / 60:.1f} min on "
             f"{args.processes} cores of its own.", "",
             "| object | grasps per CPU second |", "|---|---:|"]
    lines += [f"| {n} | {v:.1f} |" for n, v in per_object.items()]
    (args.out / "cage.md").write_text("\n".join(lines) + "\n")
    print(f"median {rate:.1f} grasps/s with {args.processes} processes (target "
          f"{TARGET_RATE:.0f}: {'meets' if rate >= TARGET_RATE else 'MISSES'} it); all "
          f"{total_grasps:,} grasps of {len(names)} objects in {projected / 60:.1f} min; from CPU "
          f"time {cpu_rate:.1f} grasps per CPU second: {cpu_rate * args.processes:.1f} grasps/s, "
          f"{projected_cpu / 60:.1f} min on {args.processes} cores of its own")
    return 0


if __name__ == "__main__":
    sys.exit(main())
