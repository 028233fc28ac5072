"""The partial-cage stage: `icrcage cage`, its table, figures, MLflow run, determinism, bad config."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from icrcage import tracking
from icrcage.cage.settings import CageSettings, check_section, merged, output_files
from icrcage.errors import UserError

REPO = Path(__file__).resolve().parents[1]


def _cage(*args, cwd):
    env = {k: v for k, v in os.environ.items() if k != "ICRCAGE_PARENT_RUN_ID"}
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    return subprocess.run([sys.executable, "-m", "icrcage.cli", "cage", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=600)


def test_the_config_file_is_the_defaults():
    """config/cage/default.yaml is the one place of the defaults: what merged() fills in, valid."""
    import yaml

    data = yaml.safe_load((REPO / "config" / "cage" / "default.yaml").read_text())
    assert merged({}) == data
    CageSettings.check(data, "cage")


@pytest.mark.parametrize("override,message", [
    ("cage.planning.planner=SBL", "cage.planning.planner='SBL': input should be 'RRT', "
                                  "'RRTConnect' or 'PRM'"),
    ("cage.planning.queries=0", "cage.planning.queries=0: input should be greater than or equal "
                                "to 1"),
    ("cage.physics.trials=-2", "cage.physics.trials=-2: input should be greater than or equal "
                               "to 1"),
    ("cage.fingers.clearance=0", "cage.fingers.clearance=0: must be > 0"),
    ("cage.fingers.radius=-1", "cage.fingers.radius=-1: input should be greater than or equal "
                               "to 0"),
    ("cage.resolution_fraction=2", "cage.resolution_fraction=2: input should be less than or "
                                   "equal to 1"),
    ("++cage.score.weights.speed=1", "cage.score.weights.speed: unknown key"),
    ("cage.physics.bias=[1]", "cage.physics.bias=[1]: expected [ax, ay]"),
])
def test_bad_values_stop_in_one_line(tmp_path, monkeypatch, capsys, override, message):
    from icrcage.cli import main

    monkeypatch.chdir(tmp_path)
    assert main(["cage", "object=square", override]) == 2
    lines = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: ") and message in lines[0], lines
    assert not (tmp_path / "results").exists()


def test_bad_value_through_the_command_line(tmp_path):
    res = _cage("object=square", "cage.planning.budget=0", cwd=tmp_path)
    assert res.returncode == 2
    assert res.stderr.strip().splitlines() == [
        "error: cage.planning.budget=0: input should be greater than or equal to 1"]


def test_unknown_object_is_one_line(tmp_path):
    # the stage looks for the name among the silhouettes too: none from folders here
    res = _cage("object=teapot", "tracking.enabled=false", "features.silhouettes.folders=[]",
                cwd=tmp_path)
    assert res.returncode == 2
    assert res.stderr.strip().splitlines()[-1].startswith("error: cage: teapot: not a known 2D")


def test_weights_summing_to_zero_are_refused():
    zero = {k: 0 for k in merged({})["score"]["weights"]}
    with pytest.raises(UserError, match="weights sum to 0"):
        check_section({"score": {"weights": zero}})


def test_output_files_follow_the_feature_objects():
    features = {"known": ["square", "ring"], "silhouettes": {"skimage": ["horse"], "folders": []}}
    files = output_files({}, features)
    assert files["tables"] == ["results/cage/square.parquet", "results/cage/ring.parquet",
                               "results/cage/horse.parquet"]
    assert len(files["figures"]) == 6
    assert output_files({"enabled": False}, {"known": ["square"]}) == {"tables": [],
                                                                       "figures": []}


def test_stage_outputs_mlflow_and_determinism(tmp_path, private_tracking_store):
    args = ["object=square", "cage.grasps=12", "cage.planning.queries=2",
            "cage.physics.trials=4"]
    first = tmp_path / "a"
    first.mkdir()
    res = _cage(*args, cwd=first)
    assert res.returncode == 0, res.stderr[-3000:]
    assert "nanobind" not in res.stderr and "leaked" not in res.stderr
    table = pd.read_parquet(first / "results" / "cage" / "square.parquet")
    assert len(table) == 12 and (table["i"] < table["j"]).all()
    for col in ("plan_escape_fraction", "path_length_mean", "path_turning_mean",
                "phys_escape_probability", "phys_steps_mean", "q_plan", "q_time", "score"):
        assert col in table.columns
    assert table["score"].between(0, 1).all()
    assert (table["plan_escapes"] >= 1).all()  # the square: two points never cage it
    for n in (2, 3):
        png = first / "results" / "figures" / f"fig{n}_cage_square.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # the same seed in a fresh process: the same numbers
    second = tmp_path / "b"
    second.mkdir()
    assert _cage(*args, cwd=second).returncode == 0
    again = pd.read_parquet(second / "results" / "cage" / "square.parquet")
    pd.testing.assert_frame_equal(table, again)
    # MLflow: the run, its parameters, the object's timing and the figures
    c = tracking.client(tracking.normalize_uri(f"sqlite:///{private_tracking_store}"))
    exp = c.get_experiment_by_name("icrcage")
    runs = [r for r in c.search_runs([exp.experiment_id], max_results=1000)
            if r.data.tags.get("icrcage.stage") == "cage"]
    assert runs
    run = runs[0]
    assert run.data.params["object"] == "square"
    assert run.data.params["planning.planner"] == "RRT"
    assert run.data.metrics["grasps"] == 12 and run.data.metrics["timing_s.grasps"] > 0
    assert run.data.metrics["thinnest_part"] == pytest.approx(20.0)
    arts = {a.path for a in c.list_artifacts(run.info.run_id, "figures")}
    assert arts == {"figures/fig2_cage_square.png", "figures/fig3_cage_square.png"}
