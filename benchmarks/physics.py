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

import sys
import time

from grasp_rate import Timed, compose, measure, parser, summarize, write

TARGET_S = 20 * 60.0


def _work(args) -> Timed:
    name, grasps, overrides = args
    import logging

    logging.getLogger("icrcage.physics").setLevel(logging.WARNING)
    logging.getLogger("icrcage.grasp2d").setLevel(logging.WARNING)
    from icrcage.physics.stage import compute_object

    cfg = compose(overrides)
    section, features = cfg["physics"], cfg["features"]
    section = {**section, "grasps": grasps, "figures": {**section["figures"], "enabled": False}}
    t, cpu = time.perf_counter(), time.process_time()
    table, info = compute_object(section, name, features, progress=False)
    return Timed(name, len(table), time.perf_counter() - t, time.process_time() - cpu,
                 {"pymunk_steps": int(info["result"]["steps"].sum())})


def main(argv=None) -> int:
    args = parser(__doc__, "physics.trials=8").parse_args(argv)
    from icrcage.physics.settings import object_names

    cfg = compose(args.overrides)
    names = object_names(cfg["physics"], cfg["features"])
    runs = measure(_work, names, None if args.full else args.grasps, args.overrides,
                   args.processes, args.repeats)
    summary = summarize(runs, names, args)
    projected = summary["projected_s_all"]
    summary.update({"physics": cfg["physics"], "target_s": TARGET_S,
                    "meets_target": projected <= TARGET_S})
    verdict = (f"Target {TARGET_S / 60:.0f} min: {'met' if projected <= TARGET_S else 'MISSED'}.")
    write(args.out, "physics", "Physics stage benchmark", summary, verdict)
    return 0


if __name__ == "__main__":
    sys.exit(main())
