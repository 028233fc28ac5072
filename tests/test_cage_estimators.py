"""The two estimators of the partial cage (OMPL planning, pymunk physics) and the score.

* two points never cage a convex polygon: every sampled grasp of the circle and the square
  escapes, in the planner and in the simulation;
* Figure 3a on hConcaveSmall: fingers squeezing into the notches score clearly higher than the
  same pair moved apart past the critical cage, which scores higher than a wider pair;
* every planner's path is valid when re-checked state by state and edge by edge with shapely,
  and ends out of cage;
* the same seed gives the same physics trials.
"""

import numpy as np
import pytest
import shapely

from icrcage.cage.model import CageObject, Formation, grasp_fingers, interpolate
from icrcage.cage.physics import PhysicsSettings, convex_pieces, simulate
from icrcage.cage.planning import PLANNERS, escape_queries, seed_ompl
from icrcage.cage.settings import merged
from icrcage.cage.stage import grasp_selection, score_fingers
from icrcage.grasp2d.contacts import contact_points
from icrcage.grasp2d.objects import load_known

#: OMPL's own goal bias and range (None), PRM's connections and goal samples of
#: config/cage/default.yaml: what the tests ran with before escape_queries lost its defaults
OMPL_DEFAULTS = {"goal_bias": None, "prange": None,
                 **{k: merged({})["planning"][k] for k in ("prm_neighbours", "prm_goal_samples")}}


@pytest.fixture(scope="module", autouse=True)
def _seeded():
    seed_ompl(0)


def _setup(name):
    o = load_known([name])[0]
    obj = CageObject.from_vertices(name, o.vertices)
    return o, obj, contact_points(o.vertices, 100, 0.5)


@pytest.mark.parametrize("name", ["circle", "square"])
def test_two_points_never_cage_a_convex_polygon(name):
    o, obj, c = _setup(name)
    pieces = convex_pieces(obj.vertices, 0.01 * obj.radius)
    i, j = grasp_selection(100, 12, 7, name)
    # the opposite-edge squeeze of the square (a narrow passage) is among them
    i, j = np.r_[i, 12], np.r_[j, 62]
    settings = PhysicsSettings(trials=8, max_steps=1500)
    for a, b in zip(i, j):
        f = Formation.from_fingers(obj, grasp_fingers(c.points, c.normals, a, b, 0.5, 0.0))
        queries = escape_queries(f, "RRT", queries=4, budget=3000, seed=int(a), **OMPL_DEFAULTS)
        assert any(q.found for q in queries), (name, a, b)
        phys = simulate(f, pieces, settings, [1, int(a), int(b)])
        assert phys.escaped.any(), (name, a, b, phys.steps)


def test_squeezing_cage_scores_higher_than_the_pair_moved_apart():
    o, _, _ = _setup("hConcaveSmall")
    section = {"planning": {"queries": 8}, "physics": {"trials": 16}}

    def score(x):
        fingers = np.array([[x, 0.0], [-x, 0.0]])  # the notch apexes are at (+-6, 0)
        return score_fingers(section, "hConcaveSmall", o.vertices, fingers, seed=1)

    squeeze, apart, wider = score(7.0), score(10.5), score(11.5)
    # the squeeze is a cage: nothing escapes
    assert squeeze["score"] == pytest.approx(1.0)
    assert not squeeze["found"].any() and not (squeeze["steps"] <= 400).any()
    assert squeeze["score"] > apart["score"] + 0.3
    assert apart["score"] > wider["score"]
    for r in (apart, wider):
        assert 0.0 <= r["score"] <= 1.0


def _shapely_check(f: Formation, path: np.ndarray, poly, radius: float) -> None:
    """Independent re-check: every state valid, every edge swept clear, the end out of cage."""
    hull = poly.convex_hull
    for s in path:
        for p in f.fingers_at(s):
            pt = shapely.Point(p)
            assert not poly.contains(pt) and poly.distance(pt) >= radius - 1e-9, s
    step = f.obj.resolution / 20
    for a, b in zip(path[:-1], path[1:]):
        travel = np.hypot(*(b[:2] - a[:2])) + f.rho_max * abs((b[2] - a[2] + np.pi) % (2 * np.pi)
                                                             - np.pi)
        dense = interpolate(a, b, np.linspace(0, 1, max(int(travel / step), 2) + 1))
        for k in range(len(f.fingers)):
            track = shapely.LineString(np.array([f.fingers_at(s)[k] for s in dense]))
            assert track.intersection(poly).length <= 1e-9, (a, b)
            assert poly.distance(track) >= radius - 1e-9, (a, b)
    end = shapely.MultiPoint([tuple(p) for p in f.fingers_at(path[-1])]).convex_hull
    assert not hull.intersects(end.buffer(radius) if radius else end)


@pytest.mark.parametrize("planner", PLANNERS)
@pytest.mark.parametrize("name,radius", [("hConcaveSmall", 0.0), ("sShape", 0.4)])
def test_every_planner_returns_valid_paths(planner, name, radius):
    o, obj, c = _setup(name)
    poly = obj.polygon
    found = 0
    for a, b in [(5, 40), (20, 70), (33, 88), (2, 51)]:
        f = Formation.from_fingers(obj, grasp_fingers(c.points, c.normals, a, b, 0.5, radius),
                                   radius)
        budget = 1500 if planner == "PRM" else 600  # PRM: a roadmap over the whole box
        for q in escape_queries(f, planner, queries=2, budget=budget, seed=a, **OMPL_DEFAULTS):
            if q.found and len(q.path) > 1:
                found += 1
                _shapely_check(f, q.path, poly, radius)
                _shapely_check(f, f.escape_part(f.shortcut(q.path)), poly, radius)
    assert found >= 2, f"{planner} found only {found} escape paths"


def test_physics_is_deterministic_under_a_seed():
    o, obj, c = _setup("hConcaveSmall")
    pieces = convex_pieces(obj.vertices, 0.01 * obj.radius)
    f = Formation.from_fingers(obj, grasp_fingers(c.points, c.normals, 10, 60, 0.5, 0.0))
    s = PhysicsSettings(trials=6)
    a, b = simulate(f, pieces, s, [3, 10, 60]), simulate(f, pieces, s, [3, 10, 60])
    assert np.array_equal(a.steps, b.steps)
    assert not np.array_equal(a.steps, simulate(f, pieces, s, [4, 10, 60]).steps)


def test_physics_bias_drives_the_object_out():
    """A strong gravity-like bias along the free direction makes escapes faster."""
    o, obj, c = _setup("square")
    pieces = convex_pieces(obj.vertices, 0.01 * obj.radius)
    # fingers above and below the square: it escapes sideways
    f = Formation.from_fingers(obj, np.array([[0.0, 10.5], [0.0, -10.5]]))
    free = simulate(f, pieces, PhysicsSettings(trials=8, kick_speed=0.2), [0])
    pushed = simulate(f, pieces, PhysicsSettings(trials=8, kick_speed=0.2, bias=(2.0, 0.0)), [0])
    assert pushed.escaped.all()
    assert np.mean(pushed.steps) < np.mean(free.steps)
