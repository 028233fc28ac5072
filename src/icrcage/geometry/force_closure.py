"""Two-finger force closure between contact points: the double-cone test of the thesis's Appendix A.

Two soft-finger contacts ``(p_x, n_x)`` and ``(p_y, n_y)`` are in force closure when the segment
joining them lies strictly inside both friction cones, or strictly inside both inverse cones::

    ((p_y - p_x) . n_x)^2 > cos^2(theta) |p_y - p_x|^2
    ((p_x - p_y) . n_y)^2 > cos^2(theta) |p_y - p_x|^2
    ((p_y - p_x) . n_x) * ((p_x - p_y) . n_y) > 0

The inequalities are strict, so a contact on a cone's boundary is not in force closure.

This module is the vectorized numpy form, for features and tests. The ICR back-ends evaluate the
same expression, in the same order of operations, inside compiled kernels
(:mod:`icrcage.icr._kernels`), so the two agree bit for bit.
"""

from __future__ import annotations

import math

import numpy as np


def cos2_of(theta_deg: float) -> float:
    """The squared cosine of a friction-cone half-angle, computed once for every back-end.

    Parameters
    ----------
    theta_deg : float
      Half-angle of the friction cone in degrees, in (0, 90).

    Returns
    -------
    cos2 : float
      ``cos(theta)**2`` as float64.
    """
    if not (0.0 < float(theta_deg) < 90.0):
        raise ValueError(f"friction half-angle must lie in (0, 90) degrees, got {theta_deg}")
    c = math.cos(math.radians(float(theta_deg)))
    return c * c


def force_closure_mask(
    p_x: np.ndarray, n_x: np.ndarray, p_y: np.ndarray, n_y: np.ndarray, theta_deg: float
) -> np.ndarray:
    """Which pairs of contacts are in two-finger force closure.

    Parameters
    ----------
    p_x, n_x : (..., d) float
      First contact points and their unit normals (d = 2 or 3).
    p_y, n_y : (..., d) float
      Second contact points and normals; broadcast against the first.
    theta_deg : float
      Friction-cone half-angle in degrees.

    Returns
    -------
    mask : (...) bool
      True where the pair is in force closure (strict inequalities).
    """
    cos2 = cos2_of(theta_deg)
    p_x, n_x, p_y, n_y = (np.asarray(a, dtype=np.float64) for a in (p_x, n_x, p_y, n_y))
    d = p_y - p_x
    e = p_x - p_y
    # Sums run over the last axis left to right, as the compiled kernels do, so that borderline
    # pairs are decided identically.
    a = _dot_last(d, n_x)
    b = _dot_last(e, n_y)
    l2 = _dot_last(d, d)
    return (a * a > cos2 * l2) & (b * b > cos2 * l2) & (a * b > 0.0)


def _dot_last(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Sum of ``u * v`` over the last axis, accumulated strictly left to right."""
    u, v = np.broadcast_arrays(u, v)
    acc = np.zeros(u.shape[:-1], dtype=np.float64)
    for c in range(u.shape[-1]):
        acc = acc + u[..., c] * v[..., c]
    return acc
