"""The iterative ICR algorithm of thesis §3.2: find, at every adjacency distance h, every pair of
contact regions (balls of radius h in the adjacency graph) that are independent contact regions.

Two back-ends give exactly the same result:

``reference``
  Appendix C as written: an A matrix in compressed rows (the adjacency sets) and a dense S matrix
  (the stable sets), both bit-packed, is_subset_of on every pair i < j at every level, the union /
  intersect recurrences for the next level. Compiled, single-threaded: the oracle of the tests and the
  baseline of every speed-up.
``cpu``
  The fast engine. ``A_i^h`` is a subset of ``S_j^h`` exactly when every pair of ``B_h(i) x B_h(j)``
  is in S^0, so the level-h pair matrix is the level-(h-1) one eroded once along the rows and once
  along the columns by the closed 1-ring; the A sets never exist, and the ball sizes come from
  the balls' BFS rings, grown for the elements that still have a partner. S^0 is decided with
  conservative bounds on blocks and groups of elements (skip a group, set it whole, or test its
  pairs), in slices with a progress line between them; rows stay bit-packed, in a
  locality-preserving element order (a principal-axis k-d tree of the centres within classes
  of normal direction) so that the partners of an element fall into short runs of words, and word masks
  let every pass visit those runs only. Multi-threaded.

Results are reported in the caller's element numbering. The best ICR maximises
``Q(N1, N2) = (N1 + N2)(alpha - |N1 - N2| / (N1 + N2))`` with alpha = 4/3; ties go to the lowest h,
then i, then j. Q is compared as the exact integer ``3 Q = 4 (N1 + N2) - 3 |N1 - N2|``.

The hand's opening (thesis §3.2.6, future work): with ``max_opening = D`` a pair of elements whose
centres (:attr:`Elements.centres`: triangle centroids, contact points) lie farther apart than D
never enters S^0, so no ICR holds it: a two-finger hand that opens at most D cannot take it. Every
back-end applies the same test, ``sum_c (c_i - c_j)^2 > D^2`` in float64
(:func:`._kernels.centre_distance2`); ``None`` (the default) is no limit.

Termination: a level with no ICR ends the run (Appendix C). So does the fixpoint reached on meshes with
small components, where every paired element's ball has stopped growing: every later level would
repeat the last one. The result then says ``saturated = True``.
"""

from __future__ import annotations

import logging
import math
import resource
import time
from dataclasses import dataclass, field

import numpy as np

from ..errors import UserError
from ..geometry.force_closure import cos2_of
from ..progress import Progress
from .elements import Elements
from .levels import level_record, log_level
from .settings import check_max_opening  # noqa: F401  (part of the engine's API)

log = logging.getLogger("icrcage.icr")

BACKENDS = ("reference", "cpu", "cuda", "auto")
ALPHA = 4.0 / 3.0


def quality(n1, n2):
    """Q(N1, N2) of §3.2.3 with alpha = 4/3 (float)."""
    return (4 * (n1 + n2) - 3 * abs(n1 - n2)) / 3.0


@dataclass
class ICRResult:
    """What one ICR run found.

    Attributes
    ----------
    levels : list of dict
      Per adjacency distance h that has an ICR: ``{"h", "pairs", "best": {"i", "j", "n1", "n2", "q"}}``.
    best : dict or None
      The best ICR over all levels: ``{"h", "i", "j", "n1", "n2", "q"}``; None when there is none.
    element_q : (n,) float64
      Per element, the best Q of the ICRs centred on it over all levels (0 where there is none).
    saturated : bool
      True when the run stopped at the fixpoint rather than at a level without ICR.
    """

    n: int
    theta_deg: float
    backend: str
    threads: int
    levels: list = field(default_factory=list)
    best: dict | None = None
    element_q: np.ndarray | None = None
    saturated: bool = False
    timing_s: dict = field(default_factory=dict)
    degenerate: int = 0
    peak_rss_mb: float = 0.0
    triplets: dict | None = None
    max_opening: float | None = None

    def summary(self, elements: Elements) -> dict:
        """The ``summary.json`` layout: the run's figures plus the grasp (the two region centres)."""
        best = None
        if self.best is not None:
            centres = elements.centres
            best = dict(self.best)
            best["contact_1"] = [float(x) for x in centres[best["i"]]]
            best["contact_2"] = [float(x) for x in centres[best["j"]]]
        return {
            "n_triangles": self.n,
            "theta_deg": self.theta_deg,
            "backend": self.backend,
            "threads": self.threads,
            "levels": self.levels,
            "best": best,
            "saturated": self.saturated,
            "timing_s": self.timing_s,
            "peak_rss_mb": self.peak_rss_mb,
            "degenerate_triangles": self.degenerate,
            "max_opening": self.max_opening,
        }


