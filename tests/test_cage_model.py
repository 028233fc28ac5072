"""The partial-cage model (icrcage.cage.model): validity, out of cage, motions, thinnest part.

Every kernel answer is checked against an independent shapely computation on random states.
"""

import numpy as np
import pytest
import shapely

from icrcage.cage.model import CageObject, Formation, interpolate, thinnest_part
from icrcage.grasp2d.objects import load_known


def _obj(name, fraction=0.5):
    o = load_known([name])[0]
    return CageObject.from_vertices(name, o.vertices, fraction)


def _fingers_shapely(f, state):
    return [shapely.Point(p) for p in f.fingers_at(state)]


def test_thinnest_part_is_derived_from_the_object():
    assert thinnest_part(_obj("square").vertices) == pytest.approx(20.0)
    glass = _obj("glass")
    assert glass.thinnest == pytest.approx(2.0, rel=1e-6)  # the 2-wide stem
    assert glass.resolution == pytest.approx(1.0)
    assert _obj("glass", 0.25).resolution == pytest.approx(0.5)
    # the ring's walls are 6 thick, its slit is not material; chords that cut the slit's
    # corners are shorter, so the thinnest part is at most the wall
    assert 0.5 < _obj("ring").thinnest <= 6.0 + 1e-9


@pytest.mark.parametrize("name,radius", [("hConcaveSmall", 0.0), ("glass", 0.7), ("ring", 0.0)])
def test_validity_and_out_of_cage_agree_with_shapely(name, radius):
    obj = _obj(name)
    poly = obj.polygon
    hull = poly.convex_hull
    rng = np.random.default_rng(3)
    fingers = obj.centroid + rng.uniform(-obj.radius, obj.radius, (2, 2))
    f = Formation.from_fingers(obj, fingers, radius)
    states = np.column_stack([rng.uniform(-f.bound, f.bound, (400, 2)),
                              rng.uniform(-np.pi, np.pi, 400)])
    valid = f.states_valid(states)
    out = f.states_out_of_cage(states)
    for s, v, o in zip(states, valid, out):
        pts = _fingers_shapely(f, s)
        expect_valid = all(poly.distance(p) >= radius and not poly.contains(p) for p in pts)
        fh = shapely.MultiPoint(pts).convex_hull.buffer(radius) if radius else \
            shapely.MultiPoint(pts).convex_hull
        expect_out = not hull.intersects(fh)
        # a state within 1e-9 of the boundary may go either way
        if min(abs(poly.distance(p) - radius) for p in pts) > 1e-7:
            assert v == expect_valid, s
        if abs(hull.distance(shapely.MultiPoint(pts).convex_hull) - radius) > 1e-7:
            assert o == expect_out, s
    assert valid.any() and (~valid).any() and out.any() and (~out).any()


def test_motion_cannot_tunnel_through_the_thinnest_part():
    glass = _obj("glass")
    poly = glass.polygon
    stem = shapely.Point(0.0, poly.bounds[1] + 2.0)  # just above the foot
    # find the stem's height band: a horizontal line through the stem crosses it over 2 units
    y = None
    for yy in np.linspace(poly.bounds[1], poly.bounds[3], 400):
        line = shapely.LineString([(-30, yy), (30, yy)]).intersection(poly)
        if line.geom_type == "LineString" and abs(line.length - 2.0) < 1e-6:
            y = yy
            break
    assert y is not None, stem
    x0 = shapely.LineString([(-30, y), (30, y)]).intersection(poly).bounds[0]
    # one point finger, left of the stem -> right of the stem, both ends valid
    f = Formation.from_fingers(glass, np.array([[x0 - 0.5, y]]), 0.0)
    assert f.valid(0.0, 0.0, 0.0) and f.valid(3.0, 0.0, 0.0)
    assert not f.motion((0.0, 0.0, 0.0), (3.0, 0.0, 0.0))
    assert f.motion((0.0, 0.0, 0.0), (-3.0, 0.0, 0.0))
    # a rotation that swings a finger through the stem is caught too
    g = Formation.from_fingers(glass, np.array([[x0 - 0.5, y], [x0 - 8.0, y]]), 0.0)
    assert g.valid(0.0, 0.0, 0.0) and g.valid(0.0, 0.0, np.pi)
    assert not g.motion((0.0, 0.0, 0.0), (0.0, 0.0, np.pi))


def test_motion_agrees_with_a_dense_shapely_sweep():
    obj = _obj("sShape")
    poly = obj.polygon
    rng = np.random.default_rng(5)
    f = Formation.from_fingers(obj, obj.centroid + rng.uniform(-20, 20, (2, 2)), 0.0)
    checked = 0
    for _ in range(300):
        a = np.r_[rng.uniform(-8, 8, 2), rng.uniform(-1, 1)]
        b = a + np.r_[rng.uniform(-6, 6, 2), rng.uniform(-0.6, 0.6)]
        if not (f.valid(*a) and f.valid(*b)):
            continue
        dense = interpolate(a, b, np.linspace(0, 1, 600))
        tracks = [shapely.LineString(np.array([f.fingers_at(s)[k] for s in dense]))
                  for k in range(2)]
        hit = [t.intersection(poly).length for t in tracks]
        if 1e-6 < max(hit) < 1e-2:
            continue  # grazing: finer than the dense sweep resolves
        assert f.motion(a, b) == (max(hit) <= 1e-6), (a, b, hit)
        checked += 1
    assert checked > 50
