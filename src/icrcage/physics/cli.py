"""``icrcage physics``: the physics labels D_P of one 2D object's grasps from the command line.

    icrcage physics object=NAME [-q] [KEY=VALUE ...]
    icrcage physics correlations [-q] [KEY=VALUE ...]
    python -m icrcage.physics.cli ...            (the same, without the top-level dispatcher)

``object=NAME`` names an object of the feature table (a known polygon or a silhouette; without
it, every object of the stage runs, one after another). ``correlations`` reads the feature table
and writes the Spearman table and figures of the features against D_P. Every other
``KEY=VALUE`` is a Hydra override of the whole config tree, e.g. ``physics.trials=4``,
``physics.grasps=50`` or ``experiment=quick``; the objects, contacts and friction angle follow
the ``features`` section. Writes ``physics.out_dir``/NAME.parquet and
``physics.figures_dir``/fig_physics_NAME.png, and logs the run to MLflow. Progress goes to
stderr (``-q``: warnings only). A bad value prints one line ``error: <reason>``, exit status 2.
"""

from __future__ import annotations

import logging
import sys

USAGE = "usage: icrcage physics [object=NAME | correlations] [-q] [KEY=VALUE ...]"


def main(argv: list[str] | None = None) -> int:
    """Run ``icrcage physics``; returns the exit status (0, or 2 after an ``error:`` line)."""
    from icrcage.cli import run_stage_cli

    return run_stage_cli(argv, __doc__, "icrcage.physics", _run)


def _run(argv: list[str], log: logging.Logger) -> int:
    from icrcage import config
    from icrcage.schemas import compose as compose_tree
    from icrcage.cli import parse_stage_args
    from icrcage.physics.settings import check_section, object_names
    from icrcage.physics.stage import run_object

    step = None
    if argv and argv[0] == "correlations":
        step, argv = argv[0], argv[1:]
    own, overrides, quiet = parse_stage_args(argv, USAGE, keys=("object",))
    log.setLevel(logging.WARNING if quiet else logging.INFO)
    cfg = compose_tree(overrides)
    section = check_section(config.section(cfg, "physics"))
    features = cfg.get("features") or {}
    if step == "correlations":
        from icrcage.physics.correlations import run_correlations

        run_correlations(section, features, tracking=cfg.get("tracking"))
        return 0
    for name in own.get("object") or object_names(section, features):
        run_object(section, name, features, tracking=cfg.get("tracking"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
