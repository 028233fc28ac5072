"""The hand's opening (icr.max_opening, features.max_opening): pairs whose centres lie farther apart
than D never enter S^0, on every back-end; off, nothing changes."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from icrcage import config as icfg
from icrcage import schemas
from icrcage.errors import UserError
from icrcage.geometry.force_closure import cos2_of
from icrcage.icr import _kernels, cuda, cuda_emulator, from_mesh, icr_regions, run_icr
from icrcage.icr.engine import locality_order, stable_pairs_cpu
from icrcage.mesh.io import write_ply
from icrcage.mesh.primitives import ico_sphere
from test_icr_cuda import banana_2k, square_contacts  # noqa: F401  (fixture)
from test_icr_engine import assert_same_result

needs_cxx = pytest.mark.skipif(cuda_emulator.compiler() is None,
                               reason="no C++ compiler (g++) for the host emulation")


def sphere(grid):
    return from_mesh(*ico_sphere(grid))


def dense(packed, n):
    return np.unpackbits(packed.view(np.uint8), axis=1, bitorder="little")[:, :n].astype(bool)


def within(el, d):
    diff = el.centres[:, None, :] - el.centres[None, :, :]
    return np.sqrt((diff ** 2).sum(axis=2)) <= d


def opening_of(el, fraction):
    """An opening that cuts the S^0 pairs of ``el`` roughly in ``fraction`` of its extent."""
    return fraction * float(np.linalg.norm(np.ptp(el.centres, axis=0)))


@pytest.mark.parametrize("sphere_d,fraction", [(1.97, 0.55), (1.99, 0.8)])
def test_s0_with_an_opening_is_s0_within_reach_pair_by_pair(banana_2k, sphere_d,  # noqa: F811
                                                            fraction):
    """Reference and cpu S^0 (the cpu's group bounds skip and set groups by distance too) equal the
    plain S^0 restricted to pairs within D, and D drops some pairs but not all."""
    for el, d in ((sphere(8), sphere_d), (banana_2k, opening_of(banana_2k, fraction))):
        theta = 20.0
        cos2 = cos2_of(theta)
        plain = dense(_kernels.s0_reference(el.points, el.normals, el.degenerate, cos2), el.n)
        ref = dense(_kernels.s0_reference_within(el.points, el.normals, el.degenerate, cos2,
                                                 el.centres, d * d), el.n)
        near = within(el, d)
        # pairs at distance D within rounding would make the float64 test and this check differ
        diff = el.centres[:, None, :] - el.centres[None, :, :]
        assert not np.any(np.abs(np.sqrt((diff ** 2).sum(axis=2)) - d) < 1e-12)
        assert np.array_equal(ref, plain & near)
        assert 0 < ref.sum() < plain.sum()
        order = locality_order(el.centres, el.normals)
        pairs, mask, _, _ = stable_pairs_cpu(el.points[order], el.normals[order],
                                             el.degenerate[order], theta, cos2, 2, d * d)
        back = np.zeros_like(ref)
        back[np.ix_(order, order)] = dense(pairs, el.n)
        assert np.array_equal(back, ref)
        exact = np.zeros_like(mask)
        _kernels.row_masks(pairs, exact, 2)
        assert not (exact & ~mask).any()


def test_reference_equals_cpu_with_an_opening(banana_2k):  # noqa: F811
    for el, d in ((sphere(8), 1.99), (banana_2k, opening_of(banana_2k, 0.6)),
                  (square_contacts(), 2.05)):
        ref = run_icr(el, 20.0, backend="reference", max_opening=d)
        cpu = run_icr(el, 20.0, backend="cpu", threads=2, max_opening=d)
        assert_same_result(ref, cpu)
        free = run_icr(el, 20.0, backend="cpu", threads=2)
        assert ref.levels and ref.levels[0]["pairs"] < free.levels[0]["pairs"]
        assert ref.max_opening == d and free.max_opening is None


@needs_cxx
def test_emulated_cuda_equals_reference_with_an_opening(monkeypatch, banana_2k):  # noqa: F811
    dev = cuda_emulator.EmulatedDevice()
    monkeypatch.setattr(cuda, "_reason", None)
    monkeypatch.setattr(cuda, "_device", dev)
    for el, d in ((sphere(8), 1.99), (banana_2k, opening_of(banana_2k, 0.6)),
                  (square_contacts(), 2.05)):
        ref = run_icr(el, 20.0, backend="reference", max_opening=d)
        res = run_icr(el, 20.0, backend="cuda", max_opening=d)
        assert res.backend == "cuda"
        assert_same_result(ref, res)
    assert dev.copies["htod"] >= 6  # the centres go up only with an opening


def test_no_opening_or_a_wide_one_changes_nothing():
    el = sphere(8)
    base = run_icr(el, 20.0, backend="cpu", threads=2)
    for d in (None, math.inf, 2.5):  # 2.5 > the sphere's diameter
        res = run_icr(el, 20.0, backend="cpu", threads=2, max_opening=d)
        assert_same_result(base, res)
    ref = run_icr(el, 20.0, backend="reference", max_opening=2.5)
    assert_same_result(base, ref)
    assert base.summary(el)["max_opening"] is None


def test_regions_respect_the_opening():
    el = sphere(8)
    res = run_icr(el, 20.0, backend="cpu", threads=2, max_opening=1.99)
    b = res.best
    masks = icr_regions(el, 20.0, b["h"], b["i"], b["j"], 1.99)
    assert masks["region_1"].sum() == b["n1"] and masks["region_2"].sum() == b["n2"]
    assert not (masks["region_2"] & ~masks["stable_1"]).any()
    far = ~within(el, 1.99)[b["i"]]
    assert not (masks["stable_1"] & far).any()
    free = icr_regions(el, 20.0, b["h"], b["i"], b["j"])
    assert (free["stable_1"] & far).any()


@pytest.mark.parametrize("value", [0, -1.0, float("nan"), "wide", True])
def test_impossible_openings_are_user_errors(value):
    with pytest.raises(UserError, match="max_opening"):
        run_icr(sphere(4), 20.0, max_opening=value)


def test_config_and_features_check_the_opening():
    with pytest.raises(UserError, match=r"^icr\.max_opening=-2: must be"):
        schemas.compose(["icr.max_opening=-2"])
    with pytest.raises(UserError, match=r"^features\.max_opening=0: must be"):
        schemas.compose(["features.max_opening=0"])
    cfg = icfg.compose(["icr.max_opening=0.05", "features.max_opening=12"])
    assert cfg["icr"]["max_opening"] == 0.05 and cfg["features"]["max_opening"] == 12
    assert icfg.compose([])["icr"]["max_opening"] is None


def icrcage(*args):
    return subprocess.run([sys.executable, "-m", "icrcage.cli", *map(str, args)],
                          capture_output=True, text=True, timeout=300)


def test_cli_max_opening_is_recorded_and_checked(tmp_path):
    mesh = tmp_path / "sphere_m.ply"
    write_ply(mesh, *ico_sphere(8))
    out = tmp_path / "run"
    proc = icrcage("icr", mesh, "--theta", 20, "--max-opening", 1.99, "--out", out, "--no-track")
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["max_opening"] == 1.99
    res = run_icr(sphere(8), 20.0, backend="cpu", max_opening=1.99)
    assert summary["levels"] == res.levels and summary["best"]["q"] == res.best["q"]
    bad = icrcage("icr", mesh, "--theta", 20, "--max-opening", 0, "--out", tmp_path / "bad",
                  "--no-track")
    assert bad.returncode == 2 and "Traceback" not in bad.stderr
    assert bad.stderr.strip().splitlines() == [
        "error: --max-opening=0.0: must be a number > 0 (mesh units), or null for no limit"]
    assert not (tmp_path / "bad").exists()


def test_features_with_an_opening():
    from icrcage.grasp2d.contacts import contact_points
    from icrcage.grasp2d.features import FeatureSettings, compute_features, within_opening
    import shapely

    square = np.array([[0, 0], [10, 0], [10, 10], [0, 10]], float)
    contacts = contact_points(square, n=40)
    polygon = shapely.Polygon(square)
    free = compute_features(polygon, contacts, FeatureSettings(icr_radius=2))
    wide = compute_features(polygon, contacts, FeatureSettings(icr_radius=2, max_opening=100.0))
    for key in ("f_id", "f_is", "f_fc"):
        assert np.array_equal(free[key], wide[key])
    # contacts 1 apart: straight across is 10, one step aside 10.05, two steps 10.198
    narrow = compute_features(polygon, contacts, FeatureSettings(icr_radius=2, max_opening=10.1))
    near = within_opening(contacts.points, 10.1)[narrow["i"], narrow["j"]]
    assert (~near).any() and near.any()
    assert np.all(narrow["f_is"][~near] == 0)
    assert np.all(narrow["f_id"] <= free["f_id"]) and np.all(narrow["f_is"] <= free["f_is"])
    # the opening takes the regions' far pairs away: straight-across grasps lose f_is and f_id
    assert (narrow["f_is"] < free["f_is"]).any() and (narrow["f_id"] < free["f_id"]).any()
    assert np.array_equal(narrow["f_fc"], free["f_fc"])
    with pytest.raises(UserError, match="features.max_opening"):
        FeatureSettings(max_opening=-3.0).check()
