"""MLflow runs written as files by the jobs and logged later, many at once (``icrcage track``).

Opening an MLflow run costs a job seconds (importing mlflow, opening the SQLite store, the
run's calls: 4-7 s per ICR job, docs/benchmarks.md "ICR job start-up"); the workflow's timed ICR
jobs each reserve every core, so that time was the whole run's. Such a job writes its run as a
*record* instead, a small JSON file beside its outputs (``mlflow_run.json``, in the same
all-or-nothing set, :mod:`icrcage.outputs`), without importing MLflow, and one later job logs
every record at once::

    from icrcage.run_records import RECORD_FILE, make_record, record_text

    record = make_record("icr", params, metrics, artifacts=["summary.json"])  # in the job
    atomic_write(out / RECORD_FILE, record_text(record))

    icrcage track results/icr --index results/logs/report/icr_mlflow.json    # afterwards

A record holds the run as the job would have opened it (:func:`icrcage.tracking.stage_run`):
its run name, its parent run (resolved when the job ran: ``$ICRCAGE_PARENT_RUN_ID``, or in a
config sweep the run of the point the job serves), its tags (the stage, a sweep's, the Slurm job
id), params and metrics (flattened as MLflow takes them), its artifacts (names of files beside
the record), its start and end time and status. The run logged from it has all of these, and

* ``icrcage.record``: the record's id. Logging is idempotent: a record whose run is already in
  the store, FINISHED, is not logged again; a run that a logger left unfinished (it failed or was
  killed half-way) is deleted and logged anew. Loggers of one SQLite store take turns (a lock
  file beside it, ``<db>.records.lock``).
* ``icrcage.host``, ``icrcage.pid``, ``icrcage.pid_start``: the process that opened the run (the
  logger), what :func:`icrcage.tracking.mark_dead_runs` checks; ``icrcage.job.host`` and
  ``icrcage.job.pid`` name the job's own process.
* The run's start and end are the job's (its work started, its outputs written).

A job that fails writes no record (its outputs are all or nothing), so it has no run; the
invocation's run ends FAILED. A record written while tracking was off (``$ICRCAGE_TRACKING=0``,
``--no-track``) says so (``"track": false``) and is never logged.
"""

from __future__ import annotations

import json
import logging
import os
import time
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from icrcage import tracking
from icrcage.errors import UserError

#: A job's run record, beside its outputs.
RECORD_FILE = tracking.RECORD_FILE
#: The records' format (a record of another format is refused, one line).
FORMAT = tracking.RECORD_FORMAT
#: Tag of a run logged from a record: the record's id.
TAG_RECORD = "icrcage.record"
#: Tags of a run logged from a record: the host and pid of the job that wrote it.
TAG_JOB_HOST = "icrcage.job.host"
TAG_JOB_PID = "icrcage.job.pid"
#: Beside a SQLite store: the lock that makes its loggers take turns.
LOCK_SUFFIX = ".records.lock"

_KEYS = {"format": str, "id": str, "stage": str, "run_name": str, "track": bool, "tags": dict,
         "params": dict, "metrics": dict, "artifacts": list, "process": dict, "start_ms": int,
         "end_ms": int, "status": str}
#: what a stage run's record adds (optional: an ICR job's record has none of them)
_RECORDED_KEYS = ("metric_log", "artifact_files", "children")
_CHILD_KEYS = {k: kind for k, kind in _KEYS.items() if k not in ("format", "stage", "track")}
_log = logging.getLogger(__name__)

USAGE = "usage: icrcage track RECORD|DIR ... [--index FILE] [-q]"


# --------------------------------------------------------------------------------------------
# The job's side: standard library only


def make_record(
    stage: str,
    params: Mapping[str, Any] | None = None,
    metrics: Mapping[str, Any] | None = None,
    artifacts: Sequence[str] = (),
    run_name: str | None = None,
    tags: Mapping[str, Any] | None = None,
    start_s: float | None = None,
    track: bool = True,
) -> dict:
    """The record of one stage job's run, as :func:`icrcage.tracking.stage_run` would open it now.

    ``params`` and ``metrics`` as ``StageRun.log_params`` and ``log_metrics`` take them (nested
    dicts flattened to ``a.b``; non-finite and non-numeric metrics left out); ``artifacts``: file
    names relative to the record's folder; ``start_s``: when the job's work started (epoch
    seconds; default now). ``track=False``, or ``$ICRCAGE_TRACKING=0``: a record never logged.
    """
    record = tracking.new_record(stage, params, run_name, tags, start_s=start_s, track=track)
    record["metrics"] = {tracking.metric_name(k): v
                         for k, v in tracking._flatten_numbers(metrics or {}).items()}
    record["artifacts"] = [str(a) for a in artifacts]
    record["end_ms"] = int(1000 * time.time())
    return record


