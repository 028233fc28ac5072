"""Escape paths with OMPL (the ``ompl`` 2.0.1 Python bindings): the planning estimator of §3.1.

For one finger formation (:class:`~.model.Formation`) :func:`escape_queries` runs ``K`` queries
from ``s0 = (0, 0, 0)`` to the out-of-cage region in an SE(2) state space bounded by the
formation's translation box (``±bound``), each with a budget of planner iterations (a state budget,
so that a run does not depend on the machine's speed). Every query is a fresh planner.

* validity: a plain Python callable calling the numba kernel :func:`~.model.state_valid`;
* motions: a :class:`ompl.base.MotionValidator` subclass calling :func:`~.model.motion_valid`
  (exact swept-segment checks; one Python call per motion instead of one per interpolated state);
* goal: :class:`OutOfCageGoal`, a :class:`ompl.base.GoalSampleableRegion` that tests a state
  (``distanceGoal`` 0 out of cage, else the missing gap) and samples out-of-cage valid states by
  rejection in the box (its own seeded numpy generator);
* planners: ``RRT`` and ``RRTConnect`` through ``solve`` with an iteration-counting termination
  condition; ``PRM``'s ``solve`` checks for solutions in a second thread, which deadlocks on
  Python callbacks and depends on timing, so PRM grows its roadmap with ``growRoadmapPtc`` (the
  same budget) and the query is answered here: the start joins its nearest milestones by valid
  motions, the goal vertices are the milestones out of cage plus goal samples joined the same
  way, and the path is the shortest one in the roadmap (scipy's Dijkstra).

Determinism, per grasp: every OMPL generator takes its seed from OMPL's process-wide seed
generator when it is created. :func:`seed_ompl` restarts that generator (``ompl.util.RNG.setSeed``:
OMPL 2.0.1 re-seeds it on every call, logging an error that sampling already started, which
:func:`seed_ompl` silences), and :func:`escape_queries` calls it with the grasp's own seed before
it creates the grasp's space, planners and samplers. So a grasp's queries depend on its seed
(``cage.seed``, object, i, j) only, not on what the process ran before; the goal sampler's numpy
generator is seeded from the same words and the query's index.
"""

from __future__ import annotations

import atexit
import gc
import logging
import math
from dataclasses import dataclass, field

import numpy as np

from icrcage.errors import UserError

from .model import Formation, motion_valid, state_gap, state_valid
from .settings import PLANNERS

log = logging.getLogger("icrcage.cage")


def seed_words(seed) -> list[int]:
    """A seed as a list of integers >= 0: ``seed`` itself (int) or its items (a sequence).

    Raises UserError for anything else (negative numbers, floats, booleans).
    """
    words = [seed] if not isinstance(seed, (list, tuple, np.ndarray)) else list(seed)
    for w in words:
        if isinstance(w, (bool, np.bool_)) or not isinstance(w, (int, np.integer)) or w < 0:
            raise UserError(f"cage.seed={seed!r}: must be an integer >= 0")
    return [int(w) for w in words]


def ompl_seed(seed) -> int:
    """The seed OMPL takes for ``seed`` (int or sequence of ints >= 0): an integer in
    1 .. 2**31 - 1 (OMPL rejects 0), hashed by numpy's SeedSequence."""
    word = int(np.random.SeedSequence(seed_words(seed)).generate_state(1, np.uint32)[0])
    return word % (2**31 - 1) + 1


def seed_ompl(seed) -> None:
    """Restart OMPL's seed generator from ``seed`` (int or sequence of ints >= 0): every OMPL
    generator created after this call, until the next one, takes its seed from that sequence.

    Raises UserError for a seed that is not an integer >= 0 (or a sequence of them).
    """
    import ompl.util as ou

    value = ompl_seed(seed)
    # OMPL logs an error on every seed after the first ("changing seed now will not lead to
    # deterministic sampling": true of generators made before); ours are all made after it
    ou.setLogLevel(ou.LOG_NONE)
    ou.RNG.setSeed(value)
    ou.setLogLevel(ou.LOG_ERROR)  # OMPL's warnings about our callbacks' planners are noise


@dataclass
class Query:
    """One escape query.

    Attributes
    ----------
    found : bool, an exact solution (a path ending out of cage) within the budget
    path : (k, 3) float64 states (x, y, theta), empty when not found
    iterations : int, planner iterations used
    """

    found: bool
    path: np.ndarray = field(default_factory=lambda: np.empty((0, 3)))
    iterations: int = 0


def _make_goal_class():
    import ompl.base as ob

    class OutOfCageGoal(ob.GoalSampleableRegion):
        """Out-of-cage states: tests (``distanceGoal``) and samples them (``sampleGoal``)."""

        def __init__(self, si, formation: Formation, rng: np.random.Generator):
            super().__init__(si)
            self.setThreshold(1e-9)
            self.f = formation
            self.rng = rng
            self._args = (formation.hull_rel, float(formation.centre[0]),
                          float(formation.centre[1]), formation.obj.hull)

        def distanceGoal(self, s):  # noqa: N802 - OMPL's name
            gap = state_gap(s.getX(), s.getY(), s.getYaw(), *self._args)
            return 0.0 if gap > self.f.radius else self.f.radius - gap + 1e-6

        def sampleGoal(self, s):  # noqa: N802
            x, y, th = sample_goal_state(self.f, self.rng)
            s.setX(x)
            s.setY(y)
            s.setYaw(th)

        def maxSampleCount(self):  # noqa: N802
            return 1 << 30

        def couldSample(self):  # noqa: N802
            return True

    return OutOfCageGoal


