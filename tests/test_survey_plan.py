"""The survey plan (icrcage.survey.plan): the expert plan's groups and duplicates, the volunteer
plan's force closure, seeding, and the config checks."""

import numpy as np
import pandas as pd
import pytest

from icrcage.errors import UserError
from icrcage.survey import settings
from icrcage.survey.plan import COLUMNS, expert_plan, read_plan, volunteer_plan


def _candidates(objects=("a", "b"), n=30, seed=1):
    """Every grasp i < j of n contacts per object, with a seeded prediction in [0, 1]."""
    rng = np.random.default_rng(seed)
    i, j = np.triu_indices(n, k=1)
    frames = [pd.DataFrame({"object": o, "kind": "known", "i": i, "j": j,
                            "prediction": rng.random(len(i))}) for o in objects]
    return pd.concat(frames, ignore_index=True)


def test_expert_plan_follows_the_thesis_counts():
    frame = _candidates()
    plan = expert_plan(frame, {})  # defaults: 20 high, 20 low, 51 middle, 3 x 3 duplicates
    assert list(plan.columns) == list(COLUMNS)
    assert np.array_equal(plan["position"], np.arange(200))
    pred = frame.set_index(["object", "i", "j"])["prediction"]
    for obj, sub in plan.groupby("object"):
        assert len(sub) == 100
        first, again = sub[sub["duplicate_of"] < 0], sub[sub["duplicate_of"] >= 0]
        assert first.groupby("group").size().to_dict() == {"high": 20, "low": 20, "middle": 51}
        assert again.groupby("group").size().to_dict() == {"high": 3, "low": 3, "middle": 3}
        # a first showing is never repeated twice, and a duplicate repeats its original's grasp
        assert not first.duplicated(["i", "j"]).any() and again["duplicate_of"].is_unique
        orig = plan.set_index("position").loc[again["duplicate_of"]]
        assert np.array_equal(orig[["object", "i", "j"]].to_numpy(), again[["object", "i", "j"]].to_numpy())
        # groups by the predictions: high > 0.8, low < 0.2
        p = pred.loc[list(zip(first["object"], first["i"], first["j"]))].to_numpy()
        g = first["group"].to_numpy()
        assert (p[g == "high"] > 0.8).all() and (p[g == "low"] < 0.2).all()
        assert ((p[g == "middle"] >= 0.2) & (p[g == "middle"] <= 0.8)).all()


def test_expert_plan_is_seeded_and_fills_a_thin_group_from_the_middle():
    frame = _candidates()
    assert expert_plan(frame, {"seed": 3}).equals(expert_plan(frame, {"seed": 3}))
    assert not expert_plan(frame, {"seed": 3}).equals(expert_plan(frame, {"seed": 4}))
    frame.loc[frame["object"] == "a", "prediction"] *= 0.7  # object a: no grasp above 0.8
    plan = expert_plan(frame, {})
    a = plan[(plan["object"] == "a") & (plan["duplicate_of"] < 0)]
    assert len(plan[plan["object"] == "a"]) == 100
    assert a.groupby("group").size().to_dict() == {"low": 20, "middle": 71}


def test_volunteer_plan_draws_force_closure_grasps():
    from icrcage.geometry.force_closure import force_closure_mask
    from icrcage.grasp2d.contacts import contact_points, grasp_pairs
    from icrcage.grasp2d.objects import load_known

    rows = []
    for obj in load_known(["square", "circle"]):
        c = contact_points(obj.vertices, 40, 0.5, obj.name)
        i, j = grasp_pairs(c.n)
        rows.append(pd.DataFrame({"object": obj.name, "kind": "known", "i": i, "j": j,
                                  "pa_x": c.points[i, 0], "pa_y": c.points[i, 1],
                                  "na_x": c.normals[i, 0], "na_y": c.normals[i, 1],
                                  "pb_x": c.points[j, 0], "pb_y": c.points[j, 1],
                                  "nb_x": c.normals[j, 0], "nb_y": c.normals[j, 1]}))
    table = pd.concat(rows, ignore_index=True)
    plan = volunteer_plan(table, {"kind": "volunteer", "per_object": 25}, 20.0)
    assert len(plan) == 50 and (plan["duplicate_of"] == -1).all()
    assert (plan["group"] == "force_closure").all()
    merged = plan.merge(table, on=["object", "i", "j"])
    xy = {c: merged[[f"{c}_x", f"{c}_y"]].to_numpy() for c in ("pa", "na", "pb", "nb")}
    assert force_closure_mask(xy["pa"], xy["na"], xy["pb"], xy["nb"], 20.0).all()
    with pytest.raises(UserError, match="force-closure grasps"):
        volunteer_plan(table, {"kind": "volunteer", "per_object": 10_000}, 20.0)


@pytest.mark.parametrize("section, message", [
    ({"kind": "crowd"}, "survey.kind"),
    ({"per_object": 99}, "add up to"),
    ({"groups": {"high": {"above": 0.1}}}, "must be under"),
    ({"groups": {"low": {"below": 1.5}}}, r"in \[0, 1\]"),
    ({"raters": [3]}, "survey.raters"),
])
def test_impossible_survey_values_are_one_line(section, message):
    with pytest.raises(UserError, match=message):
        settings.check_section(section)


def test_unknown_object_and_bad_plan_file(tmp_path):
    with pytest.raises(UserError, match="not in the feature table"):
        expert_plan(_candidates(), {"objects": ["nope"]})
    with pytest.raises(UserError, match="no survey plan"):
        read_plan(tmp_path / "missing.parquet")
    (tmp_path / "bad.parquet").write_text("not parquet")
    with pytest.raises(UserError, match="cannot read the survey plan"):
        read_plan(tmp_path / "bad.parquet")


def test_rater_files_join_the_label_files(tmp_path):
    (tmp_path / "D_x.csv").write_text("object,i,j,label\n")
    (tmp_path / "duplicates_D_x.csv").write_text("object,i,j,answers,labels,mean,spread\n")
    cfg = {"survey": {"raters": [str(tmp_path)]},
           "features": {"labels": {"files": ["other/D_a.csv"]}}}
    out = settings.with_rater_files(cfg)
    assert out["features"]["labels"]["files"] == ["other/D_a.csv", str(tmp_path / "D_x.csv")]
    assert settings.with_rater_files(out) == out  # listed once
    with pytest.raises(UserError, match="no such label file or folder"):
        settings.rater_files([str(tmp_path / "nothing")])
