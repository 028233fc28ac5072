"""MLflow tracking of the pipeline: one parent run per pipeline invocation, one run per stage job.

Every stage CLI wraps its work in :func:`stage_run`::

    from icrcage.tracking import stage_run

    with stage_run("mesh", params=section, tracking=cfg["tracking"]) as run:
        ...
        run.log_metrics({"faces": 2000})
        run.log_artifact("results/meshes/banana.ply")

Where the run goes:

* the tracking URI is ``$MLFLOW_TRACKING_URI`` when set, else ``tracking.uri`` of the config
  (default ``sqlite:///results/mlflow.db``); a relative SQLite path is made absolute and given a
  busy timeout (``?timeout=60``), so concurrent jobs wait for the database lock instead of failing
  with "database is locked";
* when ``$ICRCAGE_PARENT_RUN_ID`` is set (the Snakefile sets it for its jobs) the stage run is nested
  under that run, in its experiment; otherwise it is a top-level run of experiment
  ``tracking.experiment`` (created with its artifacts under ``tracking.artifacts``);
  in a config sweep (``$ICRCAGE_SWEEP_RUNS``) a job that one point alone needs nests under that
  point's run instead (:mod:`icrcage.sweep_tracking`);
* ``$ICRCAGE_TRACKING=0`` (or ``tracking.enabled: false``) turns tracking off: the run object then
  logs nothing.

The Snakefile creates the database, the experiment and the parent run once, in the main process,
before any job starts (:func:`start_parent_run`), and closes the parent run with
:func:`end_parent_run`. MLflow is imported only when a run is opened. A workflow's jobs do not
open theirs: with ``$ICRCAGE_RUN_RECORDS`` set (the Snakefile sets it), :func:`stage_run` and
:func:`child_run` write the run, its children (a learning job's folds), metrics, histories,
tags and artifacts (kept beside it) as a *run record* (:class:`RecordedRun`, standard library
only), and the main process logs every record when the invocation ends
(:mod:`icrcage.run_records`): a job then spends no time importing MLflow or opening the store
(about 5 s each,
docs/benchmarks.md "ICR job start-up"). A job that fails writes its record ``FAILED``; a job
killed with -9 writes none.

Every run is tagged with the host, pid and start time of the process that opened it; a run left
RUNNING by a process that is gone (``kill -9``) is marked ``KILLED`` by the next invocation on
that host (:func:`mark_dead_runs`, from :func:`start_parent_run`). A stage that ends with errors
but no exception (:meth:`StageRun.mark_failed`) ends its run ``FAILED``.
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import os
import random
import re
import socket
import time
import uuid
from collections.abc import Callable, Iterable, Iterator, Mapping
from pathlib import Path
from typing import Any, TypeVar
from urllib.parse import parse_qsl, urlencode

# a config sweep's runs file (icrcage.sweep_runs): a job's run nests under its point's run
from icrcage.sweep_runs import ENV_SWEEP_RUNS, job_parent

#: Parent run id for nested stage runs (set by the Snakefile for its jobs).
ENV_PARENT = "ICRCAGE_PARENT_RUN_ID"
#: ``0``/``false``/``off`` turns tracking off.
ENV_ENABLED = "ICRCAGE_TRACKING"
#: MLflow's own variable; overrides ``tracking.uri``.
ENV_URI = "MLFLOW_TRACKING_URI"
#: Set by Slurm in a job; a stage run inside one is tagged ``slurm.job_id`` with it.
ENV_SLURM_JOB = "SLURM_JOB_ID"
TAG_SLURM_JOB = "slurm.job_id"
#: where new experiments keep their artifacts (default: tracking.artifacts)
ENV_ARTIFACTS = "ICRCAGE_MLFLOW_ARTIFACTS"
#: A folder: a stage run opened while it is set is written there as a run record
#: (:class:`RecordedRun`) instead of opened in MLflow; the Snakefile sets it for its jobs and logs
#: the records when the invocation ends (:func:`icrcage.run_records.log_folder`).
ENV_RECORDS = "ICRCAGE_RUN_RECORDS"
#: A run record's file (one per record folder) and format (:mod:`icrcage.run_records`).
RECORD_FILE = "mlflow_run.json"
RECORD_FORMAT = "icrcage.run_record/1"
#: The process that opened a run (every run carries them): a run still RUNNING whose process is
#: gone was killed; the next pipeline invocation on that host marks it KILLED.
TAG_HOST = "icrcage.host"
TAG_PID = "icrcage.pid"
TAG_PID_START = "icrcage.pid_start"  # the process's start time (/proc), against reused pids

#: SQLite busy timeout (seconds) added to SQLite tracking URIs that do not set one.
SQLITE_TIMEOUT_S = 60
#: How long a tracking call is retried on a transient "database is locked" error.
RETRY_FOR_S = 120.0

_MAX_PARAM_CHARS = 6000  # MLflow's limit on a param value
_log = logging.getLogger(__name__)
T = TypeVar("T")


# --------------------------------------------------------------------------------------------
# Settings


def settings(tracking: Mapping[str, Any] | None = None) -> dict:
    """The tracking section to use: ``tracking`` or config/tracking/default.yaml, plus environment."""
    from icrcage.tracking_settings import TrackingSettings

    out = dict(tracking or {})
    if not set(TrackingSettings.model_fields) <= set(out):  # a partial section (or none)
        out = {**_defaults(), **out}
    env_enabled = os.environ.get(ENV_ENABLED)
    if env_enabled is not None and env_enabled.strip().lower() in ("0", "false", "off", "no"):
        out["enabled"] = False
    out["uri"] = tracking_uri(out)
    out["artifacts"] = os.environ.get(ENV_ARTIFACTS) or out["artifacts"]
    return out


def tracking_uri(tracking: Mapping[str, Any] | None = None) -> str:
    """``$MLFLOW_TRACKING_URI`` or ``tracking.uri``; SQLite paths absolute, with a busy timeout."""
    uri = os.environ.get(ENV_URI) or (tracking or {}).get("uri") or _defaults()["uri"]
    return normalize_uri(uri)


def normalize_uri(uri: str) -> str:
    """Make a ``sqlite:///relative.db`` URI absolute (from the current folder) and add a timeout."""
    prefix = "sqlite:///"
    if not uri.startswith(prefix):
        return uri
    rest = uri[len(prefix) :]
    path, _, query = rest.partition("?")
    if path and path != ":memory:" and not path.startswith("/"):
        path = str((Path.cwd() / path).resolve())
    params = dict(parse_qsl(query))
    params.setdefault("timeout", str(SQLITE_TIMEOUT_S))
    return f"sqlite:///{path}?{urlencode(params)}"


