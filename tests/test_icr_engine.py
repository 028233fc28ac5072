"""The ICR engine: reference == cpu on awkward meshes, Table 2 of the thesis, termination."""


import numpy as np
import pytest

from icrcage.errors import UserError
from icrcage.icr import _kernels, from_contacts, from_mesh, from_point_cloud, icr_regions, run_icr
from icrcage.mesh.primitives import ico_sphere
from icrcage.report.published import load_published


def assert_same_result(a, b):
    """Everything but timings and the back-end's name must agree exactly."""
    assert a.levels == b.levels
    assert a.best == b.best
    assert a.saturated == b.saturated
    assert a.degenerate == b.degenerate
    assert np.array_equal(a.element_q, b.element_q)


def both_backends(el, theta):
    ref = run_icr(el, theta, backend="reference")
    cpu = run_icr(el, theta, backend="cpu", threads=2)
    assert_same_result(ref, cpu)
    return ref


def sphere(grid):
    return from_mesh(*ico_sphere(grid))


@pytest.fixture(scope="module")
def banana_2k(tmp_path_factory):
    from icrcage.mesh.io import load_mesh
    from icrcage.mesh.prepare import prepare_object
    from icrcage.config import section_defaults

    cfg = section_defaults("mesh")
    cfg["target_faces"] = 2000
    out = tmp_path_factory.mktemp("meshes")
    prepare_object("banana", cfg, out)
    return load_mesh(out / "banana.ply")


@pytest.mark.parametrize("grid", [4, 8])
@pytest.mark.parametrize("theta", [10.0, 15.0, 20.0])
def test_reference_equals_cpu_on_spheres(grid, theta):
    res = both_backends(sphere(grid), theta)
    assert res.levels and not res.saturated


@pytest.mark.parametrize("theta", [10.0, 20.0])
def test_reference_equals_cpu_on_a_remeshed_ycb_object(banana_2k, theta):
    vertices, faces = banana_2k
    assert 1900 <= len(faces) <= 2100
    res = both_backends(from_mesh(vertices, faces), theta)
    assert res.best is not None


def test_reference_equals_cpu_on_an_open_mesh():
    vertices, faces = ico_sphere(8)
    centres = vertices[faces].mean(axis=1)
    open_faces = faces[centres[:, 2] < 0.6]  # a cap cut off: a boundary loop
    res = both_backends(from_mesh(vertices, open_faces), 20.0)
    assert res.best is not None


def test_zero_area_faces_never_join_an_icr():
    vertices, faces = ico_sphere(8)
    # Collapse some triangles onto a line: their third vertex moves to an edge midpoint.
    vertices = vertices.copy()
    extra = []
    for f in faces[::97]:
        mid = 0.5 * (vertices[f[0]] + vertices[f[1]])
        extra.append(mid)
    base = len(vertices)
    vertices = np.vstack([vertices, extra])
    faces = faces.copy()
    sliver_ids = np.arange(0, len(faces), 97)
    faces[sliver_ids, 2] = base + np.arange(len(extra))
    el = from_mesh(vertices, faces)
    assert el.degenerate.sum() == len(sliver_ids)
    res = both_backends(el, 20.0)
    assert res.degenerate == len(sliver_ids)
    assert np.all(res.element_q[sliver_ids] == 0)


def test_non_manifold_edge_links_every_pair_of_its_faces():
    vertices, faces = ico_sphere(8)
    a, b = faces[0][0], faces[0][1]
    fin_tip = 1.5 * (vertices[a] + vertices[b])
    vertices = np.vstack([vertices, fin_tip])
    faces = np.vstack([faces, [a, b, len(vertices) - 1]])  # a third face on one edge
    el = from_mesh(vertices, faces)
    fin = len(faces) - 1
    assert len(el.neighbours(fin)) == 2
    assert fin in el.neighbours(0)
    both_backends(el, 20.0)


