"""The learning stage's steps on a small synthetic feature table: the ablation drops exactly one
feature per run, f_pc enters only where it is complete, reruns give the same metrics, the tables
are written beside the published values, and impossible config values stop in one line."""

import json
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from icrcage.errors import UserError
from icrcage.learn import settings as learn_settings
from icrcage.learn.cv import run_cv
from icrcage.learn.figures import run_figures
from icrcage.learn.prediction import run_predict
from icrcage.learn.tables import run_tables

FEATURES8 = ["f_fc", "f_hfc", "f_lm", "f_a", "f_oc", "f_c", "f_is", "f_id"]
SECTION = {"structures": ["N_t1", "N_t5d"], "best": "N_t5d", "folds": 3, "seed": 0,
           "train": {"generations": 3, "population": 6, "iterations": 15, "fitness_rows": 64},
           "ablation": {"enabled": True, "features": None}}
FEATURES_SECTION = {"labels": {"synthetic": True, "files": []}}


@pytest.fixture(scope="module")
def feature_table(tmp_path_factory):
    rng = np.random.default_rng(0)
    n = 90
    t = pd.DataFrame({"object": ["a"] * n, "kind": ["known"] * n, "i": np.arange(n),
                      "j": np.arange(n) + 1})
    for f in FEATURES8:
        t[f] = rng.uniform(0, 1, n)
    t["f_pc"] = rng.uniform(0, 1, n)
    t.loc[5, "f_pc"] = np.nan  # not computed for one grasp: f_pc is left out of D_S
    t["label_D_S"] = np.clip(0.6 * t["f_lm"] + 0.3 * t["f_oc"] + 0.05, 0, 1)
    t.loc[n - 10:, "label_D_S"] = np.nan  # unlabelled rows
    path = tmp_path_factory.mktemp("learn") / "features.parquet"
    t.to_parquet(path)
    return path


def test_ablation_drops_exactly_one_feature_per_run(feature_table, tmp_path):
    section = {**SECTION, "out_dir": str(tmp_path)}
    full = run_cv(section, FEATURES_SECTION, feature_table, "D_S", "N_t5d",
                        tracking={"enabled": False})
    assert full["features"] == FEATURES8 and full["left_out"] == ["f_pc"]
    assert full["rows"] == 80
    for f in learn_settings.ablation_features(section, cage_enabled=False):
        r = run_cv(section, FEATURES_SECTION, feature_table, "D_S", "N_t5d", drop=f,
                         tracking={"enabled": False})
        assert r["features"] == [g for g in FEATURES8 if g != f]
        assert set(full["features"]) - set(r["features"]) == {f}
        folder = learn_settings.cv_dir(section, "D_S", "N_t5d", drop=f)
        assert folder.name == f"without_{f}"
        assert json.loads((folder / "cv.json").read_text())["drop"] == f
    # f_pc joins the ablation with the cage stage; D_S does not use it, so that run is skipped
    assert learn_settings.ablation_features(section, cage_enabled=True)[-1] == "f_pc"
    r = run_cv(section, FEATURES_SECTION, feature_table, "D_S", "N_t5d", drop="f_pc",
                     tracking={"enabled": False})
    assert "skipped" in r


def test_same_seed_same_metrics_and_out_of_fold_predictions(feature_table, tmp_path):
    a = run_cv({**SECTION, "out_dir": str(tmp_path / "a")}, FEATURES_SECTION, feature_table,
                     "D_S", "N_t1", tracking={"enabled": False})
    b = run_cv({**SECTION, "out_dir": str(tmp_path / "b")}, FEATURES_SECTION, feature_table,
                     "D_S", "N_t1", tracking={"enabled": False})
    assert a["summary"] == b["summary"] and a["per_fold"][0]["rmse"] == b["per_fold"][0]["rmse"]
    oof = pd.read_parquet(tmp_path / "a" / "cv" / "D_S" / "N_t1" / "oof.parquet")
    assert len(oof) == 80 and sorted(oof["fold"].unique()) == [0, 1, 2]
    assert oof["prediction"].notna().all()