def enabled(tracking: Mapping[str, Any] | None = None) -> bool:
    return bool(settings(tracking)["enabled"])


def _defaults() -> dict:
    """config/tracking/default.yaml's section: the keys a caller's section leaves out."""
    from icrcage.config import section_defaults

    return section_defaults("tracking")


# --------------------------------------------------------------------------------------------
# MLflow access (lazy import, quiet, retried)


def _quiet_mlflow() -> None:
    """Keep MLflow's INFO chatter (schema creation, alembic, emoji run links) off the terminal."""
    os.environ.setdefault("MLFLOW_LOGGING_LEVEL", "WARNING")
    for name in ("alembic", "mlflow.store.db.utils", "mlflow.tracking", "mlflow.store"):
        logging.getLogger(name).setLevel(logging.WARNING)


def client(uri: str):
    """An ``mlflow.MlflowClient`` for ``uri`` (imports MLflow), its store opened.

    For SQLite, the store is opened under an exclusive lock on ``<db>.lock``: MLflow creates and
    migrates the schema of a new database without one, so processes racing on a fresh database
    would otherwise fail (``duplicate column name``, ``database is locked``).
    """
    _quiet_mlflow()
    from mlflow import MlflowClient

    logging.getLogger("mlflow").setLevel(logging.WARNING)

    def _open():
        c = MlflowClient(tracking_uri=uri)
        c.search_experiments(max_results=1)  # opens the store: creates/migrates the schema
        return c

    if _sqlite_path(uri) is not None:
        # import the SQL store (about a second) before taking the lock, not while holding it
        import mlflow.store.tracking.sqlalchemy_store  # noqa: F401
    with _sqlite_lock(uri):
        return _retry(_open)


