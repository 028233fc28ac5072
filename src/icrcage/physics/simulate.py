"""The pinch and the shake of one grasp's trials in pymunk (top view, no gravity in the plane).

Units: lengths in object units (read as millimetres), masses in grams, time in milliseconds, so
that forces come out in newtons (g mm / ms^2 = N), speeds in m/s (mm/ms) and the weight is
``m * 9.81e-3``.

Per trial (all of a grasp's trials share one space, ``spacing`` apart, so that one
``space.step`` advances them all; a grasp's space holds nothing of any other grasp):

* the object: a dynamic body of its convex pieces, mass ``density * area``, the polygon's moment;
* the gripper: a kinematic body at the middle of the two fingers; each finger a dynamic disc
  kept on the finger axis by a groove and pulled towards the middle by a pivot joint whose force
  is capped at the squeeze force ``F`` and whose closing speed is capped at ``squeeze.speed``:
  two force-limited jaws closing symmetrically. After the squeeze finger a's jaw is locked where
  it touched (a pivot without limit) and finger b keeps squeezing with ``F``;
* **squeeze**: ``squeeze.steps`` steps with the gripper still, the object on the table (its
  velocity damped: ``squeeze.damping`` of it kept per millisecond, the friction of
  the table). The trial *slips* unless both
  fingers then touch the object within ``tolerance`` of the contacts it was meant to touch;
* **lift**: the soft-finger criterion in closed form (:mod:`.lift`) on the contacts the squeeze
  left; the trial is *dropped* when it fails;
* **shake**: the gripper follows the grasp's seeded accelerations (translations and turns, each
  segment accelerating then braking so that it ends at rest); the trial is *lost* when the
  object's pose relative to the gripper moves by more than ``tolerance`` (largest displacement of
  a hull vertex) — checked every ``shake.check_every`` steps, so lost trials stop early.

Trials that fail before the shake leave the space; a grasp with none left does no shake at all.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .geometry import closest_boundary
from .lift import lift_holds

#: outcome codes of a trial
HELD, SLIPPED, DROPPED, LOST = 0, 1, 2, 3
#: g in mm / ms^2
GRAVITY_MM_MS2 = 9.81e-3


@dataclass(frozen=True)
class PhysicsObject:
    """What the simulation needs of one object.

    Attributes
    ----------
    name : str
    vertices : (v, 2) float64, counter-clockwise
    pieces : list of (k, 2) float64 convex pieces, relative to the centroid
    piece_centres : (p, 2) float64 mean vertex of each piece (polygon frame)
    piece_radii : (p,) float64 largest distance of a piece's vertex from its mean vertex
    hull : (h, 2) float64 convex hull vertices, relative to the centroid
    centroid : (2,) float64
    radius : float, R_O: the largest distance of a vertex from the centroid
    area, mass, moment : float (object units^2, g, g mm^2)
    """

    name: str
    vertices: np.ndarray
    pieces: list
    piece_centres: np.ndarray
    piece_radii: np.ndarray
    hull: np.ndarray
    centroid: np.ndarray
    radius: float
    area: float
    mass: float
    moment: float

    @property
    def weight(self) -> float:
        """W = m g in newtons."""
        return self.mass * GRAVITY_MM_MS2


@dataclass(frozen=True)
class Settings:
    """The simulation's parameters in its own units (see :func:`.settings.model_settings`)."""

    trials: int
    radius: float
    clearance: float
    finger_mass_ratio: float
    force: float
    mu: float
    torsion_arm: float
    noise: float            # sigma, object units
    tolerance: float        # object units
    dt: float               # ms
    iterations: int
    squeeze_steps: int
    speed: float            # mm / ms
    squeeze_damping: float  # velocity kept per ms while squeezing
    shake_steps: int        # per half segment
    shake_segments: int
    amplitude: float        # mm / ms^2
    angular_amplitude: float  # rad / ms^2
    check_every: int


@dataclass
class TrialResult:
    """Per trial of one grasp: ``outcome`` (K,) int8 (HELD, SLIPPED, DROPPED, LOST) and
    ``displacement`` (K,) float64 (object units; NaN for trials that did not reach the shake);
    ``steps``: pymunk steps the grasp's space took; ``poses``: the object's pose (x, y, angle)
    in the gripper frame at the start and the end of each trial, for the figures."""

    outcome: np.ndarray
    displacement: np.ndarray
    steps: int
    poses: np.ndarray | None = None


