"""An ICR job's start-up as the workflow runs it: wall time of the whole process, per tracking mode.

A 320-triangle sphere (the work is negligible), ``icrcage icr MESH --theta 20 --backend cpu
--threads 2 --repeats 3 --out DIR`` as a fresh process, the modes taking turns ``--pairs`` times
(the machine may be loaded: medians of interleaved runs, the load printed with each):

* ``off``: ``--no-track``;
* ``direct``: tracking on, the run logged by the job itself, nested under a parent run as in the
  workflow (``$ICRCAGE_PARENT_RUN_ID``, ``$MLFLOW_TRACKING_URI`` of a fresh SQLite store);
* ``defer``: ``--defer-track``, the job only writes its run record (``mlflow_run.json``), as the
  workflow's ICR jobs do; then ``icrcage track`` logs all the records of the ``defer`` runs at
  once (timed twice: the second time finds them logged and logs nothing);
* ``stage-on``, ``stage-off``: not ICR, a stage job's MLflow part alone (:data:`STAGE_JOB`), with
  tracking on and off: the price a cage, physics or figures job paid for its run when it opened
  it itself;
* ``stage-record``: the same job as the workflow runs it now (``$ICRCAGE_RUN_RECORDS`` set): it
  only writes its run's record; then the records of all its rounds are logged at once
  (:func:`icrcage.run_records.log_folder`, what the Snakefile's ``onsuccess`` does), timed.

    python benchmarks/icr_startup.py                      # every mode; 7 rounds
    python benchmarks/icr_startup.py --modes off direct --pairs 5
    python benchmarks/icr_startup.py --modes stage-off stage-on stage-record --records 0

Everything is written under a temporary folder (``--keep DIR`` keeps it there).
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

MODES = ("off", "direct", "defer", "stage-off", "stage-on", "stage-record")
#: a stage job's MLflow part alone (what a cage, physics or figures job pays for its run): a
#: fresh process opens a stage run with 40 params, logs 5 metrics and 2 files; "stage-off" is the
#: same process with tracking off, so the difference is the price of the run
STAGE_JOB = """
import sys
from icrcage.tracking import stage_run
params = {"section": {f"key{k}": k * 0.5 for k in range(40)}}
with stage_run("cage", params, run_name="cage square") as run:
    run.log_metrics({f"m{k}": k for k in range(5)})
    for path in sys.argv[1:]:
        run.log_artifact(path)
"""


def _sphere(path: Path) -> None:
    from icrcage.mesh.io import write_ply
    from icrcage.mesh.primitives import ico_sphere

    vertices, faces = ico_sphere(4)  # 20 * 4^2 = 320 triangles
    write_ply(path, vertices, faces)


def _icrcage() -> str:
    return str(Path(sys.executable).with_name("icrcage"))


def _load() -> str:
    return "/".join(f"{x:.1f}" for x in os.getloadavg())


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--modes", nargs="+", default=list(MODES), choices=MODES)
    p.add_argument("--pairs", type=int, default=7, help="rounds (each runs every mode once)")
    p.add_argument("--keep", type=Path, default=None, help="work in this folder and keep it")
    p.add_argument("--records", type=int, default=117,
                   help="icrcage track is also timed on this many records (copies of a defer "
                        "run's folder, each with its own id; the paper run has 117)")
    args = p.parse_args(argv)
    root = args.keep or Path(tempfile.mkdtemp(prefix="icr_startup_"))
    root.mkdir(parents=True, exist_ok=True)
    mesh = root / "sphere_s.ply"
    _sphere(mesh)
    from icrcage import tracking

    uri = tracking.normalize_uri(f"sqlite:///{root / 'mlflow.db'}")
    env = {**os.environ, tracking.ENV_URI: uri, tracking.ENV_ARTIFACTS: str(root / "mlruns")}
    os.environ.update({k: env[k] for k in (tracking.ENV_URI, tracking.ENV_ARTIFACTS)})
    parent = tracking.start_parent_run(run_name="icr_startup")
    env[tracking.ENV_PARENT] = parent
    flags = {"off": ["--no-track"], "direct": [], "defer": ["--defer-track"]}
    artifacts = [str(mesh), str(root / "sphere_s.ply")]
    times: dict[str, list[float]] = {m: [] for m in args.modes}
    print(f"load before: {_load()}")
    # one untimed run first: numba's cache of the kernels, the store's schema
    subprocess.run([_icrcage(), "icr", str(mesh), "--theta", "20", "--backend", "cpu",
                    "--threads", "2", "--out", str(root / "warm"), "--no-track"],
                   env=env, check=True, capture_output=True)
    for k in range(args.pairs):
        for mode in args.modes:
            out = root / mode / f"run{k}"
            cmd = [_icrcage(), "icr", str(mesh), "--theta", "20", "--backend", "cpu",
                   "--threads", "2", "--repeats", "3", "--out", str(out), *flags.get(mode, [])]
            run_env = env
            if mode.startswith("stage-"):
                cmd = [sys.executable, "-c", STAGE_JOB, *artifacts]
                run_env = {**env, tracking.ENV_ENABLED: "0" if mode == "stage-off" else "1"}
                if mode == "stage-record":
                    run_env[tracking.ENV_RECORDS] = str(root / "stage-records")
            start = time.perf_counter()
            done = subprocess.run(cmd, env=run_env, capture_output=True, text=True)
            if done.returncode:
                sys.exit(f"{' '.join(cmd)}: rc {done.returncode}\n{done.stderr[-3000:]}")
            times[mode].append(time.perf_counter() - start)
        print(f"round {k + 1}: " + ", ".join(f"{m} {times[m][-1]:.2f} s" for m in args.modes)
              + f"  (load {_load()})")
    for mode in args.modes:
        print(f"{mode:>6}: median {statistics.median(times[mode]):.2f} s "
              f"(min {min(times[mode]):.2f}, max {max(times[mode]):.2f}, n={len(times[mode])})")
    if "defer" in args.modes:
        import json
        import uuid

        from icrcage.run_records import RECORD_FILE

        many = root / "many"
        for k in range(args.records):  # the paper run's count of ICR jobs
            shutil.copytree(root / "defer" / "run0", many / f"job{k}")
            record = json.loads((many / f"job{k}" / RECORD_FILE).read_text())
            record["id"] = uuid.uuid4().hex
            (many / f"job{k}" / RECORD_FILE).write_text(json.dumps(record))
        for folder, n in ((root / "defer", args.pairs), (many, args.records)):
            for label in ("first", "again"):
                start = time.perf_counter()
                subprocess.run([_icrcage(), "track", str(folder),
                                "--index", str(root / f"index_{folder.name}_{label}.json")],
                               env=env, check=True, capture_output=True)
                print(f"icrcage track, {n} records, {label}: "
                      f"{time.perf_counter() - start:.2f} s (load {_load()})")
    if "stage-record" in args.modes:
        from icrcage import run_records

        start = time.perf_counter()
        done = run_records.log_folder(root / "stage-records")
        print(f"log_folder, {done['new']} stage records: {time.perf_counter() - start:.2f} s "
              f"in this process, MLflow imported (load {_load()})")
    tracking.end_parent_run(parent)
    print(f"load after: {_load()}")
    if args.keep is None:
        shutil.rmtree(root, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
