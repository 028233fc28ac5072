"""``icrcage features``: the feature table, object JSON, dataset sizes, figures, MLflow, errors."""

from __future__ import annotations

import json
import logging
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from icrcage import tracking
from icrcage.cli import main as icrcage_main
from icrcage.config import ENV_CONFIG_DIR, config_dir
from icrcage.grasp2d import cli
from icrcage.grasp2d.stage import output_files

SMALL = ["features.known=[square,circle,hConcaveSmall]", "features.silhouettes.skimage=[]",
         "features.silhouettes.folders=[]"]
COLUMNS = ["object", "kind", "i", "j", "pa_x", "pa_y", "na_x", "na_y", "pb_x", "pb_y", "nb_x",
           "nb_y", "f_fc", "f_hfc", "f_lm", "f_a", "f_oc", "f_c", "f_is", "f_id", "f_pc"]


@pytest.fixture
def work(tmp_path, monkeypatch):
    for var in (tracking.ENV_URI, tracking.ENV_PARENT, ENV_CONFIG_DIR):
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setenv(tracking.ENV_ENABLED, "0")
    monkeypatch.chdir(tmp_path)
    return tmp_path


def test_stage_writes_table_objects_datasets_and_figures(work, caplog):
    labels = work / "D_a.csv"
    labels.write_text("object,i,j,label\nsquare,12,62,1\ncircle,50,0,0.75\n")
    with caplog.at_level(logging.INFO, logger="icrcage.grasp2d"):
        assert icrcage_main(["features", *SMALL, f"features.labels.files=[{labels}]"]) == 0
    import pandas as pd

    table = pd.read_parquet(work / "results" / "features" / "features.parquet")
    assert list(table.columns) == COLUMNS + ["label_D_S", "label_D_a"]
    assert len(table) == 3 * 4950
    assert set(table["kind"]) == {"known"}
    sq = table[(table.object == "square") & (table.i == 12) & (table.j == 62)].iloc[0]
    assert sq.f_fc == pytest.approx(1.0) and sq.label_D_S == pytest.approx(1.0)
    assert sq.label_D_a == 1.0
    assert table["label_D_a"].notna().sum() == 2
    assert table[table.object == "circle"].set_index(["i", "j"]).loc[(0, 50), "label_D_a"] == 0.75
    obj = json.loads((work / "results" / "objects2d" / "square.json").read_text())
    assert len(obj["vertices"]) == 4 and len(obj["contacts"]["points"]) == 100
    assert obj["contacts"]["normals"][12] == [0.0, -1.0]
    md = (work / "results" / "features" / "datasets.md").read_text()
    assert "18863" in md and "Why D_S differs" in md
    rows = (work / "results" / "features" / "datasets.csv").read_text().splitlines()
    assert rows[0].startswith("dataset,grasps") and rows[1].startswith("D_S,") and rows[2].startswith("D_a,2")
    # every output the Snakefile expects exists, and nothing else was written
    section = cli.compose_config(SMALL)["features"]
    expected = {str(work / p) for files in output_files(section).values() for p in files}
    written = {str(p) for p in (work / "results").rglob("*") if p.is_file()}
    assert expected == written
    # progress and the D_S comparison are logged (stderr, through the CLI's logging set-up)
    assert "features: square (1/3, known)" in caplog.text and "the thesis: 18863" in caplog.text


def test_mlflow_run_with_params_sizes_and_figures(work, monkeypatch):
    monkeypatch.delenv(tracking.ENV_ENABLED)
    assert cli.main([*SMALL, "features.figures.contacts_objects=[square]", "-q",
                     "tracking.experiment=features-test"]) == 0
    c = tracking.client(tracking.tracking_uri({"uri": "sqlite:///results/mlflow.db"}))
    exp = c.get_experiment_by_name("features-test")
    [run] = c.search_runs([exp.experiment_id])
    assert run.data.tags["icrcage.stage"] == "features"
    assert run.data.params["theta_deg"] == "20.0" and run.data.params["contacts.n"] == "100"
    m = run.data.metrics
    assert m["grasps"] == 3 * 4950 and m["D_S_thesis.total"] == 18863
    assert m["D_S.total"] == m["datasets.D_S"] > 0
    figures = {a.path for a in c.list_artifacts(run.info.run_id, "figures")}
    assert "figures/fig41_ds_grasps.png" in figures and "figures/fig10_square.png" in figures


def test_unknown_objects_from_a_folder(work):
    folder = work / "shapes"
    folder.mkdir()
    for k, r in enumerate((30, 40)):
        img = np.zeros((120, 160), np.uint8)
        cv2.ellipse(img, (80, 60), (r + 20, r), 0, 0, 360, 255, -1)
        cv2.imwrite(str(folder / f"ellipse-{k}.png"), img)
    assert cli.main(["features.known=[square]", "features.silhouettes.skimage=[]",
                     f"features.silhouettes.folders=[{{path:{folder},first:1}}]",
                     "features.figures.enabled=false", "-q"]) == 0
    import pandas as pd

    table = pd.read_parquet(work / "results" / "features" / "features.parquet")
    assert list(dict.fromkeys(table["object"])) == ["square", "ellipse-0"]
    unknown = table[table.kind == "unknown"]
    assert len(unknown) == 4950 and unknown["label_D_S"].isna().all()
    assert (work / "results" / "objects2d" / "ellipse-0.json").is_file()


def _error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


def test_bad_label_file_is_one_line_and_writes_nothing(work, capsys):
    bad = work / "D_b.csv"
    bad.write_text("object,i,j,label\nsquare,1,2,0.5\nsquare,3,3,1\n")
    assert cli.main([*SMALL, f"features.labels.files=[{bad}]", "-q"]) == 2
    assert _error_line(capsys) == f"error: {bad}:3: i = j = 3 is not a grasp (two different contacts needed)"
    assert not (work / "results").exists()


def test_bad_polygon_and_bad_image_name_the_object(work, capsys, monkeypatch):
    tree = work / "config"
    shutil.copytree(config_dir(), tree)
    (tree / "objects2d" / "bowtie.yaml").write_text("vertices: [[0, 0], [1, 1], [1, 0], [0, 1]]\n")
    monkeypatch.setenv(ENV_CONFIG_DIR, str(tree))
    assert cli.main(["features.known=[square,bowtie]", "-q"]) == 2
    assert _error_line(capsys).startswith("error: bowtie: the polygon self-intersects")
    folder = work / "images"
    folder.mkdir()
    cv2.imwrite(str(folder / "blank.png"), np.zeros((40, 40), np.uint8))
    assert cli.main(["features.known=[square]", "features.silhouettes.skimage=[]",
                     f"features.silhouettes.folders=[{folder}]", "-q"]) == 2
    assert _error_line(capsys) == f"error: blank ({folder / 'blank.png'}): no shape in the image (every pixel has the value 0)"
    assert not (work / "results").exists()


def test_arguments(work, capsys):
    assert cli.main(["--help"]) == 0
    assert "icrcage features" in capsys.readouterr().out
    assert cli.main(["--bogus"]) == 2
    assert _error_line(capsys).startswith("error: unknown option '--bogus'")
    assert cli.main(["features.theta_deg=95"]) == 2
    assert "features.theta_deg=95" in _error_line(capsys)