def simulate_grasp(obj: PhysicsObject, s: Settings, fa: np.ndarray, fb: np.ndarray,
                   qa: np.ndarray, qb: np.ndarray, blocked: np.ndarray,
                   shake: np.ndarray) -> TrialResult:
    """The pinch, lift and shake of one grasp's K trials (module docs).

    Parameters
    ----------
    obj : PhysicsObject
    s : Settings
    fa, fb : (K, 2) float64, the finger centres at the start (polygon frame)
    qa, qb : (K, 2) float64, the contacts each finger is meant to touch (the perturbed ones)
    blocked : (K,) bool, trials whose fingers cannot start there (they slip at once)
    shake : (segments, 3) float64, the accelerations (ax, ay in mm/ms^2, alpha in rad/ms^2)

    Returns
    -------
    TrialResult
    """
    import pymunk

    k_trials = len(fa)
    outcome = np.full(k_trials, SLIPPED, dtype=np.int8)
    displacement = np.full(k_trials, np.nan)
    poses = np.full((k_trials, 2, 3), np.nan)
    run = np.flatnonzero(~blocked)
    if len(run) == 0:
        return TrialResult(outcome, displacement, 0, poses)
    # Only the pieces a finger can reach: those within reach of the finger axis (both starts)
    # by the radius, the clearance and twice the tolerance. A trial whose object moves farther
    # has failed anyway; mass and moment are the whole polygon's.
    reach = s.radius + s.clearance + 2.0 * s.tolerance
    near = _segment_distance(obj.piece_centres, fa, fb) <= obj.piece_radii + reach  # (K, pieces)
    space = pymunk.Space()
    space.iterations = s.iterations
    space.collision_slop = 0.1 * s.radius  # overlap left alone: less creep of held objects
    spacing = 4.0 * obj.radius + 4.0 * (s.radius + s.clearance) + 10.0
    grippers, objects, fingers, drives, joints = [], [], [], [], []
    for t in run:
        off = np.array([t * spacing, 0.0])
        mid = 0.5 * (fa[t] + fb[t]) + off
        grip = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        grip.position = (float(mid[0]), float(mid[1]))
        body = pymunk.Body(obj.mass, obj.moment)
        body.position = (float(obj.centroid[0] + off[0]), float(obj.centroid[1] + off[1]))
        shapes = [pymunk.Poly(body, [tuple(p) for p in obj.pieces[k]])
                  for k in np.flatnonzero(near[t])]
        for sh in shapes:
            sh.friction = s.mu
        space.add(grip, body, *shapes)
        pair, links = [], []
        for start in (fa[t], fb[t]):
            finger = pymunk.Body(s.finger_mass_ratio * obj.mass, math.inf)
            finger.position = (float(start[0] + off[0]), float(start[1] + off[1]))
            disc = pymunk.Circle(finger, s.radius)
            disc.friction = 1.0
            local = start + off - mid
            groove = pymunk.GrooveJoint(grip, finger, (float(local[0]), float(local[1])),
                                        (0.0, 0.0), (0.0, 0.0))
            drive = pymunk.PivotJoint(grip, finger, (0.0, 0.0), (0.0, 0.0))
            drive.max_force = s.force
            drive.max_bias = s.speed
            space.add(finger, disc, groove, drive)
            pair.append(finger)
            links += [groove, drive]
            drives.append(drive)
        joints.append(links)
        grippers.append(grip)
        objects.append(body)
        fingers.append(pair)
    steps = 0
    space.damping = s.squeeze_damping  # the table under the object (and the fingers) while closing
    for _ in range(s.squeeze_steps):
        space.step(s.dt)
        steps += 1
    space.damping = 1.0  # lifted: nothing but the fingers
    # where the fingers touch the object now (polygon frame)
    m = len(run)
    pose = np.array([(b.position.x, b.position.y, b.angle) for b in objects])
    fa_world = np.array([(f[0].position.x, f[0].position.y) for f in fingers])
    fb_now = np.array([(f[1].position.x, f[1].position.y) for f in fingers])
    local_a = _to_polygon(fa_world, pose, obj.centroid)
    local_b = _to_polygon(fb_now, pose, obj.centroid)
    near, dist, inside = closest_boundary(obj.vertices, np.vstack([local_a, local_b]))
    touch = (dist <= 1.05 * s.radius) & ~inside
    touch = touch[:m] & touch[m:]
    on_target = (np.hypot(*(near[:m] - qa[run]).T) <= s.tolerance) & \
        (np.hypot(*(near[m:] - qb[run]).T) <= s.tolerance)
    squeezed = touch & on_target
    with np.errstate(invalid="ignore", divide="ignore"):
        na = (local_a - near[:m]) / dist[:m, None]
        nb = (local_b - near[m:]) / dist[m:, None]
    held, _ = lift_holds(near[:m], near[m:], na, nb, obj.centroid, obj.weight, s.force, s.mu,
                         s.torsion_arm)
    outcome[run[squeezed & ~held]] = DROPPED
    go = squeezed & held
    grip_pose = np.array([(g.position.x, g.position.y, g.angle) for g in grippers])
    start = _relative(pose, grip_pose)
    poses[run, 0] = start
    for q in np.flatnonzero(~go):
        parts = [objects[q], *objects[q].shapes, grippers[q]]
        for f in fingers[q]:
            parts += [f, *f.shapes]
        # in a fixed order: chipmunk's arrays fill a removed slot with their last element, so
        # the order of what stays (and the solver's order) follows the order of removal
        space.remove(*joints[q], *parts)
    live = np.flatnonzero(go)
    if len(live) == 0:
        return TrialResult(outcome, displacement, steps, poses)
    for q in live:
        # finger a's jaw stops where it touched; finger b keeps squeezing with F
        a = fingers[q][0]
        space.remove(drives[2 * q])
        space.add(pymunk.PivotJoint(grippers[q], a, a.position))
    outcome[run[live]] = HELD
    lost = np.zeros(len(live), dtype=bool)
    last = np.zeros(len(live))
    v = np.zeros(2)
    w = 0.0
    n_total = 2 * s.shake_segments * s.shake_steps
    count = 0
    live_grips = [grippers[q] for q in live]
    for seg in range(s.shake_segments):
        for sign in (1.0, -1.0):  # accelerate, then brake to rest
            acc = sign * shake[seg]
            for _ in range(s.shake_steps):
                v = v + acc[:2] * s.dt
                w = w + acc[2] * s.dt
                vel = (float(v[0]), float(v[1]))
                for g in live_grips:
                    g.velocity = vel
                    g.angular_velocity = w
                space.step(s.dt)
                steps += 1
                count += 1
                if count % s.check_every == 0 or count == n_total:
                    now = _relative(np.array([(objects[q].position.x, objects[q].position.y,
                                               objects[q].angle) for q in live]),
                                    np.array([(g.position.x, g.position.y, g.angle)
                                              for g in live_grips]))
                    moved = _hull_shift(obj.hull, start[live], now)
                    newly = ~lost & (moved > s.tolerance)
                    last[~lost] = moved[~lost]
                    poses[run[live[~lost]], 1] = now[~lost]
                    lost |= newly
                    if lost.all():
                        break
            if lost.all():
                break
        if lost.all():
            break
    outcome[run[live[lost]]] = LOST
    displacement[run[live]] = last
    return TrialResult(outcome, displacement, steps, poses)


