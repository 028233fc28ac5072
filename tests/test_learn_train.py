"""Training (evolutionary initialisation + L-BFGS), cross-validation folds and metrics, and the
dataset rules of the learning stage (icrcage.learn.train, .cv, .datasets)."""

import numpy as np
import pandas as pd
import pytest
import torch

from icrcage.errors import UserError
from icrcage.learn import cv, datasets
from icrcage.learn.networks import STRUCTURES
from icrcage.learn.train import GraspQualityRegressor, TrainSettings

torch.set_num_threads(1)
FAST = dict(generations=5, population=8, iterations=40, fitness_rows=128)


def synthetic(n=300, d=3, seed=0):
    """A smooth target in (0, 1) of d inputs."""
    rng = np.random.default_rng(seed)
    X = rng.uniform(0, 1, (n, d))
    y = 0.5 + 0.4 * np.sin(2.5 * X[:, 0]) * X[:, 1] - 0.2 * X[:, 2] ** 2
    return X, y


def test_training_lowers_the_loss():
    X, y = synthetic()
    m = GraspQualityRegressor("N_t5d", TrainSettings(**FAST), random_state=1).fit(X, y)
    # evolution improves its best network, L-BFGS goes on from there
    assert m.generation_loss_[-1] <= m.generation_loss_[0]
    assert m.loss_curve_[-1] < 0.5 * m.generation_loss_[-1]
    assert m.loss_curve_[-1] < m.loss_curve_[0]
    assert len(m.loss_curve_) == m.n_iter_ <= 40
    rmse = np.sqrt(np.mean((m.predict(X) - y) ** 2))
    assert rmse == pytest.approx(m.loss_curve_[-1], rel=1e-3)
    assert rmse < 0.5 * y.std()
    p = m.predict(X)
    assert p.dtype == np.float64 and ((p >= 0) & (p <= 1)).all()


def test_same_seed_same_model_other_seed_other_model():
    X, y = synthetic(n=200)
    s = TrainSettings(**FAST)
    a = GraspQualityRegressor("N_m3", s, random_state=5).fit(X, y).predict(X)
    b = GraspQualityRegressor("N_m3", s, random_state=5).fit(X, y).predict(X)
    c = GraspQualityRegressor("N_m3", s, random_state=6).fit(X, y).predict(X)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_model_round_trips_through_bytes():
    X, y = synthetic(n=100)
    m = GraspQualityRegressor("N_t3", TrainSettings(**FAST), random_state=0).fit(X, y)
    back = GraspQualityRegressor.from_bytes(m.to_bytes(["f_a", "f_b", "f_c"]))
    np.testing.assert_array_equal(back.predict(X), m.predict(X))
    assert back.features_ == ["f_a", "f_b", "f_c"]


@pytest.mark.parametrize("key,value,match", [
    ("population", 1, "learn.train.population=1: input should be greater than or equal to 2"),
    ("iterations", -1, "iterations=-1"),
    ("elite", 8, "learn.train.elite=8: must be smaller than population=8"),
    ("mutation_rate", 2.0, "mutation_rate=2.0"),
    ("dtype", "float16", "dtype='float16'"),
])
def test_impossible_settings_are_one_line_errors(key, value, match):
    with pytest.raises(UserError, match=match) as exc:
        TrainSettings(**{**FAST, key: value}).check()
    assert "\n" not in str(exc.value)


def test_bad_inputs_are_one_line_errors():
    m = GraspQualityRegressor("N_t1", TrainSettings(**FAST))
    with pytest.raises(UserError, match="NaN"):
        m.fit(np.array([[0.1], [np.nan]]), np.array([0.1, 0.2]))
    with pytest.raises(UserError, match=r"\[0, 1\]"):
        m.fit(np.array([[0.1], [0.2]]), np.array([0.1, 1.5]))
    with pytest.raises(UserError, match="call fit"):
        m.predict(np.zeros((2, 1)))


# ---- folds and metrics -----------------------------------------------------------------------


@pytest.mark.parametrize("n,k", [(10, 10), (103, 10), (50, 3)])
def test_folds_are_disjoint_and_cover_every_row(n, k):
    fold = cv.make_folds(n, k, seed=4)
    assert fold.shape == (n,)
    assert set(fold) == set(range(k))  # every fold used; each row in exactly one fold
    sizes = np.bincount(fold)
    assert sizes.max() - sizes.min() <= 1
    np.testing.assert_array_equal(fold, cv.make_folds(n, k, seed=4))
    assert not np.array_equal(fold, cv.make_folds(n, k, seed=5))


