"""Compiled (numba) kernels shared by the ICR back-ends.

Sets of elements are rows of bit-packed matrices: element ``j`` of row ``i`` is bit ``j & 63`` of
word ``j >> 6`` (least significant bit first). Every kernel here is deterministic; the parallel ones
write disjoint rows only, so their results do not depend on the number of threads.

Numba is imported by this module only; :mod:`icrcage.icr.engine` imports it when an ICR is run.

Numba's threads (its OpenMP layer) are told to sleep as soon as they wait
(``OMP_WAIT_POLICY=PASSIVE``, unless the environment sets it): by default a thread that ends
its share of a parallel region spins for a while, and on a shared machine it takes the core
the other thread needs (measured on this project's 2-core VM at load 7-8, ~20k banana and
sphere, 2 threads against 1: a speed-up of 0.53-0.79 spinning, 0.78-1.10 passive; the banana
with 2 threads 694-698 -> 359-370 ms). A passive wait costs microseconds per region, of which a
run has two per level.
"""

from __future__ import annotations

import os

import numpy as np

# before numba's threading layer (libgomp) starts, which reads it once
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

try:
    import numba
    from numba import njit, prange, types
    from numba.cpython.unsafe.numbers import trailing_zeros
    from numba.extending import intrinsic
except ImportError as exc:  # pragma: no cover - numba is in the base lock
    raise ImportError("the ICR engine needs numba: install the project's environment.lock") from exc

# the OpenMP layer first (the wait policy above is its setting): numba's default order tries TBB
# first, and the lock's TBB is too old for numba, which then warns before falling back to OpenMP
if "NUMBA_THREADING_LAYER_PRIORITY" not in os.environ:
    numba.config.THREADING_LAYER_PRIORITY = ["omp", "workqueue", "tbb"]

U1 = np.uint64(1)
U63 = np.uint64(63)
ZERO = np.uint64(0)


@njit(inline="always", cache=True)
def fc_elements(points, normals, a, b, cos2):
    """Appendix B: every pair of extreme points of elements ``a`` and ``b`` in force closure.

    The expression and its order of operations are those of
    :func:`icrcage.geometry.force_closure.force_closure_mask`, and they are symmetric in ``a`` and
    ``b`` bit for bit: ``(p_x - p_y)`` is the exact negation of ``(p_y - p_x)``.
    """
    k_a = points.shape[1]
    d = points.shape[2]
    for u in range(k_a):
        for v in range(k_a):
            s_a = 0.0
            s_b = 0.0
            l2 = 0.0
            for c in range(d):
                dy = points[b, v, c] - points[a, u, c]
                dx = points[a, u, c] - points[b, v, c]
                s_a += dy * normals[a, c]
                s_b += dx * normals[b, c]
                l2 += dy * dy
            if not (s_a * s_a > cos2 * l2 and s_b * s_b > cos2 * l2 and s_a * s_b > 0.0):
                return False
    return True


@njit(inline="always", cache=True)
def fc_points(s_a, s_b, l2, cos2):
    """One of :func:`fc_elements`' tests, on s_a = (p_b - p_a) . n_a, s_b = (p_a - p_b) . n_b
    and l2 = |p_b - p_a|^2 (each summed over the coordinates in order): the same comparisons
    without short-circuits, so that it runs in vector lanes (:func:`_lane_verdicts`).
    ``fc_elements`` keeps its own ``and`` (the ``reference`` runs it as Appendix C has it)."""
    return (s_a * s_a > cos2 * l2) & (s_b * s_b > cos2 * l2) & (s_a * s_b > 0.0)


@njit(inline="always", cache=True)
def quality_key(n1, n2):
    """3 * Q(n1, n2) with alpha = 4/3, as an exact integer: 4 (n1 + n2) - 3 |n1 - n2|."""
    diff = n1 - n2
    if diff < 0:
        diff = -diff
    return 4 * (n1 + n2) - 3 * diff


@intrinsic
def _ctpop64(typingctx, x):
    """LLVM's ctpop on a uint64 (one instruction where the CPU has it)."""
    if x != types.uint64:
        return None

    def codegen(context, builder, signature, args):
        return builder.ctpop(args[0])

    return types.uint64(types.uint64), codegen


@intrinsic
def _fetch_add(typingctx, counter, step):
    """Atomically add ``step`` to ``counter[0]`` (an int64 array) and return its old value."""
    if not (isinstance(counter, types.Array) and counter.dtype == types.int64
            and step == types.int64):
        return None

    def codegen(context, builder, signature, args):
        array = context.make_array(signature.args[0])(context, builder, args[0])
        return builder.atomic_rmw("add", array.data, args[1], "monotonic")

    return types.int64(counter, types.int64), codegen


@njit(inline="always", cache=True)
def _next_chunk(counter):
    """The next chunk of work for the calling thread (self-scheduling: see :func:`set_threads`)."""
    return _fetch_add(counter, np.int64(1))


@njit(inline="always", cache=True)
def _popcount(x):
    return np.int64(_ctpop64(x))


@njit(inline="always", cache=True)
def _ctz(x):
    # Index of the lowest set bit of a non-zero uint64.
    return np.int64(trailing_zeros(x))


@njit(cache=True)
def popcount_rows(matrix):
    """(n,) int64 number of set bits per row of an (n, w) uint64 matrix."""
    n, w = matrix.shape
    out = np.zeros(n, np.int64)
    for i in range(n):
        s = 0
        for k in range(w):
            s += _popcount(matrix[i, k])
        out[i] = s
    return out


# --------------------------------------------------------------------------------------------
# reference back-end: Appendix C as written, single-threaded
# --------------------------------------------------------------------------------------------


@njit(inline="always", cache=True)
def centre_distance2(centres, a, b):
    """|c_a - c_b|^2 of two element centres, summed over the coordinates in order (the opening
    test of every back-end: the same expression, symmetric in ``a`` and ``b`` bit for bit)."""
    d2 = 0.0
    for c in range(centres.shape[1]):
        dc = centres[a, c] - centres[b, c]
        d2 += dc * dc
    return d2


@njit(inline="always", cache=True)
def _s0_reference_body(points, normals, degenerate, cos2, centres, max2, opening):
    n = points.shape[0]
    w = (n + 63) >> 6
    s0 = np.zeros((n, w), np.uint64)
    for i in range(n):
        if degenerate[i]:
            continue
        for j in range(i + 1, n):
            if degenerate[j]:
                continue
            if opening and centre_distance2(centres, i, j) > max2:
                continue
            if fc_elements(points, normals, i, j, cos2):
                s0[i, j >> 6] |= U1 << np.uint64(j & 63)
                s0[j, i >> 6] |= U1 << np.uint64(i & 63)
    return s0


@njit(cache=True)
def s0_reference(points, normals, degenerate, cos2):
    """S^0 as a dense bit matrix: every pair i < j tested, the result mirrored.

    Returns
    -------
    s0 : (n, ceil(n / 64)) uint64
    """
    return _s0_reference_body(points, normals, degenerate, cos2, normals, 0.0, False)


@njit(cache=True)
def s0_reference_within(points, normals, degenerate, cos2, centres, max2):
    """:func:`s0_reference` with the hand's opening: a pair whose centres (``centres`` (n, d)
    float64) lie farther apart than sqrt(``max2``) never enters S^0 (tested before the cones)."""
    return _s0_reference_body(points, normals, degenerate, cos2, centres, max2, True)


@njit(cache=True)
def _crs_union(a_ptr, a_word, a_bits, adj_ptr, adj_idx, w):
    """One step of the A recurrence: A'_i = A_i | OR of A_j over the neighbours j of i (CRS rows)."""
    n = a_ptr.shape[0] - 1
    cap = a_ptr[n]
    for i in range(n):
        for q in range(adj_ptr[i], adj_ptr[i + 1]):
            j = adj_idx[q]
            cap += a_ptr[j + 1] - a_ptr[j]
    new_ptr = np.zeros(n + 1, np.int64)
    new_word = np.empty(cap, np.int64)
    new_bits = np.empty(cap, np.uint64)
    scratch = np.zeros(w, np.uint64)
    touched = np.empty(w, np.int64)
    pos = 0
    for i in range(n):
        nt = 0
        for q in range(adj_ptr[i] - 1, adj_ptr[i + 1]):
            j = i if q < adj_ptr[i] else adj_idx[q]
            for p in range(a_ptr[j], a_ptr[j + 1]):
                wd = a_word[p]
                if scratch[wd] == ZERO:
                    touched[nt] = wd
                    nt += 1
                scratch[wd] |= a_bits[p]
        words = np.sort(touched[:nt])
        for t in range(nt):
            new_word[pos] = words[t]
            new_bits[pos] = scratch[words[t]]
            scratch[words[t]] = ZERO
            pos += 1
        new_ptr[i + 1] = pos
    return new_ptr, new_word[:pos].copy(), new_bits[:pos].copy()


@njit(cache=True)
def _crs_sizes(a_ptr, a_bits):
    n = a_ptr.shape[0] - 1
    out = np.zeros(n, np.int64)
    for i in range(n):
        s = 0
        for p in range(a_ptr[i], a_ptr[i + 1]):
            s += _popcount(a_bits[p])
        out[i] = s
    return out


