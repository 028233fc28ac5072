"""``icrcage icr``: the ICR stage, or the ICRs of one mesh.

    icrcage icr [-q] [KEY=VALUE ...]
    icrcage icr MESH --theta DEG [--backend reference|cpu|cuda|auto] [--threads N] [--out DIR]
                [--max-opening D] [--repeats R] [--triplets] [--no-track | --defer-track]
                [icr.KEY=VALUE ...]

Without MESH, the whole stage of the config tree (:func:`run_stage`): every object of
``icr.objects`` (null: the mesh section's) at every ``icr.thetas`` and variant, read from
``mesh.out_dir``/<object>.ply, written to ``icr.out_dir``/<object>/theta<θ>/<variant>/; every
``KEY=VALUE`` is a Hydra override (``experiment=quick``, ``icr.thetas=[10,20]``).

With MESH, the ICR engine on that one mesh exactly as given (no remeshing, face order kept):
``summary.json``, ``element_q.npz``, ``regions.npz`` and ``best_icr.ply`` in DIR. After the flags,
``icr.backend=B``, ``icr.threads=N`` and ``icr.max_opening=D`` set what their flag sets (a flag
given wins); any other key is refused. A bad input prints one line ``error: <reason>`` and the
exit status is 2. The run is logged to MLflow (``--no-track``: not); ``--defer-track`` writes it
as a record, ``mlflow_run.json`` in DIR, for ``icrcage track`` to log later (the workflow's jobs
do: the job then never imports MLflow; :mod:`icrcage.run_records`).
"""

from __future__ import annotations

import argparse
import logging
import re
import statistics
from pathlib import Path

from ..errors import UserError
from ..run_records import RECORD_FILE

log = logging.getLogger("icrcage.icr")


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line ``error: ...``, rc 2, instead of argparse's usage + exit
        raise UserError(f"icrcage icr: {message}")


