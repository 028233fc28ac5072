"""MLflow runs as records (icrcage.run_records): what an ICR job writes, and the batch logging.

The workflow's ICR jobs write their run as ``mlflow_run.json`` (``icrcage icr --defer-track``)
without importing MLflow; ``icrcage track`` (rule ``icr_mlflow``) logs the records, once each.
Every other job of the workflow (``$ICRCAGE_RUN_RECORDS`` set) writes its stage run, children
included, as a record too (tracking.RecordedRun); the Snakefile logs them at the end
(run_records.log_folder).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from icrcage import run_records, tracking
from icrcage.errors import UserError
from icrcage.mesh.io import write_ply
from icrcage.mesh.primitives import ico_sphere

pytest.importorskip("mlflow")

#: tags that name a process or a record: a run logged later differs from one logged at once there
PROCESS_TAGS = {tracking.TAG_PID, tracking.TAG_PID_START, run_records.TAG_RECORD,
                run_records.TAG_JOB_HOST, run_records.TAG_JOB_PID}


@pytest.fixture(scope="module")
def sphere(tmp_path_factory):
    path = tmp_path_factory.mktemp("mesh") / "sphere_s.ply"
    write_ply(path, *ico_sphere(4))
    return path


@pytest.fixture(scope="module")
def store_dir(tmp_path_factory):
    """One SQLite store for the module (a new one's schema takes seconds)."""
    return tmp_path_factory.mktemp("records-store")


@pytest.fixture
def store(store_dir, monkeypatch):
    """The module's store named by the environment (as the workflow's jobs see it) and a new
    parent run in it, the invocation's; every other tracking variable cleared."""
    for var in (tracking.ENV_PARENT, tracking.ENV_ENABLED, tracking.ENV_SWEEP_RUNS,
                tracking.ENV_SLURM_JOB, tracking.ENV_RECORDS):
        monkeypatch.delenv(var, raising=False)
    uri = tracking.normalize_uri(f"sqlite:///{store_dir / 'mlflow.db'}")
    monkeypatch.setenv(tracking.ENV_URI, uri)
    monkeypatch.setenv(tracking.ENV_ARTIFACTS, str(store_dir / "mlruns"))
    parent = tracking.start_parent_run(run_name="pipeline-test")
    monkeypatch.setenv(tracking.ENV_PARENT, parent)
    return {"uri": uri, "parent": parent, "client": tracking.client(uri)}


def _icr(*args, env=None, cwd=None):
    return subprocess.run([sys.executable, "-m", "icrcage.cli", "icr", *map(str, args)],
                          capture_output=True, text=True, timeout=300, env=env, cwd=cwd)


def _summary_folder(folder: Path, theta: float = 20.0, best_h: int = 1) -> dict:
    """A folder with an ICR run's artifacts (a summary of the layout the engine writes)."""
    folder.mkdir(parents=True, exist_ok=True)
    summary = {"mesh": str(folder / "m.ply"), "n_triangles": 320, "theta_deg": float(theta),
               "backend": "cpu", "threads": 2, "repeats": 3, "max_opening": None,
               "timing_s": {"s0": 0.01, "expand": 0.02, "total": 0.03}, "peak_rss_mb": 180.5,
               "levels": [{"h": 0}, {"h": 1}][: best_h + 1],
               "best": {"h": best_h, "q": 10.5, "n1": 4, "n2": 4}}
    (folder / "summary.json").write_text(json.dumps(summary))
    for name in ("element_q.npz", "best_icr.ply"):
        (folder / name).write_bytes(os.urandom(64))
    return summary


def _record(folder: Path, **kw) -> dict:
    from icrcage.icr.cli import run_record

    record = run_record(_summary_folder(folder, **kw))
    (folder / run_records.RECORD_FILE).write_text(run_records.record_text(record))
    return record


def _runs(c, parent=None):
    exps = [e.experiment_id for e in c.search_experiments()]
    runs = c.search_runs(exps, max_results=1000)
    return [r for r in runs if parent is None or r.data.tags.get("mlflow.parentRunId") == parent]


# ---- the job's side ------------------------------------------------------------------------


def test_deferred_icr_job_writes_its_record_and_never_imports_mlflow(sphere, tmp_path, store):
    out = tmp_path / "run"
    code = ("import sys; from icrcage.cli import main; rc = main(sys.argv[1:]); "
            "print(sorted(m for m in sys.modules if m.split('.')[0] == 'mlflow')); sys.exit(rc)")
    proc = subprocess.run([sys.executable, "-c", code, "icr", str(sphere), "--theta", "20",
                           "--threads", "1", "--out", str(out), "--defer-track"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip().splitlines()[-1] == "[]"  # no mlflow module was imported
    record = run_records.read_record(out / run_records.RECORD_FILE)
    summary = json.loads((out / "summary.json").read_text())
    assert record["stage"] == "icr" and record["run_name"] == "icr" and record["track"]
    assert record["parent"] == store["parent"]  # $ICRCAGE_PARENT_RUN_ID when the job ran
    assert record["params"]["theta_deg"] == "20.0" and record["params"]["threads"] == "1"
    assert record["metrics"]["best_h"] == summary["best"]["h"]
    assert record["metrics"]["time_total_s"] == summary["timing_s"]["total"]
    assert record["artifacts"] == ["summary.json", "element_q.npz", "best_icr.ply"]
    assert record["process"][tracking.TAG_PID] != str(os.getpid())  # the job's process
    assert record["start_ms"] <= record["end_ms"]
    assert _runs(store["client"], store["parent"]) == []  # nothing logged by the job


def test_by_hand_the_job_logs_its_run_at_once(sphere, tmp_path, store):
    """`icrcage icr MESH` outside the workflow (the contract): its run is logged at once, no
    record file; --no-track logs nothing."""
    proc = _icr(sphere, "--theta", 20, "--threads", 1, "--out", tmp_path / "a")
    assert proc.returncode == 0, proc.stderr
    assert not (tmp_path / "a" / run_records.RECORD_FILE).exists()
    runs = _runs(store["client"], store["parent"])
    assert [r.info.run_name for r in runs] == ["icr"] and runs[0].info.status == "FINISHED"
    assert runs[0].data.params["theta_deg"] == "20.0"
    proc = _icr(sphere, "--theta", 20, "--threads", 1, "--out", tmp_path / "b", "--no-track")
    assert proc.returncode == 0, proc.stderr
    assert len(_runs(store["client"], store["parent"])) == 1


def test_record_and_outputs_are_one_set(sphere, tmp_path, monkeypatch, store):
    """A job that fails while writing leaves neither its outputs nor its record."""
    from icrcage.cli import main
    from icrcage.icr import cli as icr_cli

    def broken(*args, **kwargs):
        raise UserError("record broken")

    monkeypatch.setattr(icr_cli, "run_record", broken)
    out = tmp_path / "run"
    assert main(["icr", str(sphere), "--theta", "20", "--threads", "1", "--out", str(out),
                 "--defer-track"]) == 2
    assert not out.exists() or not any(out.iterdir())


def test_a_record_written_with_tracking_off_is_never_logged(tmp_path, store, monkeypatch):
    monkeypatch.setenv(tracking.ENV_ENABLED, "0")
    record = _record(tmp_path / "a")
    assert record["track"] is False
    monkeypatch.delenv(tracking.ENV_ENABLED)
    done = run_records.log_records([(record, tmp_path / "a")])
    assert done == [{"id": record["id"], "run_id": None, "logged": "off"}]
    assert _runs(store["client"], store["parent"]) == []


# ---- the logger's side ---------------------------------------------------------------------


def test_batch_logging_is_idempotent(tmp_path, store):
    records = [(_record(tmp_path / f"r{k}", theta=10 + k), tmp_path / f"r{k}") for k in range(3)]
    first = run_records.log_records(records)
    assert [d["logged"] for d in first] == ["new"] * 3
    again = run_records.log_records(records)
    assert [d["logged"] for d in again] == ["found"] * 3
    assert [d["run_id"] for d in again] == [d["run_id"] for d in first]
    runs = _runs(store["client"], store["parent"])
    assert sorted(r.info.run_id for r in runs) == sorted(d["run_id"] for d in first)
    assert {r.data.params["theta_deg"] for r in runs} == {"10.0", "11.0", "12.0"}
    assert all(r.info.status == "FINISHED" for r in runs)


def test_a_run_left_unfinished_is_logged_anew(tmp_path, store):
    """A logger killed half-way left its run RUNNING (or FAILED): the next one replaces it."""
    record = _record(tmp_path / "a")
    c = store["client"]
    exp = c.get_run(store["parent"]).info.experiment_id
    half = c.create_run(exp, run_name="icr", tags={run_records.TAG_RECORD: record["id"],
                                                   "mlflow.parentRunId": store["parent"]})
    (done,) = run_records.log_records([(record, tmp_path / "a")])
    assert done["logged"] == "new" and done["run_id"] != half.info.run_id
    runs = _runs(c, store["parent"])
    assert [r.info.run_id for r in runs] == [done["run_id"]]
    assert c.get_run(half.info.run_id).info.lifecycle_stage == "deleted"


def _logged_as_before(summary: dict, out: Path) -> str:
    """The ICR job's own logging before the records (icrcage.icr.cli._track of 293b006)."""
    params = {k: summary[k] for k in ("mesh", "n_triangles", "theta_deg", "backend", "threads",
                                      "repeats", "max_opening")}
    metrics = {f"time_{k}_s": v for k, v in summary["timing_s"].items()}
    metrics["peak_rss_mb"] = summary["peak_rss_mb"]
    metrics["levels"] = len(summary["levels"])
    if summary["best"]:
        metrics.update(best_h=summary["best"]["h"], best_q=summary["best"]["q"],
                       best_n1=summary["best"]["n1"], best_n2=summary["best"]["n2"])
    with tracking.stage_run("icr", params) as run:
        run.log_metrics(metrics)
        for name in ("summary.json", "element_q.npz", "best_icr.ply"):
            run.log_artifact(Path(out) / name)
    return run.run_id


def test_a_batched_run_is_the_run_stage_run_logs(tmp_path, store):
    """The same summary logged as the job did before (a stage_run of its own), at once
    (log_now) and from a record file by `icrcage track`: one run name, params, metrics, tags
    (but the process's and the record's) and artifacts."""
    from icrcage.icr.cli import ARTIFACTS, run_record

    folder = tmp_path / "a"
    summary = _summary_folder(folder)
    record = run_record(summary)
    ids = {"stage_run": _logged_as_before(summary, folder),
           "now": run_records.log_now(run_record(summary), folder)}
    (folder / run_records.RECORD_FILE).write_text(run_records.record_text(record))
    assert run_records.main([str(tmp_path), "--index", str(tmp_path / "index.json")]) == 0
    index = json.loads((tmp_path / "index.json").read_text())
    assert index["new"] == 1 and index["records"][0]["id"] == record["id"]
    ids["track"] = index["records"][0]["run_id"]
    c = store["client"]
    runs = {k: c.get_run(v) for k, v in ids.items()}
    for name, r in runs.items():
        base = runs["stage_run"]
        assert r.info.run_name == base.info.run_name == "icr", name
        assert r.info.status == "FINISHED", name
        assert r.data.params == base.data.params, name
        assert r.data.metrics == base.data.metrics, name
        same = {k: v for k, v in r.data.tags.items() if k not in PROCESS_TAGS}
        assert same == {k: v for k, v in base.data.tags.items() if k not in PROCESS_TAGS}, name
        assert r.data.tags["mlflow.parentRunId"] == store["parent"], name
        assert sorted(a.path for a in c.list_artifacts(r.info.run_id)) == sorted(ARTIFACTS), name
    logged = runs["track"].data.tags
    assert logged[run_records.TAG_RECORD] == record["id"]
    assert logged[tracking.TAG_PID] == str(os.getpid())  # the process that opened the run
    assert logged[run_records.TAG_JOB_PID] == record["process"][tracking.TAG_PID]
    assert runs["track"].info.start_time == record["start_ms"]
    assert runs["track"].info.end_time == record["end_ms"]


def test_records_nest_under_the_parent_of_the_job(tmp_path, store, monkeypatch):
    """A record's parent is the one of the job (the invocation's run, or a sweep point's), not
    the logger's; a parent that is not in the store gives way to the logger's."""
    from icrcage import sweep_runs

    c = store["client"]
    exp = c.get_run(store["parent"]).info.experiment_id
    point = c.create_run(exp, run_name="s/p1").info.run_id
    runs_file = tmp_path / "mlflow_runs.json"
    folder = f"{sweep_runs.STAGES_DIR}/icr-0123456789"
    runs_file.write_text(json.dumps({"sweep": "s", "parent": store["parent"],
                                     "points": {"p1": point, "p2": "other"},
                                     "folders": {"icr-0123456789": ["p1"]}}))
    monkeypatch.setenv(tracking.ENV_SWEEP_RUNS, str(runs_file))
    monkeypatch.setattr(sys, "argv", ["icrcage", "icr", "m.ply", "--out", f"{folder}/icr/m"])
    in_sweep = _record(tmp_path / "sweep")
    monkeypatch.delenv(tracking.ENV_SWEEP_RUNS)
    plain = _record(tmp_path / "plain")
    gone = {**_record(tmp_path / "gone"), "parent": "0" * 32}
    later = tracking.start_parent_run(run_name="pipeline-later")  # the logger's invocation
    monkeypatch.setenv(tracking.ENV_PARENT, later)
    done = run_records.log_records([(in_sweep, tmp_path / "sweep"), (plain, tmp_path / "plain"),
                                    (gone, tmp_path / "gone")])
    parents = [c.get_run(d["run_id"]).data.tags["mlflow.parentRunId"] for d in done]
    assert parents == [point, store["parent"], later]


def test_track_cli_one_line_errors(tmp_path, capsys, store):
    from icrcage.cli import main

    assert main(["track"]) == 2
    assert capsys.readouterr().err.strip().startswith("error: no RECORD or DIR given")
    assert main(["track", str(tmp_path)]) == 2
    assert "no run records" in capsys.readouterr().err
    bad = tmp_path / run_records.RECORD_FILE
    bad.write_text('{"format": "something else"}')
    assert main(["track", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "not a run record" in err and len(err.splitlines()) == 1
    record = _record(tmp_path / "a")
    (tmp_path / "a" / "best_icr.ply").unlink()
    assert main(["track", str(tmp_path / "a")]) == 2
    assert "best_icr.ply: artifact of run record" in capsys.readouterr().err
    assert _runs(store["client"], store["parent"]) == []
    with pytest.raises(UserError, match="not a run record"):
        run_records.read_record(bad)
    assert record["id"]


# ---- a workflow's stage runs: recorded by the job, logged at the end --------------------------

#: a stage job as the learning jobs log theirs: params, metrics, two artifacts (a file, a
#: folder) and two children (folds) with a history each; argv: its output folder, and "fail"
#: to end with an error after the folds
STAGE_JOB = """
import sys
from pathlib import Path
from icrcage.tracking import child_run, stage_run
out = Path(sys.argv[1])
(out / "figs").mkdir(parents=True, exist_ok=True)
(out / "table.csv").write_text("a,b\\n1,2\\n")
(out / "figs" / "f.png").write_bytes(b"not a png")
(out / "model.pt").write_bytes(b"a model")  # deleted once logged, as a temporary file is
try:
    with stage_run("learn", {"section": {"k": 1, "name": "x"}, "out": out.name},
                   run_name="cv N_t20d",
                   tags={"icrcage.dataset": "D_S"}) as run:
        run.log_metrics({"rmse": 0.5, "nested": {"a": 2}})
        run.log_artifact(out / "table.csv", "tables")
        run.log_artifacts(out / "figs", "figures")
        run.log_artifact(out / "model.pt", "model")
        (out / "model.pt").unlink()
        (out / "table.csv").write_text("rewritten after it was logged")
        for k in range(2):
            with child_run(run, f"cv N_t20d fold {k}", params={"fold": k}) as fold:
                fold.log_history("train_rmse", [0.3, 0.2, float("nan"), 0.1 * k])
                fold.log_metrics({"test_rmse": 0.25 + k})
        if sys.argv[2:] == ["fail"]:
            raise RuntimeError("the stage failed")
except RuntimeError:
    pass
print(sorted(m for m in sys.modules if m.split(".")[0] == "mlflow"))
"""


def _stage_job(out: Path, records: Path | None = None, fail: bool = False) -> list:
    """Run STAGE_JOB as a fresh process (recorded when ``records``); the mlflow modules it
    imported."""
    env = {k: v for k, v in os.environ.items() if k != tracking.ENV_RECORDS}
    if records is not None:
        env[tracking.ENV_RECORDS] = str(records)
    proc = subprocess.run([sys.executable, "-c", STAGE_JOB, str(out), *(["fail"] if fail else [])],
                          capture_output=True, text=True, timeout=300, env=env)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1].replace("'", '"'))


def _tree(c, run):
    """What a run says, process and record tags aside, with its children's, by run name."""
    r = c.get_run(run.info.run_id)
    children = sorted(_runs(c, run.info.run_id), key=lambda x: x.info.run_name)
    history = {k: [(m.step, m.value) for m in c.get_metric_history(run.info.run_id, k)]
               for k in r.data.metrics}
    return {"name": r.info.run_name, "status": r.info.status, "params": r.data.params,
            "metrics": r.data.metrics, "history": history,
            "tags": {k: v for k, v in r.data.tags.items()
                     if k not in PROCESS_TAGS and k != "mlflow.parentRunId"},
            "artifacts": sorted(_artifacts(c, run.info.run_id)),
            "children": [_tree(c, x) for x in children]}


def _artifacts(c, run_id, path=None):
    for a in c.list_artifacts(run_id, path):
        yield from (_artifacts(c, run_id, a.path) if a.is_dir else [a.path])


def test_a_recorded_stage_run_is_the_run_the_job_would_log(tmp_path, store):
    """The same job with its run opened at once and recorded then logged by log_folder: the
    recording job imports no MLflow, and the two runs say the same (params, metrics with their
    histories, tags, artifacts, children)."""
    c = store["client"]
    assert _stage_job(tmp_path / "direct") != []  # logged at once: imports MLflow
    (direct,) = _runs(c, store["parent"])
    records = tmp_path / "records"
    assert _stage_job(tmp_path / "recorded", records) == []  # recorded: no MLflow at all
    (folder,) = records.iterdir()
    record = run_records.read_record(folder / run_records.RECORD_FILE)
    assert record["parent"] == store["parent"] and record["status"] == "FINISHED"
    assert [ch["status"] for ch in record["children"]] == ["FINISHED", "FINISHED"]
    assert [len(ch["metric_log"]) for ch in record["children"]] == [4, 4]  # NaN left out
    # kept in the record's folder as they were when logged
    kept = {a["artifact_path"]: folder / a["path"] for a in record["artifact_files"]}
    assert kept["tables"].read_text() == "a,b\n1,2\n" and kept["model"].read_bytes() == b"a model"
    assert (kept["figures"] / "f.png").is_file()
    assert [r.info.run_id for r in _runs(c, store["parent"])] == [direct.info.run_id]
    assert run_records.log_folder(records) == {"new": 1, "found": 0, "off": 0, "left": 0}
    assert not folder.exists()  # logged: its record is gone
    (logged,) = [r for r in _runs(c, store["parent"]) if r.info.run_id != direct.info.run_id]
    want = _tree(c, direct)
    assert want["artifacts"] == ["figures/f.png", "model/model.pt", "tables/table.csv"]
    for name in ("tables/table.csv", "model/model.pt"):
        assert (Path(c.download_artifacts(logged.info.run_id, name, str(tmp_path / "dl")))
                .read_bytes() == (Path(c.download_artifacts(direct.info.run_id, name,
                                                             str(tmp_path / "dl0"))).read_bytes()))
    assert [ch["history"]["train_rmse"] for ch in want["children"]] == [
        [(0, 0.3), (1, 0.2), (3, 0.0)], [(0, 0.3), (1, 0.2), (3, 0.1)]]
    assert want["params"] == {"section.k": "1", "section.name": "x", "out": "direct"}
    assert want["tags"]["icrcage.stage"] == "learn" and want["tags"]["icrcage.dataset"] == "D_S"
    got = _tree(c, logged)
    assert (got["params"].pop("out"), want["params"].pop("out")) == ("recorded", "direct")
    assert got == want
    assert logged.data.tags[run_records.TAG_RECORD] == record["id"]
    assert run_records.log_folder(records) == {"new": 0, "found": 0, "off": 0, "left": 0}


def test_a_failed_stage_is_recorded_failed(tmp_path, store):
    records = tmp_path / "records"
    _stage_job(tmp_path / "out", records, fail=True)
    assert run_records.log_folder(records)["new"] == 1
    (run,) = _runs(store["client"], store["parent"])
    assert run.info.status == "FAILED"
    folds = _runs(store["client"], run.info.run_id)
    assert sorted(f.info.status for f in folds) == ["FINISHED", "FINISHED"]


def test_log_folder_leaves_what_it_cannot_log(tmp_path, store, caplog):
    """A file that is not a record and a record whose artifact is gone: one warning each,
    both left for the next invocation; the good record is logged."""
    records = tmp_path / "records"
    _stage_job(tmp_path / "good", records)
    _stage_job(tmp_path / "gone", records)
    gone = [f for f in records.iterdir()
            if "gone" in json.loads((f / run_records.RECORD_FILE).read_text())["params"].get(
                "out", "")]
    assert len(gone) == 1
    (kept,) = (gone[0] / "files").rglob("table.csv")
    kept.unlink()
    (records / "killed" / "files" / "0").mkdir(parents=True)  # a job killed: files, no record
    (records / "bad").mkdir()
    (records / "bad" / run_records.RECORD_FILE).write_text("{not json")
    with caplog.at_level("WARNING", logger="icrcage.run_records"):
        done = run_records.log_folder(records)
    assert done == {"new": 1, "found": 0, "off": 0, "left": 2}
    lines = [r.getMessage() for r in caplog.records if r.levelname == "WARNING"]
    assert len(lines) == 2 and all("left for the next invocation" in m for m in lines)
    assert any("table.csv: artifact of run record" in m for m in lines)
    assert any("not a run record (not JSON" in m for m in lines)
    assert sorted(f.name for f in records.iterdir()) == sorted(["bad", gone[0].name])  # no "killed"
    assert len(_runs(store["client"], store["parent"])) == 1


def test_a_recorded_run_left_unfinished_is_logged_anew_with_its_children(tmp_path, store):
    records = tmp_path / "records"
    _stage_job(tmp_path / "out", records)
    (folder,) = records.iterdir()
    record = run_records.read_record(folder / run_records.RECORD_FILE)
    c = store["client"]
    exp = c.get_run(store["parent"]).info.experiment_id
    half = c.create_run(exp, run_name="cv N_t20d", tags={run_records.TAG_RECORD: record["id"],
                                                        "mlflow.parentRunId": store["parent"]})
    child = c.create_run(exp, tags={run_records.TAG_RECORD: record["children"][0]["id"],
                                    "mlflow.parentRunId": half.info.run_id})
    assert run_records.log_folder(records)["new"] == 1
    for run in (half, child):
        assert c.get_run(run.info.run_id).info.lifecycle_stage == "deleted"
    (logged,) = _runs(c, store["parent"])
    assert logged.info.status == "FINISHED" and len(_runs(c, logged.info.run_id)) == 2


def test_a_malformed_child_record_is_one_line(tmp_path):
    record = tracking.new_record("learn", {"a": 1})
    record["children"] = [{"id": "x", "run_name": "fold 0"}]
    path = tracking.write_record(tmp_path / "r", record)
    with pytest.raises(UserError, match="child run of run record without a valid 'tags'"):
        run_records.read_record(path)
    record["children"] = []
    record["metric_log"] = [["rmse", "high", 0, 1]]
    tracking.write_record(tmp_path / "r", record)
    with pytest.raises(UserError, match="malformed metric_log entry"):
        run_records.read_record(path)