def test_tables_beside_published_values(feature_table, tmp_path):
    section = {**SECTION, "out_dir": str(tmp_path / "learn"), "tables_dir": str(tmp_path / "t"),
               "figures_dir": str(tmp_path / "f"), "ablation": {"enabled": True, "features": ["f_lm"]}}
    off = {"enabled": False}
    for s in SECTION["structures"]:
        run_cv(section, FEATURES_SECTION, feature_table, "D_S", s, tracking=off)
    run_cv(section, FEATURES_SECTION, feature_table, "D_S", "N_t5d", drop="f_lm", tracking=off)
    run_predict(section, FEATURES_SECTION, feature_table, "D_S", tracking=off)
    written = run_tables(section, FEATURES_SECTION, feature_table, tracking=off)
    names = sorted(p.name for p in written)
    assert names == sorted(["table6.csv", "table6.md", "table7.csv", "table7.md", "table11.csv",
                            "table11.md", "compare_D_S_vs_P_D_S.csv", "compare_D_S_vs_P_D_S.md"])
    assert sorted(str(p) for p in written) == sorted(
        learn_settings.table_files(section, FEATURES_SECTION))
    # the figures step draws Figures 17 and 18 (no object: no best-grasp figure)
    drawn = run_figures(section, FEATURES_SECTION, feature_table, [], tmp_path / "objects",
                        tracking=off)
    assert sorted(map(str, drawn)) == sorted(learn_settings.figure_files(section, [])["summary"])
    assert all(p.is_file() for p in drawn)
    t6 = pd.read_csv(tmp_path / "t" / "table6.csv")
    assert t6.loc[t6.network == "N_t1", "published_correlation"].item() == pytest.approx(0.951281)
    t11 = pd.read_csv(tmp_path / "t" / "table11.csv")
    row = t11.iloc[0]
    assert row["change_pct"] == pytest.approx(100 * (row.rmse_without - row.rmse_full) / row.rmse_full)
    assert row["published_change_pct"] == pytest.approx(30.71)
    pred = pd.read_parquet(tmp_path / "learn" / "predictions" / "D_S.parquet")
    assert len(pred) == 90 and pred["prediction"].between(0, 1).all()


