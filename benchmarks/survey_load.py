"""Load benchmark of the survey app: many raters answering at once, on 127.0.0.1.

``icrcage survey serve`` runs in a subprocess (one uvicorn process, SQLite in WAL mode, as a lab
would start it) on an expert plan of 100 grasps (two objects, tests/survey_helpers.py). ``--raters``
(50) raters are invited; each one is a thread with its own keep-alive HTTP connection that asks for
its next grasp and answers it, ``--answers`` (100) times, all raters at once. Bounded: the run
stops after ``--timeout`` seconds (300) whatever is left. Measured per answer: the round trip of
``POST /api/answer`` (the reply carries the next grasp). Afterwards the database is read back:
every answer that got a 200 must be stored once (0 lost), and every rater must have exactly
``--answers`` rows.

Writes ``results/benchmarks/survey_load.{json,md}``; ``--repeats`` (3) fresh databases, the median
of the runs' p95 reported.

    python benchmarks/survey_load.py                    # 50 raters x 100 answers, 3 runs
    python benchmarks/survey_load.py --raters 10 --answers 20 --repeats 1
"""

from __future__ import annotations

import argparse
import http.client
import json
import os
import platform
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))
VALUES = (0.0, 0.25, 0.5, 0.75, 1.0)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _serve(plan: Path, db: Path, objects: Path, log: Path):
    port = _free_port()
    with open(log, "w") as fh:
        proc = subprocess.Popen([sys.executable, "-m", "icrcage.cli", "survey", "serve", "--plan",
                                 str(plan), "--db", str(db), "--objects-dir", str(objects),
                                 "--host", "127.0.0.1", "--port", str(port)],
                                stdout=fh, stderr=subprocess.STDOUT, cwd=REPO)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise SystemExit(f"the server stopped: {log.read_text()[-2000:]}")
        try:
            urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=2)
        except urllib.error.HTTPError:
            return proc, port
        except OSError:
            time.sleep(0.2)
    proc.terminate()
    raise SystemExit("the server did not start within 60 s")


def _rater(port: int, token: str, answers: int, deadline: float, out: dict) -> None:
    """One rater: next grasp, answer it, ``answers`` times; round trips in ``out``."""
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=60)
    head = {"X-Survey-Token": token, "Content-Type": "application/json"}
    rtts, ok, errors = [], 0, []
    try:
        conn.request("GET", "/api/next", headers=head)
        state = json.loads(conn.getresponse().read())
        for k in range(answers):
            if time.monotonic() > deadline or state.get("done"):
                break
            g = state["grasp"]
            body = json.dumps({"grasp": g["id"], "value": VALUES[k % 5], "shown_at": g["shown_at"]})
            t = time.perf_counter()
            conn.request("POST", "/api/answer", body=body, headers=head)
            resp = conn.getresponse()
            data = resp.read()
            rtts.append(time.perf_counter() - t)
            if resp.status != 200:
                errors.append(resp.status)
                break
            ok += 1
            state = json.loads(data)
    except (OSError, http.client.HTTPException) as exc:
        errors.append(repr(exc))
    finally:
        conn.close()
    out.update(rtts=rtts, ok=ok, errors=errors)