def _make_motion_validator_class():
    import ompl.base as ob

    class SweptMotionValidator(ob.MotionValidator):
        """Exact swept-finger checks (:func:`~.model.motion_valid`) in one call per motion."""

        def __init__(self, si, formation: Formation):
            super().__init__(si)
            f = formation
            self._args = (f.rel, float(f.centre[0]), float(f.centre[1]), f.obj.vertices, f.r2,
                          f.rho_max, f.obj.resolution)

        def checkMotion(self, s1, s2, *last):  # noqa: N802
            return motion_valid(s1.getX(), s1.getY(), s1.getYaw(), s2.getX(), s2.getY(),
                                s2.getYaw(), *self._args)

    return SweptMotionValidator


_CLASSES: dict[str, type] = {}


@atexit.register
def _release() -> None:
    """Drop the Python subclasses of OMPL's classes before the interpreter exits, so that
    nanobind does not report them as leaked instances at shutdown (harmless noise otherwise)."""
    _CLASSES.clear()
    gc.collect()


def _classes():
    if not _CLASSES:
        _CLASSES["goal"] = _make_goal_class()
        _CLASSES["motion"] = _make_motion_validator_class()
    return _CLASSES["goal"], _CLASSES["motion"]


def sample_goal_state(f: Formation, rng: np.random.Generator, batch: int = 32) -> tuple:
    """A valid out-of-cage state drawn uniformly from the box (rejection sampling)."""
    b = f.bound
    for _ in range(1000):
        cand = np.column_stack([rng.uniform(-b, b, batch), rng.uniform(-b, b, batch),
                                rng.uniform(-math.pi, math.pi, batch)])
        hit = f.first_goal(cand)
        if hit >= 0:
            x, y, th = cand[hit]
            return float(x), float(y), float(th)
    raise RuntimeError("no out-of-cage state found in the box")  # pragma: no cover


class _Setup:
    """The SE(2) space, space information and problem of one formation (built once, reused by
    its K queries)."""

    def __init__(self, f: Formation):
        import ompl.base as ob

        goal_cls, motion_cls = _classes()
        self.f = f
        self.space = ob.SE2StateSpace()
        bounds = ob.RealVectorBounds(2)
        bounds.setLow(-f.bound)
        bounds.setHigh(f.bound)
        self.space.setBounds(bounds)
        self.si = ob.SpaceInformation(self.space)
        args = (f.rel, float(f.centre[0]), float(f.centre[1]), f.obj.vertices, f.r2)
        self.si.setStateValidityChecker(
            lambda s: state_valid(s.getX(), s.getY(), s.getYaw(), *args))
        self.mv = motion_cls(self.si, f)
        self.si.setMotionValidator(self.mv)
        self.si.setup()
        self.goal_cls = goal_cls
        self.start = self.space.allocState()
        self.start.setX(0.0)
        self.start.setY(0.0)
        self.start.setYaw(0.0)


def _budget(limit: int):
    import ompl.base as ob

    used = [0]

    def stop() -> bool:
        used[0] += 1
        return used[0] > limit

    return ob.PlannerTerminationCondition(stop), used


def _path_array(path) -> np.ndarray:
    states = path.getStates()
    return np.array([[s.getX(), s.getY(), s.getYaw()] for s in states], dtype=np.float64)


def _solve_tree(setup: _Setup, planner: str, budget: int, rng, goal_bias, prange) -> Query:
    import ompl.base as ob
    import ompl.geometric as og

    pdef = ob.ProblemDefinition(setup.si)
    pdef.addStartState(setup.start)
    goal = setup.goal_cls(setup.si, setup.f, rng)
    pdef.setGoal(goal)
    p = getattr(og, planner)(setup.si)
    if planner == "RRT" and goal_bias is not None:
        p.setGoalBias(float(goal_bias))
    if prange is not None:
        p.setRange(float(prange) * setup.f.obj.radius)
    p.setProblemDefinition(pdef)
    p.setup()
    ptc, used = _budget(budget)
    p.solve(ptc)
    if pdef.hasExactSolution():
        return Query(True, _path_array(pdef.getSolutionPath()), min(used[0], budget))
    return Query(False, iterations=min(used[0], budget))