def record_text(record: Mapping[str, Any]) -> str:
    return json.dumps(record, indent=1) + "\n"


def read_record(path: str | os.PathLike) -> dict:
    """The record in file ``path``; a file that is not one is a UserError (one line)."""
    try:
        record = json.loads(Path(path).read_text())
    except OSError as exc:
        raise UserError(f"{path}: cannot read ({exc.strerror or exc})") from None
    except ValueError as exc:
        raise UserError(f"{path}: not a run record (not JSON: {exc})") from None
    if not isinstance(record, dict) or record.get("format") != FORMAT:
        found = record.get("format") if isinstance(record, dict) else None
        raise UserError(f"{path}: not a run record of format {FORMAT} (format {found!r})")
    for key, kind in _KEYS.items():
        if not isinstance(record.get(key), kind):
            raise UserError(f"{path}: run record without a valid {key!r}")
    if record.get("parent") is not None and not isinstance(record["parent"], str):
        raise UserError(f"{path}: run record without a valid 'parent'")
    _check_recorded(record, path)
    return record


def _check_recorded(record: dict, path, where: str = "run record") -> None:
    """The keys a stage run's record adds (:class:`icrcage.tracking.RecordedRun`): every entry
    of ``metric_log`` ``[name, value, step, time_ms]``, of ``artifact_files`` a ``path``, of
    ``children`` a record of the same keys (format, stage, parent and track aside). Records
    without them (an ICR job's of an earlier version) get them empty."""
    for key in _RECORDED_KEYS:
        record.setdefault(key, [])
        if not isinstance(record[key], list):
            raise UserError(f"{path}: {where} without a valid {key!r}")
    for entry in record["metric_log"]:
        if not (isinstance(entry, list) and len(entry) == 4 and isinstance(entry[0], str)
                and all(isinstance(x, (int, float)) for x in entry[1:])):
            raise UserError(f"{path}: {where} with a malformed metric_log entry {entry!r}")
    for entry in record["artifact_files"]:
        if not (isinstance(entry, dict) and isinstance(entry.get("path"), str)):
            raise UserError(f"{path}: {where} with a malformed artifact_files entry {entry!r}")
    for child in record["children"]:
        if not isinstance(child, dict):
            raise UserError(f"{path}: {where} with a malformed child {child!r}")
        for key, kind in _CHILD_KEYS.items():
            if not isinstance(child.get(key), kind):
                raise UserError(f"{path}: child run of {where} without a valid {key!r}")
        _check_recorded(child, path, "child run of a run record")


def find_records(paths: Iterable[str | os.PathLike]) -> list[Path]:
    """The record files named by ``paths``: a file as it is, a folder's records below it (sorted);
    a path that does not exist, or a folder without records, is a UserError."""
    found: list[Path] = []
    for p in map(Path, paths):
        if p.is_dir():
            inside = sorted(p.rglob(RECORD_FILE))
            if not inside:
                raise UserError(f"{p}: no run records ({RECORD_FILE}) in this folder")
            found += inside
        elif p.is_file():
            found.append(p)
        else:
            raise UserError(f"{p}: no such file or folder")
    return list(dict.fromkeys(found))


# --------------------------------------------------------------------------------------------
# The logger's side: MLflow


def log_records(records: Sequence[tuple[Mapping[str, Any], str | os.PathLike]],
                tracking_section: Mapping[str, Any] | None = None) -> list[dict]:
    """Log every ``(record, folder)`` (``folder`` holds its artifacts) as an MLflow run, once.

    Returns one dict per record, in order: ``id``, ``run_id`` (None where nothing is logged) and
    ``logged``: ``"new"`` (logged now), ``"found"`` (already in the store) or ``"off"`` (the
    record says not to track, or tracking is off: ``tracking.enabled``, ``$ICRCAGE_TRACKING``).
    Where the record's parent run is not in the store (another store, a database deleted since),
    the run nests under ``$ICRCAGE_PARENT_RUN_ID`` instead, or is a top-level run.
    """
    cfg = tracking.settings(tracking_section)
    out = [{"id": r["id"], "run_id": None, "logged": "off"} for r, _ in records]
    todo = [k for k, (r, _) in enumerate(records) if r["track"]]
    if not cfg["enabled"] or not todo:
        return out
    for k in todo:  # every artifact is there before anything is logged
        _check_artifacts(*records[k])
    c = tracking.client(cfg["uri"])
    with tracking._sqlite_lock(cfg["uri"], LOCK_SUFFIX):
        parents = _parents(c, {records[k][0]["parent"] for k in todo}, cfg)
        existing = _logged_runs(c, {e for _, e in parents.values()})
        for k in todo:
            record, folder = records[k]
            runs = existing.get(record["id"], [])
            done = [r for r in runs if r.info.status == record["status"]]
            if done:
                out[k].update(run_id=done[0].info.run_id, logged="found")
                continue
            # left unfinished by a logger that failed or was killed: the run and its children
            for run in runs + [r for child in _descendants(record)
                               for r in existing.get(child["id"], [])]:
                tracking._retry(c.delete_run, run.info.run_id)
            parent, experiment_id = parents[record["parent"]]
            out[k].update(run_id=_log_one(c, record, Path(folder), parent, experiment_id),
                          logged="new")
    return out


