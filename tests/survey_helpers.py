"""Small survey inputs for the survey tests: object files and plans without a workflow run.

``objects_dir(folder)`` writes ``<object>.json`` for a few known objects as the feature stage does
(:func:`icrcage.grasp2d.stage.object_json`, 100 contacts, so rater files made on them are valid
label files for the quick and the paper experiment); ``small_plan(kind, per_object)`` is a seeded
plan over those objects with one duplicate per object for the expert kind.
"""

import json
from pathlib import Path

import numpy as np
import pandas as pd

OBJECTS = ("square", "circle")


def objects_dir(folder: Path) -> Path:
    from icrcage.grasp2d.contacts import contact_points
    from icrcage.grasp2d.objects import load_known
    from icrcage.grasp2d.stage import object_json

    folder.mkdir(parents=True, exist_ok=True)
    for obj in load_known(list(OBJECTS)):
        c = contact_points(obj.vertices, 100, 0.5, obj.name)
        (folder / f"{obj.name}.json").write_text(json.dumps(object_json(obj, c)))
    return folder


def small_plan(kind: str = "expert", per_object: int = 4, seed: int = 0) -> pd.DataFrame:
    """``per_object`` distinct grasps per object (+1 duplicate each for an expert plan)."""
    rng = np.random.default_rng(seed)
    rows = []
    for name in OBJECTS:
        pairs = set()
        while len(pairs) < per_object:
            i, j = sorted(int(v) for v in rng.choice(100, size=2, replace=False))
            pairs.add((i, j))
        first = len(rows)
        rows += [{"object": name, "i": i, "j": j, "group": "middle" if kind == "expert"
                  else "force_closure", "duplicate_of": -1} for i, j in sorted(pairs)]
        if kind == "expert":
            rows.append({**rows[first], "duplicate_of": first})
    plan = pd.DataFrame(rows)
    plan["position"] = np.arange(len(plan), dtype=np.int64)
    return plan.astype({"i": np.int64, "j": np.int64, "duplicate_of": np.int64})