def test_isolated_component_saturates_on_every_backend():
    """Two facing triangles far from a sphere pair at every level: the run stops at the fixpoint."""
    vertices, faces = ico_sphere(4)
    pad = np.array([[5.0, 0.0, 0.0], [5.1, 0.0, 0.0], [5.0, 0.1, 0.0],
                    [5.0, 0.0, 1.0], [5.0, 0.1, 1.0], [5.1, 0.0, 1.0]])
    base = len(vertices)
    faces = np.vstack([faces, [[base, base + 2, base + 1], [base + 3, base + 5, base + 4]]])
    el = from_mesh(np.vstack([vertices, pad]), faces)
    res = both_backends(el, 20.0)
    assert res.saturated
    assert res.levels[-1]["pairs"] == 1
    # The sphere alone stops at h = 1 (Table 2); the facing pair keeps the run going one more level.
    assert res.levels[-1]["h"] == 2


def test_a_long_run_logs_its_progress_and_finds_the_same(monkeypatch, caplog):
    """S^0 built in slices with a progress line after each, and the levels' progress in S^0 pairs
    eroded, as on a big mesh (forced here by small slices and no interval between lines): the
    same result as in one slice without lines."""
    import logging

    from icrcage.icr import engine

    el = sphere(8)
    whole = run_icr(el, 20.0, backend="cpu", threads=2)
    monkeypatch.setattr(engine, "S0_SLICE_PAIRS", 5000)
    monkeypatch.setattr(engine, "PROGRESS_EVERY_S", 0.0)
    with caplog.at_level(logging.INFO, logger="icrcage.icr"):
        # only this run's lines: an earlier test may have left the loggers at INFO, and then the
        # first run's closing lines are captured too
        caplog.clear()
        sliced = run_icr(el, 20.0, backend="cpu", threads=2)
    assert_same_result(whole, sliced)
    lines = [r.getMessage() for r in caplog.records]
    n, pairs = el.n, el.n * (el.n - 1) // 2
    s0 = [line for line in lines if line.startswith(f"icr: S^0 of {n} elements: ")]
    assert len(s0) == len(engine.s0_slices(n, 5000)[0]) - 1 > 10
    assert "ETA" in s0[0]
    assert s0[-1].startswith(f"icr: S^0 of {n} elements: {pairs}/{pairs} element pairs (100%)")
    levels = [line for line in lines if line.startswith(f"icr: levels of {n} elements: ")]
    first = whole.levels[0]["pairs"]
    assert not whole.saturated and len(levels) == len(whole.levels)  # h = 1, 2, ... and the end
    assert levels[-1].startswith(f"icr: levels of {n} elements: {first}/{first} S^0 pairs eroded")


def test_threads_do_not_change_the_result():
    el = sphere(8)
    one = run_icr(el, 20.0, backend="cpu", threads=1)
    two = run_icr(el, 20.0, backend="cpu", threads=2)
    assert_same_result(one, two)


PUBLISHED = {("Sphere S", 4), ("Sphere M", 8), ("Sphere L", 16)}


@pytest.mark.parametrize("name,grid", sorted(PUBLISHED))
def test_table2_rows_match_the_thesis(name, grid):
    table = load_published("table2")
    el = sphere(grid)
    for row in table[table.object == name].itertuples():
        res = run_icr(el, float(row.theta_deg), backend="cpu", threads=2)
        assert res.n == row.triangles
        best = res.best
        assert (best["h"], best["n1"], best["n2"]) == (
            row.best_h, row.best_icr_size_1, row.best_icr_size_2), (name, row.theta_deg)


def tied_mesh(seed=0):
    """A mesh with real ties, and its S^0 as an (n, n) bool matrix.

    The 320-triangle sphere at theta = 10 has ICRs at h = 0 only, every one of Q = 8/3 (one
    triangle each side). Two more triangles, copies of triangle 0 and of its antipode, form an
    isolated component: at h = 1 their balls do not grow, so level 1 repeats Q = 8/3 (a tie
    between levels), and triangle 0 pairs with its antipode and with the copy (a tie in j). The
    faces are shuffled, triangle 0 kept first, so that the engines' internal orders differ from
    the caller's numbering the ties are broken in."""
    from icrcage.geometry.force_closure import cos2_of

    v, f = ico_sphere(4)
    centres = v[f].mean(axis=1)
    anti = int(np.argmin(centres @ centres[0]))
    nv = len(v)
    v = np.concatenate([v, v[f[0]], v[f[anti]]])
    f = np.concatenate([f, [[nv, nv + 1, nv + 2], [nv + 3, nv + 4, nv + 5]]])
    rest = np.random.default_rng(seed).permutation(np.arange(1, len(f)))
    el = from_mesh(v, f[np.concatenate([[0], rest])])
    words = _kernels.s0_reference(el.points, el.normals, el.degenerate, cos2_of(10.0))
    s0 = np.unpackbits(words.view(np.uint8), axis=1, bitorder="little")[:, :el.n].astype(bool)
    return el, s0