def run_once(raters: int, answers: int, timeout: float, work: Path) -> dict:
    from survey_helpers import objects_dir, small_plan

    from icrcage.survey.plan import COLUMNS
    from icrcage.survey.store import Store

    objects = objects_dir(work / "objects2d")
    plan = small_plan("expert", per_object=answers // 2 - 1) if answers >= 4 else small_plan("expert", 1)
    plan_file = work / "plan.parquet"
    plan[list(COLUMNS)].to_parquet(plan_file)
    db = work / "survey.db"
    store = Store(db)
    store.load_plan(plan, "expert")
    tokens = [store.invite(f"load_rater_{r:03d}") for r in range(raters)]
    proc, port = _serve(plan_file, db, objects, work / "server.log")
    try:
        results = [dict() for _ in tokens]
        deadline = time.monotonic() + timeout
        threads = [threading.Thread(target=_rater, args=(port, tok, answers, deadline, res))
                   for tok, res in zip(tokens, results)]
        t0 = time.perf_counter()
        for th in threads:
            th.start()
        for th in threads:
            th.join(timeout + 60)
        wall = time.perf_counter() - t0
    finally:
        proc.terminate()
        proc.wait(timeout=30)
    frame = store.answers_frame()
    stored = frame.groupby("rater").size()
    sent_ok = sum(r.get("ok", 0) for r in results)
    rtts = sorted(x for r in results for x in r.get("rtts", []))
    q = statistics.quantiles(rtts, n=100) if len(rtts) >= 2 else [float("nan")] * 99
    return {"raters": raters, "answers_per_rater": answers, "plan_grasps": len(plan),
            "answered_200": sent_ok, "stored": int(len(frame)), "lost": sent_ok - int(len(frame)),
            "raters_complete": int((stored == min(answers, len(plan))).sum()),
            "duplicate_rows": int(frame.duplicated(["rater_id", "grasp"]).sum()),
            "errors": [e for r in results for e in r.get("errors", [])][:10],
            "wall_s": wall, "answers_per_s": len(rtts) / wall if wall else float("nan"),
            "rtt_p50_ms": 1000 * q[49], "rtt_p95_ms": 1000 * q[94], "rtt_max_ms": 1000 * rtts[-1]
            if rtts else float("nan")}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--raters", type=int, default=50)
    p.add_argument("--answers", type=int, default=100)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--timeout", type=float, default=300.0)
    p.add_argument("--out", default=str(REPO / "results" / "benchmarks"))
    args = p.parse_args(argv)
    runs = []
    for k in range(args.repeats):
        with tempfile.TemporaryDirectory(prefix="survey-load-") as tmp:
            r = run_once(args.raters, args.answers, args.timeout, Path(tmp))
        runs.append(r)
        print(f"run {k + 1}: {r['stored']}/{r['raters'] * r['answers_per_rater']} stored, lost "
              f"{r['lost']}, p50 {r['rtt_p50_ms']:.1f} ms, p95 {r['rtt_p95_ms']:.1f} ms, max "
              f"{r['rtt_max_ms']:.1f} ms, {r['answers_per_s']:.0f} answers/s, {r['wall_s']:.1f} s",
              flush=True)
    summary = {"command": "python benchmarks/survey_load.py " + " ".join(argv or sys.argv[1:]),
               "machine": f"{platform.machine()}, {os.cpu_count()} CPUs, Python {platform.python_version()}",
               "load_average_after": os.getloadavg(), "runs": runs,
               "median_rtt_p95_ms": statistics.median(r["rtt_p95_ms"] for r in runs),
               "median_rtt_p50_ms": statistics.median(r["rtt_p50_ms"] for r in runs),
               "lost_total": sum(r["lost"] for r in runs)}
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "survey_load.json").write_text(json.dumps(summary, indent=1) + "\n")
    lines = ["# Survey load benchmark", "", f"`{summary['command']}` on {summary['machine']}", "",
             "| run | stored / sent | lost | p50 ms | p95 ms | max ms | answers/s | wall s |",
             "|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for k, r in enumerate(runs, 1):
        lines.append(f"| {k} | {r['stored']} / {r['raters'] * r['answers_per_rater']} | {r['lost']} | "
                     f"{r['rtt_p50_ms']:.1f} | {r['rtt_p95_ms']:.1f} | {r['rtt_max_ms']:.1f} | "
                     f"{r['answers_per_s']:.0f} | {r['wall_s']:.1f} |")
    lines += ["", f"Median p95 round trip: **{summary['median_rtt_p95_ms']:.1f} ms**; answers lost: "
              f"{summary['lost_total']}.", ""]
    (out / "survey_load.md").write_text("\n".join(lines))
    print(f"median p95 {summary['median_rtt_p95_ms']:.1f} ms, lost {summary['lost_total']} -> "
          f"{out / 'survey_load.md'}")
    bad = summary["lost_total"] or any(r["errors"] or r["duplicate_rows"] for r in runs)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