def _peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _pick_best(levels: list) -> dict | None:
    best = None
    for level in levels:
        b = level["best"]
        # Strictly greater: the lowest h wins ties (i, j ties are settled within each level).
        if best is None or b["q"] > best["q"]:
            best = {"h": level["h"], **b}
    return best


def opening_limit2(max_opening: float | None) -> float:
    """D^2 of the opening test (``inf`` without a limit): the value every back-end compares to."""
    return math.inf if max_opening is None else float(max_opening) * float(max_opening)


def _check_threads(threads):
    from . import _kernels

    available = _kernels.max_threads()
    if threads is None:
        threads = available
    threads = int(threads)
    if threads < 1:
        raise UserError(f"threads must be at least 1, got {threads}")
    if threads > available:
        raise UserError(
            f"threads={threads} exceeds the {available} threads this process may use "
            "(raise NUMBA_NUM_THREADS to allow more)"
        )
    return threads


def run_icr(elements: Elements, theta_deg: float, backend: str = "cpu", threads: int | None = None,
            max_levels: int | None = None, triplets: bool = False,
            max_opening: float | None = None) -> ICRResult:
    """Run the iterative ICR algorithm on contact elements.

    Parameters
    ----------
    elements : Elements
      Extreme points, normals and adjacency (see :mod:`icrcage.icr.elements`).
    theta_deg : float
      Friction-cone half-angle in degrees, in (0, 90).
    backend : {"reference", "cpu", "cuda", "auto"}
      Which engine runs (same result either way). ``cuda`` runs on an NVIDIA GPU (:mod:`.cuda`);
      ``auto`` is ``cuda`` where it can run, else ``cpu``; ``result.backend`` is the one that ran.
    threads : int, optional
      Threads of the ``cpu`` back-end (default: all that numba may use); ``reference`` uses one.
    max_levels : int, optional
      Stop after this many levels (default: until termination).
    triplets : bool
      Also return every ICR as a triplet (h, i, j), i < j, in ``result.triplets`` (arrays ``h``,
      ``i``, ``j``, sorted by h, i, j). The list can be huge: tens of millions on a sphere.
    max_opening : float, optional
      The hand's opening D (the elements' units): pairs whose centres lie farther apart never
      enter S^0. None (default): no limit.

    Returns
    -------
    result : ICRResult
    """
    if backend not in BACKENDS:
        raise UserError(f"unknown ICR backend {backend!r} (choose from {', '.join(BACKENDS)})")
    try:
        cos2 = cos2_of(theta_deg)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    max_opening = check_max_opening(max_opening)
    if backend in ("cuda", "auto"):
        from . import cuda

        backend = cuda.resolve_backend(backend, elements)
    if backend == "cuda":
        threads = cuda.check_threads(threads)  # one host thread drives the device
    else:
        threads = 1 if backend == "reference" else _check_threads(threads)
    from . import _kernels

    _kernels.set_threads(threads)
    limit = math.inf if max_levels is None else int(max_levels)
    run = _run_reference if backend == "reference" else _run_cpu
    if backend == "cuda":
        run = cuda.run
    t_start = time.perf_counter()
    found = [] if triplets else None
    levels, element_key, saturated, t_s0 = run(elements, float(theta_deg), cos2, threads, limit,
                                               found, max2=opening_limit2(max_opening))
    total = time.perf_counter() - t_start
    element_q = np.where(element_key >= 0, element_key / 3.0, 0.0)
    return ICRResult(
        n=elements.n, theta_deg=float(theta_deg), backend=backend, threads=threads, levels=levels,
        best=_pick_best(levels), element_q=element_q, saturated=bool(saturated),
        timing_s={"s0": t_s0, "expand": total - t_s0, "total": total},
        degenerate=int(elements.degenerate.sum()), peak_rss_mb=_peak_rss_mb(),
        triplets=None if found is None else _stack_triplets(found), max_opening=max_opening,
    )