def test_quality_and_tie_breaks():
    res = run_icr(sphere(4), 20.0, backend="cpu", threads=1)
    best = res.best
    assert best["q"] == pytest.approx((4 + 4) * (4 / 3 - 0))
    assert res.element_q.max() == pytest.approx(best["q"])
    # real ties: lowest h, then i, then j
    el, s0 = tied_mesh()
    pairs = np.argwhere(np.triu(s0, 1))  # (i, j), i < j, in lexicographic order
    i, j = pairs[0]
    assert i == 0 and s0[0].sum() >= 2, "the lowest i must have two partners (a tie in j)"
    for backend, threads in (("reference", 1), ("cpu", 1), ("cpu", 2)):
        res = run_icr(el, 10.0, backend=backend, threads=threads)
        level0, level1 = res.levels[0], res.levels[1]
        assert level0["pairs"] == len(pairs) > 10 and level1["pairs"] >= 1
        assert level0["best"]["q"] == level1["best"]["q"] == pytest.approx(8 / 3)  # tie in h
        assert (level0["best"]["i"], level0["best"]["j"]) == (i, j), backend  # lowest i, then j
        assert res.best == {"h": 0, **level0["best"]}, backend  # lowest h


def test_regions_of_the_best_icr_are_consistent():
    el = sphere(8)
    res = run_icr(el, 20.0, backend="cpu", threads=2)
    b = res.best
    masks = icr_regions(el, 20.0, b["h"], b["i"], b["j"])
    assert masks["region_1"].sum() == b["n1"] and masks["region_2"].sum() == b["n2"]
    # Corollary 3: each region lies inside the other's stable set.
    assert not (masks["region_2"] & ~masks["stable_1"]).any()
    assert not (masks["region_1"] & ~masks["stable_2"]).any()


@pytest.mark.parametrize("theta", [5.0, 20.0, 45.0, 80.0])
def test_cpu_stable_set_equals_the_reference_pair_by_pair(banana_2k, theta):
    """The S^0 bounds (skip a group, set a group whole) never change a pair: on a sphere (where
    most pairs are set whole), a thin-walled tube (inner and outer walls face each other, as in a
    cup), a remeshed YCB banana, at narrow and wide cones."""
    import trimesh

    from icrcage.geometry.force_closure import cos2_of
    from icrcage.icr.engine import locality_order, stable_pairs_cpu

    tube = trimesh.creation.annulus(r_min=0.9, r_max=1.0, height=2.0, sections=48)
    found = []
    for el in (sphere(16), from_mesh(tube.vertices, tube.faces), from_mesh(*banana_2k)):
        cos2 = cos2_of(theta)
        ref = _kernels.s0_reference(el.points, el.normals, el.degenerate, cos2)
        order = locality_order(el.centres, el.normals)
        pairs, mask, _, _ = stable_pairs_cpu(el.points[order], el.normals[order],
                                             el.degenerate[order], theta, cos2, 2)
        n = el.n
        dense = np.unpackbits(pairs.view(np.uint8), axis=1, bitorder="little")[:, :n].astype(bool)
        back = np.zeros_like(dense)
        back[np.ix_(order, order)] = dense
        expected = np.unpackbits(ref.view(np.uint8), axis=1, bitorder="little")[:, :n].astype(bool)
        assert np.array_equal(back, expected), (theta, n)
        found.append(int(back.sum()))
        exact = np.zeros_like(mask)
        _kernels.row_masks(pairs, exact, 2)
        assert not (exact & ~mask).any()
    assert found[0] > 0 and found[1] > 0, found  # the sphere and the tube have pairs at any theta