def test_grasps_lacking_f_pc_are_rated_by_a_network_without_it(tmp_path, caplog):
    """An unknown object has no f_pc (the cage stage scores the known objects): with the fallback
    its grasps get the same structure and seed trained on the same rows without f_pc; without the
    fallback they stay NaN. The known object's grasps keep the full network either way."""
    from icrcage.learn.train import GraspQualityRegressor, TrainSettings

    rng = np.random.default_rng(2)
    n_known, n_unknown = 80, 30
    n = n_known + n_unknown
    t = pd.DataFrame({"object": ["a"] * n_known + ["u"] * n_unknown,
                      "kind": ["known"] * n_known + ["unknown"] * n_unknown,
                      "i": np.arange(n), "j": np.arange(n) + 1})
    for f in FEATURES8:
        t[f] = rng.uniform(0, 1, n)
    t["f_pc"] = np.where(np.arange(n) < n_known, rng.uniform(0, 1, n), np.nan)
    t["label_D_S"] = np.where(np.arange(n) < n_known,
                              np.clip(0.5 * t["f_lm"] + 0.4 * t["f_pc"], 0, 1), np.nan)
    path = tmp_path / "features.parquet"
    t.to_parquet(path)
    section = {**SECTION, "out_dir": str(tmp_path / "learn")}
    off = {"enabled": False}
    run_predict(section, FEATURES_SECTION, path, "D_S", tracking=off)
    pred = pd.read_parquet(tmp_path / "learn" / "predictions" / "D_S.parquet")
    known, unknown = pred["object"] == "a", pred["object"] == "u"
    assert pred["prediction"].between(0, 1).all()
    assert set(pred.loc[known, "missing"]) == {""} and set(pred.loc[unknown, "missing"]) == {"f_pc"}
    models = torch_load(tmp_path / "learn" / "models" / "D_S.pt")
    assert [m.features_ for m in models] == [FEATURES8 + ["f_pc"], FEATURES8]
    settings = TrainSettings.from_section(learn_settings.merged(section)["train"])
    X = t[FEATURES8].to_numpy()
    alone = GraspQualityRegressor("N_t5d", settings, random_state=0).fit(X[:n_known],
                                                                         t["label_D_S"][:n_known])
    np.testing.assert_allclose(pred.loc[unknown, "prediction"], alone.predict(X[n_known:]),
                               rtol=1e-6)
    full = models[0].predict(t[FEATURES8 + ["f_pc"]].to_numpy()[:n_known])
    np.testing.assert_allclose(pred.loc[known, "prediction"], full, rtol=1e-6)
    # the best-grasp panel says which network rated the object
    angles = np.linspace(0, 2 * np.pi, n + 1, endpoint=False)
    ring = np.c_[np.cos(angles), np.sin(angles)]
    objects = {name: {"name": name, "vertices": ring.tolist(), "contacts": {"points": ring.tolist()}}
               for name in ("a", "u")}
    from icrcage.learn.best_grasps import draw_best_grasps

    titles = {name: draw_best_grasps(obj, {"D_S": pred}, k=5).axes[0].get_title()
              for name, obj in objects.items()}
    assert "without" not in titles["a"] and "(network without f_pc)" in titles["u"]

    section["predict"] = {"fallback": False}
    run_predict(section, FEATURES_SECTION, path, "D_S", tracking=off)
    pred = pd.read_parquet(tmp_path / "learn" / "predictions" / "D_S.parquet")
    assert pred.loc[unknown, "prediction"].isna().all()
    assert set(pred.loc[unknown, "missing"]) == {"f_pc"}
    np.testing.assert_allclose(pred.loc[known, "prediction"], full, rtol=1e-6)
    assert len(torch_load(tmp_path / "learn" / "models" / "D_S.pt")) == 1
    # no network rates "u" now: a note figure instead of its panel, and a warning naming it
    for name, obj in objects.items():
        (tmp_path / "objects" / f"{name}.json").parent.mkdir(exist_ok=True)
        (tmp_path / "objects" / f"{name}.json").write_text(json.dumps(obj))
    section["figures_dir"] = str(tmp_path / "figures")
    section["structures"] = ["N_t5d"]  # Figure 18 of the figures step: its CV
    run_cv(section, FEATURES_SECTION, path, "D_S", "N_t5d", tracking=off)
    caplog.clear()
    with caplog.at_level("WARNING", logger="icrcage.learn"):
        written = run_figures(section, FEATURES_SECTION, path, ["a", "u"], tmp_path / "objects",
                              tracking=off)
    assert [p.name for p in written] == ["fig18_training_loss.png", "fig17_class_histogram.png",
                                         "fig_best_grasps_a.png", "fig_best_grasps_u.png"]
    assert all(p.is_file() for p in written)
    warned = [r.getMessage() for r in caplog.records if r.levelname == "WARNING"]
    assert [m.split(":")[1].strip() for m in warned] == ["u"] and "no panel" in warned[0]


def torch_load(path):
    """The networks of a ``models/<dataset>.pt`` file."""
    import io

    import torch

    from icrcage.learn.train import GraspQualityRegressor

    files = torch.load(io.BytesIO(path.read_bytes()), weights_only=False)
    return [GraspQualityRegressor.from_bytes(f) for f in files]


@pytest.mark.parametrize("key,value,message", [
    ("folds", 1, "learn.folds=1: input should be greater than or equal to 2"),
    ("best", "N_m20d", "learn.best='N_m20d': must be one of learn.structures"),
    ("structures", ["N_t7"], "learn.structures=['N_t7']: unknown network structure 'N_t7'"),
    ("threads", 0, "learn.threads=0: input should be greater than or equal to 1"),
    ("predict", {"fallback": "yes"}, "learn.predict.fallback='yes': input should be a valid boolean"),
    ("seed", True, "learn.seed=True: input should be a valid integer"),
    ("ablation", {"features": ["lm"]}, "learn.ablation.features=['lm']: expected null or a list of f_"),
    ("train", {**SECTION["train"], "elite": 6}, "learn.train.elite=6: must be smaller than population=6"),
    ("figures", {"dpi": 0}, "learn.figures.dpi=0: input should be greater than or equal to 1"),
    ("colour", "red", "learn.colour: unknown key"),
])
def test_impossible_values_are_one_line_errors(key, value, message):
    with pytest.raises(UserError, match=message.replace("[", r"\[")) as exc:
        learn_settings.check_section({**SECTION, key: value})
    assert "\n" not in str(exc.value)


