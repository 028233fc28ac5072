"""``icrcage <stage> ...``: the pipeline's command line, one sub-command per stage.

Each stage's own CLI parses the rest of the arguments; this module only dispatches (importing a
stage's module when it is called), sets up logging and turns a :class:`~icrcage.errors.UserError`
into one line ``error: <message>`` on stderr with exit status 2.
"""

from __future__ import annotations

import errno
import importlib
import logging
import sys
from collections.abc import Sequence
from typing import NamedTuple

from icrcage import __version__
from icrcage.errors import UserError

class StageCommand(NamedTuple):
    """One ``icrcage <stage>``: the module whose ``main(argv) -> int`` runs it, the argv prefix
    handed to it, its usage line (the stage's own ``USAGE``, less ``usage: ``) and what it does."""

    module: str
    prefix: tuple[str, ...]
    usage: str
    description: str


#: stage -> its command; every stage reads ``icrcage <stage> [own keys] [-q] [KEY=VALUE ...]``
STAGES: dict[str, StageCommand] = {
    "mesh": StageCommand(
        "icrcage.mesh.cli", (),
        "icrcage mesh [object=NAME[,NAME...]] [out=DIR] [-q] [KEY=VALUE ...]",
        "prepare the objects' meshes: mesh.out_dir/<object>.ply + .json",
    ),
    "icr": StageCommand(
        "icrcage.icr.cli", (),
        "icrcage icr [-q] [KEY=VALUE ...] | icrcage icr MESH --theta DEG [--backend B] "
        "[--threads N] [--out DIR] [...] [icr.KEY=VALUE ...]",
        "the ICRs of every configured object into icr.out_dir, or of one MESH into --out DIR",
    ),
    "tables": StageCommand(
        "icrcage.report.cli", ("tables",),
        "icrcage tables [-q] [KEY=VALUE ...]",
        "tables 1 and 2 from the ICR summaries of icr.out_dir: report.tables_dir/table{1,2}",
    ),
    "figures": StageCommand(
        "icrcage.report.cli", ("figures",),
        "icrcage figures [object=NAME[,NAME...]] [-q] [KEY=VALUE ...]",
        "figures 8 and 9 of each object: report.figures_dir/fig{8,9}_<object>.png",
    ),
    "report": StageCommand(
        "icrcage.report.cli", ("report",),
        "icrcage report [results=DIR] [-q] [KEY=VALUE ...]",
        "the paper's index: every thesis table and figure, its status and published values: "
        "report.paper_dir/paper.{csv,md}",
    ),
    "cage": StageCommand(
        "icrcage.cage.cli", (),
        "icrcage cage [object=NAME] [-q] [KEY=VALUE ...]",
        "partial-cage scores of 2D grasps (OMPL + pymunk): cage.out_dir/<object>.parquet",
    ),
    "physics": StageCommand(
        "icrcage.physics.cli", (),
        "icrcage physics [object=NAME | correlations] [-q] [KEY=VALUE ...]",
        "physics-simulated grasp labels D_P (pymunk pinch, lift, shake): "
        "physics.out_dir/<object>.parquet",
    ),
    "features": StageCommand(
        "icrcage.grasp2d.cli", (),
        "icrcage features [-q] [KEY=VALUE ...]",
        "the 2D grasp feature table of chapter 4 (parquet, object JSON, figures)",
    ),
    "learn": StageCommand(
        "icrcage.learn.cli", (),
        "icrcage learn cv|predict|tables|figures|all [--OPTION VALUE ...] [-q] [KEY=VALUE ...]",
        "grasp-quality networks of chapter 4.5: 10-fold CV, tables 6-11, figures 17-40",
    ),
    "sweep": StageCommand(
        "icrcage.sweep_cli", (),
        "icrcage sweep plan|summary sweep='KEY=a,b ...' [overrides='...'] [sweep_name=NAME] "
        "[out=DIR]",
        "a config sweep's points (plan) and comparison (summary)",
    ),
    "survey": StageCommand(
        "icrcage.survey.cli", (),
        "icrcage survey plan|serve|invite NAME|export|tables [--OPTION VALUE ...] [KEY=VALUE ...]",
        "the grasp survey of chapter 4.3",
    ),
    "track": StageCommand(
        "icrcage.run_records", (),
        "icrcage track RECORD|DIR ... [--index FILE] [-q]",
        "log the jobs' MLflow run records (mlflow_run.json, e.g. of `icr --defer-track`) once",
    ),
}

LOG_FORMAT = "%(asctime)s %(levelname)s %(name)s: %(message)s"


def usage() -> str:
    width = max(len(s) for s in STAGES)
    indent = " " * (width + 4)
    lines = [
        "usage: icrcage <stage> [args ...]",
        "",
        "Regenerate the tables and figures of the ICR thesis, one stage at a time (the Snakefile runs",
        "them all). Stages read the Hydra tree in config/; pass key=value overrides, e.g.",
        "experiment=quick icr.thetas=[10,20].",
        "",
        "stages:",
    ]
    for name, command in STAGES.items():
        lines += [f"  {name:<{width}}  {command.description}", f"{indent}{command.usage}"]
    lines += ["", "icrcage <stage> --help shows a stage's arguments."]
    return "\n".join(lines)