def test_fold_counts_are_checked():
    with pytest.raises(UserError, match="learn.folds=1"):
        cv.make_folds(10, 1, 0)
    with pytest.raises(UserError, match="fewer than learn.folds=10"):
        cv.make_folds(5, 10, 0)


def test_metrics_on_a_hand_made_example():
    y = np.array([0.0, 0.5, 1.0, 0.5])
    p = np.array([0.1, 0.5, 0.9, 0.3])
    m = cv.fold_metrics(y, p)
    sse = 0.01 + 0 + 0.01 + 0.04
    assert m["rmse"] == pytest.approx(np.sqrt(sse / 4))
    assert m["nse"] == pytest.approx(sse / 0.5)  # sum of (y - mean y)^2 = 0.25 + 0 + 0.25 + 0
    assert m["rmse_scaled"] == pytest.approx(2 * np.sqrt(sse / 4))  # labels span [0, 1]
    assert m["correlation"] == pytest.approx(np.corrcoef(y, p)[0, 1])


def test_cross_validation_is_reproducible_and_out_of_fold():
    X, y = synthetic(n=120)
    s = TrainSettings(**FAST)
    a = cv.cross_validate(X, y, "N_t3", s, 3, seed=2)
    b = cv.cross_validate(X, y, "N_t3", s, 3, seed=2)
    assert a["summary"] == b["summary"]
    np.testing.assert_array_equal(a["prediction"], b["prediction"])
    assert np.isfinite(a["prediction"]).all()
    assert [f["fold"] for f in a["folds"]] == [0, 1, 2]
    assert sum(f["n_test"] for f in a["folds"]) == 120
    for k, f in enumerate(a["folds"]):  # each fold's metrics are those of its own test rows
        test = a["fold"] == k
        assert f["rmse"] == pytest.approx(np.sqrt(np.mean((a["prediction"][test] - y[test]) ** 2)))
    assert a["summary"]["rmse_mean"] == pytest.approx(np.mean([f["rmse"] for f in a["folds"]]))


# ---- datasets --------------------------------------------------------------------------------


def table():
    nan = np.nan
    return pd.DataFrame({
        "object": ["a"] * 5, "i": range(5), "j": range(1, 6),
        "f_fc": [0.1, 0.2, 0.3, 0.4, 0.5], "f_lm": [0.5] * 5,
        "f_pc": [0.2, nan, 0.3, 0.1, 0.2],
        "label_D_S": [0.0, 1.0, nan, nan, nan],
        "label_D_a": [nan, 0.5, 0.25, nan, nan],
        "label_D_b": [nan, 1.0, nan, 0.75, nan],
    })


def test_dataset_list_and_combination_names():
    feats = {"labels": {"synthetic": True, "files": ["x/D_a.csv", "y/D_b.csv", "D_c.csv"]}}
    names = [d.name for d in datasets.dataset_list(feats, {"combinations": True})]
    assert names == ["D_S", "D_a", "D_b", "D_c", "D_ab", "D_ac", "D_bc", "D_abc"]
    assert [d.name for d in datasets.dataset_list(feats, {"combinations": False})] == names[:4]
    assert datasets.combination_name(["alice", "bob"]) == "alice+bob"
    with pytest.raises(UserError, match="learn.datasets: D_x not among"):
        datasets.dataset_list(feats, {"datasets": ["D_x"]})


def test_combination_is_the_union_with_labels_averaged():
    d = datasets.Dataset("D_ab", ("D_a", "D_b"))
    rows, y = datasets.dataset_rows(table(), d)
    np.testing.assert_array_equal(rows, [1, 2, 3])
    np.testing.assert_allclose(y, [0.75, 0.25, 0.75])  # row 1: mean of 0.5 and 1.0


def test_feature_selection_leaves_out_columns_with_nan():
    t = table()
    rows, _ = datasets.dataset_rows(t, datasets.Dataset("D_S", ("D_S",)))  # rows 0, 1: f_pc NaN on 1
    assert datasets.select_features(t, rows, "D_S") == (["f_fc", "f_lm"], ["f_pc"])
    assert datasets.select_features(t, np.array([0, 2, 3]), "x") == (["f_fc", "f_lm", "f_pc"], [])


