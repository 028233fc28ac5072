"""Physics labels D_P (icrcage.physics): the closed-form lift, the pinch and shake on the square,
determinism, and bad input (one-line errors naming the key or the object)."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from icrcage.errors import UserError
from icrcage.physics.lift import lift_holds
from icrcage.physics.settings import check_section
from icrcage.physics.stage import compute_object

# Square contacts: bottom edge 0..24 (left to right), right 25..49, top 50..74 (right to left),
# left 75..99; contact k of the bottom edge faces 74 - k, contact 25 + k of the right edge 99 - k.
MIDDLE = (np.array([12, 37]), np.array([62, 87]))


def labels(grasps, **section):
    table, _ = compute_object(section, "square", grasps=grasps, progress=False)
    return table


# ---- lift: the soft-finger criterion against its closed form ---------------------------------


def test_lift_on_the_axis_through_the_centre_needs_only_the_weight():
    """Contacts on the axis through the centre, normals along it: z = W/2 each, no torsion; holds
    exactly while W / 2 <= mu F."""
    ca, cb = np.array([[0.0, -10.0]]), np.array([[0.0, 10.0]])
    na, nb = np.array([[0.0, -1.0]]), np.array([[0.0, 1.0]])
    mu, force = 0.4, 1.0
    w_max = 2 * mu * force
    for w, expected in ((0.99 * w_max, True), (1.01 * w_max, False)):
        held, _ = lift_holds(ca, cb, na, nb, np.zeros(2), w, force, mu, 0.5)
        assert held[0] == expected


def test_lift_off_the_axis_matches_the_closed_form():
    """The centre d off the contact line: holds iff W d <= 2 mu e F sqrt(1 - (W / (2 mu F))^2)
    (both contacts carry W/2 out of the plane; normals along the line)."""
    mu, force, arm, w = 0.36, 0.5, 1.3, 0.3
    d_max = 2 * mu * arm * force * math.sqrt(1 - (w / (2 * mu * force)) ** 2) / w
    ca, cb = np.array([[-10.0, 0.0]] * 2), np.array([[10.0, 0.0]] * 2)
    na, nb = np.array([[-1.0, 0.0]] * 2), np.array([[1.0, 0.0]] * 2)
    centres = np.array([[0.0, 0.99 * d_max], [0.0, 1.01 * d_max]])
    held, margin = lift_holds(ca, cb, na, nb, centres, w, force, mu, arm)
    assert held.tolist() == [True, False]
    np.testing.assert_allclose(margin, w * (d_max - centres[:, 1]), rtol=1e-12)


def test_lift_slanted_normals_use_up_friction():
    """A contact normal at angle phi to the line: N = F cos phi, in-plane t = F sin phi; the
    weight is held iff t^2 + (W/2)^2 <= (mu N)^2 (centre on the line, no torsion needed)."""
    mu, force, w = 0.5, 1.0, 0.5
    outcomes = []
    for phi in (0.1, 0.3, 0.45):
        n = np.array([[-math.cos(phi), math.sin(phi)]])
        held, _ = lift_holds(np.array([[-5.0, 0.0]]), np.array([[5.0, 0.0]]), n,
                             np.array([[1.0, 0.0]]), np.zeros(2), w, force, mu, 1.0)
        normal, tangential = force * math.cos(phi), force * math.sin(phi)
        expected = tangential ** 2 + (w / 2) ** 2 <= (mu * normal) ** 2
        assert held[0] == expected
        outcomes.append(expected)
    assert outcomes == [True, True, False]


# ---- the pinch and shake on the square --------------------------------------------------------


def test_opposite_edges_through_the_middle_hold():
    t = labels(MIDDLE)
    assert (t["label"] >= 0.9).all(), t


def test_both_fingers_on_one_edge_fail():
    from icrcage.grasp2d.contacts import grasp_pairs

    i, j = grasp_pairs(100)
    same = (i // 25 == j // 25)
    pick = np.flatnonzero(same)[::23]  # a spread over the four edges
    t = labels((i[pick], j[pick]))
    assert len(t) > 40
    assert (t["label"] <= 0.1).all(), t[t["label"] > 0.1]
    assert (t["slipped"] == t["trials"]).mean() > 0.9  # they cannot even start


def test_a_grasp_near_a_corner_loses_more_when_sigma_grows():
    """Wide soft pads, so that the lift does not decide (the corner grasp's axis is 8.8 off the
    centre): the placement error moves a contact near a corner round it."""
    grasps = (np.array([12, 1]), np.array([62, 73]))  # mid-edge, 1.2 from a corner
    small = labels(grasps, noise=0.005, trials=32, fingers={"patch_radius": 15.0})["label"].to_numpy()
    large = labels(grasps, noise=0.08, trials=32, fingers={"patch_radius": 15.0})["label"].to_numpy()
    assert small.min() >= 0.9
    loss = small - large
    assert loss[1] > loss[0], (small, large)
    assert large[1] < large[0]


def test_without_friction_only_normal_axes_through_the_centre_hold():
    """mu -> 0 (with a squeeze that still carries the weight): every grasp that holds has its axis
    normal to both edges and close to the centre of mass. Normal within what the squeeze itself
    corrects (the object turns until its edges face the fingers, the contacts moving less than
    the tolerance): one contact spacing, 2.3 degrees; with mu = tan 20 degrees axes up to the
    friction cone hold."""
    from icrcage.grasp2d.contacts import grasp_pairs

    i, j = grasp_pairs(100)
    tilts = {}
    for mu in (0.02, None):
        t, info = compute_object({"friction": mu, "force": 5.0, "noise": 0.0, "trials": 1},
                                 "square", grasps=(i, j), progress=False)
        held = t[t["label"] > 0]
        p = info["contacts"].points
        d = np.abs(p[held["j"]] - p[held["i"]])
        tilts[mu] = np.degrees(np.arctan2(d.min(axis=1), d.max(axis=1)))
        if mu is not None:
            middle = np.abs(0.5 * (p[held["i"]] + p[held["j"]]))
            assert (middle.max(axis=1) <= 3.0).all(), held  # the axis passes near the centre
            assert {(12, 62), (37, 87)} <= set(zip(held["i"], held["j"]))
    assert tilts[0.02].max() < 2.5
    assert tilts[None].max() > 15.0 and len(tilts[None]) > 10 * len(tilts[0.02])


def test_labels_are_deterministic_and_do_not_depend_on_the_job():
    from icrcage.grasp2d.contacts import grasp_pairs

    i, j = grasp_pairs(100)
    rng = np.random.default_rng(1)
    job = np.sort(rng.choice(len(i), 120, replace=False))
    job = np.union1d(job, [np.flatnonzero((i == 6) & (j == 64))[0]])
    a = labels((i[job], j[job]), trials=6)
    b = labels((i[job], j[job]), trials=6)
    assert a.equals(b)
    assert (a["successes"] > 0).sum() >= 3  # the comparison covers simulated trials
    reverse = labels((i[job][::-1], j[job][::-1]), trials=6).iloc[::-1].reset_index(drop=True)
    assert a.equals(reverse)
    for k in np.flatnonzero(a["successes"].to_numpy() > 0)[:3]:
        alone = labels((i[job][k:k + 1], j[job][k:k + 1]), trials=6)
        assert alone.iloc[0].equals(a.iloc[k]), (alone, a.iloc[k])


def test_the_config_file_is_the_defaults():
    """config/physics/default.yaml is the one place of the defaults: what merged() fills in,
    valid."""
    from pathlib import Path

    import yaml

    from icrcage.physics.settings import PhysicsSettings, merged

    path = Path(__file__).resolve().parents[1] / "config" / "physics" / "default.yaml"
    data = yaml.safe_load(path.read_text())
    assert merged({}) == data
    PhysicsSettings.check(data, "physics")


def test_labels_are_the_same_in_a_fresh_process(tmp_path):
    """A job in another process (other memory addresses, nothing run before) gives the same
    rows bit for bit."""
    import pandas as pd

    grasps = ([6, 12, 37, 45, 9], [64, 62, 87, 84, 65])
    here = labels((np.array(grasps[0]), np.array(grasps[1])), trials=6)
    out = tmp_path / "t.parquet"
    code = ("import numpy as np; from icrcage.physics.stage import compute_object; "
            f"t, _ = compute_object({{'trials': 6}}, 'square', grasps=(np.array({grasps[0]}), "
            f"np.array({grasps[1]})), progress=False); t.to_parquet({str(out)!r})")
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)
    there = pd.read_parquet(out)
    assert (here["successes"] > 0).sum() >= 3
    pd.testing.assert_frame_equal(here, there, check_exact=True)


# ---- bad input --------------------------------------------------------------------------------


@pytest.mark.parametrize("key,value,message", [
    ("noise", -0.1, "physics.noise=-0.1: input should be greater than or equal to 0"),
    ("trials", 0, "physics.trials=0: input should be greater than or equal to 1"),
    ("force", 0.0, "physics.force=0.0: input should be greater than 0"),
    ("density", -1, "physics.density=-1: input should be greater than 0"),
])
def test_impossible_values_are_one_line_errors(key, value, message):
    with pytest.raises(UserError) as exc:
        check_section({key: value})
    assert str(exc.value) == message


def test_degenerate_polygon_names_its_object():
    with pytest.raises(UserError, match="^flatland: .*zero area"):
        compute_object({}, "flatland", vertices=[[0, 0], [1, 0], [2, 0]], progress=False)
    with pytest.raises(UserError, match="^spike: .*at least 3 distinct vertices"):
        compute_object({}, "spike", vertices=[[0, 0], [1, 1], [0, 0]], progress=False)


def test_cli_bad_value_is_one_line_before_any_output(tmp_path):
    out = tmp_path / "physics"
    res = subprocess.run([sys.executable, "-m", "icrcage.cli", "physics", "object=square",
                          "physics.force=-1", f"physics.out_dir={out}"],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 2
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert lines == ["error: physics.force=-1: input should be greater than 0"], res.stderr
    assert not out.exists()


@pytest.fixture(scope="module")
def workflow_copy(tmp_path_factory):
    from conftest import copy_workflow

    return copy_workflow(tmp_path_factory.mktemp("physics-workflow"))


@pytest.mark.parametrize("override,message", [
    ("physics.noise=-0.1", "physics.noise=-0.1: input should be greater than or equal to 0"),
    ("physics.trials=0", "physics.trials=0: input should be greater than or equal to 1"),
    ("physics.force=0", "physics.force=0: input should be greater than 0"),
    ("physics.density=0", "physics.density=0: input should be greater than 0"),
])
def test_snakemake_stops_before_any_job(workflow_copy, override, message):
    from conftest import workflow_env

    res = subprocess.run([sys.executable, "-m", "snakemake", "-n", "--config",
                          f"overrides=experiment=quick {override}"], cwd=workflow_copy,
                         env=workflow_env(), capture_output=True, text=True, timeout=300)
    assert res.returncode != 0
    lines = [ln for ln in (res.stdout + res.stderr).splitlines()
             if ln.strip() and not ln.startswith("Using workflow specific profile")]
    assert lines == [f"error: {message}"], lines
    assert not (workflow_copy / "results" / "physics").exists()


# ---- the labels in the feature table, the correlations -----------------------------------------


def test_feature_table_reads_the_labels(tmp_path):
    """features.labels.physics: label_D_P is the physics table's label on its grasps, NaN
    elsewhere; without it the table has no such column (D_S only)."""
    import pandas as pd

    from icrcage.grasp2d.stage import build_table, parquet_bytes

    phys = labels((np.array([12, 3, 40]), np.array([62, 90, 88])), trials=2)
    (tmp_path / "square.parquet").write_bytes(parquet_bytes(phys))
    section = {"known": ["square", "circle"], "silhouettes": {"skimage": [], "folders": []},
               "labels": {"physics": str(tmp_path)}}
    table, info = build_table(section, progress=False)
    got = table.loc[table["label_D_P"].notna(), ["object", "i", "j", "label_D_P"]]
    want = phys[["object", "i", "j", "label"]].rename(columns={"label": "label_D_P"})
    pd.testing.assert_frame_equal(got.sort_values(["i", "j"]).reset_index(drop=True),
                                  want.sort_values(["i", "j"]).reset_index(drop=True),
                                  check_dtype=False)
    assert info["datasets"]["D_P"] == 3
    plain, _ = build_table({**section, "labels": {}}, progress=False)
    assert "label_D_P" not in plain.columns and "label_D_S" in plain.columns


def test_correlations_are_spearman_per_kind():
    import pandas as pd
    from scipy.stats import spearmanr

    from icrcage.physics.correlations import binned, correlation_table

    rng = np.random.default_rng(0)
    n = 60
    y = rng.uniform(0, 1, n)
    table = pd.DataFrame({"kind": ["known"] * 40 + ["unknown"] * 20,
                          "f_fc": y + rng.normal(0, 0.3, n), "f_is": np.zeros(n),
                          "f_pc": np.r_[rng.uniform(0, 1, 40), np.full(20, np.nan)],
                          "label_D_P": y})
    frame = correlation_table(table).set_index(["feature", "objects"])
    assert frame.loc[("f_fc", "all"), "rho"] == pytest.approx(spearmanr(table["f_fc"], y)[0])
    assert frame.loc[("f_fc", "silhouettes"), "rho"] == pytest.approx(
        spearmanr(table["f_fc"][40:], y[40:])[0])
    assert frame.loc[("f_pc", "all"), "grasps"] == 40
    assert np.isnan(frame.loc[("f_pc", "silhouettes"), "rho"])   # no grasp
    assert np.isnan(frame.loc[("f_is", "all"), "rho"])           # a constant feature
    b = binned(table["f_fc"].to_numpy(), y, 4)
    assert b["grasps"].sum() == n and len(b) == 4
    inside = (table["f_fc"] >= b["lo"][0]) & (table["f_fc"] < b["hi"][0])
    assert b["mean"][0] == pytest.approx(y[inside].mean())