def _stack_triplets(found: list) -> dict:
    """One level's (i, j) arrays per entry -> sorted arrays h, i, j."""
    if not found:
        empty = np.zeros(0, np.int64)
        return {"h": empty, "i": empty, "j": empty.copy()}
    h = np.concatenate([np.full(len(i), level, np.int64) for level, (i, _) in enumerate(found)])
    i = np.concatenate([pair[0] for pair in found])
    j = np.concatenate([pair[1] for pair in found])
    order = np.lexsort((j, i, h))
    return {"h": h[order], "i": i[order], "j": j[order]}


def warm_up(backend: str = "cpu", threads: int | None = None) -> None:
    """Load (or compile) a back-end's kernels on a tiny mesh, so that timed runs measure work only."""
    vertices = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float)
    faces = np.array([[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4],
                      [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]])
    from .elements import from_mesh

    level = log.level
    log.setLevel(logging.WARNING)
    try:
        run_icr(from_mesh(vertices, faces), 80.0, backend=backend, threads=threads)
    finally:
        log.setLevel(level)


def _run_reference(el: Elements, theta_deg, cos2, threads, limit, found=None, max2=math.inf):
    from . import _kernels as k

    t0 = time.perf_counter()
    n = el.n
    if math.isinf(max2):
        s = k.s0_reference(el.points, el.normals, el.degenerate, cos2)
    else:
        s = k.s0_reference_within(el.points, el.normals, el.degenerate, cos2, el.centres, max2)
    t_s0 = time.perf_counter() - t0
    w = s.shape[1]
    ids = np.arange(n, dtype=np.int64)
    a_ptr, a_word = np.arange(n + 1, dtype=np.int64), ids >> 6
    a_bits = np.left_shift(np.uint64(1), (ids & 63).astype(np.uint64))
    a_size = np.ones(n, np.int64)
    element_key = np.full(n, -1, np.int64)
    levels, saturated, h = [], False, 0
    while h < limit:
        paired = np.zeros(n, bool)
        count, key, i, j = k.reference_find(a_ptr, a_word, a_bits, a_size, s, element_key, paired)
        if count == 0:
            break
        log_level(h, count, key, time.perf_counter() - t0)
        levels.append(level_record(h, count, key, i, j, a_size[i], a_size[j]))
        if found is not None:
            found.append(k.reference_collect(a_ptr, a_word, a_bits, s, count))
        a_ptr, a_word, a_bits, new_size = k.reference_update_a(
            a_ptr, a_word, a_bits, el.indptr, el.indices, w)
        if np.array_equal(new_size[paired], a_size[paired]):
            saturated = True
            break
        a_size = new_size
        s = k.reference_update_s(s, el.indptr, el.indices)
        h += 1
    return levels, element_key, saturated, t_s0


def locality_order(centres: np.ndarray, normals: np.ndarray | None = None) -> np.ndarray:
    """A locality-preserving order of points: the leaves of a principal-axis k-d tree,
    optionally within classes of normal direction.

    With ``normals``, the points are first split by the signed dominant axis of their normal
    (2 d classes, the faces of a cube map), then ordered within each class. On thin walls
    (a cup, a can) a purely spatial order interleaves the inner and the outer wall, whose normals
    are opposite, and the normal cones of blocks of consecutive elements become useless for the
    S^0 bounds; the split keeps each block's normals together (measured on the YCB cup: median
    normal-cone half-angle of groups of 8 from 94 to 11 degrees).

    Within a class the points are bisected recursively along their direction of largest
    spread, at multiples of 64 and 8 (:func:`_kernels.bisection_order`): every block of 64
    and group of 8 is a cell of the tree. Its cells are more compact than those of a Morton
    (Z-order) curve, which jumps across its cells' borders: on the 11 ~20k meshes of the ICR
    benchmark the balls' rings have 8-18 % fewer entries with it, and whole runs at 2 threads
    take 3-24 % less time (median of 9 alternating with the Morton order).

    Parameters
    ----------
    centres : (n, d) float
      Point positions, d = 2 or 3.
    normals : (n, d) float, optional
      Unit normals of the points.

    Returns
    -------
    order : (n,) int64
      ``order[a]`` is the original index of the a-th point (deterministic).
    """
    from . import _kernels as k

    centres = np.ascontiguousarray(centres, dtype=np.float64)
    n = centres.shape[0]
    if normals is None:
        idx = np.arange(n, dtype=np.int64)
        bounds = np.array([0, n], np.int64)
    else:
        normals = np.asarray(normals, dtype=np.float64)
        axis = np.abs(normals).argmax(axis=1)
        normal_class = 2 * axis + (normals[np.arange(n), axis] > 0)
        idx = np.argsort(normal_class, kind="stable").astype(np.int64)
        bounds = np.searchsorted(normal_class[idx], np.arange(2 * centres.shape[1] + 1))
        bounds = bounds.astype(np.int64)
    k.bisection_order(centres, idx, bounds)
    return idx


