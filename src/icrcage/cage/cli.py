"""``icrcage cage``: the partial-cage scores of one 2D object's grasps from the command line.

    icrcage cage object=NAME [-q] [KEY=VALUE ...]
    python -m icrcage.cage.cli ...               (the same, without the top-level dispatcher)

``object=NAME`` names an object of the feature table: a known 2D object (config/objects2d/NAME.yaml)
or a silhouette of ``features.silhouettes`` (without it, every object of the stage runs, one after
another). Every other ``KEY=VALUE`` is a Hydra override of the whole
config tree, e.g. ``cage.planning.planner=RRTConnect``, ``cage.grasps=50`` or ``experiment=quick``;
the contacts follow ``features.contacts``. Writes ``cage.out_dir``/NAME.parquet and the figures
fig2_cage_NAME.png, fig3_cage_NAME.png under ``cage.figures_dir``, and logs the run to MLflow.
Progress goes to stderr (``-q``: warnings only). A bad value prints one line ``error: <reason>``
and the exit status is 2.
"""

from __future__ import annotations

import logging
import sys

USAGE = "usage: icrcage cage [object=NAME] [-q] [KEY=VALUE ...]"


def main(argv: list[str] | None = None) -> int:
    """Run ``icrcage cage``; returns the exit status (0, or 2 after an ``error:`` line)."""
    from icrcage.cli import run_stage_cli

    return run_stage_cli(argv, __doc__, "icrcage.cage", _run)


def _run(argv: list[str], log: logging.Logger) -> int:
    from icrcage import config
    from icrcage.schemas import compose as compose_tree
    from icrcage.cage.stage import check_section, object_names, run_object
    from icrcage.cli import parse_stage_args

    own, overrides, quiet = parse_stage_args(argv, USAGE, keys=("object",))
    log.setLevel(logging.WARNING if quiet else logging.INFO)
    cfg = compose_tree(overrides)
    section = check_section(config.section(cfg, "cage"))
    features = cfg.get("features") or {}
    for name in own.get("object") or object_names(section, features):
        run_object(section, name, contacts=(features.get("contacts") or None),
                   tracking=cfg.get("tracking"), features=features)
    return 0


if __name__ == "__main__":
    sys.exit(main())
