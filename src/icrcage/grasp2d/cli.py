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

USAGE = "usage: icrcage features [-q] [KEY=VALUE ...]"


def compose_config(overrides: list[str]) -> dict:
    """The whole config tree after ``overrides`` (:func:`icrcage.config.compose`)."""
    from icrcage import config
    from icrcage.schemas import compose as compose_tree

    return compose_tree(list(overrides))


def main(argv: list[str] | None = None) -> int:
    """Run ``icrcage features``; returns the exit status (0, or 2 after an ``error:`` line)."""
    from icrcage.cli import run_stage_cli

    return run_stage_cli(argv, __doc__, "icrcage.grasp2d", _run)


def _run(argv: list[str], log: logging.Logger) -> int:
    from icrcage.cli import parse_stage_args
    from icrcage.grasp2d.stage import run_stage

    _, overrides, quiet = parse_stage_args(argv, USAGE)
    log.setLevel(logging.WARNING if quiet else logging.INFO)
    cfg = compose_config(overrides)
    run_stage(cfg["features"], tracking=cfg.get("tracking"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
