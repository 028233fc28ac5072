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

import sys
import time

from grasp_rate import Timed, compose, measure, parser, summarize, write

TARGET_RATE = 300.0  # grasps/s on 2 cores (issue 15)


def _work(args) -> Timed:
    name, grasps, overrides = args
    import logging

    logging.getLogger("icrcage.cage").setLevel(logging.WARNING)
    from icrcage.cage.stage import compute_object

    cfg = compose(overrides)
    section, features = cfg["cage"], cfg["features"]
    section = {**section, "grasps": grasps, "figures": {**section["figures"], "enabled": False}}
    t, cpu = time.perf_counter(), time.process_time()
    table, _ = compute_object(section, name, features["contacts"], progress=False,
                              features=features)
    return Timed(name, len(table), time.perf_counter() - t, time.process_time() - cpu)


def main(argv=None) -> int:
    args = parser(__doc__, "cage.planning.budget=500").parse_args(argv)
    from icrcage.cage.settings import object_names

    cfg = compose(args.overrides)
    names = object_names(cfg["cage"], cfg["features"])
    runs = measure(_work, names, None if args.full else args.grasps, args.overrides,
                   args.processes, args.repeats)
    summary = summarize(runs, names, args)
    rate, cpu_rate = summary["median_grasps_per_s"], summary["median_grasps_per_cpu_s"]
    summary.update({"planning": cfg["cage"]["planning"], "physics": cfg["cage"]["physics"],
                    "target_rate": TARGET_RATE, "meets_target": rate >= TARGET_RATE,
                    "meets_target_from_cpu": cpu_rate * args.processes >= TARGET_RATE})
    verdict = (f"Target {TARGET_RATE:.0f} grasps/s: {'met' if rate >= TARGET_RATE else 'MISSED'} "
               f"in wall time, {'met' if cpu_rate * args.processes >= TARGET_RATE else 'MISSED'} "
               "from CPU time.")
    write(args.out, "cage", "Partial-cage stage benchmark", summary, verdict)
    return 0


if __name__ == "__main__":
    sys.exit(main())
