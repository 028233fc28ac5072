"""Benchmark of the quick experiment through Slurm against the local executor (issue 7).

Target: through the local single-node Slurm (scripts/slurm-local.sh) the quick experiment finishes
within 3 minutes (180 s) more than with the local executor on 2 cores.

Each repeat runs the quick experiment twice, one run right after the other: with the local
executor (``--cores 2``) and with ``--profile profiles/slurm``, each in a fresh copy of the
workflow (Snakefile, config/, workflow/, profiles/) in a temporary folder, with its own MLflow
store and its own empty config cache (what a first run meets). The order alternates between
repeats, so a machine that warms up or slows down favours neither. Figures: the median wall time
of each executor, the median of the per-repeat differences (Slurm minus local), and how many
Slurm jobs a run submitted. Writes ``results/benchmarks/slurm.{json,md}``.

Needs a running Slurm whose partition is ``$ICRCAGE_SLURM_PARTITION`` (default ``local``);
``--up`` starts one with ``scripts/slurm-local.sh up`` (root) and takes it down at the end.

    sudo scripts/slurm-local.sh up && python benchmarks/slurm.py     # 3 repeats (~25 min)
    python benchmarks/slurm.py --up --repeats 5
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
WORKFLOW_FILES = ("Snakefile", "config", "workflow", "profiles")
SCRIPT = REPO / "scripts" / "slurm-local.sh"
TARGET_OVERHEAD_S = 180.0
QUICK = "overrides=experiment=quick"
SUBMITTED = re.compile(r"has been submitted with SLURM jobid (\d+)")
#: variables of the calling shell that must not reach the runs (each gets its own store)
DROP = ("MLFLOW_TRACKING_URI", "ICRCAGE_PARENT_RUN_ID", "ICRCAGE_TRACKING",
        "ICRCAGE_MLFLOW_ARTIFACTS", "ICRCAGE_CONFIG_DIR", "ICRCAGE_CONFIG_CACHE",
        "SNAKEMAKE_PROFILE")


def _run(kind: str, root: Path, cores: int, partition: str) -> dict:
    work = root / kind
    work.mkdir(parents=True)
    for name in WORKFLOW_FILES:
        src = REPO / name
        (shutil.copytree if src.is_dir() else shutil.copy2)(src, work / name)
    env = {k: v for k, v in os.environ.items() if k not in DROP}
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    env["ICRCAGE_CONFIG_CACHE"] = str(root / f"{kind}-config-cache")
    env["ICRCAGE_SLURM_PARTITION"] = partition
    executor = (["--cores", str(cores)] if kind == "local" else ["--profile", "profiles/slurm"])
    cmd = [sys.executable, "-m", "snakemake", *executor, "--config", QUICK]
    t0 = time.monotonic()
    res = subprocess.run(cmd, cwd=work, env=env, capture_output=True, text=True)
    wall = time.monotonic() - t0
    out = res.stdout + res.stderr
    if res.returncode != 0:
        sys.exit(f"slurm benchmark: the {kind} run failed (exit {res.returncode}) in {work}:\n"
                 f"{out[-4000:]}")
    return {"executor": kind, "wall_s": wall, "slurm_jobs": len(SUBMITTED.findall(out))}


def _slurm(action: str, partition: str) -> None:
    res = subprocess.run(["bash", str(SCRIPT), action], capture_output=True, text=True,
                         env={**os.environ, "ICRCAGE_SLURM_PARTITION": partition})
    if res.returncode != 0:
        sys.exit((res.stderr.strip().splitlines() or [f"slurm-local.sh {action} failed"])[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--cores", type=int, default=2, help="cores of the local run")
    ap.add_argument("--up", action="store_true",
                    help="start a local Slurm first (scripts/slurm-local.sh up, as root) and "
                         "take it down at the end")
    ap.add_argument("--out", type=Path, default=REPO / "results" / "benchmarks")
    args = ap.parse_args(argv)
    if args.repeats < 1:
        ap.error("--repeats must be at least 1")
    partition = os.environ.get("ICRCAGE_SLURM_PARTITION", "local")
    if args.up:
        _slurm("up", partition)
    elif shutil.which("sinfo") is None:
        sys.exit("slurm benchmark: no Slurm on PATH (start one: sudo scripts/slurm-local.sh up, "
                 "or pass --up)")
    pairs = []
    try:
        for r in range(args.repeats):
            order = ("local", "slurm") if r % 2 == 0 else ("slurm", "local")
            with tempfile.TemporaryDirectory(prefix="icrcage-slurm-bench-") as tmp:
                runs = {kind: _run(kind, Path(tmp), args.cores, partition) for kind in order}
            diff = runs["slurm"]["wall_s"] - runs["local"]["wall_s"]
            pairs.append({"order": list(order), "local_s": runs["local"]["wall_s"],
                          "slurm_s": runs["slurm"]["wall_s"], "overhead_s": diff,
                          "slurm_jobs": runs["slurm"]["slurm_jobs"]})
            print(f"repeat {r + 1}/{args.repeats} ({' then '.join(order)}): local "
                  f"{runs['local']['wall_s']:.0f} s, Slurm {runs['slurm']['wall_s']:.0f} s "
                  f"({runs['slurm']['slurm_jobs']} jobs): +{diff:.0f} s", flush=True)
    finally:
        if args.up:
            _slurm("down", partition)
    local = statistics.median(p["local_s"] for p in pairs)
    slurm = statistics.median(p["slurm_s"] for p in pairs)
    overhead = statistics.median(p["overhead_s"] for p in pairs)
    meets = overhead <= TARGET_OVERHEAD_S
    summary = {
        "machine": f"{platform.node()} {platform.processor() or platform.machine()}, "
                   f"{os.cpu_count()} CPUs",
        "python": sys.version.split()[0], "cores": args.cores, "repeats": args.repeats,
        "partition": partition, "median_local_s": local, "median_slurm_s": slurm,
        "median_overhead_s": overhead, "target_overhead_s": TARGET_OVERHEAD_S,
        "meets_target": meets, "pairs": pairs,
    }
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "slurm.json").write_text(json.dumps(summary, indent=1) + "\n")
    lines = ["# Quick experiment: local executor vs local Slurm", "",
             f"Median of {args.repeats} repeats: local ({args.cores} cores) **{local:.0f} s**, "
             f"through Slurm **{slurm:.0f} s**; median overhead **+{overhead:.0f} s** "
             f"(target +{TARGET_OVERHEAD_S:.0f} s).", "",
             "| repeat | order | local s | Slurm s | overhead s | Slurm jobs |",
             "|---:|---|---:|---:|---:|---:|"]
    lines += [f"| {i + 1} | {' then '.join(p['order'])} | {p['local_s']:.0f} | "
              f"{p['slurm_s']:.0f} | {p['overhead_s']:+.0f} | {p['slurm_jobs']} |"
              for i, p in enumerate(pairs)]
    (args.out / "slurm.md").write_text("\n".join(lines) + "\n")
    print(f"median: local {local:.0f} s, Slurm {slurm:.0f} s, overhead +{overhead:.0f} s "
          f"(target +{TARGET_OVERHEAD_S:.0f} s): {'meets' if meets else 'MISSES'} the target")
    return 0


if __name__ == "__main__":
    sys.exit(main())