# ---- defaults, dtype, reproducibility --------------------------------------------------------


def test_defaults_are_read_from_the_yaml(tmp_path, monkeypatch):
    """config/learn/default.yaml is the one source: TrainSettings() and stage.merged({}) are its
    values, and an edited file changes them (the YAML said float32 while TrainSettings said float64)."""
    import shutil
    from dataclasses import asdict

    import yaml

    from icrcage.config import config_dir
    from icrcage.learn import settings as learn_settings

    data = yaml.safe_load((config_dir() / "learn" / "default.yaml").read_text())
    assert asdict(TrainSettings()) == data["train"] and data["train"]["dtype"] == "float32"
    assert learn_settings.merged({}) == data
    assert data["structures"] == list(STRUCTURES)
    tree = tmp_path / "config"
    shutil.copytree(config_dir(), tree)
    path = tree / "learn" / "default.yaml"
    path.write_text(path.read_text().replace("dtype: float32", "dtype: float64"))
    monkeypatch.setenv("ICRCAGE_CONFIG_DIR", str(tree))
    assert TrainSettings().dtype == "float64" and learn_settings.merged({})["train"]["dtype"] == "float64"
    path.unlink()
    with pytest.raises(UserError, match="unknown learn 'default'"):
        TrainSettings()


def test_the_default_fit_is_float32_and_stops_only_on_a_stall():
    """The workflow's path: float32 weights; L-BFGS stops before its iterations only when nothing
    changes at float32's resolution (here a constant target, fitted exactly)."""
    from icrcage.learn.train import lbfgs_tolerances

    X, y = synthetic(n=150)
    m = GraspQualityRegressor("N_t3", TrainSettings(**FAST), random_state=3).fit(X, y)
    assert m.params_.dtype == torch.float32 and m.n_iter_ == 40
    for dtype in (torch.float32, torch.float64):
        assert lbfgs_tolerances(dtype) == (torch.finfo(dtype).tiny, torch.finfo(dtype).tiny)
    flat = GraspQualityRegressor("N_t1", TrainSettings(**FAST), random_state=0).fit(
        X, np.full(len(X), 0.5))
    assert flat.n_iter_ < 40 and flat.loss_curve_[-1] < 1e-6


FIT_SCRIPT = """
import sys, numpy as np, torch
torch.set_num_threads(1)
from icrcage.learn.train import GraspQualityRegressor, TrainSettings
rng = np.random.default_rng(0)
X = rng.uniform(0, 1, (300, 3))
y = 0.5 + 0.4 * np.sin(2.5 * X[:, 0]) * X[:, 1] - 0.2 * X[:, 2] ** 2
m = GraspQualityRegressor("N_t5d", TrainSettings(**{fast}), random_state=7).fit(X, y)
sys.stdout.buffer.write(m.params_.numpy().tobytes())
"""


def test_two_fits_give_identical_weights():
    """With one torch thread (learn.threads: 1, as every job sets it), the same seed gives the same
    weights bit for bit: twice in this process and once in a fresh one."""
    import subprocess
    import sys

    X, y = synthetic()
    a = GraspQualityRegressor("N_t5d", TrainSettings(**FAST), random_state=7).fit(X, y)
    b = GraspQualityRegressor("N_t5d", TrainSettings(**FAST), random_state=7).fit(X, y)
    assert torch.equal(a.params_, b.params_) and a.loss_curve_ == b.loss_curve_
    res = subprocess.run([sys.executable, "-c", FIT_SCRIPT.format(fast=FAST)],
                         capture_output=True, timeout=120)
    assert res.returncode == 0, res.stderr.decode()[-2000:]
    assert res.stdout == a.params_.numpy().tobytes()


