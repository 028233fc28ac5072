"""The partial-cage score of a grasp, in [0, 1], from its escape statistics (thesis §3.1.2, [51]).

[51] samples escape paths and scores a partial cage from "the number of escape paths and some
properties of the paths, e.g. length and curvature", aggregated. Here five components, each in
[0, 1] and larger for a better cage, are averaged with the weights of ``cage.score.weights``:

* ``q_plan``    = 1 - (queries that found an escape within budget) / K;
* ``q_length``  = L / (L + R_O): L the mean length of the found escape paths (mean finger travel,
  after shortcutting), R_O the object's radius; 1 when no query escaped;
* ``q_turning`` = T / (T + pi): T the mean total turning of those paths; 1 when none escaped;
* ``q_hold``    = 1 - (physics trials that escaped) / M;
* ``q_time``    = mean over trials of (steps to escape) / (max_steps + 1), a trial that did not
  escape counting max_steps + 1.

A grasp whose start state is not valid (a finger overlaps O at s0) gets NaN everywhere.
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from icrcage.errors import UserError

#: The components, in the order of ``cage.score.weights``.
COMPONENTS = ("plan", "length", "turning", "hold", "time")


def check_weights(weights) -> dict[str, float]:
    """The weights as floats; UserError for a missing, unknown or negative weight or a zero sum."""
    if not isinstance(weights, dict):
        raise UserError(f"cage.score.weights={weights!r}: expected a mapping {list(COMPONENTS)} "
                        "-> weight")
    unknown = sorted(set(weights) - set(COMPONENTS))
    if unknown:
        raise UserError(f"cage.score.weights: unknown component(s) {unknown} (choose from: "
                        f"{', '.join(COMPONENTS)})")
    out = {}
    for name in COMPONENTS:
        w = weights.get(name, 0.0)
        if isinstance(w, bool) or not isinstance(w, (int, float)) or not math.isfinite(w) or w < 0:
            raise UserError(f"cage.score.weights.{name}={w!r}: must be a number >= 0")
        out[name] = float(w)
    if sum(out.values()) <= 0:
        raise UserError("cage.score.weights: the weights sum to 0")
    return out


def components(plan_found: np.ndarray, path_length: np.ndarray, path_turning: np.ndarray,
               phys_steps: np.ndarray, max_steps: int, radius: float) -> dict[str, np.ndarray]:
    """The five components for n grasps.

    Parameters
    ----------
    plan_found : (n, K) bool
    path_length, path_turning : (n, K) float64, NaN where a query found nothing
    phys_steps : (n, M) int64, ``max_steps + 1`` where a trial did not escape
    max_steps : int
    radius : float, the object's radius R_O

    Returns
    -------
    dict name -> (n,) float64
    """
    found = np.asarray(plan_found, dtype=bool)
    any_found = found.any(axis=1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # no escape found: the mean is NaN
        mean_len = np.nanmean(np.where(found, path_length, np.nan), axis=1) if found.size else \
            np.full(len(found), np.nan)
        mean_turn = np.nanmean(np.where(found, path_turning, np.nan), axis=1) if found.size else \
            np.full(len(found), np.nan)
    steps = np.asarray(phys_steps, dtype=np.float64)
    cap = float(max_steps) + 1.0
    return {
        "plan": 1.0 - found.mean(axis=1),
        "length": np.where(any_found, mean_len / (mean_len + radius), 1.0),
        "turning": np.where(any_found, mean_turn / (mean_turn + math.pi), 1.0),
        "hold": 1.0 - (steps <= max_steps).mean(axis=1),
        "time": np.minimum(steps, cap).mean(axis=1) / cap,
    }


def partial_cage_score(comps: dict[str, np.ndarray], weights: dict[str, float]) -> np.ndarray:
    """(n,) float64 weighted mean of the components (weights from :func:`check_weights`)."""
    total = sum(weights.values())
    return sum(weights[k] * np.asarray(comps[k], dtype=np.float64) for k in COMPONENTS) / total