def _permuted(el: Elements, order: np.ndarray):
    """Elements renumbered so that new element a is old element order[a]."""
    from . import _kernels as k

    return k.permute_elements(el.points, el.normals, el.degenerate, el.indptr, el.indices,
                              order)


def _reject_bounds(half, theta):
    """cos(2 theta + beta), cos and sin of theta + beta per group; -2 where no test applies."""
    pair_angle = 2.0 * theta + half
    dir_angle = theta + half
    cos_pair = np.where(pair_angle < math.pi, np.cos(np.minimum(pair_angle, math.pi)), -2.0)
    cos_dir = np.where(dir_angle < 0.5 * math.pi, np.cos(dir_angle), -2.0)
    sin_dir = np.sin(np.minimum(dir_angle, 0.5 * math.pi))
    return cos_pair, cos_dir, sin_dir


#: Angular safety margin of the S^0 bounds tests (radians): far above float64 rounding of them.
PRUNE_MARGIN = 1e-6


#: Least seconds between two progress lines of a cpu run (S^0, levels).
PROGRESS_EVERY_S = 10.0

#: Element pairs (i < j) per slice of the S^0 build, with a chance of a progress line between
#: two: a 20k mesh (2.0e8 pairs) is built in one, a 100k one in 19. Each slice is one parallel
#: region more, measured at 8.5 ms of wall time on this 2-core VM at load 16 (tens of
#: microseconds on a quiet machine).
S0_SLICE_PAIRS = 1 << 28


