"""Benchmark of the 2D feature table (thesis chapter 4): the target is <= 30 s on 2 cores.

The whole table of the issue: the 13 known objects and 11 unknown ones (scikit-image's horse and the
first ten MPEG-7 silhouettes of ``--mpeg7``, default the repository's ``data/mpeg7``: one of each
of ten classes, the paper preset's), 4,950 grasps each, the
eight features and D_S. Each repeat runs :func:`icrcage.grasp2d.stage.build_table` from the
polygon files and images to the finished DataFrame, in this process (so after the first repeat the
numba kernels are loaded); the first repeat is also reported alone ("cold": it loads the engine's
compiled kernels from their cache). A last run in a fresh process times the whole
``icrcage features`` command with figures off (imports, table, Parquet, JSON files).

Writes ``results/benchmarks/features.{json,md,png}`` (the png: per-object times and the total
against the target).

    python benchmarks/features.py                  # 5 repeats, median reported
    python benchmarks/features.py --repeats 9 --mpeg7 /data/mpeg7
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
TARGET_S = 30.0


def section_for(mpeg7: Path) -> dict:
    from icrcage.grasp2d.stage import merged

    return merged({
        "silhouettes": {"skimage": ["horse"],
                        "folders": [{"path": str(mpeg7), "first": 10, "required": True}]},
        "figures": {"enabled": False},
    })


def per_object_times(section: dict) -> dict[str, float]:
    """Seconds per object (contacts + features + D_S) from one more run's progress log."""
    import re

    records: dict[str, float] = {}

    class Grab(logging.Handler):
        def emit(self, record):
            m = re.match(r"features: (\S+) \(\d+/\d+, \w+\): \d+ grasps in ([0-9.]+) s",
                         record.getMessage())
            if m:
                records[m[1]] = float(m[2])

    from icrcage.grasp2d.stage import build_table

    log = logging.getLogger("icrcage.grasp2d")
    handler = Grab()
    log.addHandler(handler)
    old = log.level
    log.setLevel(logging.INFO)
    try:
        build_table(section)
    finally:
        log.removeHandler(handler)
        log.setLevel(old)
    return records


def cli_seconds(mpeg7: Path) -> float:
    """Wall time of ``icrcage features`` (figures off, tracking off) in a fresh process."""
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, ICRCAGE_TRACKING="0")
        cmd = [sys.executable, "-m", "icrcage.cli", "features", "-q",
               "features.figures.enabled=false",
               f"features.silhouettes.folders=[{{path:{mpeg7},first:10,required:true}}]",
               f"features.out_dir={tmp}/features", f"features.objects_dir={tmp}/objects2d"]
        t = time.perf_counter()
        res = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=REPO)
        wall = time.perf_counter() - t
        if res.returncode != 0:
            raise SystemExit(f"icrcage features failed:\n{res.stderr}")
        return wall


def figure(per_object: dict[str, float], median: float, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4), gridspec_kw={"width_ratios": [4, 1]})
    names = list(per_object)
    a.bar(range(len(names)), [per_object[n] * 1000 for n in names], color="tab:blue")
    a.set_xticks(range(len(names)), names, rotation=70, fontsize=7)
    a.set_ylabel("ms per object (4,950 grasps, 8 features, D_S)")
    a.set_title("Per object")
    b.bar([0], [median], color="tab:green", label="whole table (median)")
    b.axhline(TARGET_S, color="red", ls="--", label=f"target {TARGET_S:g} s")
    b.set_xticks([])
    b.set_ylabel("seconds")
    b.set_ylim(0, TARGET_S * 1.1)
    b.legend(fontsize=7)
    b.set_title(f"{len(names)} objects: {median:.2f} s")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--mpeg7", type=Path, default=REPO / "data" / "mpeg7")
    p.add_argument("--out", type=Path, default=REPO / "results" / "benchmarks")
    p.add_argument("--no-cli", action="store_true", help="skip the fresh-process CLI timing")
    args = p.parse_args()
    if not args.mpeg7.is_dir():
        raise SystemExit(f"{args.mpeg7}: the MPEG-7 silhouettes are needed (--mpeg7 DIR)")
    os.environ.setdefault("ICRCAGE_TRACKING", "0")

    from icrcage.grasp2d.stage import build_table

    section = section_for(args.mpeg7)
    times, rows, objects = [], 0, 0
    for _ in range(max(1, args.repeats)):
        t = time.perf_counter()
        table, info = build_table(section, progress=False)
        times.append(time.perf_counter() - t)
        rows, objects = len(table), len(info["objects"])
    per_object = per_object_times(section)
    cli_s = None if args.no_cli else cli_seconds(args.mpeg7)
    median = statistics.median(times)
    result = {
        "objects": objects, "rows": rows, "repeats": len(times), "times_s": times,
        "median_s": median, "cold_s": times[0], "cli_wall_s": cli_s, "target_s": TARGET_S,
        "per_object_s": per_object, "cpu_count": os.cpu_count(), "python": sys.version.split()[0],
        "platform": platform.platform(),
    }
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "features.json").write_text(json.dumps(result, indent=1) + "\n")
    lines = [
        "# Feature-table benchmark", "",
        f"{objects} objects x 4,950 grasps = {rows} rows, 8 features + D_S; "
        f"{os.cpu_count()} cores, Python {result['python']}", "",
        "| measure | seconds |", "|---|---:|",
        f"| whole table, median of {len(times)} (in process) | {median:.3f} |",
        f"| first repeat (cold kernels) | {times[0]:.3f} |",
    ]
    if cli_s is not None:
        lines.append(f"| `icrcage features` in a fresh process (figures off) | {cli_s:.3f} |")
    lines += [f"| target | {TARGET_S:g} |", ""]
    (args.out / "features.md").write_text("\n".join(lines))
    figure(per_object, median, args.out / "features.png")
    print("\n".join(lines))
    return 0 if median <= TARGET_S else 1


if __name__ == "__main__":
    sys.exit(main())
