"""``icrcage mesh``: prepare the test objects' meshes from the command line.

    icrcage mesh [object=NAME[,NAME...]] [out=DIR] [-q] [KEY=VALUE ...]
    python -m icrcage.mesh.cli ...           (the same, without the top-level dispatcher)

``object=`` picks objects (default: all the config names), ``out=`` the output folder (default
``mesh.out_dir``). Every other ``KEY=VALUE`` is a Hydra override of the whole config tree, e.g.
``mesh.target_faces=2000`` or ``'mesh.folders=[/data/scans]'``. A bad input prints one line
``error: <file>: <reason>`` per failed object and the exit status is 2; other objects still run.
"""

from __future__ import annotations

import logging
import sys

from icrcage.errors import UserError
from icrcage.schemas import compose as compose_tree

__all__ = ["main", "parse_args", "mesh_config"]

USAGE = "usage: icrcage mesh [object=NAME[,NAME...]] [out=DIR] [-q] [KEY=VALUE ...]"


class _Formatter(logging.Formatter):
    def format(self, record):
        prefix = "mesh" if record.levelno < logging.WARNING else record.levelname.lower()
        return f"{prefix}: {record.getMessage()}"


def parse_args(argv: list[str]) -> tuple[list[str] | None, str | None, list[str], bool]:
    """Split the arguments into (objects or None, out dir or None, overrides, quiet)."""
    from icrcage.cli import parse_stage_args

    own, overrides, quiet = parse_stage_args(argv, USAGE, keys=("object",), paths=("out",))
    return own.get("object"), own.get("out"), overrides, quiet


def mesh_config(overrides: list[str]) -> dict:
    """The ``mesh`` section of the config tree after ``overrides`` (Hydra, :mod:`icrcage.config`)."""
    from icrcage import config

    return config.section(compose_tree(list(overrides)), "mesh")


def main(argv: list[str] | None = None) -> int:
    """Run ``icrcage mesh``; returns the exit status (0, or 2 after any ``error:`` line)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if any(a in ("-h", "--help") for a in argv):
        print(__doc__.strip())
        return 0
    log = logging.getLogger("icrcage.mesh")
    handler = None
    if not logging.getLogger().handlers and not log.handlers:
        from icrcage.cli import StderrHandler

        handler = StderrHandler()
        handler.setFormatter(_Formatter())
        log.addHandler(handler)
    old_level = log.level
    try:
        objects, out, overrides, quiet = parse_args(argv)
        log.setLevel(logging.WARNING if quiet else logging.INFO)
        mesh_cfg = mesh_config(overrides)
        out_dir = out or mesh_cfg.get("out_dir") or "results/meshes"
        from icrcage.mesh.prepare import run_mesh_stage

        from icrcage.tracking import stage_run

        with stage_run("mesh", params={"objects": objects or "all", **mesh_cfg},
                       run_name="mesh-" + ",".join(objects) if objects else "mesh") as run:
            done, failed = run_mesh_stage(mesh_cfg, out_dir, objects)
            if failed:  # exit status 2: the run is FAILED, not FINISHED
                run.mark_failed("; ".join(str(exc) for exc in failed.values()))
            for name, stats in done.items():
                run.log_metrics({name: {k: stats[k] for k in ("triangles", "vertices", "area",
                                                              "timing_s") if k in stats}})
                for ext in ("ply", "json"):
                    run.log_artifact(f"{out_dir}/{name}.{ext}")
        for exc in failed.values():
            print(f"error: {exc}", file=sys.stderr)
        if len(done) + len(failed) > 1:
            log.info("prepared %d of %d objects in %s", len(done), len(done) + len(failed),
                     out_dir)
        return 2 if failed else 0
    except UserError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    finally:
        log.setLevel(old_level)
        if handler is not None:
            log.removeHandler(handler)


if __name__ == "__main__":
    sys.exit(main())
