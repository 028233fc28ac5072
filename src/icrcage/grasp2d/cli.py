"""``icrcage features``: the feature table of thesis chapter 4 from the command line.

    icrcage features [-q] [KEY=VALUE ...]
    python -m icrcage.grasp2d.cli ...            (the same, without the top-level dispatcher)

Every ``KEY=VALUE`` is a Hydra override of the whole config tree, e.g. ``features.theta_deg=15``,
``'features.labels.files=[labels/D_a.csv]'``, ``features.figures.enabled=false`` or
``experiment=quick``. Writes ``features.out_dir``/features.parquet (+ datasets.csv, datasets.md),
``features.objects_dir``/<object>.json and the figures under ``features.figures_dir``, and logs
the run to MLflow. Progress goes to stderr (``-q``: warnings only). A bad input prints one line
``error: <reason>`` (naming the object or the file and line) and the exit status is 2.
"""

from __future__ import annotations

import logging
import sys

from icrcage.errors import UserError

USAGE = "usage: icrcage features [-q] [KEY=VALUE ...]"


def parse_args(argv: list[str]) -> tuple[list[str], bool]:
    """Split the arguments into (overrides, quiet)."""
    overrides, quiet = [], False
    for arg in argv:
        if arg in ("-q", "--quiet"):
            quiet = True
        elif arg.startswith("-"):
            raise UserError(f"unknown option {arg!r} ({USAGE})")
        elif "=" in arg.lstrip("~") or arg.startswith("~"):
            overrides.append(arg)
        else:
            raise UserError(f"unexpected argument {arg!r}: expected KEY=VALUE ({USAGE})")
    return overrides, quiet


def compose_config(overrides: list[str]) -> dict:
    """The whole config tree after ``overrides`` (:func:`icrcage.config.compose`)."""
    from icrcage import config

    return config.compose(list(overrides))


def main(argv: list[str] | None = None) -> int:
    """Run ``icrcage features``; returns the exit status (0, or 2 after an ``error:`` line)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if any(a in ("-h", "--help") for a in argv):
        print(__doc__.strip())
        return 0
    from icrcage.cli import setup_logging

    setup_logging()
    log = logging.getLogger("icrcage.grasp2d")
    old = log.level
    try:
        overrides, quiet = parse_args(argv)
        log.setLevel(logging.WARNING if quiet else logging.INFO)
        cfg = compose_config(overrides)
        from icrcage.grasp2d.stage import run_stage

        run_stage(cfg["features"], tracking=cfg.get("tracking"))
        return 0
    except UserError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    finally:
        log.setLevel(old)


if __name__ == "__main__":
    sys.exit(main())