def s0_slices(n: int, pairs_per_slice: int | None = None):
    """Slices of the S^0 build: row groups of 8 rows, about ``pairs_per_slice`` pairs i < j each
    (default :data:`S0_SLICE_PAIRS`).

    Returns
    -------
    bounds : (s + 1,) int64
      Slice ``t`` holds row groups ``bounds[t] <= rg < bounds[t + 1]``; ``bounds[-1]`` is
      ceil(n / 8).
    decided : (s + 1,) int64
      Pairs i < j whose rows lie in the slices before each bound (``decided[-1]`` = n (n - 1) / 2).
    """
    if pairs_per_slice is None:
        pairs_per_slice = S0_SLICE_PAIRS
    groups = (n + 7) >> 3
    first = np.minimum(np.arange(groups + 1, dtype=np.int64) * 8, n)  # first row of each group
    before = first * (n - 1) - first * (first - 1) // 2  # pairs of the rows before it
    slices = max(1, -(-int(before[-1]) // int(pairs_per_slice)))
    bounds = np.unique(np.searchsorted(before, np.arange(slices + 1) * before[-1] // slices))
    return bounds.astype(np.int64), before[bounds]


def stable_pairs_cpu(points, normals, degenerate, theta_deg, cos2, threads, max2=math.inf):
    """S^0 of the ``cpu`` back-end, in the order the elements are given.

    Parameters
    ----------
    points : (n, k, d) float64
      Extreme points.
    normals : (n, d) float64
    degenerate : (n,) bool
    theta_deg, cos2 : float
      Friction-cone half-angle (degrees) and cos^2 of it.
    threads : int
    max2 : float
      The hand's opening squared (:func:`opening_limit2`; ``inf``: no limit).

    Returns
    -------
    pairs : (n, ceil(n / 64)) uint64
      Bit-packed S^0 (symmetric, empty diagonal).
    mask : (n, ceil(ceil(n / 64) / 64)) uint64
      Word masks of its rows (supersets, see :func:`_kernels.transpose_bits`).
    scratch, scratch_mask :
      A second matrix of the same shape and its masks, free for reuse.
    """
    from . import _kernels as k

    n = points.shape[0]
    centres, radii = k.element_spheres(points)
    b_centre, b_radius, b_axis, b_half = k.group_bounds(centres, radii, normals, degenerate, 64)
    g_centre, g_radius, g_axis, g_half = k.group_bounds(centres, radii, normals, degenerate, 8)
    theta = math.radians(theta_deg) + PRUNE_MARGIN
    theta_acc = math.radians(theta_deg) - PRUNE_MARGIN
    b_cos_pair, b_cos_dir, b_sin_dir = _reject_bounds(b_half, theta)
    g_cos_pair, g_cos_dir, g_sin_dir = _reject_bounds(g_half, theta)
    # the tile test (a row group of 8 against a block): 2 theta' + beta_R and beta_B, cos and sin
    g_pair_angle = 2.0 * theta + g_half
    g_cos_pair2, g_sin_pair2 = np.cos(np.minimum(g_pair_angle, math.pi)), np.sin(
        np.minimum(g_pair_angle, math.pi))
    b_cos_half, b_sin_half = np.cos(b_half), np.sin(b_half)
    g_acc = theta_acc - g_half
    g_cos_acc = np.where(g_acc > 0.0, np.cos(g_acc), -2.0)
    g_sin_acc = np.where(g_acc > 0.0, np.sin(np.maximum(g_acc, 0.0)), 0.0)
    cos_pair = math.cos(2.0 * theta) if 2.0 * theta < math.pi else -2.0
    w = (n + 63) >> 6
    # np.zeros maps zeroed pages lazily: rows' empty words are never touched.
    upper = np.zeros((n, w), np.uint64)
    # Word masks (k.transpose_bits): the partners of an element fall into a few short runs of
    # words, so every pass visits those words only.
    mask, s_mask = np.zeros(k.mask_shape(n), np.uint64), np.zeros(k.mask_shape(n), np.uint64)
    # the per-pair tests in vector lanes (3 dimensions): centres, normals, radii and the first
    # extreme points as rows
    lanes = (np.ascontiguousarray(np.vstack([centres.T, normals.T, radii[None, :],
                                             points[:, 0, :].T]))
             if points.shape[2] == 3 else np.zeros((10, 0)))
    # and the element-against-group tests: the groups' bounds as rows
    glanes = (np.ascontiguousarray(np.vstack([g_centre.T, g_axis.T, g_radius[None, :],
                                              g_cos_pair, g_cos_dir, g_sin_dir, g_cos_acc,
                                              g_sin_acc]))
              if points.shape[2] == 3 else np.zeros((12, 0)))
    # in slices of row groups, a progress line between them (at most one per Progress.every_s)
    bounds, decided = s0_slices(n)
    shown = Progress(log, f"icr: S^0 of {n} elements", int(decided[-1]), "element pairs",
                     every_s=PROGRESS_EVERY_S)
    for g0, g1, done in zip(bounds[:-1], bounds[1:], decided[1:]):
        k.s0_upper_pruned(points, normals, degenerate, centres, radii, lanes, glanes, cos2,
                          b_centre,
                          b_radius,
                          b_axis, b_cos_pair, b_cos_dir, b_sin_dir, g_centre, g_radius, g_axis,
                          g_cos_pair, g_cos_dir, g_sin_dir, g_cos_acc, g_sin_acc, g_pair_angle,
                          g_cos_pair2, g_sin_pair2, b_half, b_cos_half, b_sin_half,
                          math.cos(theta), math.sin(theta), math.cos(theta_acc),
                          math.sin(theta_acc), cos_pair, not math.isinf(max2), math.sqrt(max2),
                          max2, upper, s_mask, int(g0), int(g1), threads)
        if len(bounds) > 2:
            shown.update(int(done))
    # S^0 = U | U^T; the masks stay valid (supersets), the first erosion makes them exact.
    pairs = np.zeros((n, w), np.uint64)
    k.transpose_bits(upper, s_mask, pairs, mask, threads, union=True)
    return pairs, mask, upper, s_mask


def _run_cpu(el: Elements, theta_deg, cos2, threads, limit, found=None, max2=math.inf):
    from . import _kernels as k

    t0 = time.perf_counter()
    n = el.n
    order = locality_order(k.element_spheres(el.points)[0], el.normals)
    points, normals, degenerate, adj_ptr, adj_idx = _permuted(el, order)
    pairs, mask, scratch, s_mask = stable_pairs_cpu(points, normals, degenerate, theta_deg, cos2,
                                                    threads, max2)
    t_s0 = time.perf_counter() - t0

    element_key = np.full(n, -1, np.int64)
    # The balls B_h(i) by their BFS rings, 64 elements (a block) at a time (k._grow_rings): at
    # h = 0 each element's ball is the element itself, its ring at h - 1 empty.
    prev, cur, room = k.first_rings(adj_ptr)
    w = room.size
    spare = (np.zeros(0, np.int64), np.zeros(0, np.uint64))
    size_h, size_next = np.ones(n, np.int64), np.zeros(n, np.int64)
    row_count, row_key, row_best = (np.zeros(n, np.int64) for _ in range(3))
    nxt_len, nxt_room = np.zeros(w, np.int64), np.zeros(w, np.int64)
    inv = np.empty_like(order)
    inv[order] = np.arange(n)
    levels, saturated, h = [], False, 0
    while h < limit:
        top_size, top_bit = k.word_best(size_h)
        nxt_ptr = np.cumsum(room) - room
        total = max(int(room.sum()), 1)
        nxt = spare if spare[0].size >= total else (np.empty(total, np.int64),
                                                    np.empty(total, np.uint64))
        # one pass: P_h = E (E P_{h-1})^T from scratch (h > 0), its ICRs (scan), the next ball
        # sizes (rings)
        k.level_rows(scratch, s_mask, h > 0, pairs, mask, size_h, order, top_size, top_bit,
                     element_key, row_count, row_key, row_best, adj_ptr, adj_idx, *prev, *cur,
                     *nxt, nxt_ptr, nxt_len, nxt_room, size_next, threads)
        count = int(row_count.sum()) // 2
        if count == 0:
            if h > 0:
                gone.update(gone.total)
            break
        # the level's best pair, lowest (i, j) among those of the best 3Q: i is the lowest
        # original index among the rows of that 3Q (both ends of such a pair are), j the lowest
        # of its partners with the largest ball
        key = int(row_key.max())
        cand = np.flatnonzero(row_key == key)
        a = int(cand[np.argmin(order[cand])])
        i = int(order[a])
        j = int(k.best_partner(pairs, mask, size_h, order, a, row_best[a]))
        log_level(h, count, key, time.perf_counter() - t0)
        levels.append(level_record(h, count, key, i, j, size_h[inv[i]], size_h[inv[j]]))
        if h == 0:
            # the run ends when the erosions have removed every pair of S^0: how many are gone
            # is its progress (the ETA a linear guess)
            gone = Progress(log, f"icr: levels of {n} elements", count, "S^0 pairs eroded",
                            every_s=PROGRESS_EVERY_S)
        else:
            gone.update(gone.total - count)
        if found is not None:
            found.append(k.collect_pairs(pairs, mask, order, count))
        paired = row_count > 0
        if np.array_equal(size_next[paired], size_h[paired]):
            saturated = True
            break
        # P_{h+1} = E (E P_h)^T, E = erosion of the rows by the closed 1-ring: (E P_h)^T into
        # scratch now, the outer E in the next level's pass
        k.transpose_bits(pairs, mask, scratch, s_mask, threads, adjacency=(adj_ptr, adj_idx))
        spare = prev[:2]
        prev, cur = cur, (*nxt, nxt_ptr, nxt_len.copy())
        room = nxt_room.copy()
        size_h, size_next = size_next, size_h
        h += 1
    return levels, element_key, saturated, t_s0
