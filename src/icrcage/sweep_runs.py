"""A config sweep's runs file, as a stage job reads it: which MLflow run its own run nests under.

The workflow's start writes the file (:func:`icrcage.sweep_tracking.start_point_runs`) and
``$ICRCAGE_SWEEP_RUNS`` names it for the jobs; :func:`icrcage.tracking.stage_run` asks
:func:`job_parent`. This side needs nothing of MLflow or the sweep planner (standard library only),
so the tracking module can use it without importing them back.
"""

from __future__ import annotations

import json
import os
import re
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path

#: Environment variable naming the runs file of the sweep a job belongs to.
ENV_SWEEP_RUNS = "ICRCAGE_SWEEP_RUNS"
#: The file of a sweep's run ids (under its folder).
RUNS_FILE = "mlflow_runs.json"
#: Where a sweep's stage folders live (``<STAGES_DIR>/<stage>-<hash>``).
STAGES_DIR = "results/sweeps/stages"
#: A stage folder on a job's command line.
_FOLDER = re.compile(rf"{re.escape(STAGES_DIR)}/([A-Za-z_]+-[0-9a-f]{{10}})")


def read_runs(path: str | os.PathLike | None = None) -> dict | None:
    """The runs file named by ``path`` or ``$ICRCAGE_SWEEP_RUNS`` (None: no sweep, or no file)."""
    path = path or os.environ.get(ENV_SWEEP_RUNS)
    if not path:
        return None
    try:
        return json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return None


def job_points(runs: Mapping, argv: Sequence[str]) -> list[str]:
    """The points that need a job: those using every stage folder on its command line (its
    inputs' and outputs' folders); every point when it names none."""
    folders = [f for f in dict.fromkeys(_FOLDER.findall(" ".join(argv))) if f in runs["folders"]]
    points = list(runs["points"])
    for folder in folders:
        points = [p for p in points if p in runs["folders"][folder]]
    return points


def job_parent(default: str | None, argv: Sequence[str] | None = None) -> tuple[str | None, dict]:
    """The run a stage job's run nests under, and its tags: the run of the one point that needs
    the job, else ``default`` (the invocation's run) with tag ``icrcage.sweep.points`` naming
    the points that share the job. (The point runs alone carry ``icrcage.sweep.point``.)"""
    runs = read_runs()
    if runs is None:
        return default, {}
    points = job_points(runs, sys.argv if argv is None else argv)
    if len(points) == 1:
        return runs["points"][points[0]], {}
    return default, {"icrcage.sweep.points": ",".join(points)}