def _segment_distance(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(K, p) distance of each of ``points`` (p, 2) from each segment a[k] -> b[k] (K, 2)."""
    d = (b - a)[:, None, :]
    rel = points[None, :, :] - a[:, None, :]
    ll = np.maximum((d * d).sum(axis=2), 1e-300)
    t = np.clip((rel * d).sum(axis=2) / ll, 0.0, 1.0)
    return np.hypot(*(rel - t[..., None] * d).transpose(2, 0, 1))


def _to_polygon(points: np.ndarray, pose: np.ndarray, centroid: np.ndarray) -> np.ndarray:
    """(m, 2) world points in the polygon frame of objects at ``pose`` (m, 3) (x, y, angle of a
    body whose origin is the polygon's centroid)."""
    c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
    d = points - pose[:, :2]
    return np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], axis=1) + centroid


def _relative(pose: np.ndarray, frame: np.ndarray) -> np.ndarray:
    """(m, 3) poses ``pose`` expressed in the frames ``frame`` (m, 3)."""
    c, s = np.cos(frame[:, 2]), np.sin(frame[:, 2])
    d = pose[:, :2] - frame[:, :2]
    return np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1],
                     pose[:, 2] - frame[:, 2]], axis=1)


def _hull_shift(hull: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(m,) largest distance a hull vertex (h, 2) moves between poses a and b (m, 3)."""
    def place(p):
        c, s = np.cos(p[:, 2])[:, None], np.sin(p[:, 2])[:, None]
        return np.stack([c * hull[:, 0] - s * hull[:, 1] + p[:, :1],
                         s * hull[:, 0] + c * hull[:, 1] + p[:, 1:2]], axis=2)
    return np.hypot(*(place(a) - place(b)).transpose(2, 0, 1)).max(axis=1)
