"""Tables from rater files (icrcage.survey.tables): agreement, consistency, Krippendorff's alpha,
the one-line note without raters, and, on the quick experiment's outputs, the rater files the
browser test made (tests/data/survey) through the CLI and into the DAG's label datasets."""

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from icrcage.errors import UserError

REPO = Path(__file__).resolve().parents[1]
RATERS = REPO / "tests" / "data" / "survey"


def _inputs(tmp_path):
    """A feature table of square and circle (object, i, j of 100 contacts) and predictions."""
    i, j = np.triu_indices(100, k=1)
    table = pd.concat([pd.DataFrame({"object": o, "kind": "known", "i": i, "j": j})
                       for o in ("square", "circle")], ignore_index=True)
    table.to_parquet(tmp_path / "features.parquet")
    pred = table[["object", "i", "j"]].copy()
    pred["prediction"] = np.random.default_rng(0).random(len(pred))
    pred.to_parquet(tmp_path / "pred.parquet")
    return tmp_path / "features.parquet", tmp_path / "pred.parquet"


def _section(tmp_path, raters):
    return {"raters": [str(r) for r in raters], "tables_dir": str(tmp_path / "tables"),
            "figures_dir": str(tmp_path / "figures")}


def test_tables_of_two_raters_and_an_identical_copy(tmp_path):
    from icrcage.learn.compare import quality_classes
    from icrcage.survey.tables import output_files, write_tables

    raters = tmp_path / "raters"
    shutil.copytree(RATERS, raters)
    shutil.copy(raters / "D_test_alice.csv", raters / "D_test_copy.csv")  # no duplicates file
    table, pred = _inputs(tmp_path)
    section = _section(tmp_path, [raters])
    written, metrics = write_tables(section, table, pred)
    assert sorted(map(str, written)) == sorted(output_files(section))
    t = tmp_path / "tables"
    rows = pd.read_csv(t / "survey_raters.csv").set_index("rater")
    assert list(rows.index) == ["D_test_alice", "D_test_bob", "D_test_copy"]
    # consistency from the duplicates file: two repeated grasps, each answered 0.25 apart
    dup = pd.read_csv(raters / "duplicates_D_test_alice.csv")
    diffs = [np.subtract(*map(float, s.split(";"))) for s in dup["labels"]]
    assert rows.loc["D_test_alice", "consistency_rmse"] == pytest.approx(np.sqrt(np.mean(np.square(diffs))))
    assert rows.loc["D_test_alice", "duplicates"] == len(dup)
    assert np.isnan(rows.loc["D_test_copy", "consistency_rmse"])
    assert rows.loc["D_test_alice", "grasps"] == len(pd.read_csv(raters / "D_test_alice.csv"))
    pairs = pd.read_csv(t / "survey_agreement.csv").set_index(["rater_a", "rater_b"])
    same = pairs.loc[("D_test_alice", "D_test_copy")]
    # F1 is 1 for the classes present, 0 for the absent ones (scikit-learn, zero_division=0)
    present = np.unique(quality_classes(pd.read_csv(raters / "D_test_alice.csv")["label"]))
    assert same["accuracy"] == 1.0 and same["macro_f1"] == pytest.approx(len(present) / 5)
    assert same["rmse"] == 0.0
    alpha = pd.read_csv(t / "survey_alpha.csv").iloc[0]
    assert alpha["raters"] == 3 and alpha["grasps_rated_by_all"] == 8
    # Table 3 style: the confusion matrix of alice (rows) against bob (columns), read back
    from icrcage.learn.compare import read_comparison

    conf = read_comparison(t / "survey_compare_D_test_alice_vs_D_test_bob.csv")
    pair = pairs.loc[("D_test_alice", "D_test_bob")]
    matrix = conf["confusion"].to_numpy()
    assert matrix.sum() == pair["n"] == 8
    assert np.trace(matrix) == round(pair["accuracy"] * 8)
    assert metrics["raters"] == 3


