"""MLflow for config sweeps: one run per point, and the stage runs of a point nested under it.

MLflow's tree of a sweep's invocation::

    sweep-<name>                      (the invocation's run, icrcage.tracking.start_parent_run)
    ├── <name>/<point>                (one per point: tags icrcage.sweep, icrcage.sweep.point,
    │   ├── learn cv ...               icrcage.sweep.<key>; params the point's values; metrics
    │   └── ...                        the summary's headline figures)
    └── mesh, icr, ...                (jobs several points share: tag icrcage.sweep.points)

The workflow's ``onstart`` (main process, before any job; workflow/rules/sweep_common.smk) calls
:func:`start_point_runs`: it opens the point runs under the invocation's run and writes
``results/sweeps/<name>/mlflow_runs.json`` — every point's run id and, for every stage folder of
the sweep, the points that use it — and ``$ICRCAGE_SWEEP_RUNS`` names that file for the jobs
(a Slurm job gets it through ``envvars``). A stage job's run (:func:`icrcage.tracking.stage_run`)
asks :func:`job_parent`: the stage folders on the job's command line (``results/sweeps/stages/
<stage>-<hash>``, where its inputs and outputs are) say which points need the job; when that is
one point, its run is the parent, else the invocation's run stays the parent. Reading one small
file per job is the whole cost; a plain run (no ``$ICRCAGE_SWEEP_RUNS``) never comes here. The
summary job (:func:`icrcage.sweep_summary.log_points`) logs the headline figures into the point
runs and closes them.
"""

from __future__ import annotations

import json
import os
import re
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path

from icrcage import sweep as sweeps
from icrcage import tracking
from icrcage.sweep_runs import RUNS_FILE, job_parent, job_points, read_runs

__all__ = ["RUNS_FILE", "job_parent", "job_points", "point_tags", "read_runs", "runs_file",
           "start_point_runs"]


def runs_file(plan: sweeps.Sweep, root: Path = Path(".")) -> Path:
    return root / plan.dir / RUNS_FILE


def point_tags(plan: sweeps.Sweep, point: sweeps.Point) -> dict[str, str]:
    """The tags of a point's run: the sweep, the point, one per swept key."""
    return {"icrcage.sweep": plan.name, "icrcage.sweep.point": point.name,
            **{f"icrcage.sweep.{k}": v for k, v in point.values.items()}}


def start_point_runs(plan: sweeps.Sweep, parent_id: str,
                     tracking_section: Mapping | None = None, root: Path = Path(".")) -> Path:
    """Open one run per point of ``plan`` under run ``parent_id`` (left RUNNING: the summary
    closes them) and write the sweep's runs file; returns its absolute path.

    The file: ``{"sweep", "parent", "points": {point: run id}, "folders": {"<stage>-<hash>":
    [points]}}``.
    """
    cfg = tracking.settings(tracking_section)
    c = tracking.client(cfg["uri"])
    experiment_id = tracking._retry(c.get_run, parent_id).info.experiment_id
    runs = {}
    for point in plan.points:
        tags = {"icrcage.stage": "sweep.point", "mlflow.parentRunId": parent_id,
                **tracking.process_tags(), **point_tags(plan, point)}
        run = tracking._retry(c.create_run, experiment_id, run_name=f"{plan.name}/{point.name}",
                              tags=tags)
        tracking.StageRun(c, run.info.run_id).log_params(point.values)
        runs[point.name] = run.info.run_id
    folders: dict[str, list[str]] = {}
    for point in plan.points:
        for folder in point.folders.values():
            folders.setdefault(Path(folder).name, []).append(point.name)
    path = runs_file(plan, root).resolve()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps({"sweep": plan.name, "parent": parent_id, "points": runs,
                               "folders": folders}, indent=1))
    os.replace(tmp, path)
    return path
