"""f_pc for every object (issue 15, item 1): the cage stage takes the feature table's silhouettes
as it takes the known polygons, with the same polygon and the same 100 contacts.

* the stage's objects default to every object of the feature table, known and silhouettes;
* a cage job's own command line (:func:`icrcage.cage.sources.job_overrides`) composes to a config
  in which the object is the one the feature stage builds, vertex for vertex;
* ``icrcage cage object=horse`` (scikit-image's silhouette) writes a table that the feature table
  reads as f_pc for those grasps;
* a name of ``cage.objects`` the feature table lacks is one line.
"""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from icrcage import config
from icrcage.cage import sources
from icrcage.cage.model import grasp_fingers
from icrcage.cage.settings import object_names, output_files
from icrcage.errors import UserError
from icrcage.grasp2d.contacts import contact_points
from icrcage.grasp2d.silhouettes import load_silhouettes
from icrcage.grasp2d.stage import build_table, load_objects

FEATURES = {"known": ["square", "ring"], "silhouettes": {"skimage": ["horse"], "folders": []}}


def test_the_stage_takes_every_object_of_the_feature_table():
    assert object_names({}, FEATURES) == ["square", "ring", "horse"]
    assert output_files({}, FEATURES)["tables"][-1] == "results/cage/horse.parquet"
    assert object_names({"objects": ["horse"]}, FEATURES) == ["horse"]
    assert sources.input_files("square", FEATURES)[0].endswith("objects2d/square.yaml")
    assert sources.input_files("horse", FEATURES) == []  # package data: no file to wait for
    with pytest.raises(UserError, match="cage.objects: teapot not among the known 2D objects or "
                                        "silhouettes of the feature table"):
        object_names({"objects": ["square", "teapot"]}, FEATURES)


@pytest.mark.parametrize("name", ["square", "horse"])
def test_a_job_builds_the_feature_tables_polygon(name):
    """The overrides a job gets rebuild, from the default config, the object of the full one."""
    full = config.compose(["++features.known=[square,ring]", "features.silhouettes.folders=[]",
                           "features.silhouettes.size=30.0"])["features"]
    job = config.compose(sources.job_overrides(config.compose([])["cage"], full, name))
    mine = sources.load_object(name, job["features"])
    theirs = {o.name: o for o in load_objects(full)}[name]
    assert np.array_equal(mine.vertices, theirs.vertices)
    if name == "horse":  # the silhouette's own settings travel with its job
        assert np.ptp(mine.vertices, axis=0).max() == pytest.approx(30.0, rel=0.01)  # not 40
        assert job["features"]["known"] == []
    else:
        assert job["features"]["known"] == ["square"]


def test_silhouette_through_the_command_line_gives_f_pc(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != "ICRCAGE_PARENT_RUN_ID"}
    args = ["object=horse", "cage.grasps=6", "cage.planning.queries=2", "cage.physics.trials=2",
            "cage.figures.enabled=false", "tracking.enabled=false",
            "++features.known=[square]", "features.silhouettes.folders=[]"]
    res = subprocess.run([sys.executable, "-m", "icrcage.cli", "cage", *args], cwd=tmp_path,
                         env=env, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-3000:]
    cage = pd.read_parquet(tmp_path / "results" / "cage" / "horse.parquet")
    valid = cage["start_valid"].to_numpy()
    assert len(cage) == 6 and valid.sum() >= 3
    # a finger inside the silhouette at s0 (between its legs): no score, as for a known object
    assert cage["score"][valid].between(0, 1).all() and cage["score"][~valid].isna().all()
    # the fingers stand at the feature table's contacts of the silhouette, backed off 0.5
    horse = load_silhouettes({"skimage": ["horse"], "folders": []})[0]
    c = contact_points(horse.vertices, 100, 0.5)
    for i, j, ax, ay, bx, by in cage[["i", "j", "fa_x", "fa_y", "fb_x", "fb_y"]].itertuples(
            index=False):
        expected = grasp_fingers(c.points, c.normals, i, j, 0.5, 0.0)
        assert np.array_equal(expected, [[ax, ay], [bx, by]])
    table, _ = build_table({**FEATURES, "known": ["square"], "figures": {"enabled": False},
                            "cage_dir": str(tmp_path / "results" / "cage")}, progress=False)
    rows = table[table.object == "horse"].set_index(["i", "j"])["f_pc"]
    assert rows.notna().sum() == valid.sum()
    got = rows.loc[list(zip(cage["i"], cage["j"]))].to_numpy()
    assert np.array_equal(got, cage["score"].to_numpy(), equal_nan=True)
    assert table.loc[table.object == "square", "f_pc"].isna().all()


def test_unknown_object_on_the_command_line_names_the_silhouettes(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != "ICRCAGE_PARENT_RUN_ID"}
    res = subprocess.run([sys.executable, "-m", "icrcage.cli", "cage", "object=teapot",
                          "tracking.enabled=false", "features.silhouettes.folders=[]"],
                         cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert res.returncode == 2
    last = res.stderr.strip().splitlines()[-1]
    assert last.startswith("error: cage: teapot: not a known 2D object nor a silhouette") \
        and "horse" in last, last
    assert not Path(tmp_path / "results").exists()
