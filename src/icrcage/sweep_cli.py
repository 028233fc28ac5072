"""``icrcage sweep plan|summary``: the points of a config sweep, and their comparison.

    icrcage sweep plan sweep="features.theta_deg=10,20 learn.folds=3,5" [overrides="experiment=quick"] [sweep_name=NAME]
    icrcage sweep summary sweep=... [overrides=...] [sweep_name=NAME] [out=DIR]

``plan`` prints the grid: each point and the stage folders it uses (points that share a folder
share that stage's jobs). ``summary`` writes results/sweeps/<name>/summary.{csv,md}, figures/,
points/ and one MLflow run per point (see :mod:`icrcage.sweep_summary`); the workflow's
``sweep_summary`` rule runs it once every point's files exist. The arguments are those of
``snakemake --config overrides=... sweep=... sweep_name=...``, written the same way; the flags
``--sweep``, ``--overrides``, ``--name``, ``--out`` are aliases (a flag wins). See docs/sweeps.md.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from icrcage import config as icfg
from icrcage import sweep as sweeps
from icrcage.cli import run_stage_cli
from icrcage.errors import UserError
from icrcage.schemas import compose as compose_tree


#: ``key=value`` arguments -> the flag they stand for (Snakemake's ``--config`` names)
KEYS = {"sweep": "sweep", "overrides": "overrides", "sweep_name": "name", "out": "out"}
USAGE = ("usage: icrcage sweep plan|summary sweep='KEY=a,b ...' [overrides='...'] "
         "[sweep_name=NAME] [out=DIR]")


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="icrcage sweep", add_help=False)
    p.add_argument("step", choices=("plan", "summary"))
    p.add_argument("--sweep", default=None)
    p.add_argument("--overrides", default=None)
    p.add_argument("--name", default=None)
    p.add_argument("--out", default=None)
    p.add_argument("settings", nargs="*")
    return p


def parse_args(argv: list[str]) -> argparse.Namespace:
    """The step and its settings from flags or ``key=value`` words (a flag wins)."""
    try:
        args = _parser().parse_args(argv)
    except SystemExit:
        raise UserError(USAGE) from None
    for word in args.settings:
        key, sep, value = word.partition("=")
        if not sep or key not in KEYS:
            raise UserError(f"icrcage sweep: {word!r}: expected one of "
                            f"{', '.join(k + '=' for k in KEYS)} ({USAGE})")
        if getattr(args, KEYS[key]) is None:
            setattr(args, KEYS[key], value)
    if not args.sweep:
        raise UserError(f"icrcage sweep: no sweep given ({USAGE})")
    return args


def _body(argv: list[str], log) -> int:
    args = parse_args(argv)
    base = icfg.split_overrides(args.overrides or "")
    plan = sweeps.plan(base, args.sweep, args.name)
    if args.step == "plan":
        print(sweeps.describe(plan))
        return 0
    from icrcage.sweep_summary import write_summary

    tracking = icfg.section(compose_tree(base), "tracking")
    write_summary(plan, Path(args.out or plan.dir), tracking_section=tracking)
    return 0


def main(argv: list[str] | None = None) -> int:
    return run_stage_cli(argv, __doc__, "icrcage.sweep", _body)