class StderrHandler(logging.StreamHandler):
    """Writes to whatever ``sys.stderr`` is at each record, not the stream it saw when set up:
    a handler left on the root logger must not write to a stream that was closed since (pytest's
    capture of an earlier test, a redirected stderr)."""

    def __init__(self):
        super().__init__(sys.stderr)

    @property
    def stream(self):
        return sys.stderr

    @stream.setter
    def stream(self, value):
        pass


def setup_logging(level: int = logging.INFO) -> None:
    """INFO and above to stderr, short format; idempotent."""
    root = logging.getLogger()
    if not any(getattr(h, "_icrcage", False) for h in root.handlers):
        handler = StderrHandler()
        handler.setFormatter(logging.Formatter(LOG_FORMAT, datefmt="%H:%M:%S"))
        handler._icrcage = True  # type: ignore[attr-defined]
        root.addHandler(handler)
    root.setLevel(level)


def is_override(arg: str) -> bool:
    """Whether ``arg`` is a Hydra override: ``KEY=VALUE``, ``+KEY=VALUE`` or ``~KEY``."""
    return "=" in arg.lstrip("~") or arg.startswith("~")


def parse_stage_args(argv: Sequence[str], usage: str, keys: Sequence[str] = (),
                     paths: Sequence[str] = ()) -> tuple[dict, list[str], bool]:
    """Split a stage's arguments into its own ``KEY=a,b`` arguments, Hydra overrides and ``-q``.

    Parameters
    ----------
    argv : sequence of str
    usage : str
      The stage's usage line, quoted in the error messages.
    keys : sequence of str
      The stage's own keys (``object``, ``out``): ``object=a,b`` (or ``object=[a,b]``, repeated)
      gives ``{"object": ["a", "b"]}``; every other ``KEY=VALUE`` (or ``~KEY``) is an override.
    paths : sequence of str
      The stage's own keys that take one value as written (``out=DIR``; the last one counts).

    Returns
    -------
    own : dict
      key -> the list of values (``keys``) or the value (``paths``); keys not given are absent.
    overrides : list of str
    quiet : bool
    """
    own: dict[str, list[str]] = {}
    overrides: list[str] = []
    quiet = False
    for arg in argv:
        key = arg.split("=", 1)[0]
        if arg in ("-q", "--quiet"):
            quiet = True
        elif key in paths and "=" in arg:
            own[key] = arg[len(key) + 1:]
            if not own[key]:
                raise UserError(f"{key}=: no value given ({usage})")
        elif key in keys and "=" in arg:
            values = [v.strip() for v in arg[len(key) + 1:].strip("[]").split(",") if v.strip()]
            if not values:
                raise UserError(f"{key}=: no value given ({usage})")
            own[key] = own.get(key, []) + values
        elif arg.startswith("-"):
            raise UserError(f"unknown option {arg!r} ({usage})")
        elif is_override(arg):
            overrides.append(arg)
        else:
            raise UserError(f"unexpected argument {arg!r}: expected KEY=VALUE ({usage})")
    return own, overrides, quiet


def run_stage_cli(argv: Sequence[str] | None, doc: str, logger: str, body) -> int:
    """The frame of a stage's ``main``: ``--help`` prints ``doc``; ``body(argv, log)`` runs with
    logging set up; a :class:`UserError` becomes one line ``error: ...`` and exit status 2.

    ``body`` may set ``log``'s level (``-q``); it is restored afterwards.
    """
    args = list(sys.argv[1:] if argv is None else argv)
    if any(a in ("-h", "--help") for a in args):
        print(doc.strip())
        return 0
    setup_logging()
    log = logging.getLogger(logger)
    old = log.level
    try:
        return int(body(args, log) or 0)
    except UserError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    finally:
        log.setLevel(old)


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0] in ("-h", "--help", "help"):
        print(usage())
        return 0 if args else 2
    if args[0] in ("-V", "--version"):
        print(f"icrcage {__version__}")
        return 0
    name, rest = args[0], args[1:]
    if name not in STAGES:
        print(f"error: unknown stage {name!r} (choose from: {', '.join(STAGES)})", file=sys.stderr)
        return 2
    command = STAGES[name]
    setup_logging()
    try:
        module = importlib.import_module(command.module)
        if any(a in ("-h", "--help") for a in rest):  # the one usage line, then the stage's help
            print(f"usage: {command.usage}\n")
            sys.stdout.flush()
            try:
                return int(module.main([*command.prefix, *rest]) or 0)
            except SystemExit as exc:  # argparse's help
                return int(exc.code or 0)
        code = module.main([*command.prefix, *rest])
    except UserError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        # a full disk or a read-only folder met outside icrcage.outputs (a library's own file)
        if exc.errno not in (errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EACCES):
            raise
        from icrcage.outputs import write_error

        print(f"error: {write_error(exc.filename or 'output', exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130
    return int(code or 0)


if __name__ == "__main__":
    sys.exit(main())