@contextlib.contextmanager
def _sqlite_lock(uri: str, suffix: str = ".lock") -> Iterator[None]:
    """An exclusive lock on ``<db><suffix>`` beside a SQLite store (nothing for other stores)."""
    path = _sqlite_path(uri)
    if path is None:
        yield
        return
    import fcntl

    path.parent.mkdir(parents=True, exist_ok=True)
    with open(f"{path}{suffix}", "w") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def _sqlite_path(uri: str) -> Path | None:
    if not uri.startswith("sqlite:///"):
        return None
    path = uri[len("sqlite:///") :].partition("?")[0]
    if not path or path == ":memory:":
        return None
    return Path(path if path.startswith("/") else Path.cwd() / path)


def _is_transient(exc: BaseException) -> bool:
    text = f"{type(exc).__name__} {exc}".lower()
    return "database is locked" in text or "database table is locked" in text


def _retry(fn: Callable[..., T], *args: Any, **kwargs: Any) -> T:
    """Call ``fn``; on "database is locked" retry with jittered backoff for up to RETRY_FOR_S."""
    deadline = time.monotonic() + RETRY_FOR_S
    delay = 0.2
    while True:
        try:
            return fn(*args, **kwargs)
        except Exception as exc:
            if not _is_transient(exc) or time.monotonic() > deadline:
                raise
            _log.debug("tracking: %s; retrying in %.1f s", exc, delay)
            time.sleep(delay * (0.5 + random.random()))
            delay = min(delay * 2, 5.0)


def ensure_experiment(mlflow_client, name: str, artifacts: str) -> str:
    """Id of experiment ``name``, created (artifacts under ``artifacts``) when it does not exist."""
    exp = _retry(mlflow_client.get_experiment_by_name, name)
    if exp is not None:
        if exp.lifecycle_stage == "deleted":
            _retry(mlflow_client.restore_experiment, exp.experiment_id)
        return exp.experiment_id
    location = Path(artifacts).resolve().as_uri()
    try:
        return _retry(mlflow_client.create_experiment, name, artifact_location=location)
    except Exception as exc:  # another process created it first
        exp = _retry(mlflow_client.get_experiment_by_name, name)
        if exp is None:
            raise
        _log.debug("tracking: experiment %s created concurrently (%s)", name, exc)
        return exp.experiment_id


def flatten(params: Mapping[str, Any], prefix: str = "") -> dict[str, str]:
    """``{"a": {"b": 1}, "c": [1, 2]}`` -> ``{"a.b": "1", "c": "[1, 2]"}`` (MLflow param values)."""
    out: dict[str, str] = {}
    for key, value in params.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping) and value:
            out.update(flatten(value, prefix=f"{name}."))
        else:
            text = str(value)
            out[name] = text if len(text) <= _MAX_PARAM_CHARS else text[: _MAX_PARAM_CHARS - 3] + "..."
    return out


# --------------------------------------------------------------------------------------------
# Runs


class StageRun:
    """One MLflow run; every method is a no-op when tracking is off (``run_id`` is then None)."""

    def __init__(self, mlflow_client=None, run_id: str | None = None):
        self._client = mlflow_client
        self.run_id = run_id
        self.failed = False

    @property
    def active(self) -> bool:
        return self._client is not None and self.run_id is not None

    def log_params(self, params: Mapping[str, Any]) -> None:
        if not self.active or not params:
            return
        from mlflow.entities import Param

        items = [Param(k, v) for k, v in flatten(params).items()]
        for i in range(0, len(items), 100):
            _retry(self._client.log_batch, self.run_id, params=items[i : i + 100])

    def log_metric(self, key: str, value: float, step: int | None = None) -> None:
        self.log_metrics({key: value}, step=step)

    def log_metrics(self, metrics: Mapping[str, Any], step: int | None = None) -> None:
        """Log numeric metrics (nested dicts are flattened to ``a.b``; non-numbers are skipped)."""
        if not self.active or not metrics:
            return
        from mlflow.entities import Metric

        items = [Metric(name, v, t, st) for name, v, st, t in _metric_entries(metrics, step)]
        for i in range(0, len(items), 500):
            _retry(self._client.log_batch, self.run_id, metrics=items[i : i + 500])

    def log_history(self, key: str, values: Iterable[float], start_step: int = 0) -> None:
        """Log a metric's history, one value per step (``start_step``, ``start_step + 1``, ...), in
        batches (one ``log_batch`` per 500 values instead of a call per step)."""
        if not self.active:
            return
        from mlflow.entities import Metric

        items = [Metric(name, v, t, st) for name, v, st, t in
                 _history_entries(key, values, start_step)]
        for i in range(0, len(items), 500):
            _retry(self._client.log_batch, self.run_id, metrics=items[i : i + 500])

    def log_artifact(self, path: str | os.PathLike, artifact_path: str | None = None) -> None:
        """Copy one output file into the run's artifacts (under ``artifact_path``)."""
        if not self.active:
            return
        _retry(self._client.log_artifact, self.run_id, str(path), artifact_path)

    def log_artifacts(self, folder: str | os.PathLike, artifact_path: str | None = None) -> None:
        if not self.active:
            return
        _retry(self._client.log_artifacts, self.run_id, str(folder), artifact_path)

    def set_tags(self, tags: Mapping[str, Any]) -> None:
        if not self.active:
            return
        for k, v in tags.items():
            _retry(self._client.set_tag, self.run_id, k, str(v))

    def mark_failed(self, reason: str) -> None:
        """End the run FAILED, not FINISHED, although no exception left the stage: it finished
        with errors (the mesh stage with some objects failed exits 2); ``reason`` becomes the
        tag ``icrcage.error``."""
        self.failed = True
        self.set_tags({"icrcage.error": reason[:5000]})


