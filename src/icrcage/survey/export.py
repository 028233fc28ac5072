"""Rater files from the survey database: the label-file format of ``features.labels.files``.

``D_<rater>.csv`` (``object,i,j,label``, ``i < j``): one row per grasp the rater labelled; a grasp
the plan shows twice (a duplicate) gets the mean of the rater's answers. Skipped grasps are left
out. ``duplicates_D_<rater>.csv`` (``object,i,j,answers,labels,mean,spread``) keeps every answer
of the repeated grasps (``labels`` joined by ``;``, ``spread`` = max - min): the consistency table
of ``icrcage survey tables`` reads it. ``<rater>`` is the rater's name with every character other
than letters, digits, ``_ . -`` replaced by ``_`` (a dataset name is the file's stem); two raters
whose names give the same stem get their database id appended.

``pool=NAME`` writes one file ``NAME.csv`` instead, every rater's answers averaged per grasp: the
volunteer dataset D_V of the thesis pools its volunteers.
"""

from __future__ import annotations

import re
from pathlib import Path

from icrcage.errors import UserError

from .settings import DUPLICATES_PREFIX

KEYS = ["object", "i", "j"]


def rater_stem(name: str) -> str:
    """``D_<name>`` made of the characters a dataset name may hold."""
    slug = re.sub(r"[^A-Za-z0-9_.\-]+", "_", name).strip("._-") or "rater"
    return f"D_{slug}"


def _csv(frame) -> str:
    return frame.to_csv(index=False, lineterminator="\n")


def label_frame(answers):
    """``object,i,j,label``: the mean answer per grasp of ``answers`` (rows object, i, j, value)."""
    out = answers.groupby(KEYS, sort=True, as_index=False)["value"].mean()
    return out.rename(columns={"value": "label"})[[*KEYS, "label"]]


def duplicates_frame(answers):
    """The grasps answered more than once: object, i, j, answers, labels, mean, spread."""
    import pandas as pd

    grouped = answers.groupby(KEYS, sort=True)["value"]
    stats = grouped.agg(answers="size", mean="mean", low="min", high="max").reset_index()
    texts = grouped.agg(lambda v: ";".join(f"{x:g}" for x in v)).rename("labels").reset_index()
    stats = stats.merge(texts, on=KEYS)
    stats = stats[stats["answers"] > 1]
    stats["spread"] = stats["high"] - stats["low"]
    return pd.DataFrame(stats[[*KEYS, "answers", "labels", "mean", "spread"]])


def export(store, out_dir, pool: str | None = None) -> list[Path]:
    """Write the rater files of ``store`` (a :class:`~.store.Store`) under ``out_dir``."""
    from icrcage.mesh.io import atomic_write

    frame = store.answers_frame()
    frame = frame[~frame["skipped"].astype(bool)]
    if frame.empty:
        raise UserError(f"{store.label}: no answers yet, nothing to export")
    out_dir = Path(out_dir)
    if pool is not None:
        if not re.fullmatch(r"[A-Za-z0-9_.\-]+", pool):
            raise UserError(f"--pool {pool!r}: use letters, digits, '_', '.' or '-' (a dataset name)")
        path = out_dir / f"{pool}.csv"
        atomic_write(path, _csv(label_frame(frame)))
        return [path]
    written = []
    ids = frame["rater_id"].unique()
    stems = {rid: rater_stem(frame.loc[frame["rater_id"] == rid, "rater"].iloc[0]) for rid in ids}
    taken = list(stems.values())
    for rid in ids:
        stem = stems[rid] if taken.count(stems[rid]) == 1 else f"{stems[rid]}_{int(rid)}"
        mine = frame[frame["rater_id"] == rid]
        path = out_dir / f"{stem}.csv"
        atomic_write(path, _csv(label_frame(mine)))
        dup = out_dir / f"{DUPLICATES_PREFIX}{stem}.csv"
        atomic_write(dup, _csv(duplicates_frame(mine)))
        written += [path, dup]
    return written


def answer_counts(store) -> dict[str, int]:
    """rater name -> answers stored (skips included), for the CLI's summary line."""
    frame = store.answers_frame()
    return {str(k): int(v) for k, v in frame.groupby("rater").size().items()} if len(frame) else {}