def build_parser() -> argparse.ArgumentParser:
    # no usage line of its own: `icrcage icr --help` starts with the STAGES line (icrcage.cli)
    p = _Parser(prog="icrcage icr", usage=argparse.SUPPRESS,
                description=__doc__.split("\n\n", 2)[2].strip(),
                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("mesh", help="mesh file (PLY, OBJ, STL, OFF, GLB), used as given")
    p.add_argument("--theta", type=float, required=True, help="friction-cone half-angle, degrees")
    p.add_argument("--backend", default=None,
                   help="reference, cpu, cuda (an NVIDIA GPU; `make gpu` installs pycuda) or auto "
                        "(cuda where it can run, else cpu; the summary records which ran); "
                        "default cpu")
    p.add_argument("--threads", type=int, default=None,
                   help="threads of the cpu back-end (cuda runs on one host thread)")
    p.add_argument("--out", default=None,
                   help="output folder (default results/icr/<mesh>/theta<θ>/<backend>-t<threads>, "
                        "named by the back-end that ran)")
    p.add_argument("--repeats", type=int, default=1,
                   help="run R times and report the median timings (results must agree)")
    p.add_argument("--max-opening", type=float, default=None, metavar="D",
                   help="the hand's opening in mesh units: pairs of triangles whose centroids lie "
                        "farther apart never form an ICR (default: no limit)")
    p.add_argument("--triplets", action="store_true",
                   help="also write triplets.npz: every ICR (h, i, j), i < j (can be huge)")
    p.add_argument("--no-track", action="store_true", help="do not log the run to MLflow")
    p.add_argument("--defer-track", action="store_true",
                   help=f"write the MLflow run as a record ({RECORD_FILE} in the output folder) "
                        "instead of logging it; `icrcage track` logs it later (the workflow does)")
    return p


def _comparable(summary: dict) -> dict:
    return {k: v for k, v in summary.items() if k not in ("timing_s", "peak_rss_mb")}


def run(mesh: str, theta: float, backend: str = "cpu", threads: int | None = None,
        out: str | None = None, repeats: int = 1, track: bool = True,
        triplets: bool = False, max_opening: float | None = None,
        defer_track: bool = False) -> dict:
    """Run ICR on one mesh file ``repeats`` times and write its outputs; returns the summary.

    ``max_opening``: the hand's opening (mesh units; None: no limit), see :func:`.engine.run_icr`.
    ``track``: log the run to MLflow; ``defer_track``: write it as a record (``mlflow_run.json``,
    marked not to be logged when ``track`` is False) with the outputs instead, for
    ``icrcage track`` (:mod:`icrcage.run_records`); MLflow is then never imported.
    """
    import time

    start_s = time.time()
    from ..mesh.io import load_mesh
    from ..outputs import check_folder
    from .elements import from_mesh
    from ..config import theta_label
    from .engine import run_icr, warm_up
    from .memory import check_host_memory
    from .outputs import write_icr_outputs

    from ..geometry.force_closure import cos2_of
    from .engine import BACKENDS, check_max_opening

    max_opening = check_max_opening(max_opening, "--max-opening")
    if repeats < 1:
        raise UserError(f"--repeats must be at least 1, got {repeats}")
    if backend not in BACKENDS:
        raise UserError(f"unknown ICR backend {backend!r} (choose from {', '.join(BACKENDS)})")
    try:
        cos2_of(theta)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    if out is not None:
        check_folder(out)  # before the work, not after it
    on_host = _runs_on_host(backend)
    if on_host:  # a PLY's header has the count: refuse a mesh too large before reading it
        _check_memory_from_header(mesh, backend)
    vertices, faces = load_mesh(mesh)
    if on_host:
        check_host_memory(len(faces), backend, str(mesh))
    _warn_duplicates(mesh, faces)
    try:
        elements = from_mesh(vertices, faces)
    except UserError as exc:
        raise UserError(f"{mesh}: {exc}") from None
    warm_up(backend, threads)
    results = []
    for r in range(repeats):
        log.info("%s: ICR at theta=%g with %s (run %d of %d)", mesh, theta, backend, r + 1, repeats)
        results.append(run_icr(elements, theta, backend=backend, threads=threads,
                               triplets=triplets and r == 0, max_opening=max_opening))
    first = results[0]
    runs = [dict(res.timing_s) for res in results]
    reference = _comparable(first.summary(elements))
    for other in results[1:]:
        if _comparable(other.summary(elements)) != reference:
            raise RuntimeError("repeated ICR runs disagree: the engine is not deterministic")
    timing = {key: statistics.median(res.timing_s[key] for res in results)
              for key in first.timing_s}
    first.timing_s = timing
    first.peak_rss_mb = max(res.peak_rss_mb for res in results)
    extra = {"mesh": str(mesh), "repeats": repeats, "timing_runs_s": runs}
    if out is None:
        out = Path("results/icr") / Path(mesh).stem / f"theta{theta_label(theta)}" / \
            f"{first.backend}-t{first.threads}"
    if triplets:
        extra["triplets"] = int(first.triplets["h"].size)
        extra["triplets_note"] = "timing of run 1 includes listing the triplets"
    more = None
    if defer_track:  # the record joins the outputs' set: both there, or neither
        from ..run_records import record_text

        def more(summary):
            return {RECORD_FILE: record_text(run_record(summary, start_s, track))}

    summary = write_icr_outputs(first, elements, vertices, faces, out, extra=extra,
                                more_files=more)
    log.info("%s: best ICR %s in %.3f s (median of %d) -> %s", mesh, summary["best"] and
             {k: summary["best"][k] for k in ("h", "n1", "n2")}, timing["total"], repeats, out)
    if track and not defer_track:
        from ..run_records import log_now

        log_now(run_record(summary, start_s), out)
    return summary


def _warn_duplicates(mesh: str, faces) -> None:
    """Warn about faces on the same three vertices as an earlier one: the mesh is used as given
    (face order is the output's), so they stay, and each one counts in the regions' sizes."""
    from ..mesh.clean import drop_duplicate_faces

    _, duplicates = drop_duplicate_faces(faces)
    if duplicates:
        log.warning("%s: %d duplicated face(s) (the same three vertices as an earlier face) "
                    "each count as a contact element, so regions grow by them; `icrcage mesh` "
                    "drops them", mesh, duplicates)


def _runs_on_host(backend: str) -> bool:
    """Whether a ``backend`` run keeps its pair matrices in host memory (cpu, reference, and
    auto without a usable GPU)."""
    if backend in ("cpu", "reference"):
        return True
    if backend == "auto":
        from .cuda import unavailable_reason

        return unavailable_reason() is not None
    return False


def _check_memory_from_header(mesh: str, backend: str) -> None:
    """:func:`.memory.check_host_memory` on the face count of a PLY's header (other formats, or a
    header without one, are checked once loaded)."""
    from ..cluster import ply_faces
    from .memory import check_host_memory

    if Path(mesh).suffix.lower() != ".ply":
        return
    try:
        faces = ply_faces(mesh)
    except (OSError, UserError, ValueError):
        return  # load_mesh names what is wrong with the file
    check_host_memory(faces, backend, str(mesh))


#: the files of an ICR run's MLflow artifacts
ARTIFACTS = ("summary.json", "element_q.npz", "best_icr.ply")


def run_record(summary: dict, start_s: float | None = None, track: bool = True) -> dict:
    """The MLflow run of one ICR job as a record (:func:`icrcage.run_records.make_record`):
    run name ``icr``, params the run's settings, metrics its timings, memory and best ICR,
    artifacts :data:`ARTIFACTS`. Logged at once (:func:`icrcage.run_records.log_now`) or later
    (``icrcage track``), it is the same run."""
    from ..run_records import make_record

    params = {k: summary[k] for k in ("mesh", "n_triangles", "theta_deg", "backend", "threads",
                                      "repeats", "max_opening")}
    metrics = {f"time_{k}_s": v for k, v in summary["timing_s"].items()}
    metrics["peak_rss_mb"] = summary["peak_rss_mb"]
    metrics["levels"] = len(summary["levels"])
    if summary["best"]:
        metrics.update(best_h=summary["best"]["h"], best_q=summary["best"]["q"],
                       best_n1=summary["best"]["n1"], best_n2=summary["best"]["n2"])
    return make_record("icr", params, metrics, artifacts=ARTIFACTS, start_s=start_s, track=track)


def run_stage(overrides: list[str], meshes: str | None = None,
              out: str | None = None) -> list[dict]:
    """The whole ICR stage from the config tree: objects x thetas x variants.

    ``meshes`` (default ``mesh.out_dir``) holds <object>.ply; ``out`` (default ``icr.out_dir``)
    gets <object>/theta<θ>/<variant>/.
    """
    from .. import config as icfg
    from ..mesh.sources import object_names
    from ..schemas import compose as compose_tree

    cfg = compose_tree(overrides)
    icfg.validate_dag(cfg)
    icr = icfg.section(cfg, "icr")
    meshes = meshes or icfg.section(cfg, "mesh").get("out_dir") or "results/meshes"
    out = out or icr.get("out_dir") or "results/icr"
    objects = list(icr["objects"] or object_names(icfg.section(cfg, "mesh")))
    missing = [o for o in objects if not (Path(meshes) / f"{o}.ply").exists()]
    if missing:
        raise UserError(f"{meshes}: no prepared mesh for {', '.join(missing)} "
                        "(run `icrcage mesh` first)")
    summaries = []
    jobs = [(o, t, v) for o in objects for t in icr["thetas"] for v in icfg.icr_variants(icr)]
    for k, (obj, theta, variant) in enumerate(jobs, 1):
        backend, threads = icfg.parse_variant(variant)
        repeats = icfg.timing_repeats(icr, variant)
        log.info("job %d of %d: %s theta=%s %s", k, len(jobs), obj, theta, variant)
        folder = Path(out) / obj / f"theta{icfg.theta_label(theta)}" / variant
        summaries.append(run(str(Path(meshes) / f"{obj}.ply"), float(theta), backend, threads,
                             str(folder), repeats, max_opening=icr.get("max_opening")))
    return summaries


USAGE = ("usage: icrcage icr [-q] [KEY=VALUE ...] | icrcage icr MESH --theta DEG [--backend B] "
         "[--threads N] [--out DIR] [...] [icr.KEY=VALUE ...]")

#: the config keys the single-mesh form takes after its flags -> the flag's argument they set
MESH_KEYS = {"icr.backend": "backend", "icr.threads": "threads", "icr.max_opening": "max_opening"}
#: the flags of the single-mesh form that take a value (a KEY=VALUE after one is that value)
VALUE_FLAGS = ("--theta", "--backend", "--threads", "--out", "--repeats", "--max-opening")
_OVERRIDE = re.compile(r"^[+~]{0,2}[A-Za-z_][\w.\-]*=")


def split_overrides(argv: list[str]) -> tuple[list[str], list[str]]:
    """(the arguments for the flags' parser, the ``KEY=VALUE`` overrides) of ``icrcage icr``."""
    flags, overrides = [], []
    for k, arg in enumerate(argv):
        after_flag = k > 0 and argv[k - 1] in VALUE_FLAGS
        (overrides if _OVERRIDE.match(arg) and not after_flag else flags).append(arg)
    return flags, overrides


def mesh_settings(overrides: list[str]) -> dict:
    """:func:`run`'s arguments that ``icr.backend=``, ``icr.threads=``, ``icr.max_opening=``
    overrides set, their values checked with the config tree; any other key is a UserError."""
    if not overrides:
        return {}
    given = []
    for item in overrides:
        key = item.split("=", 1)[0].lstrip("+~")
        if key not in MESH_KEYS:
            raise UserError(f"{item}: not a setting of one mesh's run (it takes "
                            f"{', '.join(k + '=' for k in MESH_KEYS)}); without MESH, "
                            "`icrcage icr KEY=VALUE ...` runs the whole stage")
        given.append(key)
    from ..config import section
    from ..schemas import compose as compose_tree

    icr = section(compose_tree(overrides), "icr")
    return {MESH_KEYS[key]: icr[key.split(".", 1)[1]] for key in given}


def main(argv: list[str] | None = None) -> int:
    argv = list(argv or [])
    flags, overrides = split_overrides(argv)
    if all(a in ("-q", "--quiet") for a in flags):  # no MESH: the whole stage
        from ..cli import parse_stage_args

        _, overrides, quiet = parse_stage_args(argv, USAGE)
        old = log.level
        log.setLevel(logging.WARNING if quiet else old)
        try:
            run_stage(overrides)
        finally:
            log.setLevel(old)
        return 0
    args = build_parser().parse_args(flags)
    settings = {"backend": args.backend, "threads": args.threads, "max_opening": args.max_opening}
    for name, value in mesh_settings(overrides).items():
        if settings[name] is None:  # a flag given wins over its key
            settings[name] = value
    run(args.mesh, args.theta, backend=settings["backend"] or "cpu", threads=settings["threads"],
        out=args.out, repeats=args.repeats, track=not args.no_track, triplets=args.triplets,
        max_opening=settings["max_opening"], defer_track=args.defer_track)
    return 0


if __name__ == "__main__":  # pragma: no cover
    import sys

    from ..cli import main as top_main

    sys.exit(top_main(["icr", *sys.argv[1:]]))