@pytest.mark.parametrize("n,union", [(200, False), (200, True), (130, True)])
def test_transpose_kernel_matches_numpy(n, union):
    rng = np.random.default_rng(3)
    w = (n + 63) // 64
    dense = rng.random((n, n)) < 0.05
    packed = np.packbits(np.pad(dense, ((0, 0), (0, 64 * w - n))), axis=1, bitorder="little")
    matrix = packed.view(np.uint64).copy()
    mask = np.zeros(_kernels.mask_shape(n), np.uint64)
    _kernels.row_masks(matrix, mask, 2)
    # a stale destination: its old words (named by its mask) must be cleared
    out = np.zeros_like(matrix)
    out[:, 1] = np.uint64(12345)
    out_mask = np.zeros_like(mask)
    out_mask[:, 0] = np.uint64(0b10)
    _kernels.transpose_bits(matrix, mask, out, out_mask, 2, union=union)
    back = np.unpackbits(out.view(np.uint8), axis=1, bitorder="little")[:, :n].astype(bool)
    assert np.array_equal(back, (dense.T | dense) if union else dense.T)
    # the new masks cover every non-zero word; without the union they name those words only
    exact = np.zeros_like(mask)
    _kernels.row_masks(out, exact, 2)
    assert not (exact & ~out_mask).any()
    if not union:
        assert np.array_equal(exact, out_mask)


def test_cpu_set_up_kernels_match_their_numpy_definitions(banana_2k):
    """The cpu back-end's set-up (compiled): centroids bit for bit those of Elements.centres (the
    opening's exact test uses them), spheres and normal cones that cover their elements, the
    element order, the renumbered elements and adjacency."""
    from icrcage.icr.engine import _permuted, locality_order

    el = from_mesh(*banana_2k)
    el.degenerate[:5] = True  # a group of 8 with some degenerate elements
    centres, radii = _kernels.element_spheres(el.points)
    assert np.array_equal(centres, el.centres)
    assert np.array_equal(radii, np.sqrt(((el.points - el.centres[:, None, :]) ** 2)
                                         .sum(axis=2)).max(axis=1))
    for size in (8, 64):
        centre, radius, axis, half = _kernels.group_bounds(centres, radii, el.normals,
                                                           el.degenerate, size)
        g = np.arange(el.n) // size
        good = ~el.degenerate
        reach = np.linalg.norm(centres - centre[g], axis=1) + radii
        assert (reach[good] <= radius[g][good] * (1 + 1e-12)).all()
        angle = np.arccos(np.clip((el.normals * axis[g]).sum(axis=1), -1.0, 1.0))
        assert (angle[good] <= half[g][good] + 1e-12).all()
        assert np.allclose(np.linalg.norm(axis, axis=1), 1.0)
    order = locality_order(centres, el.normals)
    assert np.array_equal(np.sort(order), np.arange(el.n))
    points, normals, degenerate, indptr, indices = _permuted(el, order)
    assert np.array_equal(points, el.points[order]) and np.array_equal(normals, el.normals[order])
    assert np.array_equal(degenerate, el.degenerate[order])
    for a in (0, 17, el.n - 1):
        assert sorted(order[indices[indptr[a]:indptr[a + 1]]]) == sorted(el.neighbours(order[a]))


