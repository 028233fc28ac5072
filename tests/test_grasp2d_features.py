"""The eight features of thesis §4.4: hand-computed cases, invariance, f_is from the ICR engine."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely

from icrcage.geometry.force_closure import force_closure_mask
from icrcage.grasp2d.contacts import contact_points, grasp_pairs
from icrcage.grasp2d.features import (FEATURES, FeatureSettings, compute_features,
                                      curvature_scores, icr_levels, unit_directions)
from icrcage.grasp2d.objects import KNOWN_OBJECTS, check_polygon, load_known, rotate
from icrcage.errors import UserError

S = FeatureSettings()
COS20 = math.cos(math.radians(20.0))
#: sum of max(0, r_k . n) over the 16 directions for a normal along one of them
FLAT_APPROACH = 1 + 2 * sum(math.sin(math.radians(22.5 * k)) for k in (1, 2, 3))


@pytest.fixture(scope="module")
def known():
    return {o.name: o for o in load_known(KNOWN_OBJECTS)}


@pytest.fixture(scope="module")
def tables(known):
    out = {}
    for name, obj in known.items():
        c = contact_points(obj.vertices, 100)
        out[name] = (c, compute_features(obj.polygon, c, S))
    return out


def grasp(table, i, j):
    k = int(np.flatnonzero((table["i"] == i) & (table["j"] == j))[0])
    return {f: float(table[f][k]) for f in FEATURES}


def test_every_feature_in_unit_interval(tables):
    for name, (_, t) in tables.items():
        assert len(t["i"]) == 4950
        for f in FEATURES:
            assert np.isfinite(t[f]).all() and (t[f] >= 0).all() and (t[f] <= 1).all(), (name, f)


def test_square_best_grasp_of_appendix_d(tables):
    # contacts 12 and 62: the centres of the bottom and top edges
    g = grasp(tables["square"][1], 12, 62)
    assert g["f_fc"] == pytest.approx(1.0) and g["f_hfc"] == pytest.approx(1.0)
    # 7 directions blocked by each contact, the 2 along the edges free (Figure 13, middle square)
    assert g["f_lm"] == pytest.approx(0.9 * 2 / 16 * (14 - 8))
    assert g["f_a"] == pytest.approx(2 * FLAT_APPROACH / 16)
    assert g["f_oc"] == pytest.approx(1.0)
    assert g["f_c"] == pytest.approx(0.0, abs=1e-12)          # flat around both contacts
    # window pairs (12+u, 62+v): the bottom one at x = 0.8 u, the top one at x = -0.8 v; in force
    # closure while |0.8 (u + v)| < 20 tan 20 deg, i.e. |u + v| <= 9: all but (5, 5), (-5, -5)
    assert g["f_id"] == pytest.approx(119 / 121)
    assert g["f_is"] == pytest.approx(4 / 5)                  # |u + v| <= 2 h <= 9


def test_square_worst_grasp_of_appendix_d(tables):
    # contacts 0 = (-9.6, -10) and 50 = (9.6, 10): next to opposite corners, on opposing edges
    c, t = tables["square"]
    assert np.allclose(c.points[[0, 50]], [[-9.6, -10], [9.6, 10]])
    g = grasp(t, 0, 50)
    fhat = 20 / math.hypot(19.2, 20)
    assert g["f_fc"] == 0.0 and g["f_hfc"] == pytest.approx((fhat + 1) / 2)
    assert g["f_oc"] == pytest.approx(1.0)                    # the diagonal passes the centre
    assert g["f_id"] == 0.0 and g["f_is"] == 0.0


def test_grasp_on_one_edge(tables):
    g = grasp(tables["square"][1], 10, 15)                    # both on the bottom edge
    assert g["f_fc"] == 0.0 and g["f_hfc"] == pytest.approx(0.5)
    assert g["f_lm"] == pytest.approx(0.1 * 7 / 16)           # the same 7 blocked directions
    assert g["f_a"] == pytest.approx(2 * FLAT_APPROACH / 16)
    assert g["f_oc"] == pytest.approx(1 - 10 / math.sqrt(800))
    assert g["f_id"] == 0.0 and g["f_is"] == 0.0


def test_circle_antipodal_grasp(known, tables):
    c, t = tables["circle"]
    g = grasp(t, 0, 50)
    assert np.allclose(c.points[50], -c.points[0]) and np.allclose(c.normals[50], -c.normals[0])
    # angle between the edge normal and the radius through the contact
    v = known["circle"].vertices
    mid = (v[0] + v[1]) / 2
    phi = math.atan2(np.linalg.norm(c.points[0] - mid), np.linalg.norm(mid))
    assert g["f_fc"] == pytest.approx((math.cos(phi) - COS20) / (1 - COS20))
    assert g["f_hfc"] == pytest.approx((math.cos(phi) + 1) / 2)
    assert g["f_oc"] == pytest.approx(1.0)
    assert g["f_is"] > 0 and g["f_id"] > 0.5


def test_concave_notch_grasp(tables):
    # hConcaveSmall, contacts next to the apexes of the two V notches (faces at 45 degrees)
    c, t = tables["hConcaveSmall"]
    assert np.allclose(c.points[[36, 86]], [[6.03, -0.03], [-6.03, 0.03]], atol=0.01)
    g = grasp(t, 36, 86)
    fhat = float(c.normals[36] @ (c.points[36] - c.points[86])
                 / np.linalg.norm(c.points[36] - c.points[86]))
    assert fhat == pytest.approx(math.sqrt(0.5), abs=0.01)
    assert g["f_fc"] == 0.0 and g["f_hfc"] == pytest.approx((fhat + 1) / 2)
    # each contact blocks 11 directions (7 into the object, 1 along its face into the apex,
    # 3 against the notch's other face); together all 16, 6 by both
    assert g["f_lm"] == pytest.approx(0.9 * 2 / 16 * 8 + 0.1 * 6 / 16)
    assert g["f_oc"] == pytest.approx(1.0, abs=1e-3)


def test_curvature_vanishing_normal_is_one():
    points = np.array([[0.0, 0.0], [0.0, 1.0]])
    normals = np.array([[1.0, 0.0], [-1.0, 0.0]])
    assert np.allclose(curvature_scores(points, normals, 5.0), 1.0)
    # a right-angle corner: hand-computed with the formula
    points = np.array([[-1.0, 0.0], [0.0, -1.0]])
    normals = np.array([[0.0, 1.0], [1.0, 0.0]])
    n_h = np.array([1.0, 1.0]) / math.sqrt(2)
    p_h = points.mean(axis=0)
    t1 = [abs(n_h @ (p - p_h) / np.linalg.norm(p - p_h)) for p in points]
    t2 = [1 - (n_h @ n + 1) / 2 for n in normals]
    assert np.allclose(curvature_scores(points, normals, 5.0), (sum(t1) + sum(t2)) / 4)


def _reference_features(poly, c, i, j, nd=16):
    """f_lm, f_a, f_c by loops over grasps and directions (the formulas as printed)."""
    R = unit_directions(nd)
    from icrcage.grasp2d.features import RAY_EPSILON, bbox_diagonal

    d_o = bbox_diagonal(poly)
    far = 3 * d_o

    def free(p, n, r):
        start = p + RAY_EPSILON * d_o * n
        return not shapely.LineString([start, start + far * r]).intersects(poly)

    lm, fa = [], []
    for a, b in zip(i, j):
        r1 = {k for k in range(nd) if not free(c.points[a], c.normals[a], -R[k])}
        r2 = {k for k in range(nd) if not free(c.points[b], c.normals[b], -R[k])}
        lm.append(0.9 * 2 / nd * max(0, len(r1 | r2) - nd / 2) + 0.1 * len(r1 & r2) / nd)
        fa.append(sum(max(0.0, float(free(c.points[x], c.normals[x], R[k])) * R[k] @ c.normals[x])
                      for x in (a, b) for k in range(nd)) / nd)
    return np.array(lm), np.array(fa)


@pytest.mark.parametrize("name", ["ring", "driller", "hConcave"])
def test_vectorized_rays_match_a_loop(known, tables, name):
    c, t = tables[name]
    rng = np.random.default_rng(7)
    pick = rng.choice(4950, 40, replace=False)
    lm, fa = _reference_features(known[name].polygon, c, t["i"][pick], t["j"][pick])
    assert np.allclose(t["f_lm"][pick], lm) and np.allclose(t["f_a"][pick], fa)


def _transformed(vertices, degrees, shift):
    return check_polygon("moved", rotate(vertices, degrees) + np.asarray(shift))


@pytest.mark.parametrize("name", ["square", "ring", "driller", "hConcaveSmall", "glass"])
def test_invariance_to_translation_and_rotation(known, tables, name):
    base = tables[name][1]
    for degrees, shift in ((0.0, (17.0, -4.5)), (37.0, (0.0, 0.0)), (-123.4, (-3.0, 8.0))):
        v = _transformed(known[name].vertices, degrees, shift)
        c = contact_points(v, 100)
        moved = compute_features(shapely.Polygon(v), c, S)
        for f in ("f_fc", "f_hfc", "f_oc", "f_c", "f_is", "f_id"):
            assert np.allclose(moved[f], base[f], atol=1e-9), (name, f, degrees)
        if degrees == 0.0:  # the fixed directions of f_lm and f_a do not move with the object
            assert np.allclose(moved["f_lm"], base["f_lm"]) and np.allclose(moved["f_a"],
                                                                            base["f_a"])
    # a turn by a multiple of 360 / N_d maps the direction set onto itself: f_lm and f_a too
    v = _transformed(known[name].vertices, 45.0, (1.0, 2.0))
    moved = compute_features(shapely.Polygon(v), contact_points(v, 100), S)
    assert np.allclose(moved["f_a"], base["f_a"], atol=1e-9)
    assert np.allclose(moved["f_lm"], base["f_lm"], atol=1e-9)


def test_f_lm_changes_when_the_square_turns(known, tables):
    # the thesis's own remark (Figure 13): turned a little, every direction is blocked
    v = _transformed(known["square"].vertices, 10.0, (0, 0))
    moved = compute_features(shapely.Polygon(v), contact_points(v, 100), S)
    k = int(np.flatnonzero((moved["i"] == 12) & (moved["j"] == 62))[0])
    assert moved["f_lm"][k] == pytest.approx(0.9)
    assert grasp(tables["square"][1], 12, 62)["f_lm"] == pytest.approx(0.675)


def _brute_f_is(points, normals, a, b, r, theta):
    n = len(points)
    best = 0
    for h in range(r + 1):
        ia = (a + np.arange(-h, h + 1)) % n
        ib = (b + np.arange(-h, h + 1)) % n
        ok = force_closure_mask(points[ia][:, None], normals[ia][:, None], points[ib][None],
                                normals[ib][None], theta)
        if not ok.all():
            break
        best = h
    else:
        return best / r
    return best / r if h > 0 else 0.0


@pytest.mark.parametrize("name", ["circle", "square", "ring", "hConcaveSmall", "sShape"])
def test_f_is_from_the_icr_engine_equals_brute_force(known, tables, name):
    c, t = tables[name]
    rng = np.random.default_rng(42)
    # random grasps, plus the ones in force closure (where f_is can be non-zero)
    fc = np.flatnonzero(t["f_id"] > 0)
    pick = np.unique(np.r_[rng.choice(4950, 60, replace=False),
                           rng.choice(fc, min(60, len(fc)), replace=False)])
    brute = [_brute_f_is(c.points, c.normals, a, b, 5, 20.0)
             for a, b in zip(t["i"][pick], t["j"][pick])]
    assert np.array_equal(t["f_is"][pick], np.array(brute))
    assert (t["f_is"] > 0).any()


def test_icr_levels_agree_with_run_icr(tables):
    from icrcage.icr import from_contacts, run_icr

    c, _ = tables["circle"]
    levels = icr_levels(c.points, c.normals, 20.0, 5)
    # the reference back-end (Appendix C as written) gives the same levels
    res = run_icr(from_contacts(c.points, c.normals), 20.0, backend="reference", max_levels=6)
    upper = np.triu(np.ones((100, 100), bool), 1)
    for level in res.levels:
        assert int(((levels >= level["h"]) & upper).sum()) == level["pairs"]
    assert np.array_equal(levels, levels.T)


def test_f_id_counts_the_121_window_pairs(tables):
    c, t = tables["ring"]
    n = 100
    for a, b in ((3, 71), (10, 60), (0, 99)):
        ia = (a + np.arange(-5, 6)) % n
        ib = (b + np.arange(-5, 6)) % n
        ok = force_closure_mask(c.points[ia][:, None], c.normals[ia][:, None],
                                c.points[ib][None], c.normals[ib][None], 20.0)
        assert grasp(t, a, b)["f_id"] == pytest.approx(ok.sum() / 121)


def test_settings_are_checked(known, tables):
    c, _ = tables["square"]
    for bad in (FeatureSettings(theta_deg=95.0), FeatureSettings(directions=1),
                FeatureSettings(bbox="round"), FeatureSettings(icr_radius=0)):
        with pytest.raises(UserError, match=r"^features\."):
            compute_features(known["square"].polygon, c, bad)
    few = contact_points(known["square"].vertices, 8)
    with pytest.raises(UserError, match="too few"):
        compute_features(known["square"].polygon, few, S)