@njit(cache=True)
def reference_find(a_ptr, a_word, a_bits, a_size, s, element_key, paired):
    """Lines 9-16 of Appendix C: every i < j with A_i a subset of S_j, for one level.

    Updates ``element_key`` (best 3Q per element) and ``paired`` in place.

    Returns
    -------
    count, best_key, best_i, best_j : int
      Pairs found and the best of them (ties: lowest i, then j; -1 when none).
    """
    n = a_ptr.shape[0] - 1
    count = 0
    best_key = -1
    best_i = -1
    best_j = -1
    for i in range(n - 1):
        lo = a_ptr[i]
        hi = a_ptr[i + 1]
        for j in range(i + 1, n):
            subset = True
            for p in range(lo, hi):
                if a_bits[p] & ~s[j, a_word[p]]:
                    subset = False
                    break
            if subset:
                count += 1
                key = quality_key(a_size[i], a_size[j])
                if key > best_key:
                    best_key = key
                    best_i = i
                    best_j = j
                if key > element_key[i]:
                    element_key[i] = key
                if key > element_key[j]:
                    element_key[j] = key
                paired[i] = True
                paired[j] = True
    return count, best_key, best_i, best_j


@njit(cache=True)
def reference_update_s(s, adj_ptr, adj_idx):
    """Lines 22-29 of Appendix C for S: S'_i = S_i & AND of S_j over the neighbours j of i."""
    n, w = s.shape
    new_s = s.copy()
    for i in range(n):
        for q in range(adj_ptr[i], adj_ptr[i + 1]):
            j = adj_idx[q]
            for k in range(w):
                new_s[i, k] &= s[j, k]
    return new_s


def reference_update_a(a_ptr, a_word, a_bits, adj_ptr, adj_idx, w):
    """Lines 22-29 of Appendix C for A (CRS rows); also returns the new set sizes."""
    new_ptr, new_word, new_bits = _crs_union(a_ptr, a_word, a_bits, adj_ptr, adj_idx, w)
    return new_ptr, new_word, new_bits, _crs_sizes(new_ptr, new_bits)


# --------------------------------------------------------------------------------------------
# cpu back-end: the set-up (element order, bounds), one pass each instead of numpy temporaries
# --------------------------------------------------------------------------------------------


@njit(cache=True)
def element_spheres(points):
    """Each element's centroid and the radius of the sphere about it covering its extreme points.

    The centroid is :attr:`Elements.centres`' ``points.mean(axis=1)`` bit for bit (the points
    summed in order, then divided by their number): the opening's exact test uses it.

    Parameters
    ----------
    points : (n, k, d) float64

    Returns
    -------
    centres : (n, d) float64
    radii : (n,) float64
    """
    n, k_a, d = points.shape
    centres = np.empty((n, d))
    radii = np.empty(n)
    for i in range(n):
        for c in range(d):
            acc = points[i, 0, c]
            for u in range(1, k_a):
                acc += points[i, u, c]
            centres[i, c] = acc / k_a
        r2 = 0.0
        for u in range(k_a):
            s = 0.0
            for c in range(d):
                dc = points[i, u, c] - centres[i, c]
                s += dc * dc
            r2 = max(r2, s)
        radii[i] = np.sqrt(r2)
    return centres, radii


@njit(cache=True)
def group_bounds(centres, radii, normals, degenerate, size):
    """Bounding spheres and normal cones of groups of ``size`` consecutive elements.

    Parameters
    ----------
    centres, radii : (n, d), (n,) float64
      Bounding sphere of each element's extreme points.
    normals : (n, d) float64
    degenerate : (n,) bool
    size : int

    Returns
    -------
    centre : (g, d) float64
    radius : (g,) float64
      Covers the bounding spheres of the group's non-degenerate elements.
    axis : (g, d) float64
      Unit axis of the normal cone (zero where the normals cancel out or the group has no
      non-degenerate element).
    half : (g,) float64
      Half-angle of the cone in radians (pi where the axis is undefined).
    """
    n, d = centres.shape
    groups = (n + size - 1) // size
    centre = np.zeros((groups, d))
    radius = np.zeros(groups)
    axis = np.zeros((groups, d))
    half = np.full(groups, np.pi)
    for g in range(groups):
        lo = g * size
        hi = min(n, lo + size)
        count = 0
        for i in range(lo, hi):
            if not degenerate[i]:
                count += 1
                for c in range(d):
                    centre[g, c] += centres[i, c]
                    axis[g, c] += normals[i, c]
        if count == 0:
            for c in range(d):
                axis[g, c] = 0.0
            continue
        for c in range(d):
            centre[g, c] /= count
        length = 0.0
        for c in range(d):
            length += axis[g, c] * axis[g, c]
        length = np.sqrt(length)
        ok = length > 1e-6
        for c in range(d):
            axis[g, c] = axis[g, c] / length if ok else 0.0
        widest = 0.0
        for i in range(lo, hi):
            if degenerate[i]:
                continue
            dist = 0.0
            cos = 0.0
            for c in range(d):
                dc = centres[i, c] - centre[g, c]
                dist += dc * dc
                cos += normals[i, c] * axis[g, c]
            radius[g] = max(radius[g], np.sqrt(dist) + radii[i])
            widest = max(widest, np.arccos(min(1.0, max(-1.0, cos))))
        if ok:
            half[g] = widest
    return centre, radius, axis, half


#: Power-iteration steps of a split's direction (:func:`_principal_axis`).
POWER_STEPS = 8


@njit(inline="always", cache=True)
def _principal_axis(centres, idx, start, stop, mean, cov, axis, nxt):
    """The direction of largest spread of ``centres[idx[start:stop]]`` into ``axis`` (d,) and
    their mean into ``mean``: the covariance's leading eigenvector by power iteration from the
    coordinate axis of largest variance, estimated on at most ~256 of the points (evenly
    strided; the split needs a good direction, not the eigenvector). Where the two leading
    eigenvalues are close it may end between their eigenvectors, which spreads the points
    about as well."""
    d = centres.shape[1]
    stride = max(1, (stop - start) >> 8)
    m = 0
    for c in range(d):
        mean[c] = 0.0
    for t in range(start, stop, stride):
        m += 1
        for c in range(d):
            mean[c] += centres[idx[t], c]
    for c in range(d):
        mean[c] /= m
    for c in range(d):
        for e in range(d):
            cov[c, e] = 0.0
    for t in range(start, stop, stride):
        i = idx[t]
        for c in range(d):
            dc = centres[i, c] - mean[c]
            for e in range(c, d):
                cov[c, e] += dc * (centres[i, e] - mean[e])
    widest = 0
    for c in range(d):
        for e in range(c):
            cov[c, e] = cov[e, c]
        if cov[c, c] > cov[widest, widest]:
            widest = c
    for c in range(d):
        axis[c] = 0.0
    axis[widest] = 1.0
    for _ in range(POWER_STEPS):
        norm = 0.0
        for c in range(d):
            x = 0.0
            for e in range(d):
                x += cov[c, e] * axis[e]
            nxt[c] = x
            norm += x * x
        if norm == 0.0:  # all points at one place: any direction
            return
        norm = np.sqrt(norm)
        for c in range(d):
            axis[c] = nxt[c] / norm


@njit(inline="always", cache=True)
def _partition(key, idx, lo, hi, pivot, inclusive):
    """Move the entries of ``key[lo:hi]`` (and ``idx`` alike) below ``pivot`` (at most
    ``pivot`` when ``inclusive``) to the front; returns where the others begin. Branch-free
    (Lomuto's scheme, a swap at every step): the comparisons of a split are unpredictable."""
    store = lo
    for i in range(lo, hi):
        kv = key[i]
        iv = idx[i]
        front = (kv <= pivot) if inclusive else (kv < pivot)
        key[i] = key[store]
        idx[i] = idx[store]
        key[store] = kv
        idx[store] = iv
        store += front
    return store


@njit(inline="always", cache=True)
def _select(key, idx, start, stop, kth):
    """Reorder ``key[start:stop]`` and ``idx`` alike so that no key before ``kth`` is larger
    than one from ``kth`` on (quickselect, median-of-three pivots: deterministic)."""
    lo = start
    hi = stop
    while hi - lo > 1:
        a, b, c = key[lo], key[(lo + hi) >> 1], key[hi - 1]
        pivot = max(min(a, b), min(max(a, b), c))
        cut = _partition(key, idx, lo, hi, pivot, False)
        if cut == lo:  # the pivot is the least key: split off the keys equal to it
            cut = _partition(key, idx, lo, hi, pivot, True)
            if kth < cut:
                return
        if kth < cut:
            hi = cut
        else:
            lo = cut


