"""kill -9, then rerun: stale runs become KILLED, a stage with errors is FAILED, the rerun completes.

The end-to-end case is the quick experiment's sphere mesh jobs in a temporary copy of the workflow,
its snakemake process group killed with SIGKILL while a job is at work (its outputs not all
written, so they are marked incomplete), then `--unlock` (the README's stale-lock line) and a
plain rerun: the default profile reruns the incomplete job. The workflow's jobs record their
runs (tracking.RecordedRun) and the invocation logs them at its end: the killed job leaves no
run, the killed invocation's run is marked KILLED, and the rerun logs the records of the jobs
that had finished before the kill.
"""

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from conftest import copy_workflow, workflow_env
from icrcage import tracking
from icrcage.mesh.io import write_ply
from icrcage.mesh.primitives import ico_sphere

REPO = Path(__file__).resolve().parents[1]


def store_client(uri=None):
    return tracking.client(tracking.normalize_uri(uri or os.environ["MLFLOW_TRACKING_URI"]))


def dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def test_runs_of_dead_processes_are_marked_killed():
    c = store_client()
    exp = tracking.ensure_experiment(c, "recovery-unit", str(Path(os.environ[
        "ICRCAGE_MLFLOW_ARTIFACTS"]) / "recovery"))
    host = socket.gethostname()

    def run(**tags):
        return c.create_run(exp, tags=tags).info.run_id

    killed = run(**{tracking.TAG_HOST: host, tracking.TAG_PID: str(dead_pid())})
    alive = run(**tracking.process_tags())
    reused = run(**{tracking.TAG_HOST: host, tracking.TAG_PID: str(os.getpid()),
                    tracking.TAG_PID_START: "1"})  # this pid, but another process's start
    elsewhere = run(**{tracking.TAG_HOST: host + "-other-node", tracking.TAG_PID: "1"})
    untagged = run()
    finished = run(**{tracking.TAG_HOST: host, tracking.TAG_PID: str(dead_pid())})
    c.set_terminated(finished, "FINISHED")
    assert sorted(tracking.mark_dead_runs(c, [exp])) == sorted([killed, reused])
    status = {r: c.get_run(r).info.status for r in (killed, alive, reused, elsewhere, untagged,
                                                     finished)}
    assert status == {killed: "KILLED", alive: "RUNNING", reused: "KILLED",
                      elsewhere: "RUNNING", untagged: "RUNNING", finished: "FINISHED"}


def test_a_stage_that_ends_with_errors_is_failed(tmp_path, capsys):
    """The mesh stage with one object failed exits 2: its run is FAILED, naming the error."""
    from icrcage.mesh.cli import main as mesh_main

    scans = tmp_path / "scans"
    scans.mkdir()
    write_ply(scans / "good.ply", *ico_sphere(2))
    (scans / "broken.ply").write_bytes(b"ply\nformat nonsense\n")
    code = mesh_main(["object=good,broken", f"out={tmp_path / 'out'}", f"mesh.folders=[{scans}]",
                      "mesh.target_faces=200", "-q"])
    assert code == 2
    assert "error: " in capsys.readouterr().err
    c = store_client()
    runs = [r for r in c.search_runs([e.experiment_id for e in c.search_experiments()],
                                     max_results=2000)
            if r.info.run_name == "mesh-good,broken" and str(scans) in r.data.params["folders"]]
    assert len(runs) == 1
    assert runs[0].info.status == "FAILED"
    assert "broken.ply" in runs[0].data.tags["icrcage.error"]
    assert runs[0].data.tags[tracking.TAG_PID] == str(os.getpid())


def _wait_for(predicate, timeout, what):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


def _group_gone(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return True
    return False


@pytest.mark.workflow
def test_kill_9_then_rerun(tmp_path):
    work = copy_workflow(tmp_path / "wf")
    objects = ("sphere_s", "sphere_m")  # ico-spheres: no remeshing, seconds per job
    cmd = [sys.executable, "-m", "snakemake", *[f"results/meshes/{o}.ply" for o in objects],
           "--config", "overrides=experiment=quick"]
    env = workflow_env()
    logs = work / "results" / "logs" / "mesh"

    def one_is_working():
        # a mesh job logs "<object>: loading" only once its stage run is open (stage_run comes
        # first), and its work takes longer than our poll: killed now, it is cut off with its
        # run open and its outputs not all written. (Waiting for "wrote" raced the run's end,
        # a few tenths of a second later, and lost on a quiet machine.)
        return any(": loading" in p.read_text(errors="replace") for p in logs.glob("*.log"))

    with open(tmp_path / "first.log", "w") as out:
        first = subprocess.Popen(cmd, cwd=work, env=env, stdout=out, stderr=subprocess.STDOUT,
                                 start_new_session=True)
        try:
            _wait_for(lambda: first.poll() is not None or (logs.is_dir() and one_is_working()),
                      240, "a mesh job at work")
            assert first.poll() is None, (tmp_path / "first.log").read_text()[-3000:]
        finally:
            os.killpg(first.pid, signal.SIGKILL)
            first.wait()
    _wait_for(lambda: _group_gone(first.pid), 30, "the killed jobs to end")
    assert any((work / ".snakemake" / "incomplete").iterdir()), "no job was cut off"
    # the runs of the jobs that ended before the kill: records the killed invocation never logged
    records = work / "results" / "logs" / "mlflow_records"
    left = len(list(records.glob("*/mlflow_run.json"))) if records.is_dir() else 0

    # the lock of the killed invocation stays: one line says what to do (README)
    locked = subprocess.run(cmd, cwd=work, env=env, capture_output=True, text=True, timeout=300)
    assert locked.returncode != 0 and "--unlock" in locked.stdout + locked.stderr
    unlock = subprocess.run([*cmd, "--unlock"], cwd=work, env=env, capture_output=True,
                            text=True, timeout=300)
    assert unlock.returncode == 0, unlock.stderr[-3000:]
    # a plain rerun: the profile reruns the incomplete jobs
    rerun = subprocess.run(cmd, cwd=work, env=env, capture_output=True, text=True, timeout=600)
    assert rerun.returncode == 0, rerun.stdout[-3000:] + rerun.stderr[-5000:]
    for o in objects:
        assert (work / "results" / "meshes" / f"{o}.ply").is_file()
        assert (work / "results" / "meshes" / f"{o}.json").is_file()

    c = store_client(f"sqlite:///{work / 'results' / 'mlflow.db'}")
    runs = c.search_runs([e.experiment_id for e in c.search_experiments()], max_results=1000)
    status = {}
    for r in runs:
        status.setdefault((r.data.tags.get("icrcage.stage"), r.info.status), []).append(r)
    assert not [k for k in status if k[1] == "RUNNING"], sorted(status)
    assert len(status[("pipeline", "KILLED")]) == 1  # the killed invocation
    assert len(status[("pipeline", "FINISHED")]) == 1  # the rerun
    # the job cut off had its run open as a record, never written: it left no run at all
    assert {k for k in status if k[0] == "mesh"} == {("mesh", "FINISHED")}, sorted(status)
    # every mesh job that ended has its run: those before the kill (logged by the rerun) and
    # the rerun's own
    ran = rerun.stdout.count("rule mesh:") + rerun.stderr.count("rule mesh:")
    assert ran >= 1 and len(status[("mesh", "FINISHED")]) == left + ran, (left, ran)
    assert not list(records.glob("*/mlflow_run.json"))  # all logged
