"""Benchmark of Table 6: the 14 network structures x 10 folds on D_S of the paper experiment.

Builds the paper experiment's feature table once (``icrcage features``, figures off), then runs
the Table 6 jobs — one ``learn_cv`` job per structure on D_S, 50 generations + 250 L-BFGS
iterations, one torch thread each — through Snakemake with ``--cores`` cores (default 2), as the
pipeline does, MLflow tracking on (a private SQLite store), ``--runs`` times (median reported,
default 3). Prints and writes ``results/benchmarks/learn.json`` and ``.md``: wall time per run, the
median, the target (10 minutes on 2 cores), and the mean CV correlation and RMSE of every structure
of the last run (the target: the best structure >= 0.95).

    python benchmarks/learn.py                      # 3 runs, 2 cores
    python benchmarks/learn.py --runs 1 --structures N_t1 N_t20d --folds 3   # a smaller check

``--fold K`` times one fold instead, in this process (no Snakemake, no MLflow): fold K of
``--folds`` of one dataset (``--dataset``, default D_P) of a feature table (``--table``, e.g.
results/features/features.parquet of a paper run), trained as ``learn cv`` trains it (the
config's ``learn.train``, ``learn.seed`` + K, ``learn.threads``). It prints one JSON line per
repeat: CPU seconds of the fit (``time.process_time``, robust to a loaded machine) and of its two
phases, wall seconds, L-BFGS closure evaluations, the final training RMSE and a SHA-256 of the
weights and of the loss curve, so that two code versions can be checked for bit-identical fits:

    python benchmarks/learn.py --fold 8 --table results/features/features.parquet --dataset D_P
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
TARGET_S = 600.0
STRUCTURES = ["N_t1", "N_t3", "N_t5", "N_t11", "N_t5d", "N_t10d", "N_t20d",
              "N_m1", "N_m3", "N_m5", "N_m11", "N_m5d", "N_m10d", "N_m20d"]


def env() -> dict[str, str]:
    e = {k: v for k, v in os.environ.items()
         if k not in ("MLFLOW_TRACKING_URI", "ICRCAGE_PARENT_RUN_ID", "ICRCAGE_TRACKING",
                      "ICRCAGE_MLFLOW_ARTIFACTS", "ICRCAGE_CONFIG_DIR", "SNAKEMAKE_PROFILE")}
    e["PATH"] = f"{BIN}{os.pathsep}{e.get('PATH', '')}"
    return e


def time_fold(args) -> int:
    """``--fold``: fit fold ``args.fold`` of one dataset ``args.repeat`` times; one JSON line each."""
    import hashlib
    import resource

    import numpy as np
    import torch

    from icrcage.config import section_defaults
    from icrcage.learn import cv, datasets as ds, networks
    from icrcage.learn.train import GraspQualityRegressor, TrainSettings, set_torch_threads

    learn = section_defaults("learn")
    set_torch_threads(learn["threads"])
    c0 = time.process_time()
    table = ds.read_table(args.table)
    d = ds.Dataset(args.dataset, (args.dataset,))  # one label source of the table
    rows, y = ds.dataset_rows(table, d)
    used, _ = ds.select_features(table, rows, d.name)
    X = table[used].to_numpy(dtype=np.float64)[rows]
    load_cpu = time.process_time() - c0
    train = cv.make_folds(len(y), args.folds, learn["seed"]) != args.fold
    evals = [0]
    plain = networks.forward

    def counting(struct, params, x):  # counts the closure's evaluations (a gradient is taken)
        evals[0] += bool(params.requires_grad and params.dim() == 1)
        return plain(struct, params, x)

    networks.forward = counting
    for r in range(args.repeat):
        evals[0] = 0
        f0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
        c0, t0 = time.process_time(), time.perf_counter()
        model = GraspQualityRegressor(args.structure, TrainSettings(**learn["train"]),
                                      random_state=learn["seed"] + args.fold).fit(X[train], y[train])
        cpu, wall = time.process_time() - c0, time.perf_counter() - t0
        test = cv.fold_metrics(y[~train], model.predict(X[~train]), (float(y.min()), float(y.max())))
        params = model.params_.detach().contiguous().numpy().tobytes()
        curve = np.asarray(model.loss_curve_, dtype=np.float64).tobytes()
        print(json.dumps({
            "dataset": args.dataset, "structure": args.structure, "fold": args.fold,
            "repeat": r, "rows": int(train.sum()), "features": used, "load_cpu_s": load_cpu,
            "fit_cpu_s": cpu, "fit_wall_s": wall, "phase_wall_s": model.fit_time_s_,
            "n_iter": model.n_iter_, "closure_evaluations": evals[0],
            "minor_page_faults": resource.getrusage(resource.RUSAGE_SELF).ru_minflt - f0,
            "train_rmse": model.loss_curve_[-1] if model.loss_curve_ else None,
            "test_rmse": test["rmse"], "test_correlation": test["correlation"],
            "weights_sha256": hashlib.sha256(params).hexdigest(),
            "curve_sha256": hashlib.sha256(curve).hexdigest(),
            "loadavg": os.getloadavg()[0], "torch": torch.__version__,
        }), flush=True)
    networks.forward = plain
    return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--cores", type=int, default=2)
    ap.add_argument("--structures", nargs="+", default=STRUCTURES)
    ap.add_argument("--folds", type=int, default=10)
    ap.add_argument("--out", default=str(REPO / "results" / "benchmarks"))
    ap.add_argument("--fold", type=int, default=None, help="time this one fold in-process")
    ap.add_argument("--table", default=str(REPO / "results" / "features" / "features.parquet"))
    ap.add_argument("--dataset", default="D_P")
    ap.add_argument("--structure", default="N_t20d")
    ap.add_argument("--repeat", type=int, default=1)
    args = ap.parse_args()
    if args.fold is not None:
        return time_fold(args)

    work = Path(tempfile.mkdtemp(prefix="icrcage-bench-learn-"))
    for name in ("Snakefile", "config", "workflow", "profiles"):
        src = REPO / name
        (shutil.copytree if src.is_dir() else shutil.copy2)(src, work / name)
    # cage.enabled=false: the partial-cage stage upstream of the feature table is not what is timed;
    # D_S then has the eight thesis features
    overrides = (f"cage.enabled=false learn.folds={args.folds} "
                 f"'learn.structures=[{','.join(args.structures)}]' "
                 f"learn.best={args.structures[-1] if 'N_t20d' not in args.structures else 'N_t20d'}")
    targets = [f"results/learn/cv/D_S/{s}/cv.json" for s in args.structures]
    # the feature table first (not timed)
    t0 = time.perf_counter()
    res = subprocess.run([str(BIN / "snakemake"), "results/features/features.parquet", "--cores",
                          str(args.cores), "--config", f"overrides={overrides}"],
                         cwd=work, env=env(), capture_output=True, text=True)
    if res.returncode != 0:
        print(res.stdout[-3000:], res.stderr[-5000:])
        return 1
    print(f"feature table: {time.perf_counter() - t0:.1f} s", flush=True)
    walls = []
    for k in range(args.runs):
        shutil.rmtree(work / "results" / "learn", ignore_errors=True)
        t0 = time.perf_counter()
        res = subprocess.run([str(BIN / "snakemake"), *targets, "--cores", str(args.cores),
                              "--config", f"overrides={overrides}"],
                             cwd=work, env=env(), capture_output=True, text=True)
        wall = time.perf_counter() - t0
        if res.returncode != 0:
            print(res.stdout[-3000:], res.stderr[-5000:])
            return 1
        walls.append(wall)
        print(f"run {k + 1}/{args.runs}: {wall:.1f} s", flush=True)
    rows = []
    for s in args.structures:
        cv = json.loads((work / "results" / "learn" / "cv" / "D_S" / s / "cv.json").read_text())
        sm = cv["summary"]
        fit = [f["fit_s"] for f in cv["per_fold"]]
        rows.append({"structure": s, "rows": cv["rows"], "rmse_mean": sm["rmse_mean"],
                     "correlation_mean": sm["correlation_mean"],
                     "correlation_std": sm["correlation_std"],
                     "fit_s_mean": statistics.mean(fit)})
    median = statistics.median(walls)
    best = max(rows, key=lambda r: r["correlation_mean"])
    report = {
        "machine": f"{platform.node()} {platform.processor() or platform.machine()}, "
                   f"{os.cpu_count()} CPUs visible, --cores {args.cores}",
        "structures": len(args.structures), "folds": args.folds, "walls_s": walls,
        "median_s": median, "target_s": TARGET_S, "meets_target": median <= TARGET_S,
        "best_structure": best["structure"], "best_correlation": best["correlation_mean"],
        "per_structure": rows,
    }
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "learn.json").write_text(json.dumps(report, indent=1))
    lines = [f"# Table 6 benchmark: {len(args.structures)} structures x {args.folds} folds on D_S", "",
             f"- machine: {report['machine']}",
             f"- wall per run (s): {', '.join(f'{w:.1f}' for w in walls)}; median {median:.1f} s "
             f"(target {TARGET_S:.0f} s: {'met' if median <= TARGET_S else 'MISSED'})", "",
             "| structure | rows | mean test RMSE | mean correlation | sd | mean fit (s) |",
             "|---|---:|---:|---:|---:|---:|"]
    lines += [f"| {r['structure']} | {r['rows']} | {r['rmse_mean']:.4f} | {r['correlation_mean']:.4f} | "
              f"{r['correlation_std']:.4f} | {r['fit_s_mean']:.2f} |" for r in rows]
    (out / "learn.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