def _metric_entries(metrics: Mapping[str, Any], step: int | None) -> list[list]:
    """``[name, value, step, time_ms]`` of each numeric metric (nested dicts flattened to
    ``a.b``, names made valid for MLflow): what a run logs, now or from its record."""
    now = int(time.time() * 1000)
    return [[metric_name(k), v, step or 0, now] for k, v in _flatten_numbers(metrics).items()]


def _history_entries(key: str, values: Iterable[float], start_step: int) -> list[list]:
    """``[name, value, step, time_ms]`` of a metric's history, one per finite value."""
    now, name = int(time.time() * 1000), metric_name(key)
    return [[name, float(v), start_step + k, now] for k, v in enumerate(values)
            if math.isfinite(float(v))]


class RecordedRun(StageRun):
    """A stage run kept as a run record (a dict) for a logger to replay later, not opened in
    MLflow: what :func:`stage_run` yields while ``$ICRCAGE_RUN_RECORDS`` is set. The same
    methods as :class:`StageRun`; children (:func:`child_run`) are records inside this one.
    ``run_id`` is None: the run has no id until it is logged.

    ``folder`` is the record's own folder (``$ICRCAGE_RUN_RECORDS/<id>``). An artifact is copied
    there when logged, as MLflow copies it (not a hard link: a file rewritten in place would
    change its link too): a file the job deletes or rewrites afterwards (a temporary model file)
    is logged as it was.
    """

    def __init__(self, record: dict, folder: Path, _count: list | None = None):
        super().__init__()
        self.record = record
        self.folder = Path(folder)
        self._count = _count if _count is not None else [0]  # shared with the children

    @property
    def active(self) -> bool:
        return True

    def log_params(self, params: Mapping[str, Any]) -> None:
        self.record["params"].update(flatten(params or {}))

    def log_metrics(self, metrics: Mapping[str, Any], step: int | None = None) -> None:
        self.record["metric_log"] += _metric_entries(metrics or {}, step)

    def log_history(self, key: str, values: Iterable[float], start_step: int = 0) -> None:
        self.record["metric_log"] += _history_entries(key, values, start_step)

    def log_artifact(self, path: str | os.PathLike, artifact_path: str | None = None) -> None:
        self._artifact(path, artifact_path, folder=False)

    def log_artifacts(self, folder: str | os.PathLike, artifact_path: str | None = None) -> None:
        self._artifact(folder, artifact_path, folder=True)

    def _artifact(self, path, artifact_path, folder: bool) -> None:
        import shutil

        src = Path(path)
        if not (src.is_dir() if folder else src.is_file()):
            raise FileNotFoundError(f"{src}: no such {'folder' if folder else 'file'} to log")
        kept = Path("files") / str(self._count[0]) / src.name  # below the record's folder
        self._count[0] += 1
        (self.folder / kept).parent.mkdir(parents=True, exist_ok=True)
        if folder:
            shutil.copytree(src, self.folder / kept)
        else:
            shutil.copy2(src, self.folder / kept)
        self.record["artifact_files"].append(
            {"path": kept.as_posix(), "artifact_path": artifact_path, "folder": folder})

    def set_tags(self, tags: Mapping[str, Any]) -> None:
        self.record["tags"].update({k: str(v) for k, v in tags.items()})

    def child(self, run_name: str, params: Mapping[str, Any] | None = None,
              tags: Mapping[str, Any] | None = None) -> "RecordedRun":
        """A run nested under this one (its record kept inside this one's ``children``)."""
        record = _blank_record(run_name, {k: str(v) for k, v in (tags or {}).items()}, params,
                               self.record["process"], "RUNNING")
        self.record["children"].append(record)
        return RecordedRun(record, self.folder, self._count)