def _solve_prm(setup: _Setup, budget: int, rng, neighbours: int, goal_samples: int) -> Query:
    """PRM: grow the roadmap for ``budget`` iterations, then answer the query (module docs)."""
    import ompl.base as ob
    import ompl.geometric as og
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra

    f = setup.f
    p = og.PRM(setup.si)
    p.setMaxNearestNeighbors(int(neighbours))
    pdef = ob.ProblemDefinition(setup.si)
    pdef.addStartState(setup.start)
    pdef.setGoal(setup.goal_cls(setup.si, f, rng))
    p.setProblemDefinition(pdef)
    p.setup()
    ptc, used = _budget(budget)
    p.growRoadmapPtc(ptc)
    data = ob.PlannerData(setup.si)
    p.getPlannerData(data)
    n = data.numVertices()
    if n == 0:
        return Query(False, iterations=budget)
    states = np.empty((n, 3))
    rows, cols = [], []
    for v in range(n):
        s = data.getVertex(v).getState()
        states[v] = (s.getX(), s.getY(), s.getYaw())
        for w in data.getEdges(v):
            rows.append(v)
            cols.append(int(w))
    # the query: start (index n) and goal samples (n + 1 ...) joined to their nearest milestones
    extra = [np.zeros(3)] + [np.array(sample_goal_state(f, rng)) for _ in range(goal_samples)]
    all_states = np.vstack([states, *extra])
    for q in range(n, len(all_states)):
        d = _se2_distance(all_states[q], states)
        for v in np.argsort(d, kind="stable")[:neighbours]:
            a, b = (all_states[q], states[v]) if q == n else (states[v], all_states[q])
            if f.motion(a, b):
                rows.append(q if q == n else int(v))
                cols.append(int(v) if q == n else q)
    is_goal = np.zeros(len(all_states), dtype=bool)
    is_goal[:n] = f.states_out_of_cage(states)
    is_goal[n + 1:] = True
    r, c = np.asarray(rows, dtype=np.int64), np.asarray(cols, dtype=np.int64)
    w = _se2_distance_pairs(all_states[r], all_states[c])
    graph = coo_matrix((np.maximum(w, 1e-12), (r, c)), shape=(len(all_states),) * 2).tocsr()
    dist, pred = dijkstra(graph, directed=False, indices=n, return_predecessors=True)
    goals = np.flatnonzero(is_goal & np.isfinite(dist))
    if len(goals) == 0:
        return Query(False, iterations=min(used[0], budget))
    node = int(goals[np.argmin(dist[goals])])
    chain = [node]
    while chain[-1] != n:
        chain.append(int(pred[chain[-1]]))
    return Query(True, all_states[chain[::-1]].copy(), min(used[0], budget))


def _se2_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """OMPL's SE(2) distance (R^2 weight 1, SO(2) weight 0.5) from ``a`` (3,) to rows of ``b``."""
    d = b - a
    dth = np.abs((d[:, 2] + np.pi) % (2 * np.pi) - np.pi)
    return np.hypot(d[:, 0], d[:, 1]) + 0.5 * dth


def _se2_distance_pairs(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    d = b - a
    dth = np.abs((d[:, 2] + np.pi) % (2 * np.pi) - np.pi)
    return np.hypot(d[:, 0], d[:, 1]) + 0.5 * dth


def escape_queries(f: Formation, planner: str, queries: int, budget: int, *, seed,
                   goal_bias: float | None, prange: float | None, prm_neighbours: int,
                   prm_goal_samples: int) -> list[Query]:
    """Run ``queries`` escape queries of ``planner`` from s0 for formation ``f``.

    Every parameter is given (``cage.planning`` of config/cage/default.yaml holds the values),
    so that no second copy of a default lives here.

    Parameters
    ----------
    f : Formation
    planner : one of :data:`PLANNERS`
    queries : int, K
    budget : int, planner iterations per query (the state budget)
    seed : int or sequence of int >= 0, the grasp's seed: OMPL's generators are restarted from
      it (:func:`seed_ompl`) before anything of OMPL is made, and the goal sampler of query ``q``
      is seeded by ``(*seed, q)``
    goal_bias : float, RRT's goal bias (None: OMPL's default 0.05)
    prange : float, the tree planners' range in units of the object's radius (None: OMPL's
      default, a fifth of the space's extent)
    prm_neighbours, prm_goal_samples : the PRM query's connections and goal samples

    Returns
    -------
    list of Query
      One per query; a start state that is not valid gives K queries with ``found`` False and
      no iterations (it cannot move at all).
    """
    if planner not in PLANNERS:
        raise UserError(f"cage.planning.planner={planner!r}: unknown planner (choose from: "
                        f"{', '.join(PLANNERS)})")
    if not f.valid(0.0, 0.0, 0.0):
        return [Query(False) for _ in range(queries)]
    if f.out_of_cage(0.0, 0.0, 0.0):
        return [Query(True, np.zeros((1, 3))) for _ in range(queries)]
    words = seed_words(seed)
    seed_ompl(words)
    setup = _Setup(f)
    out = []
    for q in range(queries):
        rng = np.random.default_rng([*words, q])
        if planner == "PRM":
            out.append(_solve_prm(setup, budget, rng, prm_neighbours, prm_goal_samples))
        else:
            out.append(_solve_tree(setup, planner, budget, rng, goal_bias, prange))
    return out