@pytest.mark.parametrize("d", [2, 3])
def test_bisection_order_cells_are_compact(d):
    """The k-d tree order keeps each segment's points in place, is a permutation, the same
    on every call, and its aligned groups of 8 and blocks of 64 are compact: on a grid of
    unit spacing a cell of m points spans at most 2.5 m^(1/d) spacings (a square or cube of m
    points spans ~1.2 m^(1/d); the splits of a square run along a diagonal, into triangles)."""
    side = 64 if d == 2 else 16
    grid = np.stack(np.meshgrid(*[np.arange(side, dtype=float)] * d, indexing="ij"), -1)
    points = grid.reshape(-1, d) + np.random.default_rng(0).normal(0, 1e-3, (side ** d, d))
    n = points.shape[0]
    shuffled = np.random.default_rng(1).permutation(n).astype(np.int64)
    # two segments (the first not a multiple of 64): each keeps its points
    bounds = np.array([0, 1000, n], np.int64)
    split = shuffled.copy()
    _kernels.bisection_order(points, split, bounds)
    assert [set(split[a:b]) for a, b in zip(bounds[:-1], bounds[1:])] == [
        set(shuffled[a:b]) for a, b in zip(bounds[:-1], bounds[1:])]
    # one segment: a permutation, the same on every call, compact cells
    whole = np.array([0, n], np.int64)
    first, again = shuffled.copy(), shuffled.copy()
    _kernels.bisection_order(points, first, whole)
    _kernels.bisection_order(points, again, whole)
    assert np.array_equal(first, again)
    assert np.array_equal(np.sort(first), np.arange(n))
    for size in (8, 64):
        widest = 2.5 * size ** (1 / d)  # a shuffled order's cells span ~the whole grid
        for g in range(n // size):
            cell = points[first[g * size:(g + 1) * size]]
            assert np.linalg.norm(np.ptp(cell, axis=0)) <= widest, (size, g)


def test_bisection_order_with_ties():
    """Points at one place (every projection ties) and in two places: still a permutation."""
    for points in (np.zeros((300, 3)), np.repeat([[0.0, 0.0], [1.0, 0.0]], 150, axis=0)):
        n = points.shape[0]
        idx = np.arange(n, dtype=np.int64)
        _kernels.bisection_order(points, idx, np.array([0, n], np.int64))
        assert np.array_equal(np.sort(idx), np.arange(n))
    # the two places split at 128 and 192: the first 128 at one place
    assert (points[idx[:128]] == points[idx[0]]).all()


def test_2d_contacts_and_point_clouds_use_the_same_engine():
    # A square's boundary, 100 contacts: opposite edges are ICRs.
    t = np.linspace(0, 4, 100, endpoint=False)
    side = np.floor(t).astype(int)
    s = t - side
    corners = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], float)
    pts = corners[side] + (corners[(side + 1) % 4] - corners[side]) * s[:, None]
    normals = np.array([[0, -1], [1, 0], [0, 1], [-1, 0]], float)[side]
    res2d = both_backends(from_contacts(pts, normals), 20.0)
    assert res2d.best is not None and res2d.best["h"] > 0
    v, f = ico_sphere(4)
    cloud = from_point_cloud(v[f].mean(1), v[f].mean(1), k=6)
    res3d = both_backends(cloud, 20.0)
    assert res3d.best is not None


def test_bad_inputs_are_user_errors():
    v, f = ico_sphere(4)
    with pytest.raises(UserError, match="backend"):
        run_icr(from_mesh(v, f), 20.0, backend="gpu")
    with pytest.raises(UserError, match="half-angle"):
        run_icr(from_mesh(v, f), 95.0)
    with pytest.raises(UserError, match="threads"):
        run_icr(from_mesh(v, f), 20.0, threads=0)
    bad = v.copy()
    bad[3, 1] = np.nan
    with pytest.raises(UserError, match="NaN"):
        from_mesh(bad, f)


def test_triplets_on_request_agree_between_backends():
    el = sphere(8)
    ref = run_icr(el, 20.0, backend="reference", triplets=True)
    cpu = run_icr(el, 20.0, backend="cpu", threads=2, triplets=True)
    assert run_icr(el, 20.0, backend="cpu").triplets is None
    for key in ("h", "i", "j"):
        assert np.array_equal(ref.triplets[key], cpu.triplets[key])
    h, i, j = cpu.triplets["h"], cpu.triplets["i"], cpu.triplets["j"]
    assert np.all(i < j)
    assert np.bincount(h).tolist() == [level["pairs"] for level in cpu.levels]
    best = cpu.best
    assert ((h == best["h"]) & (i == best["i"]) & (j == best["j"])).any()
