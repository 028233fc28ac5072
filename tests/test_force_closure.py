"""Appendix A (two-point force closure) and Appendix B / Theorem 4 (triangle pairs)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from icrcage.geometry.force_closure import cos2_of, force_closure_mask
from icrcage.icr import from_mesh
from icrcage.icr import _kernels

UP, DOWN = np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, -1.0])
O, TOP = np.zeros(3), np.array([0.0, 0.0, 1.0])


def test_squeezing_grasp_is_force_closure():
    # Outward normals on the bottom and top faces of a slab: the fingers push towards each other.
    assert force_closure_mask(O, DOWN, TOP, UP, 20.0)


def test_stretching_grasp_is_force_closure():
    # Inward normals (inside a hollow): the fingers pull apart, inside both inverse cones.
    assert force_closure_mask(O, UP, TOP, DOWN, 20.0)


def test_contact_on_the_cone_boundary_is_not_force_closure():
    # At 45 degrees, (1, 0, 1) lies on the cone of axis z: strict inequalities reject it...
    p_y = np.array([1.0, 0.0, 1.0])
    assert not force_closure_mask(O, DOWN, p_y, np.array([-1.0, 0.0, 1.0]) / np.sqrt(2), 45.0)
    # ...while a point just inside passes.
    p_in = np.array([0.9, 0.0, 1.0])
    n_in = p_in / np.linalg.norm(p_in)
    assert force_closure_mask(O, DOWN, p_in, n_in, 45.0)


def test_one_contact_in_a_cone_and_the_other_in_an_inverse_cone():
    # Both normals point up: p_y is in the cone of p_x, p_x in the inverse cone of p_y.
    assert not force_closure_mask(O, UP, TOP, UP, 20.0)
    assert not force_closure_mask(O, DOWN, TOP, DOWN, 20.0)


def test_outside_the_cone_is_not_force_closure():
    p_y = np.array([1.0, 0.0, 1.0])  # 45 degrees off the normal, theta = 20
    assert not force_closure_mask(O, DOWN, p_y, UP, 20.0)


@pytest.mark.parametrize("theta", [0.0, -5.0, 90.0, 120.0])
def test_impossible_friction_angle(theta):
    with pytest.raises(ValueError, match="half-angle"):
        cos2_of(theta)


def _random_triangle_pairs(rng, count):
    """Triangles near z = 0 (normal down) and z = 1 (normal up), as one mesh of 2 * count faces."""
    base = rng.uniform(-0.3, 0.3, size=(count, 3, 3))
    bottom = base * [1.0, 1.0, 0.05]
    top = rng.uniform(-0.3, 0.3, size=(count, 3, 3)) * [1.0, 1.0, 0.05] + [0.0, 0.0, 1.0]
    bottom = bottom[:, [0, 2, 1]]  # clockwise from above: normal points down (outward)
    vertices = np.concatenate([bottom, top]).reshape(-1, 3)
    faces = np.arange(vertices.shape[0]).reshape(-1, 3)
    return vertices, faces


def test_numpy_predicate_agrees_bit_for_bit_with_the_compiled_kernel():
    rng = np.random.default_rng(7)
    vertices, faces = _random_triangle_pairs(rng, 300)
    el = from_mesh(vertices, faces)
    cos2 = cos2_of(20.0)
    rows = np.arange(el.n, dtype=np.int64)
    kernel = _kernels.s0_rows(el.points, el.normals, el.degenerate, rows, cos2)
    # The numpy form over all 9 vertex pairs of every triangle pair.
    p = el.points
    mask = np.ones((el.n, el.n), bool)
    for u in range(3):
        for v in range(3):
            mask &= force_closure_mask(p[:, None, u], el.normals[:, None], p[None, :, v],
                                       el.normals[None, :], 20.0)
    np.fill_diagonal(mask, False)
    assert kernel.sum() > 100  # the sample does contain passing pairs
    assert np.array_equal(kernel, mask)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), theta=st.sampled_from([10.0, 15.0, 20.0, 30.0]))
def test_theorem4_interior_points_of_a_passing_triangle_pair_pass(seed, theta):
    """Corollary 5: if all 9 vertex pairs pass, so do random interior point pairs."""
    rng = np.random.default_rng(seed)
    vertices, faces = _random_triangle_pairs(rng, 40)
    el = from_mesh(vertices, faces)
    rows = np.arange(el.n, dtype=np.int64)
    s0 = _kernels.s0_rows(el.points, el.normals, el.degenerate, rows, cos2_of(theta))
    a, b = np.nonzero(np.triu(s0))
    if a.size == 0:
        return
    w1 = rng.dirichlet(np.ones(3), size=(a.size, 50))
    w2 = rng.dirichlet(np.ones(3), size=(a.size, 50))
    p1 = np.einsum("psk,pkc->psc", w1, el.points[a])
    p2 = np.einsum("psk,pkc->psc", w2, el.points[b])
    ok = force_closure_mask(p1, el.normals[a][:, None], p2, el.normals[b][:, None], theta)
    assert ok.all()
