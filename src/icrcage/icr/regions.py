"""The sets behind one ICR: its two contact regions (adjacency sets) and their stable sets.

Figure 8 of the thesis draws them: the regions ``A_i^h`` and ``A_j^h`` lie inside each other's stable
sets ``S_j^h`` and ``S_i^h``. They are recomputed here for one pair only, from S^0 rows of the
regions' members, with the same predicate as the engine.
"""

from __future__ import annotations

import numpy as np

from ..geometry.force_closure import cos2_of
from .elements import Elements


def adjacency_ball(elements: Elements, centre: int, h: int) -> np.ndarray:
    """Elements within adjacency distance ``h`` of ``centre``.

    Returns
    -------
    ball : (n,) bool
    """
    ball = np.zeros(elements.n, dtype=bool)
    ball[centre] = True
    frontier = np.array([centre], dtype=np.int64)
    for _ in range(h):
        if frontier.size == 0:
            break
        starts, stops = elements.indptr[frontier], elements.indptr[frontier + 1]
        reached = np.concatenate([elements.indices[a:b] for a, b in zip(starts, stops)])
        reached = np.unique(reached[~ball[reached]])
        ball[reached] = True
        frontier = reached
    return ball


def stable_set(elements: Elements, region: np.ndarray, theta_deg: float,
               max_opening: float | None = None) -> np.ndarray:
    """Elements that form an ICR with every element of ``region`` (the intersection of S^0 rows).

    Parameters
    ----------
    region : (n,) bool
    theta_deg : float
    max_opening : float, optional
      The hand's opening (see :func:`icrcage.icr.run_icr`); None: no limit.

    Returns
    -------
    stable : (n,) bool
    """
    from . import _kernels
    from .engine import check_max_opening, opening_limit2

    rows = np.flatnonzero(region).astype(np.int64)
    max2 = opening_limit2(check_max_opening(max_opening))
    s0 = _kernels.s0_rows(elements.points, elements.normals, elements.degenerate, rows,
                          cos2_of(theta_deg), elements.centres, max2)
    return s0.all(axis=0)


def icr_regions(elements: Elements, theta_deg: float, h: int, i: int, j: int,
                max_opening: float | None = None) -> dict:
    """The two regions of the ICR (i, j, h) and their stable sets, as (n,) bool masks
    (``max_opening``: the hand's opening the run had, None for none).

    Returns
    -------
    masks : dict
      ``region_1`` = A_i^h, ``region_2`` = A_j^h, ``stable_1`` = S_i^h (holds region_2),
      ``stable_2`` = S_j^h (holds region_1).
    """
    region_1 = adjacency_ball(elements, i, h)
    region_2 = adjacency_ball(elements, j, h)
    return {
        "region_1": region_1,
        "region_2": region_2,
        "stable_1": stable_set(elements, region_1, theta_deg, max_opening),
        "stable_2": stable_set(elements, region_2, theta_deg, max_opening),
    }
