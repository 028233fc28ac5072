"""Test-wide set-up: stage runs that the tests trigger log to a throw-away MLflow store.

Without this, CLI tests run from the project root would add runs to the user's
``results/mlflow.db`` (or to a server named by their ``MLFLOW_TRACKING_URI``).
"""

import os

import pytest


@pytest.fixture(scope="session", autouse=True)
def private_tracking_store(tmp_path_factory):
    store = tmp_path_factory.mktemp("mlflow") / "mlflow.db"
    keys = ("MLFLOW_TRACKING_URI", "ICRCAGE_PARENT_RUN_ID", "ICRCAGE_MLFLOW_ARTIFACTS")
    saved = {k: os.environ.get(k) for k in keys}
    os.environ["MLFLOW_TRACKING_URI"] = f"sqlite:///{store}"
    os.environ["ICRCAGE_MLFLOW_ARTIFACTS"] = str(store.parent / "mlruns")
    os.environ.pop("ICRCAGE_PARENT_RUN_ID", None)
    yield store
    for key, value in saved.items():
        if value is None:
            os.environ.pop(key, None)
        else:
            os.environ[key] = value
