"""Escapes under physics with pymunk: the simulation estimator of the partial cage (§3.1.2).

The object O is a dynamic pymunk body made of the convex pieces of its polygon
(:func:`convex_pieces`, pymunk's ``autogeometry.convex_decomposition``), the fingers are static
circles (radius ``max(r, point_radius)``: pymunk needs a size; a point finger gets a tiny one).
The task space is uniform ("task space uniform", thesis §3.1.2): every ``kick_every`` steps the
object gets a random impulse, its direction uniform on the circle and its angular impulse
uniform in ``[-1, 1]`` times the largest one, scaled so that a kick alone gives the object the
speed ``kick_speed`` (object radii per unit time) and the angular speed ``kick_speed`` radians per
unit time; an optional constant acceleration (``bias``, e.g. gravity) acts throughout. The
simulation runs until the object is out of cage (its convex hull clear of the fingers' hull by
more than r) or for ``max_steps`` steps; ``M`` trials give the escape probability and the steps
to escape.

The ``M`` trials of a grasp run side by side in one pymunk space, each object and its fingers
``spacing`` apart so that trials never touch; one ``space.step`` advances them all and the
out-of-cage test runs on all of them at once (numba). Random numbers come from one numpy
generator per grasp (``seed``): the same seed gives the same trials.

Speed: the shapes, the steps, the kicks and the removals call chipmunk (pymunk's cffi library)
directly, the calls pymunk's wrappers make in the same order, and the escape test reads the
bodies' poses in chipmunk's memory (:func:`body_layout`): the same trials as through pymunk's API
(tests/test_cage_speed.py), about twice as fast (docs/cage.md, *Speed*).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from icrcage.config import yaml_field

from .model import Formation, hull_gap


def convex_pieces(vertices: np.ndarray, tolerance: float) -> list[np.ndarray]:
    """Convex pieces of polygon O (pymunk's approximate convex decomposition).

    Parameters
    ----------
    vertices : (v, 2) float64, counter-clockwise
    tolerance : float, the largest deviation allowed (in object units)

    Returns
    -------
    list of (k, 2) float64 arrays
    """
    from pymunk.autogeometry import convex_decomposition

    closed = [tuple(map(float, p)) for p in vertices] + [tuple(map(float, vertices[0]))]
    pieces = convex_decomposition(closed, tolerance)
    return [np.array([(p.x, p.y) for p in piece], dtype=np.float64) for piece in pieces]


@nb.njit(cache=True, inline="always")
def _trial_gap(x, y, a, t, hull_local, fingers_hull, spacing, placed, fh):
    """Gap of trial t: O's hull placed at (x, y, a) against the trial's finger hull."""
    c, s = math.cos(a), math.sin(a)
    for k in range(hull_local.shape[0]):
        placed[k, 0] = c * hull_local[k, 0] - s * hull_local[k, 1] + x
        placed[k, 1] = s * hull_local[k, 0] + c * hull_local[k, 1] + y
    for k in range(fingers_hull.shape[0]):
        fh[k, 0] = fingers_hull[k, 0] + t * spacing
        fh[k, 1] = fingers_hull[k, 1]
    return hull_gap(placed, fh)


@nb.njit(cache=True)
def _gaps(pos, ang, hull_local, fingers_hull, spacing):
    """Gap of every trial: O's hull placed at (pos[t], ang[t]) against trial t's finger hull."""
    m = pos.shape[0]
    out = np.empty(m)
    placed = np.empty((hull_local.shape[0], 2))
    fh = np.empty_like(fingers_hull)
    for t in range(m):
        out[t] = _trial_gap(pos[t, 0], pos[t, 1], ang[t], t, hull_local, fingers_hull, spacing,
                            placed, fh)
    return out


@nb.njit(cache=True)
def _gaps_in_place(bodies, active, ix, iy, ia, hull_local, fingers_hull, spacing, radius):
    """:func:`_gaps` of the active trials, their poses read from the chipmunk bodies' memory
    (``bodies[t]``: the doubles of trial t's struct cpBody, x, y and the angle at ``ix, iy, ia``).

    Returns (gaps (m,) float64, -1 where not active; whether any exceeds ``radius``)."""
    m = len(bodies)
    out = np.full(m, -1.0)
    placed = np.empty((hull_local.shape[0], 2))
    fh = np.empty_like(fingers_hull)
    free = False
    for t in range(m):
        if active[t]:
            b = bodies[t]
            out[t] = _trial_gap(b[ix], b[iy], b[ia], t, hull_local, fingers_hull, spacing,
                                placed, fh)
            free = free or out[t] > radius
    return out, free


#: Where a chipmunk body keeps its position and angle: indices of x, y and the angle among the
#: doubles of its struct cpBody, and how many doubles to view; None where not found. Pymunk's
#: cffi declares the struct opaque, so the layout is found once per process by setting known
#: values through chipmunk's API and looking for them (chipmunk 7: 8, 9 and 14).
_LAYOUT: dict = {}


def body_layout():
    """(ix, iy, ia, n) of :data:`_LAYOUT`, or None (then the poses are read one call at a time)."""
    if "layout" not in _LAYOUT:
        import pymunk
        from pymunk._chipmunk import ffi, lib

        n = 16  # 128 bytes: within the struct (chipmunk 7's cpBody holds more than 20 doubles)
        found = None
        body = pymunk.Body(1.0, 1.0)
        lib.cpBodySetPosition(body._body, (1.2345678901, -9.87654321))
        lib.cpBodySetAngle(body._body, 0.314159265)
        view = np.frombuffer(ffi.buffer(ffi.cast("char *", body._body), 8 * n), np.float64)
        ix, iy, ia = (np.flatnonzero(view == v) for v in (1.2345678901, -9.87654321, 0.314159265))
        if len(ix) and len(iy) and len(ia) and iy[0] == ix[0] + 1:
            found = (int(ix[0]), int(iy[0]), int(ia[0]), int(max(ix[0], iy[0], ia[0])) + 1)
            lib.cpBodySetPosition(body._body, (-3.25, 7.5))
            lib.cpBodySetAngle(body._body, -1.0625)
            if not (view[found[0]] == -3.25 and view[found[1]] == 7.5
                    and view[found[2]] == -1.0625):
                found = None
        _LAYOUT["layout"] = found
    return _LAYOUT["layout"]


@dataclass(frozen=True)
class PhysicsSettings:
    """Parameters of the simulation (config ``cage.physics``); a field left out takes its value
    from config/cage/default.yaml, the only place the defaults are written."""

    trials: int = yaml_field("cage.physics.trials")
    max_steps: int = yaml_field("cage.physics.max_steps")
    dt: float = yaml_field("cage.physics.dt")
    kick_every: int = yaml_field("cage.physics.kick_every")
    kick_speed: float = yaml_field("cage.physics.kick_speed")
    damping: float = yaml_field("cage.physics.damping")
    bias: tuple[float, float] = yaml_field("cage.physics.bias", tuple)
    friction: float = yaml_field("cage.physics.friction")
    elasticity: float = yaml_field("cage.physics.elasticity")
    point_radius: float = yaml_field("cage.physics.point_radius")
    decomposition_tolerance: float = yaml_field("cage.physics.decomposition_tolerance")


@dataclass
class PhysicsResult:
    """Per grasp: ``steps`` (M,) int64 steps to escape, ``max_steps + 1`` where no escape."""

    steps: np.ndarray
    max_steps: int

    @property
    def escaped(self) -> np.ndarray:
        return self.steps <= self.max_steps


def simulate(f: Formation, pieces: list[np.ndarray], settings: PhysicsSettings,
             seed) -> PhysicsResult:
    """Run the ``M`` trials of one formation (module docs).

    Parameters
    ----------
    f : Formation (fingers at s0 around the object)
    pieces : convex pieces of O in object coordinates (:func:`convex_pieces`)
    settings : PhysicsSettings
    seed : int or sequence of int, the numpy generator's seed

    Returns
    -------
    PhysicsResult
    """
    import pymunk

    s = settings
    m = int(s.trials)
    obj = f.obj
    rng = np.random.default_rng(seed)
    size = obj.radius
    spacing = 4.0 * (size + f.rho_max + f.radius) + 10.0
    space = pymunk.Space()
    space.gravity = (float(s.bias[0]) * size, float(s.bias[1]) * size)
    space.damping = float(s.damping)
    finger_r = max(f.radius, s.point_radius * size)
    # pymunk lets shapes overlap by collision_slop (0.1 units by default) before it pushes them
    # apart: keep that far below the finger radius, so no finger sinks into O
    space.collision_slop = 0.01 * finger_r
    centroid = obj.centroid
    mass = 1.0
    local, moment = _rigid_body(pieces, centroid, mass)
    # Shapes and the step loop go to chipmunk (pymunk's cffi library) directly: the calls that
    # pymunk.Poly / Circle, their friction and elasticity, Space.add and Space.remove,
    # Body.position and angle, apply_impulse_at_local_point, angular_velocity and Space.step
    # make, in the same order, without their Python wrappers (most of the simulation's time):
    # the same trials, bit for bit (tests/test_cage_speed.py against pymunk's own API).
    # Space.step's extra work is for callbacks; there are none. The shapes are freed here.
    from pymunk._chipmunk import lib

    space_ptr = space._space
    static_ptr = space.static_body._body
    identity = pymunk.Transform.identity()
    friction, elasticity = float(s.friction), float(s.elasticity)
    bodies, handles, body_shapes, finger_shapes = [], [], [], []

    def new_shape(sh):
        lib.cpShapeSetFriction(sh, friction)
        lib.cpShapeSetElasticity(sh, elasticity)
        return sh

    try:
        for t in range(m):
            body = pymunk.Body(mass, moment)
            body.position = (float(centroid[0] + t * spacing), float(centroid[1]))
            polys = [new_shape(lib.cpPolyShapeNew(body._body, len(p), p, identity, 0.0))
                     for p in local]
            space.add(body)
            for sh in polys:
                lib.cpSpaceAddShape(space_ptr, sh)
            for p in f.fingers:
                c = new_shape(lib.cpCircleShapeNew(static_ptr, finger_r,
                                                   (float(p[0] + t * spacing), float(p[1]))))
                lib.cpSpaceAddShape(space_ptr, c)
                finger_shapes.append(c)
            bodies.append(body)
            handles.append(body._body)
            body_shapes.append(polys)
        steps = _trials(space, handles, f, s, rng, mass, spacing, lib,
                        lambda t: _remove_trial(space, bodies[t], body_shapes[t], lib))
    finally:
        for sh in [*(sh for polys in body_shapes for sh in polys), *finger_shapes]:
            if lib.cpSpaceContainsShape(space_ptr, sh):
                lib.cpSpaceRemoveShape(space_ptr, sh)
            lib.cpShapeFree(sh)
    return PhysicsResult(steps=steps, max_steps=int(s.max_steps))


def _remove_trial(space, body, shapes, lib) -> None:
    """Take an escaped trial's body and shapes out of the space (as Space.remove(body, *shapes))."""
    space.remove(body)
    for sh in shapes:
        lib.cpSpaceRemoveShape(space._space, sh)


def _trials(space, handles, f: Formation, s: PhysicsSettings, rng, mass: float, spacing: float,
            lib, remove) -> np.ndarray:
    """Step the trials' space until every trial escaped or ``max_steps``: (m,) int64 steps to
    escape (``max_steps + 1`` where none); ``remove(t)`` takes trial t out when it escapes."""
    m = len(handles)
    obj = f.obj
    hull_local = np.ascontiguousarray(obj.hull - obj.centroid)
    fingers_hull = np.ascontiguousarray(f.hull_rel + f.centre)
    steps = np.full(m, s.max_steps + 1, dtype=np.int64)
    pos = np.zeros((m, 2))
    ang = np.zeros(m)
    speed = s.kick_speed * obj.radius
    space_ptr = space._space
    get_pos, get_angle = lib.cpBodyGetPosition, lib.cpBodyGetAngle
    get_w, set_w = lib.cpBodyGetAngularVelocity, lib.cpBodySetAngularVelocity
    impulse = lib.cpBodyApplyImpulseAtLocalPoint
    space_step = lib.cpSpaceStep
    dt = float(s.dt)
    radius = float(f.radius)
    active = list(range(m))
    is_active = np.ones(m, dtype=bool)
    origin = (0, 0)
    # the poses read in place, in chipmunk's memory (the bodies live as long as ``space``)
    layout = body_layout()
    views = None
    if layout is not None:
        from pymunk._chipmunk import ffi

        ix, iy, ia, n = layout
        views = tuple(np.frombuffer(ffi.buffer(ffi.cast("char *", h), 8 * n), np.float64)
                      for h in handles)
    for step in range(1, s.max_steps + 1):
        if (step - 1) % s.kick_every == 0:
            phi = rng.uniform(0.0, 2.0 * math.pi, m)
            spin = rng.uniform(-1.0, 1.0, m)
            for t in active:
                h = handles[t]
                impulse(h, (float(mass * speed * math.cos(phi[t])),
                            float(mass * speed * math.sin(phi[t]))), origin)
                set_w(h, get_w(h) + float(s.kick_speed * spin[t]))
        space_step(space_ptr, dt)
        if views is not None:
            gaps, any_free = _gaps_in_place(views, is_active, ix, iy, ia, hull_local,
                                            fingers_hull, spacing, radius)
            if not any_free:
                continue
        else:
            for t in active:
                h = handles[t]
                p = get_pos(h)
                pos[t, 0] = p.x
                pos[t, 1] = p.y
                ang[t] = get_angle(h)
            gaps = _gaps(pos, ang, hull_local, fingers_hull, spacing)
        free = [t for t in active if gaps[t] > radius]
        if free:
            steps[free] = step
            is_active[free] = False
            active = [t for t in active if t not in free]
            for t in free:
                remove(t)
            if not active:
                break
    return steps


#: The rigid bodies of the objects simulated last (their grasps share one): key -> body.
_BODIES: dict[bytes, tuple[list[list[tuple[float, float]]], float]] = {}


def _rigid_body(pieces: list[np.ndarray], centroid: np.ndarray, mass: float):
    """The pieces about the centroid as pymunk takes them (lists of (x, y) float tuples) and the
    body's moment of inertia: the same for every grasp of an object, so computed once."""
    import pymunk

    key = b"".join(p.tobytes() + b"|" for p in pieces) + np.asarray(centroid).tobytes() + \
        np.float64(mass).tobytes()
    body = _BODIES.get(key)
    if body is None:
        local = [np.ascontiguousarray(p - centroid) for p in pieces]
        area = sum(abs(_area(p)) for p in local)
        moment = sum(pymunk.moment_for_poly(mass * abs(_area(p)) / area, [tuple(q) for q in p])
                     for p in local)
        if len(_BODIES) >= 16:
            _BODIES.clear()
        body = _BODIES[key] = ([[tuple(q) for q in p.tolist()] for p in local], moment)
    return body


def _area(p: np.ndarray) -> float:
    x, y = p[:, 0], p[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))
