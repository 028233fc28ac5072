"""The harness of the per-object grasp-rate benchmarks (``cage.py``, ``physics.py``).

Both time a stage that works object by object (one Snakemake job per object): every repeat hands
each object's seeded sample of grasps to a pool of ``processes`` spawned workers, as two
Snakemake jobs would run side by side, after a warm-up that loads the compiled kernels and
libraries in every worker. A repeat's figure is its wall time from the first object to the last,
and the workers' CPU time (what the stage costs on cores of its own: a shared machine's other
load inflates the wall time but not the CPU time). This module owns the options, the pool, the
medians and the JSON/markdown reports; each benchmark gives the stage's work function.

A work function takes ``(object name, grasps or None, overrides)`` and returns a
:class:`Timed`.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from multiprocessing import get_context
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
#: grasps of one object: every pair of its 100 contact points
GRASPS_PER_OBJECT = 4950


@dataclass(frozen=True)
class Timed:
    """One object's share of a repeat."""

    name: str
    grasps: int
    wall_s: float
    cpu_s: float
    #: counts to sum over the objects (e.g. pymunk steps)
    totals: dict = field(default_factory=dict)


def parser(doc: str, override_example: str) -> argparse.ArgumentParser:
    """The options every grasp-rate benchmark takes."""
    ap = argparse.ArgumentParser(description=doc.splitlines()[0])
    ap.add_argument("--grasps", type=int, default=300, help="grasps sampled per object")
    ap.add_argument("--full", action="store_true", help="every grasp (4,950 per object)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--processes", type=int, default=2)
    ap.add_argument("--out", type=Path, default=REPO / "results" / "benchmarks")
    ap.add_argument("overrides", nargs="*", help=f"Hydra overrides, e.g. {override_example}")
    return ap


def compose(overrides: Sequence[str]) -> dict:
    """The config tree the benchmark's jobs see (MLflow off)."""
    from icrcage.schemas import compose as compose_tree

    return compose_tree(["tracking.enabled=false", *overrides])


def measure(work: Callable[[tuple], Timed], names: Sequence[str], grasps: int | None,
            overrides: Sequence[str], processes: int, repeats: int) -> list[dict]:
    """``repeats`` timed passes of ``work`` over every object of ``names``; one dict per pass."""
    os.environ.setdefault("ICRCAGE_TRACKING", "0")
    runs = []
    overrides = list(overrides)
    with ProcessPoolExecutor(processes, mp_context=get_context("spawn")) as pool:
        list(pool.map(work, [(names[0], 2, overrides)] * processes))  # warm-up in every worker
        for r in range(repeats):
            t = time.perf_counter()
            results = list(pool.map(work, [(n, grasps, overrides) for n in names]))
            wall = time.perf_counter() - t
            count = sum(x.grasps for x in results)
            cpu = sum(x.cpu_s for x in results)
            totals: dict = {}
            for x in results:
                for key, value in x.totals.items():
                    totals[key] = totals.get(key, 0) + value
            runs.append({"wall_s": wall, "grasps": count, "grasps_per_s": count / wall,
                         "cpu_s": cpu, "grasps_per_cpu_s": count / cpu, **totals,
                         "per_object_s": {x.name: x.wall_s for x in results},
                         "per_object_cpu_s": {x.name: x.cpu_s for x in results},
                         "per_object_grasps_per_cpu_s": {x.name: x.grasps / x.cpu_s
                                                         for x in results}})
            print(f"repeat {r + 1}/{repeats}: {count} grasps in {wall:.1f} s = "
                  f"{count / wall:.1f} grasps/s ({cpu:.1f} CPU s: {count / cpu:.1f} grasps per "
                  f"CPU second)", flush=True)
    return runs


def summarize(runs: list[dict], names: Sequence[str], args: argparse.Namespace) -> dict:
    """Medians over the repeats and the projections for every grasp of ``names``."""
    total = GRASPS_PER_OBJECT * len(names)
    rate = statistics.median(r["grasps_per_s"] for r in runs)
    cpu_rate = statistics.median(r["grasps_per_cpu_s"] for r in runs)
    return {
        "machine": f"{platform.node()} {platform.processor() or platform.machine()}, "
                   f"{os.cpu_count()} CPUs",
        "load_average": os.getloadavg(), "python": sys.version.split()[0],
        "processes": args.processes,
        "grasps_per_object": GRASPS_PER_OBJECT if args.full else args.grasps,
        "repeats": args.repeats, "overrides": args.overrides, "objects": list(names),
        "all_grasps": total, "median_grasps_per_s": rate, "projected_s_all": total / rate,
        "median_grasps_per_cpu_s": cpu_rate,
        # CPU time does not count what other programs take from the workers: the projection
        # for cores of its own
        "projected_s_all_from_cpu": total / (cpu_rate * args.processes),
        "per_object_grasps_per_cpu_s": {
            n: statistics.median(r["per_object_grasps_per_cpu_s"][n] for r in runs) for n in names},
        "runs": runs,
    }


def headline(summary: dict) -> str:
    """One sentence: processes, sample, wall and CPU rates, projections."""
    s = summary
    return (f"{s['processes']} processes, {s['grasps_per_object']} grasps per object x "
            f"{len(s['objects'])} objects, median of {s['repeats']} repeats: "
            f"**{s['median_grasps_per_s']:.1f} grasps/s**, projected "
            f"{s['projected_s_all'] / 60:.1f} min for all {s['all_grasps']:,} grasps. From CPU "
            f"time: {s['median_grasps_per_cpu_s']:.1f} grasps per CPU second, "
            f"{s['projected_s_all_from_cpu'] / 60:.1f} min on {s['processes']} cores of its own.")


def write(out: Path, name: str, title: str, summary: dict, verdict: str) -> None:
    """``<out>/<name>.json`` (everything) and ``<out>/<name>.md`` (the headline, the verdict and
    the per-object rates); prints the headline and the verdict."""
    import pandas as pd

    out.mkdir(parents=True, exist_ok=True)
    (out / f"{name}.json").write_text(json.dumps(summary, indent=1) + "\n")
    per_object = pd.DataFrame({"object": list(summary["per_object_grasps_per_cpu_s"]),
                               "grasps per CPU second": [
                                   round(v, 1)
                                   for v in summary["per_object_grasps_per_cpu_s"].values()]})
    text = "\n\n".join([f"# {title}", f"{headline(summary)} {verdict}",
                        per_object.to_markdown(index=False)])
    (out / f"{name}.md").write_text(text + "\n")
    print(headline(summary).replace("**", ""), verdict)
