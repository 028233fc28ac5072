"""``icrcage cage``: the partial-cage scores of one 2D object's grasps from the command line.

    icrcage cage object=NAME [-q] [KEY=VALUE ...]
    python -m icrcage.cage.cli ...               (the same, without the top-level dispatcher)

``object=NAME`` names a known 2D object (config/objects2d/NAME.yaml; without it, every object of
the stage runs, one after another). Every other ``KEY=VALUE`` is a Hydra override of the whole
config tree, e.g. ``cage.planning.planner=RRTConnect``, ``cage.grasps=50`` or ``experiment=quick``;
the contacts follow ``features.contacts``. Writes ``cage.out_dir``/NAME.parquet and the figures
fig2_cage_NAME.png, fig3_cage_NAME.png under ``cage.figures_dir``, and logs the run to MLflow.
Progress goes to stderr (``-q``: warnings only). A bad value prints one line ``error: <reason>``
and the exit status is 2.
"""

from __future__ import annotations

import logging
import sys

from icrcage.errors import UserError

USAGE = "usage: icrcage cage [object=NAME] [-q] [KEY=VALUE ...]"


def parse_args(argv: list[str]) -> tuple[list[str] | None, list[str], bool]:
    """Split the arguments into (objects or None, overrides, quiet)."""
    objects, overrides, quiet = None, [], False
    for arg in argv:
        if arg in ("-q", "--quiet"):
            quiet = True
        elif arg.startswith("object="):
            objects = [n.strip() for n in arg[len("object="):].strip("[]").split(",") if n.strip()]
            if not objects:
                raise UserError("object=: no object name given")
        elif arg.startswith("-"):
            raise UserError(f"unknown option {arg!r} ({USAGE})")
        elif "=" in arg.lstrip("~") or arg.startswith("~"):
            overrides.append(arg)
        else:
            raise UserError(f"unexpected argument {arg!r}: expected KEY=VALUE ({USAGE})")
    return objects, overrides, quiet


def main(argv: list[str] | None = None) -> int:
    """Run ``icrcage cage``; returns the exit status (0, or 2 after an ``error:`` line)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if any(a in ("-h", "--help") for a in argv):
        print(__doc__.strip())
        return 0
    from icrcage.cli import setup_logging

    setup_logging()
    log = logging.getLogger("icrcage.cage")
    old = log.level
    try:
        objects, overrides, quiet = parse_args(argv)
        log.setLevel(logging.WARNING if quiet else logging.INFO)
        from icrcage import config
        from icrcage.cage.stage import check_section, object_names, run_object

        cfg = config.compose(overrides)
        section = check_section(config.stage(cfg, "cage"))
        features = cfg.get("features") or {}
        names = objects or object_names(section, features)
        for name in names:
            run_object(section, name, contacts=(features.get("contacts") or None),
                       tracking=cfg.get("tracking"))
        return 0
    except UserError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    finally:
        log.setLevel(old)


if __name__ == "__main__":
    sys.exit(main())
