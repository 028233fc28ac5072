"""The faster cage stage (issue 15, item 2) gives the same answers as the plain computations.

* the physics loop that calls chipmunk directly (and reads the bodies' poses in its memory) runs
  the same trials, step for step, as the same algorithm written with pymunk's own API (the stage
  before the change, kept here as reference);
* the clearance kernels that skip far edges agree with a dense shapely sweep of finger discs on a
  silhouette of 286 edges;
* the thickness floor leaves every known object's motion resolution as measured, and lifts the
  horse's (its tips measure 0.002 of its radius).
"""

import math

import numpy as np
import pytest
import shapely

from icrcage import config
from icrcage.cage.model import CageObject, Formation, grasp_fingers, interpolate
from icrcage.cage.physics import PhysicsSettings, _rigid_body, convex_pieces, simulate
from icrcage.cage.settings import merged
from icrcage.cage.sources import load_object
from icrcage.grasp2d.contacts import contact_points
from icrcage.grasp2d.objects import KNOWN_OBJECTS

FEATURES = {"silhouettes": {"skimage": ["horse"], "folders": []}}


def _reference_simulate(f, pieces, s, seed):
    """The trials of :func:`simulate` through pymunk's public API, one body at a time."""
    import pymunk

    from icrcage.cage.model import hull_gap

    m, obj = s.trials, f.obj
    rng = np.random.default_rng(seed)
    size = obj.radius
    spacing = 4.0 * (size + f.rho_max + f.radius) + 10.0
    space = pymunk.Space()
    space.gravity = (float(s.bias[0]) * size, float(s.bias[1]) * size)
    space.damping = float(s.damping)
    finger_r = max(f.radius, s.point_radius * size)
    space.collision_slop = 0.01 * finger_r
    local, moment = _rigid_body(pieces, obj.centroid, 1.0)
    bodies = []
    for t in range(m):
        body = pymunk.Body(1.0, moment)
        body.position = (float(obj.centroid[0] + t * spacing), float(obj.centroid[1]))
        shapes = [pymunk.Poly(body, p) for p in local]
        for sh in shapes:
            sh.friction, sh.elasticity = s.friction, s.elasticity
        space.add(body, *shapes)
        for p in f.fingers:
            c = pymunk.Circle(space.static_body, finger_r, (float(p[0] + t * spacing), float(p[1])))
            c.friction, c.elasticity = s.friction, s.elasticity
            space.add(c)
        bodies.append(body)
    hull_local = obj.hull - obj.centroid
    steps = np.full(m, s.max_steps + 1)
    active = set(range(m))
    speed = s.kick_speed * size
    for step in range(1, s.max_steps + 1):
        if (step - 1) % s.kick_every == 0:
            phi, spin = rng.uniform(0.0, 2.0 * math.pi, m), rng.uniform(-1.0, 1.0, m)
            for t in sorted(active):
                b = bodies[t]
                b.apply_impulse_at_local_point((float(speed * math.cos(phi[t])),
                                                float(speed * math.sin(phi[t]))))
                b.angular_velocity = b.angular_velocity + float(s.kick_speed * spin[t])
        space.step(s.dt)
        for t in sorted(active):
            b = bodies[t]
            c, sn = math.cos(b.angle), math.sin(b.angle)
            placed = hull_local @ np.array([[c, sn], [-sn, c]]) + np.array(b.position)
            fingers = f.hull_rel + f.centre + np.array([t * spacing, 0.0])
            if hull_gap(np.ascontiguousarray(placed), np.ascontiguousarray(fingers)) > f.radius:
                steps[t] = step
                active.discard(t)
                space.remove(b, *b.shapes)
        if not active:
            break
    return steps


@pytest.mark.parametrize("name,in_place", [("hConcaveSmall", True), ("ring", True),
                                           ("hConcaveSmall", False)])
def test_fast_physics_runs_the_reference_trials(name, in_place, monkeypatch):
    """Poses read in chipmunk's memory (or, where its layout is not found, one call per body)."""
    from icrcage.cage import physics

    assert physics.body_layout() is not None  # chipmunk 7: found
    if not in_place:
        monkeypatch.setitem(physics._LAYOUT, "layout", None)
    o = load_object(name, FEATURES)
    obj = CageObject.from_vertices(name, o.vertices)
    c = contact_points(o.vertices, 100, 0.5)
    pieces = convex_pieces(obj.vertices, 0.01 * obj.radius)
    s = PhysicsSettings(trials=6, max_steps=300)
    escaped = held = 0
    for a, b in [(10, 60), (36, 86), (5, 40), (20, 70), (0, 50)]:
        f = Formation.from_fingers(obj, grasp_fingers(c.points, c.normals, a, b, 0.5, 0.0))
        fast = simulate(f, pieces, s, [7, a, b]).steps
        assert np.array_equal(fast, _reference_simulate(f, pieces, s, [7, a, b])), (name, a, b)
        escaped += int((fast <= s.max_steps).sum())
        held += int((fast > s.max_steps).sum())
    assert escaped > 0  # trials that escape at different steps: the comparison has content


def test_skipped_edges_change_no_motion_on_a_silhouette():
    o = load_object("horse", FEATURES)
    obj = CageObject.from_vertices("horse", o.vertices, 0.5, 0.05)
    poly = obj.polygon
    radius = 0.3
    rng = np.random.default_rng(11)
    c = contact_points(o.vertices, 100, 0.5)
    f = Formation.from_fingers(obj, grasp_fingers(c.points, c.normals, 20, 70, 0.5, radius),
                               radius)
    checked = blocked = 0
    for _ in range(200):
        a = np.r_[rng.uniform(-4, 4, 2), rng.uniform(-0.3, 0.3)]
        b = a + np.r_[rng.uniform(-5, 5, 2), rng.uniform(-0.3, 0.3)]
        if not (f.valid(*a) and f.valid(*b)):
            continue
        dense = interpolate(a, b, np.linspace(0, 1, 500))
        gaps = [poly.distance(shapely.LineString(np.array([f.fingers_at(s)[k] for s in dense])))
                for k in range(2)]
        if abs(min(gaps) - radius) < 2e-2:
            continue  # grazing: finer than the dense sweep resolves
        assert f.motion(a, b) == (min(gaps) > radius), (a, b, gaps)
        checked += 1
        blocked += min(gaps) <= radius
    assert checked > 40 and 0 < blocked < checked


def test_thickness_floor_lifts_only_the_silhouettes_tips():
    floor = merged({})["thickness_floor"]
    for name in KNOWN_OBJECTS:
        o = load_object(name, {"known": [name]})
        obj = CageObject.from_vertices(name, o.vertices, 0.5, floor)
        assert obj.resolution == 0.5 * obj.thinnest, name  # as measured: above the floor
    horse = load_object("horse", FEATURES)
    obj = CageObject.from_vertices("horse", horse.vertices, 0.5, floor)
    assert obj.thinnest < 0.01 * obj.radius
    assert obj.resolution == pytest.approx(0.5 * floor * obj.radius)
    # the config's floor is the stage's
    assert config.compose([])["cage"]["thickness_floor"] == floor