def _start_ticks(pid: int) -> str:
    """The start time of process ``pid`` in clock ticks since boot ("" where /proc has none)."""
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii", errors="replace") as fh:
            return fh.read().rsplit(")", 1)[1].split()[19]
    except (OSError, IndexError):
        return ""


def process_tags() -> dict[str, str]:
    """Tags naming this process: host, pid and its start time."""
    return {TAG_HOST: socket.gethostname(), TAG_PID: str(os.getpid()),
            TAG_PID_START: _start_ticks(os.getpid())}


def process_alive(pid: int, start: str = "") -> bool:
    """Whether process ``pid`` (started at ``start`` ticks, when known) still runs on this host;
    a zombie or another process that got the same pid counts as gone."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # it exists, owned by another user
        pass
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii", errors="replace") as fh:
            fields = fh.read().rsplit(")", 1)[1].split()
        if fields[0] == "Z" or (start and fields[19] != start):
            return False
    except (OSError, IndexError):
        pass
    return True


def mark_dead_runs(mlflow_client, experiment_ids: Iterable[str]) -> list[str]:
    """Mark KILLED every RUNNING run of ``experiment_ids`` opened on this host by a process that
    is gone (a pipeline or stage killed with -9, a lost node's job never reports); returns their
    ids. Runs of other hosts, and of processes still alive, are left alone."""
    host = socket.gethostname().replace("'", "")
    query = f"attributes.status = 'RUNNING' and tags.`{TAG_HOST}` = '{host}'"
    killed = []
    token = None
    while True:
        page = _retry(mlflow_client.search_runs, list(experiment_ids), filter_string=query,
                      max_results=1000, page_token=token)
        for run in page:
            tags = run.data.tags
            try:
                pid = int(tags.get(TAG_PID, ""))
            except ValueError:
                continue
            if not process_alive(pid, tags.get(TAG_PID_START, "")):
                _retry(mlflow_client.set_terminated, run.info.run_id, "KILLED")
                killed.append(run.info.run_id)
        token = page.token
        if not token:
            break
    if killed:
        _log.warning("tracking: %d run(s) of killed invocations marked KILLED", len(killed))
    return killed


#: characters MLflow refuses in a metric's name (it allows letters, digits, ``_ - . : /`` and spaces)
_METRIC_NAME_BAD = re.compile(r"[^\w\-. :/]")


def metric_name(key: str) -> str:
    """``key`` with every character MLflow refuses in a metric name replaced by ``_``: a dataset
    name such as ``D_test_alice+D_test_bob`` (a combination of two label files) is a valid
    dataset name but not a valid metric name."""
    return _METRIC_NAME_BAD.sub("_", key)


def _flatten_numbers(metrics: Mapping[str, Any], prefix: str = "") -> dict[str, float]:
    out: dict[str, float] = {}
    for key, value in metrics.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(_flatten_numbers(value, prefix=f"{name}."))
        elif isinstance(value, bool):
            out[name] = float(value)
        elif isinstance(value, (int, float)) and math.isfinite(value):
            out[name] = float(value)
        else:
            try:  # numpy scalars
                f = float(value)
            except (TypeError, ValueError):
                continue
            if math.isfinite(f):
                out[name] = f
    return out


def job_tags(stage: str,
             tags: Mapping[str, Any] | None = None) -> tuple[str | None, dict[str, str]]:
    """The parent run of this process's stage run and the run's tags: ``icrcage.stage``, the
    process tags, a sweep's tags, ``tags``, ``mlflow.parentRunId``, the Slurm job id.

    The parent is ``$ICRCAGE_PARENT_RUN_ID`` (None when unset or empty), or in a config sweep the
    run of the one point the job serves (:func:`icrcage.sweep_runs.job_parent`, from the stage
    folders on the command line). Standard library only: a job that only writes its run's
    record (:mod:`icrcage.run_records`) calls it without importing MLflow.
    """
    parent = os.environ.get(ENV_PARENT) or None
    sweep_tags: dict[str, str] = {}
    if os.environ.get(ENV_SWEEP_RUNS):  # a sweep's job: under the run of the point it serves
        parent, sweep_tags = job_parent(parent)
    all_tags = {"icrcage.stage": stage, **process_tags(), **sweep_tags,
                **{k: str(v) for k, v in (tags or {}).items()}}
    if parent:
        all_tags["mlflow.parentRunId"] = parent
    if os.environ.get(ENV_SLURM_JOB):  # a cluster job: which one (the cluster's log, sacct, ...)
        all_tags[TAG_SLURM_JOB] = os.environ[ENV_SLURM_JOB]
    return parent, all_tags


def new_record(stage: str, params: Mapping[str, Any] | None = None, run_name: str | None = None,
               tags: Mapping[str, Any] | None = None, start_s: float | None = None,
               track: bool = True) -> dict:
    """The run record of one stage job's run as :func:`stage_run` would open it now: its parent
    and tags (:func:`job_tags`), params (flattened), the process, no metrics or artifacts yet,
    status FINISHED (:mod:`icrcage.run_records` says what each key means).

    ``start_s``: when the job's work started (epoch seconds; default now). ``track=False``, or
    ``$ICRCAGE_TRACKING=0``: a record that is never logged.
    """
    parent, all_tags = job_tags(stage, tags)
    process = {k: all_tags.pop(k) for k in (TAG_HOST, TAG_PID, TAG_PID_START)}
    all_tags.pop("mlflow.parentRunId", None)  # the record's parent says it
    off = os.environ.get(ENV_ENABLED, "").strip().lower() in ("0", "false", "off", "no")
    return {"format": RECORD_FORMAT, "stage": stage, "track": bool(track) and not off,
            "parent": parent, **_blank_record(run_name or stage, all_tags, params, process,
                                              "FINISHED", start_s)}


def _blank_record(run_name: str, tags: dict, params: Mapping[str, Any] | None, process: dict,
                  status: str, start_s: float | None = None) -> dict:
    """The keys a job's record and its children's share: a new id, no metrics or artifacts."""
    now = int(1000 * (time.time() if start_s is None else start_s))
    return {"id": uuid.uuid4().hex, "run_name": run_name, "tags": tags,
            "params": flatten(params or {}), "metrics": {}, "metric_log": [], "artifacts": [],
            "artifact_files": [], "children": [], "process": process, "start_ms": now,
            "end_ms": now, "status": status}


def write_record(folder: str | os.PathLike, record: Mapping[str, Any]) -> Path:
    """Write ``record`` as ``folder/mlflow_run.json`` (whole or not at all); its path."""
    path = Path(folder) / RECORD_FILE
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(record, indent=1) + "\n")
    os.replace(tmp, path)
    return path


@contextlib.contextmanager
def stage_run(
    stage: str,
    params: Mapping[str, Any] | None = None,
    tracking: Mapping[str, Any] | None = None,
    run_name: str | None = None,
    tags: Mapping[str, Any] | None = None,
) -> Iterator[StageRun]:
    """Open a run for one stage job, log ``params``, yield it, close it FINISHED (FAILED on error).

    Nested under ``$ICRCAGE_PARENT_RUN_ID`` when set, else a top-level run. ``tracking`` is the
    config's tracking section (default: config/tracking/default.yaml).
    """
    cfg = settings(tracking)
    if not cfg["enabled"]:
        yield StageRun()
        return
    records = os.environ.get(ENV_RECORDS)
    if records:  # a workflow's job: the run is written as a record, logged at the end
        record = new_record(stage, params, run_name, tags)
        with _recorded(RecordedRun(record, Path(records) / record["id"])) as handle:
            yield handle
        return
    c = client(cfg["uri"])
    parent, all_tags = job_tags(stage, tags)
    if parent:
        experiment_id = _retry(c.get_run, parent).info.experiment_id
    else:
        experiment_id = ensure_experiment(c, cfg["experiment"], cfg["artifacts"])
    with _open_run(c, experiment_id, run_name or stage, all_tags, params) as handle:
        _log.debug("tracking: %s run %s (parent %s)", stage, handle.run_id, parent)
        yield handle


@contextlib.contextmanager
def child_run(
    parent: StageRun,
    run_name: str,
    params: Mapping[str, Any] | None = None,
    tags: Mapping[str, Any] | None = None,
) -> Iterator[StageRun]:
    """Open a run nested under ``parent`` (a stage run), in its experiment; log ``params``, yield
    it, close it FINISHED (FAILED on error). A no-op run when ``parent`` is inactive.

    For work split below a stage job, e.g. one run per cross-validation fold of a learning job.
    """
    if not parent.active:
        yield StageRun()
        return
    if isinstance(parent, RecordedRun):
        with _recorded(parent.child(run_name, params, tags), write=False) as handle:
            yield handle
        return
    c = parent._client
    experiment_id = _retry(c.get_run, parent.run_id).info.experiment_id
    all_tags = {"mlflow.parentRunId": parent.run_id, **process_tags(),
                **{k: str(v) for k, v in (tags or {}).items()}}
    with _open_run(c, experiment_id, run_name, all_tags, params) as handle:
        yield handle


@contextlib.contextmanager
def _recorded(handle: "RecordedRun", write: bool = True) -> Iterator["RecordedRun"]:
    """Yield ``handle``; at the end set its record's status (FAILED on an error) and end time,
    and write the record into its folder (a child's is written with its parent's: ``write``
    False)."""
    status = "FAILED"
    try:
        yield handle
        status = "FAILED" if handle.failed else "FINISHED"
    finally:
        handle.record["status"] = status
        handle.record["end_ms"] = int(time.time() * 1000)
        if write:
            write_record(handle.folder, handle.record)


@contextlib.contextmanager
def _open_run(c, experiment_id: str, run_name: str, tags: Mapping[str, str],
              params: Mapping[str, Any] | None) -> Iterator[StageRun]:
    """Create a run, log ``params``, yield it; close it FINISHED, or FAILED on an error."""
    run = _retry(c.create_run, experiment_id, run_name=run_name, tags=dict(tags))
    handle = StageRun(c, run.info.run_id)
    status = "FAILED"
    try:
        handle.log_params(params or {})
        yield handle
        status = "FAILED" if handle.failed else "FINISHED"
    finally:
        _retry(c.set_terminated, handle.run_id, status)


def start_parent_run(
    tracking: Mapping[str, Any] | None = None,
    run_name: str = "pipeline",
    params: Mapping[str, Any] | None = None,
    tags: Mapping[str, Any] | None = None,
) -> str | None:
    """Create the database, the experiment and a top-level run; return its id (None when off).

    Called once by the Snakefile in the main process, before the jobs start; the caller exports
    the id as ``$ICRCAGE_PARENT_RUN_ID`` and ``uri`` as ``$MLFLOW_TRACKING_URI`` for the jobs.
    """
    cfg = settings(tracking)
    if not cfg["enabled"]:
        return None
    c = client(cfg["uri"])
    experiment_id = ensure_experiment(c, cfg["experiment"], cfg["artifacts"])
    mark_dead_runs(c, [experiment_id])  # runs an earlier invocation left RUNNING when killed
    all_tags = {"icrcage.stage": "pipeline", **process_tags(),
                **{k: str(v) for k, v in (tags or {}).items()}}
    run = _retry(c.create_run, experiment_id, run_name=run_name, tags=all_tags)
    if params:
        StageRun(c, run.info.run_id).log_params(params)
    return run.info.run_id


def end_parent_run(
    run_id: str | None,
    status: str = "FINISHED",
    tracking: Mapping[str, Any] | None = None,
    log_file: str | os.PathLike | Iterable[str | os.PathLike] | None = None,
) -> None:
    """Mark the parent run ``FINISHED`` or ``FAILED``, attaching Snakemake's log file(s) if given."""
    if not run_id:
        return
    cfg = settings(tracking)
    c = client(cfg["uri"])
    if isinstance(log_file, (str, os.PathLike)):
        log_file = [log_file]
    for path in log_file or ():
        if path and Path(path).is_file():
            _retry(c.log_artifact, run_id, str(path), "snakemake")
    _retry(c.set_terminated, run_id, status)
