"""MLflow tracking: a parent run, stage runs nested under it, concurrent jobs on one SQLite store."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from icrcage import tracking

pytest.importorskip("mlflow")


@pytest.fixture(scope="module")
def shared_dir(tmp_path_factory):
    """One folder (and so one SQLite store) for the tests that need no fresh database."""
    return tmp_path_factory.mktemp("tracking")


@pytest.fixture
def store(request, shared_dir, monkeypatch):
    """A tracking section in the shared folder, one experiment per test; environment cleared."""
    for var in (tracking.ENV_URI, tracking.ENV_PARENT, tracking.ENV_ENABLED, tracking.ENV_ARTIFACTS):
        monkeypatch.delenv(var, raising=False)
    monkeypatch.chdir(shared_dir)
    return {
        "enabled": True,
        "uri": "sqlite:///results/mlflow.db",
        "artifacts": "results/mlruns",
        "experiment": f"test-{request.node.name}",
    }


def _runs(section):
    c = tracking.client(tracking.tracking_uri(section))
    exp = c.get_experiment_by_name(section["experiment"])
    return c, c.search_runs([exp.experiment_id], max_results=1000)


def test_normalize_uri(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    uri = tracking.normalize_uri("sqlite:///results/mlflow.db")
    assert uri == f"sqlite:///{tmp_path.resolve()}/results/mlflow.db?timeout=60"
    assert tracking.normalize_uri("sqlite:////abs/x.db?timeout=5") == "sqlite:////abs/x.db?timeout=5"
    assert tracking.normalize_uri("http://host:5000") == "http://host:5000"
    monkeypatch.setenv(tracking.ENV_URI, "sqlite:///other.db")
    assert tracking.tracking_uri({"uri": "sqlite:///results/mlflow.db"}).endswith("/other.db?timeout=60")


def test_standalone_stage_run_is_top_level(store, shared_dir):
    out = shared_dir / "out.txt"
    out.write_text("hello\n")
    with tracking.stage_run("mesh", {"object": "banana", "mesh": {"target_faces": 2000}}, store) as run:
        run.log_metrics({"faces": 2000, "stats": {"area": 0.5}, "name": "not a number"})
        run.log_artifact(out, "outputs")
    assert (shared_dir / "results" / "mlflow.db").is_file()
    c, runs = _runs(store)
    (r,) = runs
    assert r.info.status == "FINISHED"
    assert "mlflow.parentRunId" not in r.data.tags
    assert r.data.tags["icrcage.stage"] == "mesh"
    assert r.data.params["mesh.target_faces"] == "2000" and r.data.params["object"] == "banana"
    assert r.data.metrics == {"faces": 2000.0, "stats.area": 0.5}
    assert [a.path for a in c.list_artifacts(r.info.run_id, "outputs")] == ["outputs/out.txt"]
    art = Path(r.info.artifact_uri.removeprefix("file://"))
    assert art.is_relative_to(shared_dir / "results" / "mlruns")



def test_metric_names_mlflow_refuses_are_mended(store):
    """A dataset combination's name (D_a+D_b of two label files) in a metric name: '+' -> '_'."""
    with tracking.stage_run("learn", {}, store) as run:
        run.log_metrics({"table7.D_test_alice+D_test_bob.correlation": 0.5, "ok:a/b c-d.e": 1.0})
        run.log_history("loss of D_x+D_y", [0.3, 0.2])
    c, (r,) = _runs(store)
    assert r.data.metrics == {"table7.D_test_alice_D_test_bob.correlation": 0.5, "ok:a/b c-d.e": 1.0,
                              "loss of D_x_D_y": 0.2}

def test_failed_stage_run_is_marked_failed(store):
    with pytest.raises(RuntimeError):
        with tracking.stage_run("icr", {"theta": 20}, store):
            raise RuntimeError("boom")
    _, (r,) = _runs(store)
    assert r.info.status == "FAILED"


def test_disabled_tracking_logs_nothing(store, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv(tracking.ENV_ENABLED, "0")
    with tracking.stage_run("mesh", {"a": 1}, store) as run:
        run.log_metrics({"x": 1})
        run.log_artifact(tmp_path / "missing")
        assert run.run_id is None
    assert not (tmp_path / "results").exists()


_CHILD = textwrap.dedent(
    """
    import os, sys, time
    from pathlib import Path
    from icrcage.tracking import stage_run

    i = int(sys.argv[1])
    out = Path(f"results/out/job{i}.txt")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(f"job {i}\\n")
    section = {"enabled": True, "uri": "sqlite:///results/mlflow.db",
               "artifacts": "results/mlruns", "experiment": os.environ["TEST_EXPERIMENT"]}
    n = int(sys.argv[2])
    with stage_run("icr", {"job": i, "theta": 10 + i}, section, run_name=f"job{i}") as run:
        # barrier: all n runs are open before any logs, so the writes below really overlap
        Path(f"results/out/open{i}").touch()
        deadline = time.monotonic() + 120
        while len(list(Path("results/out").glob("open*"))) < n and time.monotonic() < deadline:
            time.sleep(0.05)
        for step in range(5):
            run.log_metrics({"progress": step / 4, "step_metric": step}, step=step)
        run.log_artifact(out)
    print("ok", run.run_id)
    """
)


def _spawn(n: int, cwd: Path, env: dict[str, str], experiment: str) -> None:
    env = {**env, "TEST_EXPERIMENT": experiment}
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", _CHILD, str(i), str(n)],
            cwd=cwd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )
        for i in range(n)
    ]
    for p in procs:
        out, err = p.communicate(timeout=300)
        assert p.returncode == 0, err
        assert out.startswith("ok "), (out, err)
        assert "database is locked" not in err
        assert "Traceback" not in err


def test_four_concurrent_nested_runs(store, shared_dir):
    parent = tracking.start_parent_run(store, run_name="pipeline-test", params={"icr": {"thetas": [10]}})
    env = {**os.environ, tracking.ENV_PARENT: parent, tracking.ENV_URI: tracking.tracking_uri(store)}
    _spawn(4, shared_dir, env, store["experiment"])
    tracking.end_parent_run(parent, "FINISHED", store)

    c, runs = _runs(store)
    by_id = {r.info.run_id: r for r in runs}
    assert by_id[parent].info.status == "FINISHED"
    assert by_id[parent].data.params["icr.thetas"] == "[10]"
    children = [r for r in runs if r.data.tags.get("mlflow.parentRunId") == parent]
    assert sorted(r.info.run_name for r in children) == ["job0", "job1", "job2", "job3"]
    # the four runs were open at the same time
    assert max(r.info.start_time for r in children) <= min(r.info.end_time for r in children)
    for r in children:
        assert r.info.status == "FINISHED"
        assert r.data.metrics["progress"] == 1.0
        assert len(c.list_artifacts(r.info.run_id)) == 1


def test_four_concurrent_standalone_runs_on_a_fresh_store(store, tmp_path, monkeypatch):
    """Without the Snakefile's up-front creation, racing first runs still all succeed."""
    monkeypatch.chdir(tmp_path)
    env = {k: v for k, v in os.environ.items() if k not in (tracking.ENV_PARENT, tracking.ENV_URI)}
    _spawn(4, tmp_path, env, store["experiment"])
    assert (tmp_path / "results" / "mlflow.db").is_file()
    _, runs = _runs(store)
    assert len(runs) == 4 and all(r.info.status == "FINISHED" for r in runs)
    assert all("mlflow.parentRunId" not in r.data.tags for r in runs)