@njit(inline="always", cache=True)
def _aligned_split(start, stop, q):
    """The multiple of ``q`` strictly inside ``(start, stop)`` nearest their middle (the
    nearest end's when the middle's is outside), or -1 when none lies inside."""
    split = ((start + stop + q) // (2 * q)) * q
    if start < split < stop:
        return split
    first = (start // q + 1) * q
    if first >= stop:
        return -1
    return first if split <= start else ((stop - 1) // q) * q


@njit(inline="always", cache=True)
def _bisect_segment(centres, idx, key, first, last):
    """:func:`bisection_order` of ``idx[first:last]`` (``key``: (n,) float scratch, this
    segment's part only)."""
    d = centres.shape[1]
    mean = np.empty(d)
    cov = np.empty((d, d))
    axis = np.empty(d)
    nxt = np.empty(d)
    stack = np.empty((2 * (last - first) + 2, 2), np.int64)
    stack[0, 0] = first
    stack[0, 1] = last
    top = 1
    while top > 0:
        top -= 1
        start = stack[top, 0]
        stop = stack[top, 1]
        split = _aligned_split(start, stop, 64)
        if split < 0:
            split = _aligned_split(start, stop, 8)
            if split < 0:
                continue  # within one group of 8: a leaf
        _principal_axis(centres, idx, start, stop, mean, cov, axis, nxt)
        for t in range(start, stop):
            i = idx[t]
            x = 0.0
            for c in range(d):
                x += (centres[i, c] - mean[c]) * axis[c]
            key[t] = x
        _select(key, idx, start, stop, split)
        stack[top, 0] = start
        stack[top, 1] = split
        stack[top + 1, 0] = split
        stack[top + 1, 1] = stop
        top += 2


@njit(parallel=True, cache=True)
def bisection_order(centres, idx, bounds):
    """Recursive bisection of point sets along their direction of largest spread (a
    principal-axis k-d tree), in place.

    Each segment ``idx[bounds[s]:bounds[s + 1]]`` (int64 indices into ``centres`` (n, d) float)
    is split in two at a position that is a multiple of 64 when one lies strictly inside it
    (else of 8; the one nearest its middle), by the points' projections on their principal
    axis, and both halves again, until no multiple of 8 lies inside. Every aligned block of 64
    and group of 8 within a segment is then one cell of the tree: compact in space, which is
    what the S^0 bounds of blocks and groups and the balls' rings of a block profit from
    (see :func:`icrcage.icr.engine.locality_order`).
    """
    key = np.empty(centres.shape[0])
    # the segments (normal classes) in parallel, each with its own stack of (start, stop)
    for s in prange(bounds.shape[0] - 1):
        if bounds[s + 1] - bounds[s] > 1:
            _bisect_segment(centres, idx, key, bounds[s], bounds[s + 1])


@njit(cache=True)
def permute_elements(points, normals, degenerate, indptr, indices, order):
    """The elements renumbered so that new element ``a`` is old element ``order[a]``: their
    points, normals, degenerate flags and adjacency (compressed rows, renumbered)."""
    n = order.shape[0]
    inv = np.empty(n, np.int64)
    for a in range(n):
        inv[order[a]] = a
    new_ptr = np.zeros(n + 1, np.int64)
    for a in range(n):
        i = order[a]
        new_ptr[a + 1] = new_ptr[a] + indptr[i + 1] - indptr[i]
    new_idx = np.empty(new_ptr[n], np.int64)
    new_points = np.empty((n,) + points.shape[1:])
    new_normals = np.empty((n, normals.shape[1]))
    new_degenerate = np.empty(n, np.bool_)
    for a in range(n):
        i = order[a]
        new_points[a] = points[i]
        new_normals[a] = normals[i]
        new_degenerate[a] = degenerate[i]
        p = new_ptr[a]
        for q in range(indptr[i], indptr[i + 1]):
            new_idx[p] = inv[indices[q]]
            p += 1
    return new_points, new_normals, new_degenerate, new_ptr, new_idx


# --------------------------------------------------------------------------------------------
# cpu back-end: S^0 with conservative pruning, then erosion of the pair matrix
# --------------------------------------------------------------------------------------------


#: |D|^2 must exceed R^2 by this factor before the bounds use the angle delta = asin(R / |D|):
#: spheres that (nearly) overlap are left to the exact tests.
CLEAR = 1.0 + 1e-6


@njit(inline="always", cache=True)
def _centre_terms(a, normals, centres, g, g_centre, g_axis, d):
    """|D|^2, D . n_a and D . axis_g for D = centre of group ``g`` - centre of element ``a``."""
    dist2 = 0.0
    dot_a = 0.0
    dot_y = 0.0
    for c in range(d):
        dc = g_centre[g, c] - centres[a, c]
        dist2 += dc * dc
        dot_a += dc * normals[a, c]
        dot_y += dc * g_axis[g, c]
    return dist2, dot_a, dot_y


@njit(inline="always", cache=True)
def _may_pass(a, normals, centres, radii, g, g_centre, g_radius, g_axis, g_cos_pair, g_cos_dir,
              g_sin_dir, cos_dir, sin_dir, d):
    """False when no pair of element ``a`` and group ``g`` can be in S^0 (see s0_upper_pruned)."""
    dot_n = 0.0
    for c in range(d):
        dot_n -= normals[a, c] * g_axis[g, c]
    if dot_n < g_cos_pair[g]:
        return False
    dist2, dot_a, dot_y = _centre_terms(a, normals, centres, g, g_centre, g_axis, d)
    reach = radii[a] + g_radius[g]
    reach2 = reach * reach
    if dist2 > reach2 * CLEAR:
        # |D| cos(x + delta) = |D| cos x cos delta - |D| sin x sin delta, with |D| sin delta = R
        # and |D| cos delta = sqrt(|D|^2 - R^2): one square root, no division
        far = np.sqrt(dist2 - reach2)
        if abs(dot_a) < cos_dir * far - sin_dir * reach:
            return False
        if g_cos_dir[g] > -1.5:
            if abs(dot_y) < g_cos_dir[g] * far - g_sin_dir[g] * reach:
                return False
    return True


@njit(inline="always", cache=True)
def _accepts(dist2, dot_a, dot_y, reach, cos_acc, sin_acc, g_cos_acc, g_sin_acc):
    """The accept test of s0_upper_pruned on the centre terms (:func:`_centre_terms`) of an
    element and a group: D within theta'' - delta of +-n_a and theta'' - beta - delta of +-axis
    (cos and sin of theta'' and of theta'' - beta given), with opposite signs."""
    # s_a = seg . n_a and s_b = -seg . n_b take the signs of dot_a and -dot_y: they must agree
    if not dot_a * dot_y < 0.0:
        return False
    reach2 = reach * reach
    if not dist2 > reach2 * CLEAR:
        return False
    # sin delta = R / |D| must stay below sin theta'' and sin(theta'' - beta)
    if reach2 >= sin_acc * sin_acc * dist2 or reach2 >= g_sin_acc * g_sin_acc * dist2:
        return False
    # |D| cos(x - delta) = |D| cos x cos delta + |D| sin x sin delta, x - delta in (0, pi / 2)
    far = np.sqrt(dist2 - reach2)
    if abs(dot_a) <= cos_acc * far + sin_acc * reach:
        return False
    return abs(dot_y) > g_cos_acc * far + g_sin_acc * reach


@njit(inline="always", cache=True)
def _must_pass(a, normals, centres, radii, g, g_centre, g_radius, g_axis, g_cos_acc, g_sin_acc,
               cos_acc, sin_acc, d):
    """True when every pair of element ``a`` and group ``g`` is in S^0 (see s0_upper_pruned)."""
    if g_cos_acc[g] < -1.5:
        return False
    dist2, dot_a, dot_y = _centre_terms(a, normals, centres, g, g_centre, g_axis, d)
    return _accepts(dist2, dot_a, dot_y, radii[a] + g_radius[g], cos_acc, sin_acc, g_cos_acc[g],
                    g_sin_acc[g])


@njit(inline="always", cache=True)
def _pair_verdict(a, b, normals, centres, radii, cos_dir, sin_dir, cos_acc, sin_acc, d):
    """The group tests of :func:`s0_upper_pruned` on one pair, ``b`` a group of one (no normal
    cone), with their two bounding spheres: -1 when no pair of their points can pass (reject,
    direction), 1 when every pair must (accept), 0 when only :func:`fc_elements` can tell. Much
    cheaper than its 9 vertex pairs on the many clear-cut pairs: on a ~20k banana at 20 degrees,
    19 of 20 pairs that reach the vertex test fail it."""
    dist2, dot_a, dot_b = _centre_terms(a, normals, centres, b, centres, normals, d)
    reach = radii[a] + radii[b]
    reach2 = reach * reach
    if not dist2 > reach2 * CLEAR:
        return 0
    far = np.sqrt(dist2 - reach2)  # |D| cos delta, as in _may_pass
    # |D| cos(theta' + delta): below it D is too far from +-n_a (or +-n_b) for any segment
    lim = cos_dir * far - sin_dir * reach
    if abs(dot_a) < lim or abs(dot_b) < lim:
        return -1
    if not dot_a * dot_b < 0.0 or reach2 >= sin_acc * sin_acc * dist2:
        return 0
    # |D| cos(theta'' - delta), theta'' - delta in (0, pi / 2)
    acc = cos_acc * far + sin_acc * reach
    if abs(dot_a) > acc and abs(dot_b) > acc:
        return 1
    return 0


@njit(inline="always", cache=True)
def _lane_terms(ax, ay, az, nx, ny, nz, cx, cy, cz, ux, uy, uz):
    """The centre terms of the lane kernels, in 3 dimensions, for a sphere at (ax, ay, az) with
    direction n and one at (cx, cy, cz) with direction u: -n . u, |D|^2, D . n and D . u for
    D = c - a, each summed over the coordinates in order (as :func:`_centre_terms` does)."""
    dot_n = 0.0
    dot_n -= nx * ux
    dot_n -= ny * uy
    dot_n -= nz * uz
    dx = cx - ax
    dy = cy - ay
    dz = cz - az
    dist2 = 0.0
    dist2 += dx * dx
    dist2 += dy * dy
    dist2 += dz * dz
    dot_a = 0.0
    dot_a += dx * nx
    dot_a += dy * ny
    dot_a += dz * nz
    dot_u = 0.0
    dot_u += dx * ux
    dot_u += dy * uy
    dot_u += dz * uz
    return dot_n, dist2, dot_a, dot_u


@njit(inline="always", cache=True)
def _lane_verdicts(a, start, stop, lanes, points, normals, centres, radii, cos_pair, cos_dir,
                   sin_dir, cos_acc, sin_acc, max2, cos2):
    """The per-pair tests of :func:`s0_upper_pruned` for element ``a`` against the elements
    ``start <= b < stop`` (at most 8, one group) at once, in 3 dimensions: the normal test, then
    :func:`_pair_verdict`, in the same arithmetic, and the hand's opening (the distance of
    :func:`centre_distance2`, term by term; ``max2`` = inf: no limit), without a branch per pair
    so that the compiler can run the pairs in vector lanes (``lanes``: (10, n) float64, the
    centres' coordinates, the normals', the radii and the first extreme point's coordinates as
    rows). Where the bounds leave a pair open, the first of :func:`fc_elements`' tests (the two
    first extreme points, the same expression, :func:`fc_points`) is done here too: on the
    ~20k YCB meshes at 20 degrees it fails on 55-58 % of the pairs left open (89-90 % of them
    fail some test).

    Returns
    -------
    accepted, undecided : uint64
      Bit ``b & 63`` set where pair (a, b) must pass, and where only :func:`fc_elements` can
      tell; the pairs in neither cannot pass. Words of bits rather than a code per pair: the
      caller's loop then visits the undecided pairs only.
    """
    ax = centres[a, 0]
    ay = centres[a, 1]
    az = centres[a, 2]
    nx = normals[a, 0]
    ny = normals[a, 1]
    nz = normals[a, 2]
    ra = radii[a]
    px = points[a, 0, 0]
    py = points[a, 0, 1]
    pz = points[a, 0, 2]
    sin_acc2 = sin_acc * sin_acc
    accepted = ZERO
    undecided = ZERO
    for b in range(start, stop):
        bx = lanes[3, b]
        by = lanes[4, b]
        bz = lanes[5, b]
        dn, dist2, dot_a, dot_b = _lane_terms(ax, ay, az, nx, ny, nz, lanes[0, b], lanes[1, b],
                                              lanes[2, b], bx, by, bz)
        reach = ra + lanes[6, b]
        reach2 = reach * reach
        clear = dist2 > reach2 * CLEAR
        far = np.sqrt(max(dist2 - reach2, 0.0))  # |D| cos delta, as in _pair_verdict
        lim = cos_dir * far - sin_dir * reach
        abs_a = abs(dot_a)
        abs_b = abs(dot_b)
        # (c_b - c_a)^2 summed in order is centre_distance2's sum bit for bit
        reject = ((dn < cos_pair) | (clear & ((abs_a < lim) | (abs_b < lim)))
                  | (dist2 > max2))
        acc = cos_acc * far + sin_acc * reach
        accept = (clear & (dot_a * dot_b < 0.0) & (reach2 < sin_acc2 * dist2) & (abs_a > acc)
                  & (abs_b > acc))
        # fc_elements' first test (u = v = 0), its expression term by term: s_a = (q - p) . n_a,
        # l2 = |q - p|^2, and s_b = (p - q) . n_b, the exact negation of (q - p) . n_b
        _, l2, s_a, minus_s_b = _lane_terms(px, py, pz, nx, ny, nz, lanes[7, b], lanes[8, b],
                                            lanes[9, b], bx, by, bz)
        first = fc_points(s_a, -minus_s_b, l2, cos2)
        shift = np.uint64(b & 63)
        out = np.uint64(reject | (first ^ True)) ^ U1
        accepted |= (np.uint64(accept) & out) << shift
        undecided |= ((np.uint64(accept) ^ U1) & out) << shift
    return accepted, undecided


@njit(inline="always", cache=True)
def _group_lanes(a, g0, g1, glanes, normals, centres, radii, cos_dir, sin_dir, opening, max_open):
    """:func:`_may_pass` (and, with the opening, not :func:`_beyond`) of element ``a`` and the
    groups ``g0 <= g < g1`` (at most 8, one block) at once, in 3 dimensions, in the same
    arithmetic without a branch per group (``glanes``: (12, groups) float64, the groups'
    centres' coordinates, their axes', their radii, ``grp_cos_pair``, ``grp_cos_dir``,
    ``grp_sin_dir``, ``grp_cos_acc`` and ``grp_sin_acc`` as rows; the last two serve
    :func:`_tile_accepts`).

    Returns
    -------
    may : uint64
      Bit ``g - g0`` set where some pair of ``a`` and group ``g`` may be in S^0.
    """
    ax = centres[a, 0]
    ay = centres[a, 1]
    az = centres[a, 2]
    nx = normals[a, 0]
    ny = normals[a, 1]
    nz = normals[a, 2]
    ra = radii[a]
    may = ZERO
    for g in range(g0, g1):
        dot_n, dist2, dot_a, dot_y = _lane_terms(ax, ay, az, nx, ny, nz, glanes[0, g],
                                                 glanes[1, g], glanes[2, g], glanes[3, g],
                                                 glanes[4, g], glanes[5, g])
        g_radius = glanes[6, g]
        g_cos_dir = glanes[8, g]
        reach = ra + g_radius
        reach2 = reach * reach
        clear = dist2 > reach2 * CLEAR
        far = np.sqrt(max(dist2 - reach2, 0.0))  # |D| cos delta, as in _may_pass
        reject = (dot_n < glanes[7, g]) | (clear & (
            (abs(dot_a) < cos_dir * far - sin_dir * reach)
            | ((g_cos_dir > -1.5) & (abs(dot_y) < g_cos_dir * far - glanes[9, g] * reach))))
        if opening:  # _beyond
            reject = reject | (np.sqrt(dist2) > (max_open + g_radius) * (1.0 + OPENING_MARGIN))
        may |= (np.uint64(reject) ^ U1) << np.uint64(g - g0)
    return may


@njit(inline="always", cache=True)
def _tile_accepts(rg, g0, g1, glanes, opening, max_open):
    """The accept test of :func:`_must_pass` with row group ``rg``'s sphere and normal cone in
    place of one element's, for the groups ``g0 <= g < g1`` (``g0 > rg``, at most 8, one block)
    at once, without a branch per group (``glanes`` as in :func:`_group_lanes`): D within
    theta'' - beta_R - delta of +-axis_R and theta'' - beta_B - delta of +-axis_B, with opposite
    signs, so that every pair of the 8 x 8 is in S^0 (with the opening, every pair within it:
    :func:`_within`).

    Returns
    -------
    whole : uint64
      Bit ``g - g0`` set where every pair of ``rg`` and group ``g`` is in S^0.
    """
    cx = glanes[0, rg]
    cy = glanes[1, rg]
    cz = glanes[2, rg]
    ux = glanes[3, rg]
    uy = glanes[4, rg]
    uz = glanes[5, rg]
    r_radius = glanes[6, rg]
    r_cos = glanes[10, rg]
    r_sin = glanes[11, rg]
    whole = ZERO
    if r_cos < -1.5:
        return whole
    for g in range(g0, g1):
        _, dist2, dot_r, dot_y = _lane_terms(cx, cy, cz, ux, uy, uz, glanes[0, g], glanes[1, g],
                                             glanes[2, g], glanes[3, g], glanes[4, g],
                                             glanes[5, g])
        g_radius = glanes[6, g]
        g_cos = glanes[10, g]
        g_sin = glanes[11, g]
        reach = r_radius + g_radius
        reach2 = reach * reach
        far = np.sqrt(max(dist2 - reach2, 0.0))  # |D| cos delta, as in _accepts
        accept = ((g_cos > -1.5) & (dot_r * dot_y < 0.0) & (dist2 > reach2 * CLEAR)
                  & (reach2 < r_sin * r_sin * dist2) & (reach2 < g_sin * g_sin * dist2)
                  & (abs(dot_r) > r_cos * far + r_sin * reach)
                  & (abs(dot_y) > g_cos * far + g_sin * reach))
        if opening:  # every centre within the opening: _within with both spheres
            accept = accept & (np.sqrt(dist2) + reach < max_open * (1.0 - OPENING_MARGIN))
        whole |= np.uint64(accept) << np.uint64(g - g0)
    return whole


@njit(inline="always", cache=True)
def _tile_may_pass(rg, blk, grp_centre, grp_radius, grp_axis, grp_cos_dir, grp_sin_dir,
                   grp_pair_angle, grp_cos_pair2, grp_sin_pair2, blk_centre, blk_radius, blk_axis,
                   blk_cos_dir, blk_sin_dir, blk_half, blk_cos_half, blk_sin_half, d):
    """False when no pair of an element of row group ``rg`` and one of block ``blk`` can be in
    S^0: the tests of :func:`_may_pass` with the row group's sphere and normal cone in place of
    one element's (see s0_upper_pruned)."""
    # normals: n_a within beta_R of u_R, n_b within beta_B of u_B, angle(n_a, -n_b) < 2 theta'
    angle = grp_pair_angle[rg] + blk_half[blk]
    if angle < np.pi:
        dot_n = 0.0
        for c in range(d):
            dot_n -= grp_axis[rg, c] * blk_axis[blk, c]
        # cos(2 theta' + beta_R + beta_B) from the cos and sin of its two parts
        if dot_n < grp_cos_pair2[rg] * blk_cos_half[blk] - grp_sin_pair2[rg] * blk_sin_half[blk]:
            return False
    dist2 = 0.0
    dot_r = 0.0
    dot_b = 0.0
    for c in range(d):
        dc = blk_centre[blk, c] - grp_centre[rg, c]
        dist2 += dc * dc
        dot_r += dc * grp_axis[rg, c]
        dot_b += dc * blk_axis[blk, c]
    reach = grp_radius[rg] + blk_radius[blk]
    reach2 = reach * reach
    if dist2 > reach2 * CLEAR:
        far = np.sqrt(dist2 - reach2)  # |D| cos delta, as in _may_pass
        if grp_cos_dir[rg] > -1.5:
            if abs(dot_r) < grp_cos_dir[rg] * far - grp_sin_dir[rg] * reach:
                return False
        if blk_cos_dir[blk] > -1.5:
            if abs(dot_b) < blk_cos_dir[blk] * far - blk_sin_dir[blk] * reach:
                return False
    return True


#: Relative margin of the opening bounds: far above float64 rounding of the distances.
OPENING_MARGIN = 1e-9


@njit(inline="always", cache=True)
def _group_distance(a, centres, g, g_centre, d):
    dist2 = 0.0
    for c in range(d):
        dc = g_centre[g, c] - centres[a, c]
        dist2 += dc * dc
    return np.sqrt(dist2)


@njit(inline="always", cache=True)
def _beyond(a, centres, g, g_centre, g_radius, max_open, d):
    """True when every centre of group ``g`` lies farther than ``max_open`` from element ``a``'s
    (the group's sphere covers its elements' centres)."""
    return (_group_distance(a, centres, g, g_centre, d)
            > (max_open + g_radius[g]) * (1.0 + OPENING_MARGIN))


@njit(inline="always", cache=True)
def _beyond_groups(rg, grp_centre, grp_radius, blk, blk_centre, blk_radius, max_open, d):
    """True when every centre of block ``blk`` lies farther than ``max_open`` from every centre of
    row group ``rg``."""
    return (_group_distance(rg, grp_centre, blk, blk_centre, d)
            > (max_open + grp_radius[rg] + blk_radius[blk]) * (1.0 + OPENING_MARGIN))


@njit(inline="always", cache=True)
def _within(a, centres, g, g_centre, g_radius, max_open, d):
    """True when every centre of group ``g`` lies within ``max_open`` of element ``a``'s."""
    return (_group_distance(a, centres, g, g_centre, d) + g_radius[g]
            < max_open * (1.0 - OPENING_MARGIN))


@njit(parallel=True, cache=True)
def s0_upper_pruned(points, normals, degenerate, centres, radii, lanes, glanes, cos2,
                    blk_centre, blk_radius, blk_axis, blk_cos_pair, blk_cos_dir, blk_sin_dir,
                    grp_centre, grp_radius, grp_axis, grp_cos_pair, grp_cos_dir, grp_sin_dir,
                    grp_cos_acc, grp_sin_acc, grp_pair_angle, grp_cos_pair2, grp_sin_pair2,
                    blk_half, blk_cos_half, blk_sin_half, cos_dir, sin_dir, cos_acc, sin_acc,
                    cos_pair, opening, max_open, max2, out, out_mask, g0, g1, nthreads):
    """Upper triangle (j > i) of S^0 in the engine's element order, decided group by group.

    Elements are bounded in blocks of 64 (one word) and groups of 8 consecutive elements: a
    bounding sphere and a normal cone (axis, half-angle beta) each. For a row group of 8 and a
    block (:func:`_tile_may_pass`), then the row group and each group of the block
    (:func:`_tile_accepts`), then each element ``a`` of the row group and the block, then each
    group of the block, conservative tests on the bounds decide, whatever the exact positions
    inside them, that no pair can pass (the block or group is skipped) or, for a group, that every
    pair passes (its bits are set); every other pair gets the same reject and accept tests on its
    own two bounding spheres (:func:`_pair_verdict`), then, where they leave it open,
    :func:`fc_elements`. The bounds are widened by a margin far above float64 rounding of the
    predicate, so the result is exactly that of testing every pair. With theta' = theta + margin:

    * reject, normals: the angle between n_a and -n_b is below 2 theta (the segment lies within theta
      of both n_a and -n_b), so n_a lies within 2 theta' + beta of -axis;
    * reject, direction: every vertex-to-vertex segment lies within theta of +-n_a and of +-n_b, and
      it deviates from the centre-to-centre segment D by at most delta = asin(R / |D|), R the sum of
      the bounding radii; so D lies within theta' + delta of +-n_a and theta' + beta + delta of
      +-axis. cos(x + delta) is expanded as cos x cos delta - sin x sin delta;
    * accept, with theta'' = theta - margin: D lies within theta'' - delta of +-n_a and within
      theta'' - beta - delta of +-axis (so every segment lies within theta'' of +-n_a and of +-n_b),
      and D . n_a and D . axis have opposite signs (s_a s_b > 0).

    Parameters
    ----------
    centres, radii : (n, d), (n,) float64
      Bounding sphere of each element's extreme points.
    lanes : (10, n) float64
      In 3 dimensions, the centres' coordinates, the normals', the radii and the first extreme
      point's coordinates as rows (the pairs of a group are tested in vector lanes,
      :func:`_lane_verdicts`); (10, 0) otherwise.
    glanes : (12, ceil(n / 8)) float64
      In 3 dimensions, the groups' bounds as rows (:func:`_group_lanes`, :func:`_tile_accepts`);
      (12, 0) otherwise.
    blk_centre, blk_radius : (w, d), (w,) float64
      Bounding sphere of each block (covering its elements' spheres); ``grp_*`` the same for the
      groups of 8, (ceil(n / 8), ...).
    blk_axis : (w, d) float64
      Axis of each block's normal cone, half-angle beta.
    blk_cos_pair : (w,) float64
      cos(2 theta' + beta), or -2 where that angle reaches pi (no pruning).
    blk_cos_dir, blk_sin_dir : (w,) float64
      cos and sin of theta' + beta; blk_cos_dir = -2 where that angle reaches pi / 2.
    grp_pair_angle, grp_cos_pair2, grp_sin_pair2 : (ceil(n / 8),) float64
      2 theta' + beta of each row group, its cos and sin; with ``blk_half`` (beta of each block)
      and its cos and sin, the tile's normal test: reject when the angle between the two axes'
      directions (one negated) exceeds 2 theta' + beta_R + beta_B (below pi).
    grp_cos_acc, grp_sin_acc : (ceil(n / 8),) float64
      cos and sin of theta'' - beta; grp_cos_acc = -2 where that angle is not positive.
    cos_dir, sin_dir, cos_acc, sin_acc : float
      cos and sin of theta' and of theta''.
    cos_pair : float
      cos(2 theta'), for the per-pair normal test.
    opening : bool
      Whether the hand's opening applies: pairs whose centres lie farther apart than
      ``max_open`` (``max2`` its square, the exact test of :func:`centre_distance2`) are not in
      S^0. A block or group is skipped when its bounding sphere lies beyond ``max_open`` of the
      element's centre, and set whole only when it lies within, both with a relative margin.
    out : (n, ceil(n / 64)) uint64
      Zeros on entry (``np.zeros``: pages the kernel never writes are never touched); receives
      the upper triangle.
    out_mask : (n, ceil(w / 64)) uint64
      Zeros on entry; receives the word mask of each row (see :func:`transpose_bits`).
    g0, g1 : int
      The row groups (of 8 rows) to decide, ``g0 <= rg < g1``: the caller may build S^0 in
      slices (to report progress between them); the threads take chunks of ``S0_CHUNK`` groups
      as they become free.
    """
    n = points.shape[0]
    d = points.shape[2]
    w = (n + 63) >> 6
    in_lanes = lanes.shape[1] == n and d == 3
    # per block, the bits of its non-degenerate elements
    live = np.zeros(w, np.uint64)
    for b in range(n):
        if not degenerate[b]:
            live[b >> 6] |= U1 << np.uint64(b & 63)
    counter = np.zeros(1, np.int64)
    for t in prange(nthreads):
        # row groups rg < end from the thread's current chunk, then the next free chunk
        rg = g1
        end = g1
        while True:
            if rg >= end:
                rg = g0 + _next_chunk(counter) * S0_CHUNK
                if rg >= g1:
                    break
                end = min(g1, rg + S0_CHUNK)
            for blk in range(rg >> 3, w):
                # the row group (8 consecutive rows, within one block) against the block first
                if opening and _beyond_groups(rg, grp_centre, grp_radius, blk, blk_centre,
                                              blk_radius, max_open, d):
                    continue
                if not _tile_may_pass(rg, blk, grp_centre, grp_radius, grp_axis, grp_cos_dir,
                                      grp_sin_dir, grp_pair_angle, grp_cos_pair2, grp_sin_pair2,
                                      blk_centre, blk_radius, blk_axis, blk_cos_dir, blk_sin_dir,
                                      blk_half, blk_cos_half, blk_sin_half, d):
                    continue
                # the groups before the row group's lie below the diagonal
                g_lo = max(blk << 3, rg)
                g_hi = min((n + 7) >> 3, (blk + 1) << 3)
                # the groups after the row group's whose 64 pairs with it all pass (bits from
                # g_lo), and their elements' bits
                whole = ZERO
                whole_bits = ZERO
                if in_lanes and g_hi > max(g_lo, rg + 1):
                    g_first = max(g_lo, rg + 1)
                    whole = _tile_accepts(rg, g_first, g_hi, glanes, opening, max_open) << (
                        np.uint64(g_first - g_lo))
                    m = whole
                    while m != ZERO:
                        g = g_lo + _ctz(m)
                        m &= m - U1
                        whole_bits |= np.uint64(0xFF) << np.uint64((g & 7) << 3)
                    whole_bits &= live[blk]
                for a in range(rg << 3, min(n, (rg + 1) << 3)):
                    if degenerate[a]:
                        continue
                    if opening and _beyond(a, centres, blk, blk_centre, blk_radius, max_open, d):
                        continue
                    if not _may_pass(a, normals, centres, radii, blk, blk_centre, blk_radius,
                                     blk_axis, blk_cos_pair, blk_cos_dir, blk_sin_dir, cos_dir,
                                     sin_dir, d):
                        continue
                    word = whole_bits
                    may = ZERO
                    if in_lanes:
                        may = _group_lanes(a, g_lo, g_hi, glanes, normals, centres, radii,
                                           cos_dir, sin_dir, opening, max_open) & ~whole
                    for g in range(g_lo, g_hi):
                        if in_lanes and not (may >> np.uint64(g - g_lo)) & U1:
                            continue
                        start = g << 3
                        if start <= a:
                            start = a + 1
                        stop = min(n, (g + 1) << 3)
                        if start >= stop:
                            continue
                        if not in_lanes:
                            if opening and _beyond(a, centres, g, grp_centre, grp_radius,
                                                   max_open, d):
                                continue
                            if not _may_pass(a, normals, centres, radii, g, grp_centre,
                                             grp_radius, grp_axis, grp_cos_pair, grp_cos_dir,
                                             grp_sin_dir, cos_dir, sin_dir, d):
                                continue
                        if in_lanes:
                            # no element-against-group accept test here (the row group's is
                            # above): the lanes accept a group's pairs for about what the test
                            # costs (S^0 at 1 thread, CPU time: banana 155 -> 137 ms, cup 218
                            # -> 197, power_drill 194 -> 179, sphere 374 -> 373, cube 190 -> 200)
                            accepted, undecided = _lane_verdicts(
                                a, start, stop, lanes, points, normals, centres, radii,
                                cos_pair, cos_dir, sin_dir, cos_acc, sin_acc, max2, cos2)
                            word |= accepted & live[blk]
                            undecided &= live[blk]
                            while undecided != ZERO:
                                bit = _ctz(undecided)
                                undecided &= undecided - U1
                                if fc_elements(points, normals, a, (blk << 6) + bit, cos2):
                                    word |= U1 << np.uint64(bit)
                            continue
                        if _must_pass(a, normals, centres, radii, g, grp_centre, grp_radius,
                                      grp_axis, grp_cos_acc, grp_sin_acc, cos_acc, sin_acc,
                                      d) and (
                                not opening
                                or _within(a, centres, g, grp_centre, grp_radius, max_open, d)):
                            for b in range(start, stop):
                                if not degenerate[b]:
                                    word |= U1 << np.uint64(b & 63)
                            continue
                        for b in range(start, stop):
                            if degenerate[b]:
                                continue
                            dn = 0.0
                            for c in range(d):
                                dn -= normals[a, c] * normals[b, c]
                            if dn < cos_pair:
                                continue
                            if opening and centre_distance2(centres, a, b) > max2:
                                continue
                            verdict = _pair_verdict(a, b, normals, centres, radii, cos_dir, sin_dir,
                                                    cos_acc, sin_acc, d)
                            if verdict > 0 or (verdict == 0
                                               and fc_elements(points, normals, a, b, cos2)):
                                word |= U1 << np.uint64(b & 63)
                    if word != ZERO:
                        out[a, blk] = word
                        out_mask[a, blk >> 6] |= U1 << np.uint64(blk & 63)
            rg += 1


#: Row groups (of 8 rows) per chunk of :func:`s0_upper_pruned`'s self-scheduled work.
S0_CHUNK = 4


@njit(cache=True)
def _transpose64(x):
    """In-place transpose of a 64 x 64 bit block held in 64 uint64 words (row r, bit c)."""
    j = 32
    m = np.uint64(0x00000000FFFFFFFF)
    while j != 0:
        uj = np.uint64(j)
        # the rows k with bit j clear, as runs of j consecutive rows: the inner loop runs in
        # vector lanes, a branch on k & j kept it scalar (the S^0 transpose of the ~20k sphere
        # and orange at 1 thread, CPU time: 22.1 -> 20.6 and 21.1 -> 17.9 ms)
        for base in range(0, 64, 2 * j):
            for k in range(base, base + j):
                t = ((x[k] >> uj) ^ x[k + j]) & m
                x[k] ^= t << uj
                x[k + j] ^= t
        j >>= 1
        m ^= m << np.uint64(j)


@njit(inline="always", cache=True)
def _tile_word(raw, src, j, s0, s1, yb):
    """Word ``yb`` of row ``j`` of ``src``: from ``raw`` (the words of rows s0 <= j < s1, the
    tile being transposed) where it lies there."""
    if s0 <= j < s1:
        return raw[j - s0]
    return src[j, yb]


def transpose_bits(src, src_mask, dst, dst_mask, nthreads, union=False, adjacency=None):
    """``dst = src^T`` (``union``: ``dst = src^T | src``; ``adjacency``: ``dst = (E src)^T``, E
    the erosion of :func:`_erode_row`) for square bit matrices (n rows, w words, n <= 64 w).

    Word masks: bit ``k`` of row ``i``'s mask (word ``k >> 6`` of ``mask[i]``, bit ``k & 63``) is
    set when word ``k`` of the row may be non-zero; every word whose bit is clear is zero. The rows
    of the pair matrices are long but their partners fall into a few short runs (the k-d tree
    order), so the kernels visit only the masked words. ``src_mask`` skips empty 64 x 64 tiles; ``dst_mask``
    holds the old content of ``dst`` on entry (cleared here) and receives the new masks: exact
    (a row's bit for a tile only where its transposed word is non-zero, so that the level pass's
    erosion visits no word the transpose left empty); with ``union``, each row's own mask is
    added (a superset where ``src_mask`` is one).

    Parameters
    ----------
    src, dst : (n, w) uint64
    src_mask, dst_mask : (n, ceil(w / 64)) uint64
    union : bool
      Also OR ``src`` into ``dst`` (S^0 = U | U^T from its upper triangle U).
    adjacency : (indptr, indices) int64, optional
      Erode ``src`` by the closed 1-ring along its rows while reading it (the tiles of ``src``
      bound those of its erosion, which lies within it); not with ``union``.
    """
    erode = adjacency is not None
    if not erode:
        adjacency = (np.zeros(src.shape[0] + 1, np.int64), np.zeros(0, np.int64))
    _transpose_bits(src, src_mask, dst, dst_mask, int(nthreads), bool(union), erode,
                    adjacency[0], adjacency[1])


@njit(parallel=True, cache=True)
def _transpose_bits(src, src_mask, dst, dst_mask, nthreads, union, erode, adj_ptr, adj_idx):
    n, w = src.shape
    mw = src_mask.shape[1]
    # tiles[xb, mk]: the masks of source block-row xb (64 rows) together, bit yb: tile (xb, yb)
    tiles = np.zeros((w, mw), np.uint64)
    for r in range(n):
        for mk in range(mw):
            tiles[r >> 6, mk] |= src_mask[r, mk]
    counter = np.zeros(1, np.int64)
    for t in prange(nthreads):
        # Destination block-row yb is made of tile (xb, yb) of every source block-row xb,
        # transposed: each thread writes its own rows only.
        block = np.empty(64, np.uint64)
        raw = np.empty(64, np.uint64)
        row = np.empty(mw, np.uint64)
        exact = np.empty((64, mw), np.uint64)
        while True:
            yb = _next_chunk(counter)
            if yb >= w:
                break
            r0 = yb << 6
            r1 = min(n, r0 + 64)
            for mk in range(mw):
                row[mk] = ZERO
                for r in range(64):
                    exact[r, mk] = ZERO
            bit = U1 << np.uint64(yb & 63)
            for xb in range(w):
                if not tiles[xb, yb >> 6] & bit:
                    continue
                s0 = xb << 6
                s1 = min(n, s0 + 64)
                # the tile's words first, then their erosion: a neighbour within the block-row
                # is read from the tile (most are, in the k-d tree order), and a zero word needs none
                nonzero = False
                for r in range(64):
                    word = ZERO
                    if s0 + r < s1:
                        word = src[s0 + r, yb]  # zero outside the masks
                    raw[r] = word
                    if word != ZERO:
                        nonzero = True
                if not nonzero:
                    continue
                if erode:
                    nonzero = False
                    for r in range(s1 - s0):
                        word = raw[r]
                        if word != ZERO:
                            q0 = adj_ptr[s0 + r]
                            q1 = adj_ptr[s0 + r + 1]
                            if q1 - q0 == 3:  # as in _erode_row
                                word &= _tile_word(raw, src, adj_idx[q0], s0, s1, yb)
                                word &= _tile_word(raw, src, adj_idx[q0 + 1], s0, s1, yb)
                                word &= _tile_word(raw, src, adj_idx[q0 + 2], s0, s1, yb)
                            else:
                                for q in range(q0, q1):
                                    word &= _tile_word(raw, src, adj_idx[q], s0, s1, yb)
                            if word != ZERO:
                                nonzero = True
                        block[r] = word
                    for r in range(s1 - s0, 64):
                        block[r] = ZERO
                    if not nonzero:
                        continue
                else:
                    for r in range(64):
                        block[r] = raw[r]
                _transpose64(block)
                xbit = U1 << np.uint64(xb & 63)
                for r in range(r0, r1):
                    word = block[r - r0]
                    dst[r, xb] = word
                    if word != ZERO:
                        exact[r - r0, xb >> 6] |= xbit
                row[xb >> 6] |= xbit
            for r in range(r0, r1):
                # the old words of the tiles not written above (the others are overwritten)
                for mk in range(mw):
                    old = dst_mask[r, mk] & ~row[mk]
                    while old != ZERO:
                        dst[r, (mk << 6) + _ctz(old)] = ZERO
                        old &= old - U1
                    dst_mask[r, mk] = exact[r - r0, mk]
                if union:
                    for mk in range(mw):
                        m = src_mask[r, mk]
                        dst_mask[r, mk] |= m
                        while m != ZERO:
                            k = (mk << 6) + _ctz(m)
                            m &= m - U1
                            dst[r, k] |= src[r, k]


@njit(inline="always", cache=True)
def _erode_row(src, src_mask, adj_ptr, adj_idx, dst, dst_mask, i, cand):
    """``dst_i = src_i & AND of src_j`` over the neighbours j of i, with the word masks.

    The neighbourhood includes ``i``: one erosion step by the closed 1-ring along the rows. Only
    the words in the AND of the rows' masks can be non-zero. ``dst_mask`` holds the old content
    of ``dst`` on entry and the exact mask of the new row on return (``cand``: (mw,) uint64
    scratch).
    """
    mw = src_mask.shape[1]
    for mk in range(mw):
        m = src_mask[i, mk]
        for q in range(adj_ptr[i], adj_ptr[i + 1]):
            m &= src_mask[adj_idx[q], mk]
        cand[mk] = m
        old = dst_mask[i, mk]
        while old != ZERO:
            dst[i, (mk << 6) + _ctz(old)] = ZERO
            old &= old - U1
    q0 = adj_ptr[i]
    if adj_ptr[i + 1] - q0 == 3:
        # three neighbours (every triangle of a closed manifold mesh): their rows held at once
        j0 = adj_idx[q0]
        j1 = adj_idx[q0 + 1]
        j2 = adj_idx[q0 + 2]
        for mk in range(mw):
            m = cand[mk]
            kept = ZERO
            while m != ZERO:
                bit = _ctz(m)
                m &= m - U1
                k = (mk << 6) + bit
                word = src[i, k] & src[j0, k] & src[j1, k] & src[j2, k]
                if word != ZERO:
                    dst[i, k] = word
                    kept |= U1 << np.uint64(bit)
            dst_mask[i, mk] = kept
        return
    for mk in range(mw):
        m = cand[mk]
        kept = ZERO
        while m != ZERO:
            bit = _ctz(m)
            m &= m - U1
            k = (mk << 6) + bit
            word = src[i, k]
            for q in range(adj_ptr[i], adj_ptr[i + 1]):
                word &= src[adj_idx[q], k]
            if word != ZERO:
                dst[i, k] = word
                kept |= U1 << np.uint64(bit)
        dst_mask[i, mk] = kept


#: Rows per chunk of the row kernels' self-scheduled work (:func:`set_threads`).
ROW_CHUNK = 32


@njit(parallel=True, cache=True)
def row_masks(matrix, mask, nthreads):
    """The exact word mask of each row of ``matrix`` (see :func:`transpose_bits`)."""
    n, w = matrix.shape
    chunks = (n + ROW_CHUNK - 1) // ROW_CHUNK
    counter = np.zeros(1, np.int64)
    for t in prange(nthreads):
        while True:
            chunk = _next_chunk(counter)
            if chunk >= chunks:
                break
            for i in range(chunk * ROW_CHUNK, min(n, (chunk + 1) * ROW_CHUNK)):
                for mk in range(mask.shape[1]):
                    mask[i, mk] = ZERO
                for k in range(w):
                    if matrix[i, k] != ZERO:
                        mask[i, k >> 6] |= U1 << np.uint64(k & 63)


def mask_shape(n: int) -> tuple[int, int]:
    """Shape of the word masks of an n x n bit matrix: (n, ceil(ceil(n / 64) / 64))."""
    w = (n + 63) >> 6
    return n, (w + 63) >> 6


@njit(inline="always", cache=True)
def _grow_rings(blk, live, adj_ptr, adj_idx, prev_v, prev_b, prev_ptr, prev_len, cur_v, cur_b,
                cur_ptr, cur_len, nxt_v, nxt_b, nxt_ptr, nxt_len, nxt_cap, mark, acc, touched,
                counts):
    """The rings at adjacency distance h + 1 of the 64 elements of block ``blk`` at once, from
    their rings at h and h - 1 (a breadth-first search from 64 sources in one word per element).

    The rings of a block are one list of (element, bits) entries in compressed rows: entry ``p``
    of ``r_v[r_ptr[blk] : r_ptr[blk] + r_len[blk]]`` says that element ``r_v[p]`` lies in the
    ring of the block's element ``(blk << 6) + c`` for every bit ``c`` of ``r_b[p]`` (uint64);
    an element appears once per list. The next ring of element ``a`` is every neighbour of its
    current ring that lies in neither (BFS layers: B_{h+1}(a) = B_h(a) plus that ring), grown
    only for the bits of ``live`` (uint64): the others get none. The consecutive elements of a
    block lie close together (a cell of the k-d tree order), so their rings overlap and one
    pass over the union's entries grows all 64; they overlap less as h grows and as elements
    leave ``live`` (a block of the ~20k sphere spans a median 17 adjacency steps, about the
    radius of its late balls, h = 14 to 20), which is why an entry's bits are counted one by
    one.

    The new list is written at ``nxt_ptr[blk]`` (room for ``nxt_cap``-many entries, the sum of
    the degrees of the current list's elements, computed one level before); ``nxt_cap[blk]``
    then receives the room the list after it needs. ``counts`` (64,) int64 receives the length
    of each element's new ring (its bit ``c``). ``mark`` and ``acc`` (n,) uint64 and
    ``touched`` (n + 1,) int64 are per-thread scratch; ``mark`` and ``acc`` are zero on entry
    and on return.

    Returns
    -------
    entries : int
      The length of the new list.
    """
    c0 = cur_ptr[blk]
    c1 = c0 + cur_len[blk]
    p0 = prev_ptr[blk]
    p1 = p0 + prev_len[blk]
    for p in range(p0, p1):
        mark[prev_v[p]] |= prev_b[p]
    for p in range(c0, c1):
        mark[cur_v[p]] |= cur_b[p]
    nt = 0
    for p in range(c0, c1):
        bits = cur_b[p] & live
        if bits == ZERO:
            continue
        x = cur_v[p]
        for q in range(adj_ptr[x], adj_ptr[x + 1]):
            y = adj_idx[q]
            # appended at every visit, kept at the first: no branch to mispredict (the same
            # for the entries below; the list has room for every visit)
            seen = acc[y]
            touched[nt] = y
            nt += seen == ZERO
            acc[y] = seen | bits
    for c in range(64):
        counts[c] = 0
    out = nxt_ptr[blk]
    m = 0
    room = 0
    for t in range(nt):
        y = touched[t]
        bits = acc[y] & ~mark[y]
        acc[y] = ZERO
        nxt_v[out + m] = y
        nxt_b[out + m] = bits
        kept = bits != ZERO
        m += kept
        room += (adj_ptr[y + 1] - adj_ptr[y]) * kept
        # an entry holds 1.3 bits on average (the sphere at h = 14): one step per bit
        while bits != ZERO:
            counts[_ctz(bits)] += 1
            bits &= bits - U1
    for p in range(p0, p1):
        mark[prev_v[p]] = ZERO
    for p in range(c0, c1):
        mark[cur_v[p]] = ZERO
    nxt_len[blk] = m
    nxt_cap[blk] = room
    return m


def first_rings(adj_ptr):
    """The rings of level 0 for :func:`level_rows`: each element's ball is the element itself
    (its ring at h = 0), its ring at h - 1 empty, and the next list needs room for the degrees
    of the block's elements.

    Returns
    -------
    prev, cur : tuples (v (int64), b (uint64), ptr (w,) int64, len (w,) int64)
      The lists of each block of 64 elements (see :func:`_grow_rings`).
    room : (w,) int64
    """
    n = adj_ptr.shape[0] - 1
    w = (n + 63) >> 6
    ids = np.arange(n, dtype=np.int64)
    blocks = np.arange(w, dtype=np.int64)
    prev = (np.zeros(1, np.int64), np.zeros(1, np.uint64), np.zeros(w, np.int64),
            np.zeros(w, np.int64))
    cur = (ids, np.left_shift(U1, (ids & 63).astype(np.uint64)), blocks << 6,
           np.minimum(64, n - (blocks << 6)))
    room = np.bincount(ids >> 6, weights=np.diff(adj_ptr), minlength=w).astype(np.int64)
    return prev, cur, room


@njit(cache=True)
def word_best(size):
    """Per word of 64 elements: the largest ball size among its elements and the bit of the
    first element that has it (the best partner the word can hold: :func:`_scan_row` skips a
    word that cannot beat the row's best, and takes this size directly when its bit is set).

    Returns
    -------
    top_size : (ceil(n / 64),) int64
    top_bit : (ceil(n / 64),) uint64
    """
    n = size.shape[0]
    w = (n + 63) >> 6
    top_size = np.full(w, -1, np.int64)
    top_bit = np.zeros(w, np.uint64)
    for b in range(n):
        k = b >> 6
        if size[b] > top_size[k]:
            top_size[k] = size[b]
            top_bit[k] = U1 << np.uint64(b & 63)
    return top_size, top_bit


@njit(inline="always", cache=True)
def _scan_row(pairs, mask, size, top_size, top_bit, a):
    """Row ``a``'s number of partners and the largest ball size among them (-1 when none).

    With N_a fixed, 3Q = 4 (N_a + N_b) - 3 |N_a - N_b| grows strictly with N_b, so the row's best
    3Q is that of its largest partner ball: one comparison per partner instead of a quality per
    partner, and the ties of the level's best pair are settled afterwards on one row only
    (:func:`best_partner`). A word whose largest ball (``top_size`` of :func:`word_best`) cannot
    beat the row's best so far is only counted, its bits are not visited.
    """
    mw = mask.shape[1]
    count = 0
    best_n = -1
    for mk in range(mw):
        m = mask[a, mk]
        while m != ZERO:
            k = (mk << 6) + _ctz(m)
            m &= m - U1
            word = pairs[a, k]
            if word == ZERO:
                continue
            count += _popcount(word)
            if top_size[k] <= best_n:
                continue
            if word & top_bit[k]:  # the word's largest ball is a partner: the best here
                best_n = top_size[k]
                continue
            base = k << 6
            while word != ZERO:
                b = base + _ctz(word)
                word &= word - U1
                if size[b] > best_n:
                    best_n = size[b]
    return count, best_n


@njit(cache=True)
def best_partner(pairs, mask, size, order, a, n_b):
    """The lowest original index (``order``) among row ``a``'s partners whose ball size is
    ``n_b`` (-1 when none): the level's best pair is (order[a], this) for the lowest original
    ``a`` among the rows whose best 3Q is the level's (see :func:`level_rows`)."""
    mw = mask.shape[1]
    best_o = -1
    for mk in range(mw):
        m = mask[a, mk]
        while m != ZERO:
            k = (mk << 6) + _ctz(m)
            m &= m - U1
            word = pairs[a, k]
            while word != ZERO:
                b = (k << 6) + _ctz(word)
                word &= word - U1
                if size[b] == n_b and (best_o < 0 or order[b] < best_o):
                    best_o = order[b]
    return best_o


@njit(parallel=True, cache=True)
def level_rows(src, src_mask, erode, pairs, mask, size, order, top_size, top_bit, element_key,
               row_count, row_key, row_best, adj_ptr, adj_idx, prev_v, prev_b, prev_ptr,
               prev_len, cur_v, cur_b, cur_ptr, cur_len, nxt_v, nxt_b, nxt_ptr, nxt_len, nxt_cap,
               size_next, nthreads):
    """One pass over the rows for a level, a block of 64 rows at a time: with ``erode``, P_h's
    rows first (``pairs`` = E ``src``, :func:`_erode_row`: ``src`` = (E P_{h-1})^T, so that
    P_h = E (E P_{h-1})^T); then, on each row in the same loop, the level's ICRs
    (:func:`_scan_row` of P_h); then the block's ball sizes of level h + 1
    (:func:`_grow_rings`): one parallel region per level besides the transpose. Without
    ``erode`` ``pairs`` holds P_h already (S^0 at h = 0).

    Per row ``a`` (engine order): ``row_count`` its partners, ``row_best`` their largest ball
    size, ``row_key`` its best 3Q (-1 when it has no partner); ``element_key`` (caller's order,
    ``order``) keeps each element's best 3Q over the levels. Only the rows with a partner grow
    their balls (a row without one has none at any later level: P_{h+1} is within P_h); the
    others get ``size_next`` -1 and an empty next ring. The ring lists (``prev_*``, ``cur_*``,
    ``nxt_*``, ``nxt_cap``) are those of :func:`_grow_rings`, one per block (w entries).
    """
    n = pairs.shape[0]
    mw = mask.shape[1]
    blocks = (n + 63) >> 6
    counter = np.zeros(1, np.int64)
    for t in prange(nthreads):
        cand = np.empty(mw, np.uint64)
        mark = np.zeros(n, np.uint64)
        acc = np.zeros(n, np.uint64)
        touched = np.empty(n + 1, np.int64)
        counts = np.empty(64, np.int64)
        while True:
            blk = _next_chunk(counter)
            if blk >= blocks:
                break
            r0 = blk << 6
            r1 = min(n, r0 + 64)
            live = ZERO
            for i in range(r0, r1):
                if erode:
                    _erode_row(src, src_mask, adj_ptr, adj_idx, pairs, mask, i, cand)
                count, best_n = _scan_row(pairs, mask, size, top_size, top_bit, i)
                row_count[i] = count
                row_best[i] = best_n
                key = -1
                if count > 0:
                    key = quality_key(size[i], best_n)
                    if key > element_key[order[i]]:
                        element_key[order[i]] = key
                    live |= U1 << np.uint64(i & 63)
                row_key[i] = key
            if live == ZERO:
                nxt_len[blk] = 0
                nxt_cap[blk] = 0
            else:
                _grow_rings(blk, live, adj_ptr, adj_idx, prev_v, prev_b, prev_ptr, prev_len,
                            cur_v, cur_b, cur_ptr, cur_len, nxt_v, nxt_b, nxt_ptr, nxt_len,
                            nxt_cap, mark, acc, touched, counts)
            for i in range(r0, r1):
                if (live >> np.uint64(i & 63)) & U1:
                    size_next[i] = size[i] + counts[i & 63]
                else:
                    size_next[i] = -1


def set_threads(threads: int) -> int:
    """Set numba's thread count; returns the number in use.

    The parallel kernels schedule their work themselves: each thread takes the next free chunk
    of rows (a block of 64 rows in the level pass and the transpose, ``ROW_CHUNK`` rows in
    :func:`row_masks`, ``S0_CHUNK`` row groups in
    S^0) from an atomic counter until none is left. The work per row varies along the k-d tree
    order and falls along the upper triangle of S^0, and on a shared machine a thread may lose
    its core for a while: fixed shares (prange's halves, or rows t, t + T, ... as before) left
    the region waiting for the slower thread. Every chunk writes its own rows only, so the
    results do not depend on the number of threads or the order the chunks are taken in.
    """
    numba.set_num_threads(int(threads))
    return numba.get_num_threads()


def max_threads() -> int:
    """Threads numba can use in this process (NUMBA_NUM_THREADS, by default the core count)."""
    return int(numba.config.NUMBA_NUM_THREADS)


def s0_rows(points, normals, degenerate, rows, cos2, centres=None, max2=np.inf):
    """Rows of S^0 for the elements ``rows``: (len(rows), n) bool, by the same predicate.

    ``centres`` (n, d) float64 and ``max2``, the hand's opening squared: pairs whose centres lie
    farther apart never enter S^0 (default: no limit).
    """
    if centres is None:
        centres, max2 = normals, np.inf
    return _s0_rows(points, normals, degenerate, rows, cos2, centres, float(max2))


@njit(parallel=True, cache=True)
def _s0_rows(points, normals, degenerate, rows, cos2, centres, max2):
    n = points.shape[0]
    out = np.zeros((rows.shape[0], n), np.bool_)
    for r in prange(rows.shape[0]):
        a = rows[r]
        if degenerate[a]:
            continue
        for b in range(n):
            if b != a and not degenerate[b]:
                if centre_distance2(centres, a, b) > max2:
                    continue
                out[r, b] = fc_elements(points, normals, a, b, cos2)
    return out


@njit(cache=True)
def reference_collect(a_ptr, a_word, a_bits, s, count):
    """The ``count`` pairs i < j of one level with A_i a subset of S_j, in (i, j) order."""
    n = a_ptr.shape[0] - 1
    out_i = np.empty(count, np.int64)
    out_j = np.empty(count, np.int64)
    pos = 0
    for i in range(n - 1):
        for j in range(i + 1, n):
            subset = True
            for p in range(a_ptr[i], a_ptr[i + 1]):
                if a_bits[p] & ~s[j, a_word[p]]:
                    subset = False
                    break
            if subset:
                out_i[pos] = i
                out_j[pos] = j
                pos += 1
    return out_i, out_j


@njit(cache=True)
def collect_pairs(pairs, mask, order, count):
    """The ``count`` unordered pairs of a symmetric pair matrix, in the caller's numbering, i < j."""
    n, w = pairs.shape
    out_i = np.empty(count, np.int64)
    out_j = np.empty(count, np.int64)
    pos = 0
    for a in range(n):
        for k in range(w):
            if not (mask[a, k >> 6] >> np.uint64(k & 63)) & U1:
                continue
            word = pairs[a, k]
            while word != ZERO:
                b = (k << 6) + _ctz(word)
                word &= word - U1
                if b > a:
                    oa = order[a]
                    ob = order[b]
                    out_i[pos] = min(oa, ob)
                    out_j[pos] = max(oa, ob)
                    pos += 1
    return out_i, out_j
