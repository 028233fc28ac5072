"""Seeds per grasp (issue 16, item 4): a grasp's escape statistics and score depend on
(cage.seed, object, i, j) only, not on the other grasps of its job nor on their order.

The grasps of a sampled job (``cage.grasps=30``) are evaluated again inside a larger job that
holds them at other positions (interleaved with other grasps, in reverse order): every column of
their rows must be equal bit for bit. A process-wide OMPL seed (the stage before this change)
fails it: the planners' generators then continue one sequence across the grasps of a job.
"""

import numpy as np
import pandas as pd
import pytest

from icrcage.cage.stage import compute_object, grasp_selection
from icrcage.grasp2d.contacts import grasp_pairs

FAST = {"planning": {"queries": 2, "budget": 150}, "physics": {"trials": 4, "max_steps": 200}}


def _section(planner: str, grasps=None) -> dict:
    return {**FAST, "planning": {**FAST["planning"], "planner": planner}, "grasps": grasps,
            "figures": {"enabled": False}}


@pytest.mark.parametrize("name,planner", [("square", "RRT"), ("hConcaveSmall", "RRT"),
                                          ("hConcaveSmall", "PRM")])
def test_a_grasp_scores_the_same_in_any_job(name, planner):
    sampled, _ = compute_object(_section(planner, 30), name, progress=False)
    si, sj = grasp_selection(100, 30, 0, name)
    assert np.array_equal(sampled["i"], si) and np.array_equal(sampled["j"], sj)
    # a larger job: 30 other grasps interleaved with the sampled ones, the whole in reverse order
    ai, aj = grasp_pairs(100)
    chosen = set(zip(si.tolist(), sj.tolist()))
    others = [k for k in range(0, len(ai), 97) if (int(ai[k]), int(aj[k])) not in chosen][:30]
    bi = np.ravel(np.column_stack([si, ai[others]]))[::-1].astype(np.int64)
    bj = np.ravel(np.column_stack([sj, aj[others]]))[::-1].astype(np.int64)
    big, _ = compute_object(_section(planner), name, grasps=(bi, bj), progress=False)
    assert len(big) == 60
    again = big.set_index(["i", "j"]).loc[list(zip(si, sj))].reset_index()
    pd.testing.assert_frame_equal(sampled.reset_index(drop=True), again[sampled.columns],
                                  check_exact=True)
    # the grasps escape in some queries and not in others: the comparison has content
    assert sampled["plan_escapes"].nunique() > 1 or sampled["phys_escapes"].nunique() > 1


def test_the_seed_still_matters():
    a, _ = compute_object(_section("RRT", 10), "hConcaveSmall", progress=False)
    b, _ = compute_object({**_section("RRT", None), "seed": 1}, "hConcaveSmall",
                          grasps=(a["i"].to_numpy(np.int64), a["j"].to_numpy(np.int64)),
                          progress=False)
    assert not a["plan_iterations_mean"].equals(b["plan_iterations_mean"])