def test_krippendorff_alpha_is_one_for_agreeing_raters_and_low_for_noise(tmp_path):
    from icrcage.survey.tables import alpha_row, label_matrix

    rng = np.random.default_rng(0)
    keys = [("square", k, k + 1) for k in range(60)]
    truth = rng.choice([0.0, 0.25, 0.5, 0.75, 1.0], size=60)
    agree = label_matrix({"a": dict(zip(keys, truth)), "b": dict(zip(keys, truth))})
    assert alpha_row(agree)["alpha_ordinal"] == pytest.approx(1.0)
    assert alpha_row(agree)["unanimous_class"] == 60
    noise = label_matrix({"a": dict(zip(keys, truth)),
                          "b": dict(zip(keys, rng.permutation(truth)))})
    assert abs(alpha_row(noise)["alpha_ordinal"]) < 0.3


def test_no_rater_files_one_line(tmp_path):
    from icrcage.survey.tables import NO_RATERS, output_files, write_tables

    table, pred = _inputs(tmp_path)
    section = _section(tmp_path, [])
    written, _ = write_tables(section, table, pred)
    assert sorted(map(str, written)) == sorted(output_files(section))
    for p in written:
        if p.suffix == ".md":  # an empty table and the note, one line
            assert p.read_text().strip().splitlines()[-1] == f"- {NO_RATERS}"
        else:
            assert len(p.read_text().splitlines()) == 1  # the header only


def test_a_malformed_rater_file_is_one_line(tmp_path):
    from icrcage.survey.tables import write_tables

    table, pred = _inputs(tmp_path)
    bad = tmp_path / "D_bad.csv"
    bad.write_text("object,i,j,label\nsquare,1,2,1.5\n")
    with pytest.raises(UserError, match=r"D_bad.csv:2: label 1.5 outside \[0, 1\]"):
        write_tables(_section(tmp_path, [bad]), table, pred)
    assert not (tmp_path / "tables").exists()


@pytest.mark.workflow
def test_quick_run_with_the_browser_tests_rater_files(quick_run, tmp_path):
    """The rater files the browser test exported, on the quick experiment's feature table and
    D_S network: the survey tables through the CLI, and the DAG that takes them as label datasets
    (a dry run: features, a CV/ablation/predict per rater and their combination)."""
    work, _ = quick_run
    out = tmp_path / "out"
    res = subprocess.run(
        [sys.executable, "-m", "icrcage.cli", "survey", "tables", "experiment=quick",
         f"survey.raters=[{RATERS}]", f"survey.tables_dir={out}/tables",
         f"survey.figures_dir={out}/figures", f"features.out_dir={work}/results/features",
         f"learn.out_dir={work}/results/learn"],
        cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-3000:]
    rows = pd.read_csv(out / "tables" / "survey_raters.csv")
    assert rows["rater"].tolist() == ["D_test_alice", "D_test_bob"]
    assert (rows["vs_P_n"] == rows["grasps"]).all()  # every rated grasp has a D_S prediction
    assert (out / "tables" / "survey_compare_D_test_alice_vs_D_test_bob.csv").is_file()
    assert (out / "figures" / "fig17_survey_classes.png").read_bytes()[:4] == b"\x89PNG"
    dry = subprocess.run(
        [sys.executable, "-m", "snakemake", "-n", "--config",
         f"overrides=experiment=quick survey.raters=[{RATERS}]"],
        cwd=work, capture_output=True, text=True, timeout=300)
    assert dry.returncode == 0, dry.stderr[-3000:]
    text = dry.stdout
    for dataset in ("D_test_alice", "D_test_bob", "D_test_alice+D_test_bob"):
        assert f"learn predict --dataset {dataset} " in text, dataset
    assert "results/tables/survey_compare_D_test_alice_vs_D_test_bob.csv" in text
    assert "results/tables/compare_D_test_alice_vs_P_D_test_alice.csv" in text  # Tables 8-10
