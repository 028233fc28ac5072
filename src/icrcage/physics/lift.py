"""The lift of a pinch grasp in closed form: two soft-finger contacts hold the weight.

See docs/physics.md.

The object lies in the plane; lifting it, its weight ``W = m g`` acts out of the plane at the
centre of mass ``c`` and must be carried by friction at the two contacts. The fingers squeeze with
``F`` along the contact line ``l = (c_b - c_a) / L`` (``L = |c_b - c_a|``), so at contact ``k``
with outward normal ``n_k``:

* normal force ``N_k = F |l . n_k|`` and in-plane tangential force ``t_k = F |l x n_k|``;
* out-of-plane force from the balance of forces and of moments about the in-plane axis normal
  to ``l``: ``z_a = W (L - s) / L``, ``z_b = W s / L``, ``s = (c - c_a) . l``;
* the moment of the weight about the contact line, ``W d`` (``d`` the distance of ``c`` from the
  line), is carried by torsional friction about the contact normals (soft fingers: a contact patch
  of radius ``a``, torsional arm ``e = 2a/3`` for uniform pressure), the share along ``l`` of each.

Soft-finger limit surface at each contact (elliptic): ``(t_k^2 + z_k^2) / (mu N_k)^2 +
tau_k^2 / (mu e N_k)^2 <= 1``. The torsion split between the contacts is free, so the grasp holds
when both contacts carry their forces (``t_k^2 + z_k^2 <= (mu N_k)^2``) and

    sum_k |n_k . l| mu e N_k sqrt(1 - (t_k^2 + z_k^2) / (mu N_k)^2)  >=  W d.
"""

from __future__ import annotations

import numpy as np


def lift_holds(ca: np.ndarray, cb: np.ndarray, na: np.ndarray, nb: np.ndarray,
               centre: np.ndarray, weight: float, force: float, mu: float,
               torsion_arm: float) -> tuple[np.ndarray, np.ndarray]:
    """Whether each pinch grasp holds its object's weight when lifted (module docs).

    Parameters
    ----------
    ca, cb : (m, 2) float64, the contact points (object frame)
    na, nb : (m, 2) float64, the object's outward unit normals there
    centre : (2,) or (m, 2) float64, the centre of mass
    weight : float, W = m g (N)
    force : float, the squeeze force F (N)
    mu : float, Coulomb friction coefficient
    torsion_arm : float, e = 2/3 of the contact patch radius (object units)

    Returns
    -------
    holds : (m,) bool
    margin : (m,) float64, torsion capacity along the line minus W d (N x object unit);
      -inf where a contact cannot even carry its forces
    """
    ca, cb = np.atleast_2d(ca), np.atleast_2d(cb)
    na, nb = np.atleast_2d(na), np.atleast_2d(nb)
    axis = cb - ca
    length = np.hypot(axis[:, 0], axis[:, 1])
    with np.errstate(invalid="ignore", divide="ignore"):
        line = axis / length[:, None]
        rel = np.asarray(centre, dtype=np.float64) - ca
        s = (rel * line).sum(axis=1)
        z = np.stack([weight * (length - s) / length, weight * s / length], axis=1)  # (m, 2)
    d = np.abs(line[:, 0] * rel[:, 1] - line[:, 1] * rel[:, 0])
    capacity = np.zeros(len(ca))
    ok = length > 0
    for k, n in enumerate((na, nb)):
        cos = np.abs((line * n).sum(axis=1))
        normal = force * cos
        tangential = force * np.sqrt(np.clip(1.0 - cos * cos, 0.0, None))
        with np.errstate(invalid="ignore", divide="ignore"):
            load = (tangential ** 2 + z[:, k] ** 2) / (mu * normal) ** 2
        ok &= (normal > 0) & (load <= 1.0)
        torsion = mu * torsion_arm * normal * np.sqrt(np.clip(1.0 - load, 0.0, None))
        capacity += cos * np.where(np.isfinite(torsion), torsion, 0.0)
    margin = np.where(ok, capacity - weight * d, -np.inf)
    return ok & (margin >= 0.0), margin
