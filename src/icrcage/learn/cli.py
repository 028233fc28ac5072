"""``icrcage learn``: the grasp-quality networks of thesis §4.5 from the command line.

    icrcage learn cv --dataset D --structure S [--drop F] [--table P] [--out DIR] [KEY=VALUE ...]
    icrcage learn predict --dataset D [--table P] [--out P] [--model-out P] [KEY=VALUE ...]
    icrcage learn tables [--table P] [--cage] [KEY=VALUE ...]
    icrcage learn figures [--table P] [--objects-dir DIR] [--objects A,B,...] [KEY=VALUE ...]
    icrcage learn all [KEY=VALUE ...]        (every step in this process, one after the other)

``cv``: k-fold cross-validation of one structure (N_t1 ... N_m20d) on one dataset (D_S, a user
label file's stem, a combination like D_ab), ``--drop f_x`` without one feature (Table 11); writes
cv.json, oof.parquet and models.pt under learn.out_dir/cv/<dataset>/<structure>/ (ablation:
learn.out_dir/ablation/<dataset>/without_<f>/). ``predict``: the best structure (learn.best)
trained on all rows of a dataset, predicting every grasp: learn.out_dir/predictions/<dataset>.parquet.
``tables``: Tables 6, 7, 11 and the comparisons under learn.tables_dir (``--cage``: f_pc is part
of the ablation). ``figures``: every figure under learn.figures_dir, Figures 17 (classes) and 18
(training loss), and the best grasps of every object (Figures 19-40). The feature table defaults
to features.out_dir/features.parquet.

Every ``KEY=VALUE`` is a Hydra override of the whole tree (``learn.folds=3``,
``learn.train.iterations=20``, ``experiment=quick``). A bad input prints one line
``error: <reason>`` and the exit status is 2.
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from icrcage.errors import UserError
from icrcage.schemas import compose as compose_tree

STEPS = ("cv", "predict", "tables", "figures", "all")


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, through UserError, instead of argparse's usage + exit
        raise UserError(f"icrcage learn: {message}")


def parser() -> argparse.ArgumentParser:
    p = _Parser(prog="icrcage learn", add_help=False)
    p.add_argument("step", choices=STEPS)
    p.add_argument("--dataset")
    p.add_argument("--structure")
    p.add_argument("--drop")
    p.add_argument("--table")
    p.add_argument("--out")
    p.add_argument("--model-out")
    p.add_argument("--objects-dir")
    p.add_argument("--objects")
    p.add_argument("--cage", action="store_true")
    p.add_argument("-q", "--quiet", action="store_true")
    p.add_argument("overrides", nargs="*")
    return p


def main(argv: list[str] | None = None) -> int:
    """Run ``icrcage learn``; returns the exit status (0, or 2 after an ``error:`` line)."""
    from icrcage.cli import run_stage_cli

    return run_stage_cli(argv, __doc__, "icrcage.learn", _run)


def _run(argv: list[str], log: logging.Logger) -> int:
    if not argv:
        raise UserError(f"icrcage learn: name a step ({', '.join(STEPS)}); --help shows them")
    args = parser().parse_intermixed_args(argv)
    from icrcage.cli import is_override

    for o in args.overrides:
        if not is_override(o):
            raise UserError(f"unexpected argument {o!r}: expected KEY=VALUE")
    log.setLevel(logging.WARNING if args.quiet else logging.INFO)
    run(args)
    return 0


def run(args) -> None:
    """Run one step (``args.step``) on the tree composed with ``args.overrides``."""
    from icrcage import config

    from . import stage
    from .cv import run_cv
    from .figures import run_figures
    from .prediction import run_predict
    from .tables import run_tables

    cfg = compose_tree(args.overrides)
    learn, features = config.section(cfg, "learn"), config.section(cfg, "features")
    tracking = cfg.get("tracking")
    table = args.table or str(Path(features.get("out_dir", "results/features")) / "features.parquet")
    objects_dir = args.objects_dir or features.get("objects_dir", "results/objects2d")
    cage = args.cage or bool((cfg.get("cage") or {}).get("enabled", False))

    def need(name):
        value = getattr(args, name)
        if not value:
            raise UserError(f"icrcage learn {args.step}: --{name} is required")
        return value

    if args.step == "cv":
        run_cv(learn, features, table, need("dataset"), need("structure"), args.drop, args.out,
               tracking)
    elif args.step == "predict":
        run_predict(learn, features, table, need("dataset"), args.out, args.model_out, tracking)
    elif args.step == "tables":
        run_tables(learn, features, table, cage, tracking)
    elif args.step == "figures":
        run_figures(learn, features, table, _objects(args, features), objects_dir, tracking)
    else:  # all, in this process
        stage.run_all(learn, features, table, _objects(args, features), objects_dir, cage, tracking)


def _objects(args, features) -> list[str]:
    if args.objects:
        return [o for o in args.objects.split(",") if o]
    from icrcage.grasp2d.stage import object_names

    return object_names(features)


if __name__ == "__main__":
    sys.exit(main())