def test_cli_impossible_value_is_one_line(tmp_path):
    res = subprocess.run([sys.executable, "-m", "icrcage.cli", "learn", "cv", "--dataset", "D_S",
                          "--structure", "N_t1", "learn.train.iterations=-3"],
                         capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert res.returncode == 2
    assert res.stderr.strip().splitlines()[-1] == (
        "error: learn.train.iterations=-3: input should be greater than or equal to 0")
    assert "Traceback" not in res.stderr
    res = subprocess.run([sys.executable, "-m", "icrcage.cli", "learn", "cv", "--dataset", "D_x",
                          "--structure", "N_t1", f"features.out_dir={tmp_path}"],
                         capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert res.returncode == 2 and res.stderr.strip().startswith("error: ")


def test_user_label_files_and_their_combination(tmp_path):
    """D_S, two user label sources and their union D_ab: Table 7 has a row each, the sources are
    compared pairwise on their common grasps, every dataset against its out-of-fold predictions."""
    rng = np.random.default_rng(1)
    n = 120
    t = pd.DataFrame({"object": ["a"] * n, "kind": ["known"] * n, "i": np.arange(n),
                      "j": np.arange(n) + 1})
    for f in ("f_fc", "f_lm", "f_oc"):
        t[f] = rng.uniform(0, 1, n)
    q = np.clip(0.7 * t["f_lm"] + 0.2 * t["f_oc"], 0, 1)
    t["label_D_S"] = np.where(np.arange(n) < 60, q, np.nan)
    t["label_D_a"] = np.where((np.arange(n) >= 40) & (np.arange(n) < 100), np.round(q * 4) / 4, np.nan)
    t["label_D_b"] = np.where(np.arange(n) >= 70, np.round(q * 4) / 4, np.nan)
    path = tmp_path / "features.parquet"
    t.to_parquet(path)
    feats = {"labels": {"synthetic": True, "files": ["labels/D_a.csv", "labels/D_b.csv"]}}
    section = {**SECTION, "structures": ["N_t1"], "best": "N_t1", "out_dir": str(tmp_path / "learn"),
               "tables_dir": str(tmp_path / "t"), "figures_dir": str(tmp_path / "f"),
               "ablation": {"enabled": False, "features": None}}
    off = {"enabled": False}
    for d in ("D_S", "D_a", "D_b", "D_ab"):
        run_cv(section, feats, path, d, "N_t1", tracking=off)
        run_predict(section, feats, path, d, tracking=off)
    run_tables(section, feats, path, tracking=off)
    run_figures(section, feats, path, [], tmp_path / "objects", tracking=off)
    t7 = pd.read_csv(tmp_path / "t" / "table7.csv")
    assert list(t7["dataset"]) == ["D_S", "D_a", "D_b", "D_ab"]
    assert list(t7["grasps"]) == [60, 60, 50, 80]  # D_ab: rows 40..119, the union
    assert t7.loc[t7.dataset == "D_ab", "published_correlation"].item() == pytest.approx(0.883716)
    stems = learn_settings.comparison_stems(section, feats)
    assert stems == ["compare_D_S_vs_D_a", "compare_D_S_vs_D_b", "compare_D_a_vs_D_b",
                     *(f"compare_{d}_vs_P_{d}" for d in ("D_S", "D_a", "D_b", "D_ab"))]
    from icrcage.learn.compare import read_comparison

    assert read_comparison(tmp_path / "t" / "compare_D_S_vs_D_a.csv")["n"] == 20  # rows 40..59
    assert read_comparison(tmp_path / "t" / "compare_D_a_vs_D_b.csv")["n"] == 30  # rows 70..99
    assert "No common labelled grasps" in (tmp_path / "t" / "compare_D_S_vs_D_b.md").read_text()
    assert (tmp_path / "f" / "fig17_class_histogram.png").is_file()
