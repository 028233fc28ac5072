"""Command line of the report stage: ``icrcage tables``, ``icrcage figures`` and ``icrcage report``.

    icrcage tables [-q] [KEY=VALUE ...]
    icrcage figures [object=NAME[,NAME...]] [-q] [KEY=VALUE ...]
    icrcage report [results=DIR] [-q] [KEY=VALUE ...]

``tables``: Tables 1 and 2 (CSV + Markdown) from the ICR summaries under ``icr.out_dir``
(<object>/theta<θ>/<variant>/summary.json) into ``report.tables_dir``; the summaries' triangle
counts are checked against ``mesh.out_dir``/<object>.ply when that folder exists.
``figures``: Figures 8 and 9 (PNG) of each object (default ``report.figures.objects``, null: every
ICR object) from ``mesh.out_dir``/<object>.ply and its main variant's ICR output at
``icr.figure_theta`` (``icr.out_dir``/<object>/theta<θ>/<icr.backend>-t<icr.threads>/), into
``report.figures_dir``. ``report``: the paper's index (:mod:`icrcage.report.paper`), every thesis
table and figure with its status and the published-vs-regenerated headline, read from the folders
the tree names (with ``results=DIR``: those under ``results/`` taken under DIR) into
``report.paper_dir``/paper.{csv,md} (under DIR too); it only reads files. Every ``KEY=VALUE`` is a
Hydra override of the whole tree (``report.figures.dpi=150``,
``report.tables.table2.title=Spheres``, ``experiment=quick``).

The folders may also be named by the flags of earlier releases (what the Snakefile's rules
pass): ``tables --summaries DIR --out DIR [--meshes DIR]`` (the meshes are then checked only when
``--meshes`` is given) and ``figures --object NAME [--mesh PLY] [--icr DIR] [--out DIR]``; a flag
wins over its key. ``main(["tables", ...])`` / ``main(["figures", ...])`` / ``main(["report",
...])``: the top-level ``icrcage`` command hands its arguments here, subcommand first;
``tables_main``, ``figures_main`` and ``report_main`` take the arguments after the subcommand. A
bad input prints one line ``error: <message>`` and the exit status is 2.
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path
from typing import Sequence

from icrcage.errors import UserError
from icrcage.report.published import report_cfg

log = logging.getLogger("icrcage.report")

TABLES_USAGE = "usage: icrcage tables [-q] [KEY=VALUE ...]"
FIGURES_USAGE = "usage: icrcage figures [object=NAME[,NAME...]] [-q] [KEY=VALUE ...]"
REPORT_USAGE = "usage: icrcage report [results=DIR] [-q] [KEY=VALUE ...]"
#: what --help says above the flags: this docstring without its synopsis
HELP = __doc__.split("\n\n", 2)[2].strip()


def load_tree(overrides: Sequence[str]) -> dict:
    """The whole config tree for these ``key=value`` overrides, validated."""
    from icrcage.schemas import compose

    return compose(list(overrides))


def load_cfg(overrides: Sequence[str]) -> dict:
    """The effective report settings for these ``key=value`` overrides."""
    from icrcage.config import section as config_section

    return report_cfg(config_section(load_tree(overrides), "report"))


def _run(fn, argv: Sequence[str]) -> int:
    from icrcage.cli import setup_logging

    setup_logging()
    old = log.level
    try:
        fn(list(argv))
    except UserError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    finally:
        log.setLevel(old)
    return 0


def folder(section: dict, key: str, name: str, default: str) -> Path:
    """The folder ``section[key]`` names (``name``: the dotted key, for the message); a tree
    without the key (an older config/) gets ``default``."""
    value = section.get(key, default)
    if not value or not str(value).strip():
        raise UserError(f"{name}: no folder given")
    return Path(str(value))


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line ``error: ...``, rc 2, instead of argparse's usage + exit
        raise UserError(f"{self.prog}: {message}")


def _parse(parser: argparse.ArgumentParser, argv: list[str], usage: str,
           keys: Sequence[str] = (), paths: Sequence[str] = ()) -> tuple[argparse.Namespace, dict, dict]:
    """The alias flags, the stage's own ``KEY=a,b`` (``keys``) and ``KEY=DIR`` (``paths``)
    arguments and the composed tree."""
    from icrcage.cli import parse_stage_args

    parser.add_argument("-q", "--quiet", action="store_true", help="warnings only")
    parser.add_argument("overrides", nargs="*", metavar="KEY=VALUE", help="config overrides")
    args = parser.parse_intermixed_args(argv)
    own, overrides, _ = parse_stage_args(args.overrides, usage, keys=keys, paths=paths)
    log.setLevel(logging.WARNING if args.quiet else logging.INFO)
    return args, own, load_tree(overrides)


def _tables(argv: list[str]) -> None:
    from icrcage.config import section as config_section
    from icrcage.report.tables import make_tables
    from icrcage.tracking import stage_run

    p = _Parser(prog="icrcage tables", usage=argparse.SUPPRESS, description=HELP,
                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--summaries", type=Path, default=None,
                   help="alias of icr.out_dir=DIR: root of <object>/theta<θ>/<variant>/summary.json")
    p.add_argument("--out", type=Path, default=None, help="alias of report.tables_dir=DIR")
    p.add_argument("--meshes", type=Path, default=None,
                   help="processed meshes folder (<object>.ply): check the summaries' triangle counts")
    args, _, tree = _parse(p, argv, TABLES_USAGE)
    cfg = report_cfg(config_section(tree, "report"))
    summaries = args.summaries or folder(config_section(tree, "icr"), "out_dir", "icr.out_dir",
                                         "results/icr")
    out = args.out or folder(cfg, "tables_dir", "report.tables_dir", "results/tables")
    meshes = args.meshes
    if meshes is None and args.summaries is None:  # the key=value form: the configured meshes
        meshes = folder(config_section(tree, "mesh"), "out_dir", "mesh.out_dir", "results/meshes")
        if not meshes.is_dir():
            log.info("%s: no such folder, the summaries' triangle counts are not checked", meshes)
            meshes = None

    # the paper's index is `icrcage report`'s: its folder is no parameter of the tables
    params = {k: v for k, v in cfg.items() if k != "paper_dir"}
    with stage_run("tables", params={"summaries": str(summaries), **params}) as run:
        tables = make_tables(summaries, out, cfg, meshes_dir=meshes)
        for name, frame in tables.items():
            run.log_metrics({f"{name}_rows": len(frame)})
            for ext in ("csv", "md"):
                run.log_artifact(out / f"{name}.{ext}")


def figure_objects(tree: dict) -> list[str]:
    """The objects ``icrcage figures`` draws by default: ``report.figures.objects``, else every
    ICR object (``icr.objects``, else the mesh section's)."""
    from icrcage.config import section as config_section
    from icrcage.mesh.sources import object_names

    figures = report_cfg(config_section(tree, "report")).get("figures") or {}
    icr = config_section(tree, "icr")
    return list(figures.get("objects") or icr.get("objects") or object_names(config_section(tree, "mesh")))


def _figures(argv: list[str]) -> None:
    from icrcage import config as icfg
    from icrcage.report.figures import make_figures
    from icrcage.tracking import stage_run

    p = _Parser(prog="icrcage figures", usage=argparse.SUPPRESS, description=HELP,
                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--object", dest="name", default=None, help="alias of object=NAME")
    p.add_argument("--mesh", type=Path, default=None,
                   help="the processed mesh PLY the ICR ran on (default mesh.out_dir/NAME.ply)")
    p.add_argument("--icr", type=Path, default=None,
                   help="ICR output folder (summary.json, element_q.npz[, regions.npz]; default "
                        "icr.out_dir/NAME/theta<icr.figure_theta>/<main variant>)")
    p.add_argument("--out", type=Path, default=None, help="alias of report.figures_dir=DIR")
    args, own, tree = _parse(p, argv, FIGURES_USAGE, keys=("object",))
    cfg = report_cfg(icfg.section(tree, "report"))
    icr = icfg.section(tree, "icr")
    names = ([args.name] if args.name else []) + own.get("object", [])
    names = names or figure_objects(tree)
    if len(names) != 1 and (args.mesh or args.icr):
        raise UserError(f"--mesh/--icr name one object's files, but {len(names)} objects "
                        f"are drawn ({', '.join(names)}): name one with object=NAME")
    out = args.out or folder(cfg, "figures_dir", "report.figures_dir", "results/figures")
    meshes = folder(icfg.section(tree, "mesh"), "out_dir", "mesh.out_dir",
                    "results/meshes")
    icr_root = folder(icr, "out_dir", "icr.out_dir", "results/icr")
    run_dir = Path(f"theta{icfg.theta_label(icr['figure_theta'])}", icfg.main_variant(icr))
    for name in names:
        mesh = args.mesh or meshes / f"{name}.ply"
        icr_dir = args.icr or icr_root / name / run_dir
        params = {"object": name, "mesh": str(mesh), "icr": str(icr_dir),
                  **cfg.get("figures", {})}
        with stage_run("figures", params=params, run_name=f"figures-{name}") as run:
            for path in make_figures(name, mesh, icr_dir, out, cfg):
                run.log_artifact(path)


def _report(argv: list[str]) -> None:
    from icrcage import config as icfg
    from icrcage.report.paper import write_paper
    from icrcage.tracking import stage_run

    p = _Parser(prog="icrcage report", usage=argparse.SUPPRESS, description=HELP,
                formatter_class=argparse.RawDescriptionHelpFormatter)
    _, own, tree = _parse(p, argv, REPORT_USAGE, paths=("results",))
    cfg = report_cfg(icfg.section(tree, "report"))
    root = Path(own["results"]) if "results" in own else None
    out = folder(cfg, "paper_dir", "report.paper_dir", "results/report")
    if root is not None and not out.is_absolute() and out.parts[:1] == ("results",):
        out = Path(root, *out.parts[1:])
    params = {"results": str(root) if root is not None else "", "paper_dir": str(out)}
    with stage_run("paper", params=params, run_name="paper") as run:
        frame, paths = write_paper(tree, out, root)
        counts = frame["status"].value_counts()
        for status, n in counts.items():
            log.info("report: %d %s", n, status)
        run.log_metrics({"items": len(frame),
                         "regenerated": int(frame["status"].str.startswith("regenerated").sum()),
                         "cells_compared": int(frame["cells_compared"].sum())})
        for path in paths:
            run.log_artifact(path)
        log.info("report: wrote %s and %s (%d items)", paths[0], paths[1], len(frame))


def tables_main(argv: Sequence[str] | None = None) -> int:
    """``icrcage tables`` with the arguments after the subcommand; returns the exit status."""
    return _run(_tables, sys.argv[1:] if argv is None else argv)


def figures_main(argv: Sequence[str] | None = None) -> int:
    """``icrcage figures`` with the arguments after the subcommand; returns the exit status."""
    return _run(_figures, sys.argv[1:] if argv is None else argv)


def report_main(argv: Sequence[str] | None = None) -> int:
    """``icrcage report`` with the arguments after the subcommand; returns the exit status."""
    return _run(_report, sys.argv[1:] if argv is None else argv)


def main(argv: Sequence[str] | None = None) -> int:
    """Dispatch ``tables ...``, ``figures ...`` or ``report ...``; returns the exit status (0, or 2
    on bad input)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    commands = {"tables": tables_main, "figures": figures_main, "report": report_main}
    if not argv or argv[0] not in commands:
        print("usage: icrcage {tables,figures,report} ...", file=sys.stderr)
        return 2
    return commands[argv[0]](argv[1:])


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
