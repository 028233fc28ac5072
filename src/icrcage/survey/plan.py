"""The survey plan: which grasps a survey asks about (thesis §4.3), seeded.

**Expert survey** (survey 2, D_a D_b D_c): per object, the grasps are grouped by the quality the
network trained on D_S predicts for them (``survey.predictions``): *high* above
``groups.high.above`` (0.8), *low* below ``groups.low.below`` (0.2), *middle* otherwise. Drawn
without replacement: ``high.count`` (20) high, ``low.count`` (20) low and ``middle.count`` (51)
middle grasps; then ``duplicates_per_group`` (3) of the drawn grasps of each group are asked a
second time, to measure each rater's consistency: 100 per object. An object with too few grasps
in a group gets the shortfall from the middle group, then from the other groups (logged), so that
every object has ``per_object`` grasps.

**Volunteer survey** (survey 1, D_V): per object, ``per_object`` grasps drawn at random among its
force-closure grasps (the strict two-finger test of Appendix A at ``features.theta_deg``), group
``force_closure``, no duplicates.

The plan (:data:`COLUMNS`): ``position`` is the grasp's id in the survey (0 … N-1, the plan's row),
``duplicate_of`` the position of the grasp it repeats (-1 for a first showing). Every random
choice comes from ``numpy.random.default_rng(survey.seed)``.
"""

from __future__ import annotations

import logging

import numpy as np

from icrcage.errors import UserError

from .settings import check_section

log = logging.getLogger("icrcage.survey")

COLUMNS = ("object", "i", "j", "group", "duplicate_of", "position")
GROUPS = ("high", "low", "middle")


def expert_groups(prediction: np.ndarray, high: float, low: float) -> np.ndarray:
    """(m,) object array of ``"high"``, ``"low"`` or ``"middle"`` for (m,) float predictions."""
    return np.where(prediction > high, "high", np.where(prediction < low, "low", "middle")).astype(object)


def _draw_expert(rng, groups: np.ndarray, wanted: dict[str, int], name: str) -> np.ndarray:
    """Rows (into ``groups``) drawn for one object: ``wanted[g]`` of each group, shortfalls
    taken from the middle, then from the others."""
    pools = {g: rng.permutation(np.flatnonzero(groups == g)) for g in GROUPS}
    take = {g: min(wanted[g], len(pools[g])) for g in GROUPS}
    short = sum(wanted.values()) - sum(take.values())
    for g in ("middle", "high", "low"):
        extra = min(short, len(pools[g]) - take[g])
        take[g] += extra
        short -= extra
    if short:
        raise UserError(f"survey plan: object {name!r} has only {len(groups)} rated grasps, "
                        f"{sum(wanted.values())} wanted")
    if take != wanted:
        log.warning("survey plan: %s: groups %s instead of %s (too few grasps in a group)", name,
                    take, wanted)
    return np.concatenate([pools[g][:take[g]] for g in GROUPS])


def expert_plan(frame, section: dict):
    """The expert plan from ``frame`` (object, i, j, prediction: the candidate grasps).

    Returns a DataFrame with :data:`COLUMNS`.
    """
    import pandas as pd

    s = check_section(section)
    g = s["groups"]
    rng = np.random.default_rng(s["seed"])
    wanted = {k: int(g[k]["count"]) for k in GROUPS}
    dup = int(g["duplicates_per_group"])
    parts = []
    for name in _objects(frame, s):
        sub = frame[frame["object"] == name]
        pred = sub["prediction"].to_numpy(dtype=np.float64)
        sub, pred = sub[np.isfinite(pred)], pred[np.isfinite(pred)]
        groups = expert_groups(pred, g["high"]["above"], g["low"]["below"])
        rows = _draw_expert(rng, groups, wanted, name)
        first = pd.DataFrame({"object": name, "i": sub["i"].to_numpy()[rows],
                              "j": sub["j"].to_numpy()[rows], "group": groups[rows]})
        first["duplicate_of"] = -1
        # duplicates: dup of each group's drawn grasps (fewer where a group has fewer), the
        # shortfall from the grasps not yet repeated
        picks = [rng.permutation(np.flatnonzero(first["group"].to_numpy() == k))[:dup] for k in GROUPS]
        chosen = np.concatenate(picks).astype(np.int64)
        rest = np.setdiff1d(np.arange(len(first)), chosen)
        chosen = np.concatenate([chosen, rng.permutation(rest)[:3 * dup - len(chosen)]])
        again = first.iloc[chosen].copy()
        again["duplicate_of"] = chosen  # a row of `first`; shifted to plan positions below
        parts.append((first, again))
    return _assemble(parts)


