"""Test-wide set-up: stage runs that the tests trigger log to a throw-away MLflow store.

Without this, CLI tests run from the project root would add runs to the user's
``results/mlflow.db`` (or to a server named by their ``MLFLOW_TRACKING_URI``).

``quick_run``: the quick experiment, run once per session with the local executor in a temporary
copy of the workflow; tests/test_workflow.py checks its outputs, tests/test_slurm.py compares the
same run through Slurm with it.
"""

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
WORKFLOW_FILES = ("Snakefile", "config", "workflow", "profiles", "data")  # data: the paper's silhouettes
#: variables of the calling shell that must not leak into a workflow run
_RUN_ENV_DROP = ("MLFLOW_TRACKING_URI", "ICRCAGE_PARENT_RUN_ID", "ICRCAGE_TRACKING",
                 "ICRCAGE_MLFLOW_ARTIFACTS", "ICRCAGE_RUN_RECORDS", "ICRCAGE_CONFIG_DIR",
                 "SNAKEMAKE_PROFILE")


@pytest.fixture(scope="session", autouse=True)
def private_config_cache(tmp_path_factory):
    """Composed trees go to a throw-away folder (inherited by the workflows the tests start)."""
    saved = os.environ.get("ICRCAGE_CONFIG_CACHE")
    os.environ["ICRCAGE_CONFIG_CACHE"] = str(tmp_path_factory.mktemp("config-cache"))
    yield
    if saved is None:
        os.environ.pop("ICRCAGE_CONFIG_CACHE", None)
    else:
        os.environ["ICRCAGE_CONFIG_CACHE"] = saved


@pytest.fixture(scope="session", autouse=True)
def private_tracking_store(tmp_path_factory):
    store = tmp_path_factory.mktemp("mlflow") / "mlflow.db"
    keys = ("MLFLOW_TRACKING_URI", "ICRCAGE_PARENT_RUN_ID", "ICRCAGE_MLFLOW_ARTIFACTS",
            "ICRCAGE_RUN_RECORDS")
    saved = {k: os.environ.get(k) for k in keys}
    os.environ["MLFLOW_TRACKING_URI"] = f"sqlite:///{store}"
    os.environ["ICRCAGE_MLFLOW_ARTIFACTS"] = str(store.parent / "mlruns")
    os.environ.pop("ICRCAGE_PARENT_RUN_ID", None)
    os.environ.pop("ICRCAGE_RUN_RECORDS", None)  # stage runs opened at once, not recorded
    yield store
    for key, value in saved.items():
        if value is None:
            os.environ.pop(key, None)
        else:
            os.environ[key] = value


def copy_workflow(work: Path) -> Path:
    """Copy the Snakefile, config/, workflow/, profiles/ and data/ into ``work`` (created if needed)."""
    work.mkdir(parents=True, exist_ok=True)
    for name in WORKFLOW_FILES:
        src = REPO / name
        (shutil.copytree if src.is_dir() else shutil.copy2)(src, work / name)
    return work


def workflow_env(**extra: str) -> dict[str, str]:
    """The environment of a workflow run: no tracking variables of the caller, this venv first."""
    env = {k: v for k, v in os.environ.items() if k not in _RUN_ENV_DROP}
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    env.update(extra)
    return env


@pytest.fixture(scope="session")
def quick_run(tmp_path_factory):
    """The quick experiment, run once in a temporary copy of the workflow (local executor).

    Returns ``(work, res)``; ``res.elapsed_s`` is its wall time.
    """
    work = copy_workflow(tmp_path_factory.mktemp("workflow"))
    cores = os.environ.get("ICRCAGE_TEST_CORES", "2")
    t0 = time.monotonic()
    res = subprocess.run(
        [sys.executable, "-m", "snakemake", "--cores", cores, "--config",
         "overrides=experiment=quick"],
        cwd=work, env=workflow_env(), capture_output=True, text=True, timeout=1200)
    res.elapsed_s = time.monotonic() - t0
    logs = "\n".join(f"--- {p}\n{p.read_text()[-2000:]}"
                     for p in sorted((work / "results" / "logs").rglob("*.log"))
                     if res.returncode != 0)
    assert res.returncode == 0, res.stdout[-4000:] + res.stderr[-8000:] + logs
    print(f"\nquick experiment, local executor, {cores} cores: {res.elapsed_s:.0f} s")
    return work, res
