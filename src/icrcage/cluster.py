"""Cluster execution helpers for the Snakefile: job resources that follow from the inputs, and the
check that a Slurm run can start at all.

* :func:`icr_mem_mb` sizes an ICR job's memory from its mesh's triangle count (the PLY header): the
  engine holds a few bit-packed n x n pair matrices next to a fixed interpreter + numba footprint;
* :func:`is_gpu_variant` tells the variants that need a GPU (``cuda-t1``, ...), and
  :func:`icr_gpus` the GPUs an ICR job asks for: one for a ``cuda-*`` variant, and one for an
  ``auto-*`` variant (``icr.backend=auto``) when a GPU partition is configured
  (``$ICRCAGE_GPU_PARTITION``; the ICR jobs then go to that partition);
* :func:`slurm_preflight` runs before the first job when the executor is ``slurm``: the Slurm
  commands must be on PATH, the controller must answer, and every partition the jobs ask for must
  exist; otherwise it raises :class:`~icrcage.errors.UserError` with one line, instead of sbatch
  failing job after job (or a status loop waiting on jobs that were never queued).
"""

from __future__ import annotations

import math
import os
import re
import shutil
import subprocess
from collections.abc import Iterable

from icrcage.errors import UserError

#: Environment variable naming the partition (profiles/slurm/config.yaml reads it).
ENV_PARTITION = "ICRCAGE_SLURM_PARTITION"
#: Environment variable naming the GPU model for cuda variants (e.g. ``a100``); empty: any GPU.
ENV_GPU_MODEL = "ICRCAGE_GPU_MODEL"
#: Environment variable naming a partition with GPUs: the ICR jobs go there, and ``auto-*``
#: variants ask for a GPU as ``cuda-*`` ones do; empty: the default partition, ``auto`` asks none.
ENV_GPU_PARTITION = "ICRCAGE_GPU_PARTITION"
#: Slurm commands the executor calls.
SLURM_COMMANDS = ("sbatch", "squeue", "sinfo", "scancel")

#: Memory of an ICR job that does not depend on the mesh (interpreter, numba, MLflow), MB. The
#: quick experiment's jobs peak at about 215 MB (summary.json: peak_rss_mb).
ICR_BASE_MB = 1000
#: n x n bit matrices the engine may hold at once (pair matrix, eroded copies, S^0 blocks).
ICR_PAIR_MATRICES = 6

_FACE_LINE = re.compile(rb"^element\s+face\s+(\d+)\s*$", re.M)


def ply_faces(path: str | os.PathLike) -> int:
    """Triangle count of a PLY file, from its header (``element face N``).

    Raises FileNotFoundError when the file does not exist (Snakemake then defers a resource that
    needs it until the mesh job has run).
    """
    with open(path, "rb") as fh:
        head = fh.read(4096)
    end = head.find(b"end_header")
    m = _FACE_LINE.search(head if end < 0 else head[:end])
    if not m:
        raise UserError(f"{path}: no 'element face' line in the PLY header")
    return int(m[1])


def icr_mem_mb(triangles: int) -> int:
    """Memory (MB) to request for an ICR job on a mesh of ``triangles`` triangles."""
    matrices = ICR_PAIR_MATRICES * triangles * triangles / 8 / 2**20
    return int(ICR_BASE_MB + 100 * math.ceil(matrices / 100))


def is_gpu_variant(variant: str) -> bool:
    """``cuda-t1`` (any backend name starting with ``cuda``) runs on a GPU."""
    return str(variant).split("-t")[0].lower().startswith("cuda")


def icr_gpus(variant: str, gpu_partition: str = "") -> int:
    """GPUs an ICR job of ``variant`` asks Slurm for: 1 for ``cuda-*``; 1 for ``auto-*`` when
    ``gpu_partition`` names a partition with GPUs (``auto`` runs ``cuda`` where it can, so
    without a GPU it would run ``cpu``); else 0."""
    backend = str(variant).split("-t")[0].lower()
    if backend.startswith("cuda"):
        return 1
    return int(backend == "auto" and bool(gpu_partition))


def gpu_partition() -> str:
    """The partition with GPUs for the ICR jobs (``$ICRCAGE_GPU_PARTITION``), empty for none."""
    return os.environ.get(ENV_GPU_PARTITION, "").strip()


def gpu_model() -> str:
    """The GPU model cuda variants ask for (``$ICRCAGE_GPU_MODEL``), empty for any."""
    return os.environ.get(ENV_GPU_MODEL, "").strip()


def _run(cmd: list[str], timeout: float = 20) -> subprocess.CompletedProcess:
    try:
        return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        raise UserError(f"slurm: '{' '.join(cmd)}' did not answer within {timeout:.0f} s "
                        "(is slurmctld up?)") from None
    except OSError as exc:
        raise UserError(f"slurm: cannot run {cmd[0]}: {exc}") from None


def _last_line(text: str) -> str:
    lines = [line.strip() for line in (text or "").splitlines() if line.strip()]
    return lines[-1] if lines else ""


def slurm_partitions() -> list[str]:
    """Partitions of the cluster (``sinfo``), the default one marked with ``*``."""
    res = _run(["sinfo", "-h", "-o", "%P"])
    if res.returncode != 0:
        raise UserError(f"slurm: sinfo failed: {_last_line(res.stderr) or 'no output'}")
    return [p for p in res.stdout.split() if p]


def slurm_preflight(partitions: Iterable[str | None]) -> None:
    """Check that jobs can be submitted: Slurm on PATH, controller up, ``partitions`` exist.

    ``partitions`` are the ``slurm_partition`` resources of the jobs to run (None or empty: the
    cluster's default partition). Raises UserError with one line when a check fails.
    """
    missing = [c for c in SLURM_COMMANDS if shutil.which(c) is None]
    if missing:
        raise UserError(
            f"slurm: {', '.join(missing)} not found on PATH (executor 'slurm' needs the Slurm "
            "client commands: install or load them, e.g. 'module load slurm', or run without "
            "--profile profiles/slurm)")
    known = slurm_partitions()
    names = {p.rstrip("*") for p in known}
    wanted = sorted({str(p) for p in partitions if p not in (None, "")})
    for p in wanted:
        if "$" in p:
            raise UserError(
                f"slurm: slurm_partition is {p!r}: set {ENV_PARTITION} to one of "
                f"{', '.join(known) or '(none)'} (or set slurm_partition in the profile)")
        if p not in names:
            raise UserError(
                f"slurm: partition {p!r} does not exist (sinfo lists: {', '.join(known) or 'none'});"
                f" set {ENV_PARTITION} or slurm_partition in the profile")
    if not wanted and not any(p.endswith("*") for p in known):
        raise UserError("slurm: no partition given and the cluster has no default partition; "
                        f"set {ENV_PARTITION}")


def job_partitions(jobs) -> list[str | None]:
    """The ``slurm_partition`` resource of each Snakemake job that will be submitted."""
    out = []
    for job in jobs:
        if job.is_local:
            continue
        try:
            out.append(job.resources.get("slurm_partition"))
        except Exception:  # a resource that cannot be evaluated yet: checked when submitted
            continue
    return out