def _descendants(record: Mapping[str, Any]) -> list:
    """The child records of ``record``, theirs, and so on."""
    out = []
    for child in record.get("children", ()):
        out += [child, *_descendants(child)]
    return out


def _check_artifacts(record: Mapping[str, Any], folder: str | os.PathLike) -> None:
    """A UserError naming the first artifact of ``record`` (or of a child) that is missing."""
    for one in (record, *_descendants(record)):
        paths = [Path(folder) / name for name in one["artifacts"]]
        paths += [Path(folder) / a["path"] for a in one.get("artifact_files", ())]
        for path in paths:
            if not path.exists():
                raise UserError(f"{path}: artifact of run record {one['id']} is missing")


def _parents(c, ids: set, cfg: Mapping[str, Any]) -> dict:
    """record parent id (or None) -> (the parent to nest under or None, its experiment id)."""
    fallback = os.environ.get(tracking.ENV_PARENT) or None
    out: dict = {}
    for parent in sorted(ids, key=str):
        for candidate in (parent, fallback):
            if not candidate:
                continue
            try:
                out[parent] = (candidate, tracking._retry(c.get_run, candidate).info.experiment_id)
                break
            except Exception as exc:  # noqa: BLE001 - MLflow's "run not found"
                _log.warning("tracking: parent run %s not in the store (%s)", candidate,
                             str(exc).splitlines()[0] if str(exc) else type(exc).__name__)
        else:
            out[parent] = (None, tracking.ensure_experiment(c, cfg["experiment"], cfg["artifacts"]))
    return out


def _logged_runs(c, experiment_ids: set) -> dict[str, list]:
    """record id -> the runs of ``experiment_ids`` tagged with it (one search, paged)."""
    found: dict[str, list] = {}
    token = None
    while True:
        page = tracking._retry(c.search_runs, sorted(experiment_ids),
                               filter_string=f"tags.`{TAG_RECORD}` IS NOT NULL",
                               max_results=1000, page_token=token)
        for run in page:
            found.setdefault(run.data.tags[TAG_RECORD], []).append(run)
        token = page.token
        if not token:
            return found


def _log_one(c, record: Mapping[str, Any], folder: Path, parent: str | None,
             experiment_id: str) -> str:
    """Create the record's run, log its params, metrics and artifacts, end it; its id."""
    from mlflow.entities import Metric, Param

    process = record["process"]
    tags = {**record["tags"], **tracking.process_tags(), TAG_RECORD: record["id"],
            TAG_JOB_HOST: str(process.get(tracking.TAG_HOST, "")),
            TAG_JOB_PID: str(process.get(tracking.TAG_PID, ""))}
    if parent:
        tags["mlflow.parentRunId"] = parent
    run = tracking._retry(c.create_run, experiment_id, start_time=record["start_ms"],
                          tags=tags, run_name=record["run_name"])
    run_id = run.info.run_id
    status = "FAILED"
    try:
        params = [Param(k, str(v)) for k, v in record["params"].items()]
        metrics = [Metric(k, float(v), record["end_ms"], 0) for k, v in record["metrics"].items()]
        metrics += [Metric(k, float(v), int(t), int(step))
                    for k, v, step, t in record.get("metric_log", ())]
        while params or metrics:  # MLflow's limits: 100 params, 1000 entries per batch
            tracking._retry(c.log_batch, run_id, params=params[:100], metrics=metrics[:500])
            params, metrics = params[100:], metrics[500:]
        for name in record["artifacts"]:
            parent_dir = str(Path(name).parent)
            tracking._retry(c.log_artifact, run_id, str(folder / name),
                            None if parent_dir == "." else parent_dir)
        for a in record.get("artifact_files", ()):
            log = c.log_artifacts if a.get("folder") else c.log_artifact
            tracking._retry(log, run_id, str(folder / a["path"]), a.get("artifact_path"))
        for child in record.get("children", ()):  # before this run ends: a run found FINISHED
            _log_one(c, child, folder, run_id, experiment_id)  # has all its children
        status = record["status"]
    finally:
        tracking._retry(c.set_terminated, run_id, status, end_time=record["end_ms"])
    return run_id