def volunteer_plan(frame, section: dict, theta_deg: float):
    """The volunteer plan: ``per_object`` random force-closure grasps per object of ``frame``
    (the feature table's rows: object, i, j, pa_x … nb_y)."""
    import pandas as pd

    from icrcage.geometry.force_closure import force_closure_mask

    s = check_section(section)
    rng = np.random.default_rng(s["seed"])
    parts = []
    for name in _objects(frame, s):
        sub = frame[frame["object"] == name]
        xy = {c: sub[[f"{c}_x", f"{c}_y"]].to_numpy(dtype=np.float64) for c in ("pa", "na", "pb", "nb")}
        fc = np.flatnonzero(force_closure_mask(xy["pa"], xy["na"], xy["pb"], xy["nb"], theta_deg))
        if len(fc) < s["per_object"]:
            raise UserError(f"survey plan: object {name!r} has {len(fc)} force-closure grasps, "
                            f"survey.per_object={s['per_object']} wanted")
        rows = rng.choice(fc, size=s["per_object"], replace=False)
        first = pd.DataFrame({"object": name, "i": sub["i"].to_numpy()[rows],
                              "j": sub["j"].to_numpy()[rows], "group": "force_closure",
                              "duplicate_of": -1})
        parts.append((first, first.iloc[:0].copy()))
    return _assemble(parts)


def _objects(frame, s: dict) -> list[str]:
    known = list(dict.fromkeys(frame.loc[frame["kind"] == "known", "object"])) if "kind" in frame \
        else list(dict.fromkeys(frame["object"]))
    wanted = s["objects"] if s["objects"] is not None else known
    present = set(frame["object"])
    missing = [o for o in wanted if o not in present]
    if missing:
        raise UserError(f"survey.objects: {', '.join(missing)} not in the feature table "
                        f"({', '.join(known)})")
    return list(wanted)


def _assemble(parts):
    """One plan from per-object (first showings, duplicates): positions 0..N-1, object by
    object, each object's first showings then its duplicates (``duplicate_of`` -> positions)."""
    import pandas as pd

    frames, start = [], 0
    for first, again in parts:
        again = again.copy()
        again["duplicate_of"] = again["duplicate_of"].to_numpy(dtype=np.int64) + start
        block = pd.concat([first, again], ignore_index=True)
        block["position"] = np.arange(start, start + len(block), dtype=np.int64)
        start += len(block)
        frames.append(block)
    plan = pd.concat(frames, ignore_index=True)
    plan = plan.astype({"i": np.int64, "j": np.int64, "duplicate_of": np.int64})
    plan["group"] = plan["group"].astype(str)
    return plan[list(COLUMNS)]


def read_plan(path):
    """The plan parquet, checked (columns, positions 0..N-1); UserError otherwise."""
    import pandas as pd
    from pathlib import Path

    path = Path(path)
    if not path.is_file():
        raise UserError(f"{path}: no survey plan (run `icrcage survey plan` first)")
    try:
        plan = pd.read_parquet(path)
    except Exception as exc:  # pyarrow's many error types: one line
        raise UserError(f"{path}: cannot read the survey plan ({type(exc).__name__}: {exc})") from None
    missing = [c for c in COLUMNS if c not in plan.columns]
    if missing:
        raise UserError(f"{path}: not a survey plan (missing columns {', '.join(missing)})")
    if len(plan) == 0 or not np.array_equal(plan["position"].to_numpy(), np.arange(len(plan))):
        raise UserError(f"{path}: a survey plan's positions must be 0 .. N-1 in order")
    return plan


def run_plan(section: dict, features: dict, table_path, predictions_path=None, out=None,
             tracking: dict | None = None):
    """Build the plan of ``section`` from the feature table (and, for an expert survey, the
    predictions parquet of ``survey.predictions``) and write it; returns its path."""
    import io
    from pathlib import Path

    import pandas as pd

    from icrcage.learn.datasets import read_table
    from icrcage.mesh.io import atomic_write
    from icrcage.tracking import stage_run

    from .settings import plan_path

    s = check_section(section)
    out = Path(out) if out else plan_path(s)
    table = read_table(table_path)
    with stage_run("survey", params=s, tracking=tracking, run_name=f"survey plan {s['name']}",
                   tags={"icrcage.survey.step": "plan"}) as run:
        if s["kind"] == "expert":
            if predictions_path is None or not Path(predictions_path).is_file():
                raise UserError(f"{predictions_path}: no predictions of {s['predictions']} for the "
                                "expert plan (run `icrcage learn predict --dataset "
                                f"{s['predictions']}` first)")
            pred = pd.read_parquet(predictions_path, columns=["object", "i", "j", "prediction"])
            frame = table[["object", "kind", "i", "j"]].merge(pred, on=["object", "i", "j"],
                                                             how="left")
            plan = expert_plan(frame, s)
        else:
            plan = volunteer_plan(table, s, float(features.get("theta_deg", 20.0)))
        buf = io.BytesIO()
        plan.to_parquet(buf, index=False)
        atomic_write(out, buf.getvalue())
        run.log_artifact(out, "survey")
        counts = plan.groupby("group").size().to_dict()
        run.log_metrics({"grasps": len(plan), "objects": int(plan["object"].nunique()),
                         **{f"group.{k}": int(v) for k, v in counts.items()}})
        log.info("survey plan: %s, %d grasps on %d objects %s -> %s", s["kind"], len(plan),
                 plan["object"].nunique(), counts, out)
    return out