class _PlainQuasiNewton(GraspQualityRegressor):
    """The L-BFGS phase written plainly: the same closure, and the final training loss from one
    more full-batch forward pass at the final weights (what fit read back before issue 15)."""

    def _quasi_newton(self, start, x, t):
        import math

        from icrcage.learn import networks
        from icrcage.learn.train import lbfgs_tolerances

        s, st = self.settings_, self.structure_
        w = start.clone().requires_grad_(True)
        tol_grad, tol_change = lbfgs_tolerances(w.dtype)
        opt = torch.optim.LBFGS([w], lr=1.0, max_iter=s.iterations,
                                max_eval=s.iterations * 5 // 4 + 25, history_size=s.history_size,
                                line_search_fn="strong_wolfe", tolerance_grad=tol_grad,
                                tolerance_change=tol_change)
        best = {}

        def closure():
            opt.zero_grad()
            loss = torch.mean((networks.forward(st, w, x) - t) ** 2)
            loss.backward()
            k = opt.state[w].get("n_iter", 0)
            if k > 0:
                best[k] = min(float(loss.detach()), best.get(k, math.inf))
            return loss

        opt.step(closure)
        with torch.no_grad():
            final = float(torch.mean((networks.forward(st, w, x) - t) ** 2))
        curve = [math.sqrt(best[k]) for k in sorted(best)]
        curve[-1] = math.sqrt(final)
        return w.detach(), curve


@pytest.mark.parametrize("structure,dtype", [("N_t5d", "float32"), ("N_m3", "float64")])
def test_the_fit_equals_the_plain_path(structure, dtype):
    """fit reads the final training loss back from the line search's evaluation at the final
    weights: the weights and the whole loss curve are those of the plain path bit for bit."""
    X, y = synthetic(n=250, seed=2)
    s = TrainSettings(**{**FAST, "dtype": dtype})
    a = GraspQualityRegressor(structure, s, random_state=4).fit(X, y)
    b = _PlainQuasiNewton(structure, s, random_state=4).fit(X, y)
    assert torch.equal(a.params_, b.params_)
    assert a.loss_curve_ == b.loss_curve_ and len(a.loss_curve_) == 40
    assert a.generation_loss_ == b.generation_loss_


def test_the_regressor_is_a_scikit_learn_estimator():
    """sklearn.base.clone gives an unfitted copy with the same parameters; cross_val_score runs
    it over sklearn's KFold and its fold-0 score is the project's CV fold 0 (the same folds and
    the same seed: cv.cross_validate trains fold k with random_state = seed + k)."""
    from sklearn.base import clone
    from sklearn.model_selection import KFold, cross_val_score

    X, y = synthetic(n=120)
    settings = TrainSettings(**{**FAST, "iterations": 10})
    model = GraspQualityRegressor("N_t3", settings, random_state=4)
    copy = clone(model)
    assert copy is not model and copy.get_params() == model.get_params()
    assert copy.get_params()["settings"] == settings and copy.get_params()["random_state"] == 4
    model.fit(X, y)
    assert not hasattr(clone(model), "params_") and hasattr(model, "params_")
    folds = KFold(3, shuffle=True, random_state=4)
    scores = cross_val_score(model, X, y, cv=folds, scoring="neg_root_mean_squared_error")
    again = cross_val_score(model, X, y, cv=folds, scoring="neg_root_mean_squared_error")
    np.testing.assert_array_equal(scores, again)
    ours = cv.cross_validate(X, y, "N_t3", settings, n_splits=3, seed=4, folds=[0])
    assert -scores[0] == pytest.approx(ours["folds"][0]["rmse"], rel=1e-12)
    assert model.score(X, y) == pytest.approx(1 - np.sum((model.predict(X) - y) ** 2)
                                              / np.sum((y - y.mean()) ** 2))


def test_the_regressor_defaults_are_the_yaml():
    """With no structure, settings or seed the regressor trains learn.best with learn.train and
    learn.seed of config/learn/default.yaml (no Python copy of any)."""
    from icrcage.config import section_defaults

    learn = section_defaults("learn")
    model = GraspQualityRegressor()
    assert model.get_params() == {"structure": None, "settings": None, "random_state": None}
    X, y = synthetic(n=40)
    fast = GraspQualityRegressor(settings=TrainSettings(**{**FAST, "iterations": 2})).fit(X, y)
    assert fast.structure_.name == learn["best"] and fast.random_state_ == learn["seed"]
    seeded = GraspQualityRegressor(learn["best"], fast.settings, random_state=learn["seed"])
    np.testing.assert_array_equal(seeded.fit(X, y).predict(X), fast.predict(X))
    from dataclasses import asdict

    assert asdict(TrainSettings()) == learn["train"]