def log_folder(folder: str | os.PathLike,
               tracking_section: Mapping[str, Any] | None = None) -> dict[str, int]:
    """Log every run record below ``folder`` (one folder per record: the stage runs of a
    workflow's jobs, ``$ICRCAGE_RUN_RECORDS``) and remove the folders of those logged.

    Called by the Snakefile's ``onsuccess`` and ``onerror`` in the main process, after the jobs
    (no job of the invocation still writes one). A record that cannot be logged (not a record,
    an artifact gone) is named in one warning and left where it is, for the next invocation; the
    others are logged. A folder without a record (its job was killed before its run ended) is
    removed. Returns the counts: ``new``, ``found`` (logged before), ``off`` (not tracked) and
    ``left``.
    """
    import shutil

    folder = Path(folder)
    files = sorted(folder.rglob(RECORD_FILE)) if folder.is_dir() else []
    counts = {"new": 0, "found": 0, "off": 0, "left": 0}
    # a folder without its record: a job killed before its run ended left only its artifacts
    for orphan in (p for p in (folder.iterdir() if folder.is_dir() else ())
                   if p.is_dir() and not (p / RECORD_FILE).exists()):
        shutil.rmtree(orphan, ignore_errors=True)
    good = []
    for f in files:
        try:
            record = read_record(f)
            _check_artifacts(record, f.parent)
        except UserError as exc:
            _log.warning("tracking: %s (left for the next invocation)", exc)
            counts["left"] += 1
            continue
        good.append((record, f))
    if not good:
        return counts
    start = time.monotonic()
    for (_, f), done in zip(good, log_records([(r, f.parent) for r, f in good],
                                              tracking_section)):
        counts[done["logged"]] += 1
        shutil.rmtree(f.parent, ignore_errors=True)
    _log.info("tracking: %d stage run(s) logged from their records in %.1f s (%d logged before, "
              "%d not tracked)", counts["new"], time.monotonic() - start, counts["found"],
              counts["off"])
    return counts


def log_now(record: Mapping[str, Any], folder: str | os.PathLike,
            tracking_section: Mapping[str, Any] | None = None) -> str | None:
    """Log one record at once (a job run by hand): its run id, None when nothing is logged."""
    return log_records([(record, folder)], tracking_section)[0]["run_id"]


# --------------------------------------------------------------------------------------------
# icrcage track


def main(argv: list[str] | None = None) -> int:
    """``icrcage track RECORD|DIR ... [--index FILE] [-q]``: log run records to MLflow, once.

    Every RECORD file (``mlflow_run.json``) given, and every one below each DIR, is logged as an
    MLflow run (:func:`log_records`; where the tracking goes: ``$MLFLOW_TRACKING_URI``, else
    config/tracking/default.yaml's). A record already logged is not logged again. ``--index FILE``
    writes what was done (record file, id, run id, new/found/off) as JSON. The workflow's rule
    ``icr_mlflow`` logs the ICR jobs' records this way.
    """
    from icrcage.cli import run_stage_cli

    return run_stage_cli(argv, (main.__doc__ or "").split("\n\n", 1)[1], "icrcage.run_records",
                         _main)


def _main(argv: list[str], log: logging.Logger) -> int:
    paths, index = [], None
    args = iter(argv)
    for arg in args:
        if arg == "--index":
            index = next(args, None)
            if not index:
                raise UserError(f"--index: no FILE given ({USAGE.removeprefix('usage: ')})")
        elif arg in ("-q", "--quiet"):
            log.setLevel(logging.WARNING)
        elif arg.startswith("-"):
            raise UserError(f"unknown option {arg!r} ({USAGE.removeprefix('usage: ')})")
        else:
            paths.append(arg)
    if not paths:
        raise UserError(f"no RECORD or DIR given ({USAGE.removeprefix('usage: ')})")
    files = find_records(paths)
    records = [(read_record(f), f.parent) for f in files]
    start = time.monotonic()
    done = log_records(records)
    counts = {k: sum(d["logged"] == k for d in done) for k in ("new", "found", "off")}
    log.info("%d run record(s): %d logged, %d already logged, %d not tracked (%.1f s)",
             len(done), counts["new"], counts["found"], counts["off"], time.monotonic() - start)
    if index:
        from icrcage.outputs import atomic_write

        rows = [{"record": str(f), **d} for f, d in zip(files, done)]
        atomic_write(index, json.dumps({"records": rows, **counts}, indent=1) + "\n")
    return 0
