"""2D objects: the 13 known polygons of Figure 14 as config data, validation, contact placement."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely

from icrcage.errors import UserError
from icrcage.grasp2d.contacts import contact_points, grasp_pairs, same_edge
from icrcage.grasp2d.objects import (KNOWN_OBJECTS, check_polygon, load_known, polygon_from_spec,
                                     regular_polygon)


@pytest.fixture(scope="module")
def known():
    return {o.name: o for o in load_known(KNOWN_OBJECTS)}


def test_the_13_known_objects_are_simple_ccw_polygons(known):
    assert list(known) == list(KNOWN_OBJECTS) and len(known) == 13
    for obj in known.values():
        poly = shapely.Polygon(obj.vertices)
        assert poly.is_valid and poly.is_simple and poly.exterior.is_ccw, obj.name
        assert obj.kind == "known" and obj.description, obj.name


def test_square_diamond_circle_as_the_issue_specifies(known):
    sq = known["square"].vertices
    assert np.allclose(np.linalg.norm(np.roll(sq, -1, 0) - sq, axis=1), 20.0)
    assert np.allclose(sq.mean(axis=0), 0.0) and np.allclose(np.abs(sq), 10.0)   # axis-aligned
    di = known["diamond"].vertices
    assert np.allclose(np.linalg.norm(np.roll(di, -1, 0) - di, axis=1), 20.0)
    assert math.isclose(np.ptp(di[:, 0]), math.sqrt(800)) and math.isclose(np.ptp(di[:, 1]),
                                                                               math.sqrt(800))
    ci = known["circle"].vertices
    assert len(ci) == 16
    assert np.allclose(np.linalg.norm(ci, axis=1), 10.0)


def test_designed_shapes_have_their_properties(known):
    # ring: reads as a ring (a hole but for a narrow slit) -- its area is far below its hull's
    ring = known["ring"].polygon
    assert ring.area < 0.8 * ring.convex_hull.area
    # hConcaveSmall / vConcaveSmall: notches symmetric about the x / y axis, mirror images
    h, v = known["hConcaveSmall"].polygon, known["vConcaveSmall"].polygon
    assert h.symmetric_difference(shapely.affinity.scale(h, 1, -1, origin=(0, 0))).area < 1e-9
    assert h.symmetric_difference(shapely.affinity.rotate(v, -90, origin=(0, 0))).area < 1e-9
    for name in ("hConcave", "hConcaveSmall", "vConcaveSmall", "simpleConcave", "hShape",
                 "sShape", "ring", "driller", "glass", "bottle"):
        p = known[name].polygon
        assert p.area < p.convex_hull.area - 1e-6, f"{name} should not be convex"


def test_bad_polygons_name_the_object():
    bowtie = [[0, 0], [1, 1], [1, 0], [0, 1]]
    with pytest.raises(UserError, match=r"^bowtie: the polygon self-intersects"):
        check_polygon("bowtie", bowtie)
    with pytest.raises(UserError, match=r"^two: a polygon needs at least 3 distinct vertices, got 2"):
        check_polygon("two", [[0, 0], [1, 1], [0, 0], [1, 1]])
    with pytest.raises(UserError, match=r"^flat: the polygon has zero area"):
        check_polygon("flat", [[0, 0], [1, 1], [2, 2]])
    with pytest.raises(UserError, match=r"^nan: .*NaN"):
        check_polygon("nan", [[0, 0], [1, float("nan")], [0, 1]])
    with pytest.raises(UserError, match=r"^shape: .*\[x, y\] pairs"):
        check_polygon("shape", [[0, 0, 0], [1, 0, 0], [0, 1, 0]])
    with pytest.raises(UserError, match=r"^q: unknown keys"):
        polygon_from_spec("q", {"vertices": [[0, 0], [1, 0], [0, 1]], "colour": "red"})
    with pytest.raises(UserError, match=r"^nope: no polygon file"):
        load_known(["nope"])


def test_clockwise_and_closed_input_is_normalized():
    v = check_polygon("cw", [[0, 0], [0, 1], [1, 1], [1, 0], [0, 0]])
    assert len(v) == 4 and shapely.Polygon(v).exterior.is_ccw


def test_contacts_by_arc_length_with_outward_normals(known):
    c = contact_points(known["square"].vertices, 100)
    assert c.points.shape == (100, 2) and c.normals.shape == (100, 2)
    gaps = np.linalg.norm(np.roll(c.points, -1, 0) - c.points, axis=1)
    # 0.8 apart along each edge; across a corner the chord of 0.4 + 0.4 is shorter
    assert np.allclose(gaps[gaps > 0.7], 0.8) and (gaps > 0.7).sum() == 96
    assert (c.vertex < 0).all()                      # half-spacing offset: no contact on a corner
    assert np.allclose(c.points[[12, 62]], [[0, -10], [0, 10]])
    assert np.allclose(c.normals[[12, 37, 62, 87]], [[0, -1], [1, 0], [0, 1], [-1, 0]])
    # outward: a point a little along the normal is outside
    poly = known["square"].polygon
    assert not shapely.contains_xy(poly, *(c.points + 1e-3 * c.normals).T).any()
    assert len(grasp_pairs(100)[0]) == 4950


def test_vertex_rule(known):
    # On the circle, contact 12 lands on vertex 2: bisecting normal, on both edges.
    c = contact_points(known["circle"].vertices, 100)
    k = int(np.flatnonzero(c.vertex == 2)[0])
    assert np.allclose(c.points[k], regular_polygon(16, 10.0)[2])
    assert np.allclose(c.normals[k], [math.cos(math.radians(45)), math.sin(math.radians(45))])
    assert tuple(c.edges[k]) == (1, 2)
    assert same_edge(c.edges, np.array([k, k]), np.array([k - 1, k + 1])).all()
    assert not same_edge(c.edges, np.array([k - 1]), np.array([k + 1])).any()
    # every normal is a unit vector
    assert np.allclose(np.linalg.norm(c.normals, axis=1), 1.0)
