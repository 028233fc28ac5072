"""Command line of the report stage: ``icrcage tables`` and ``icrcage figures``.

``main(["tables", ...])`` / ``main(["figures", ...])`` (the top-level ``icrcage`` command hands its
arguments here, subcommand first); ``tables_main`` and ``figures_main`` take the arguments after
the subcommand. Trailing ``key=value`` arguments are config overrides (Hydra syntax, e.g.
``report.figures.dpi=150``), composed by :mod:`icrcage.config`; the ``report`` section is merged
over :data:`icrcage.report.published.DEFAULT_REPORT_CFG`. Bad inputs print ``error: <message>``
on one line and return 2.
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


def load_cfg(overrides: Sequence[str]) -> dict:
    """The effective report settings for these ``key=value`` overrides."""
    for item in overrides:
        if "=" not in item or item.startswith("="):
            raise UserError(f"{item!r}: expected a config override key=value")
    from icrcage.config import stage
    from icrcage.schemas import compose

    return report_cfg(stage(compose(list(overrides)), "report"))


def _run(fn, argv: Sequence[str]) -> int:
    from icrcage.cli import setup_logging

    setup_logging()
    try:
        fn(list(argv))
    except UserError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


def _tables(argv: list[str]) -> None:
    from icrcage.report.tables import make_tables

    p = argparse.ArgumentParser(prog="icrcage tables",
                                description="Tables 1 and 2 (CSV + Markdown) from the ICR summaries.")
    p.add_argument("--summaries", type=Path, default=Path("results/icr"),
                   help="root of <object>/theta<θ>/<variant>/summary.json (default: results/icr)")
    p.add_argument("--out", type=Path, default=Path("results/tables"),
                   help="output folder for table1.csv/.md, table2.csv/.md (default: results/tables)")
    p.add_argument("--meshes", type=Path, default=None,
                   help="processed meshes folder (<object>.ply): check the summaries' triangle counts")
    p.add_argument("overrides", nargs="*", metavar="key=value", help="config overrides")
    args = p.parse_args(argv)
    cfg = load_cfg(args.overrides)
    from icrcage.tracking import stage_run

    with stage_run("tables", params={"summaries": str(args.summaries), **cfg}) as run:
        tables = make_tables(args.summaries, args.out, cfg, meshes_dir=args.meshes)
        for name, frame in tables.items():
            run.log_metrics({f"{name}_rows": len(frame)})
            for ext in ("csv", "md"):
                run.log_artifact(args.out / f"{name}.{ext}")


def _figures(argv: list[str]) -> None:
    from icrcage.report.figures import make_figures

    p = argparse.ArgumentParser(prog="icrcage figures",
                                description="Figures 8 and 9 (PNG) for one object's ICR output.")
    p.add_argument("--object", required=True, dest="name", help="object name (used in the file names)")
    p.add_argument("--mesh", required=True, type=Path, help="the processed mesh PLY the ICR ran on")
    p.add_argument("--icr", required=True, type=Path,
                   help="ICR output folder (summary.json, element_q.npz[, regions.npz])")
    p.add_argument("--out", type=Path, default=Path("results/figures"),
                   help="output folder for fig8_<object>.png, fig9_<object>.png (default: results/figures)")
    p.add_argument("overrides", nargs="*", metavar="key=value", help="config overrides")
    args = p.parse_args(argv)
    cfg = load_cfg(args.overrides)
    from icrcage.tracking import stage_run

    params = {"object": args.name, "mesh": str(args.mesh), "icr": str(args.icr),
              **cfg.get("figures", {})}
    with stage_run("figures", params=params, run_name=f"figures-{args.name}") as run:
        for path in make_figures(args.name, args.mesh, args.icr, args.out, cfg):
            run.log_artifact(path)


def tables_main(argv: Sequence[str] | None = None) -> int:
    """``icrcage tables`` with the arguments after the subcommand; returns the exit status."""
    return _run(_tables, sys.argv[1:] if argv is None else argv)


def figures_main(argv: Sequence[str] | None = None) -> int:
    """``icrcage figures`` with the arguments after the subcommand; returns the exit status."""
    return _run(_figures, sys.argv[1:] if argv is None else argv)


def main(argv: Sequence[str] | None = None) -> int:
    """Dispatch ``tables ...`` or ``figures ...``; returns the exit status (0, or 2 on bad input)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    commands = {"tables": tables_main, "figures": figures_main}
    if not argv or argv[0] not in commands:
        print("usage: icrcage {tables,figures} ...", file=sys.stderr)
        return 2
    return commands[argv[0]](argv[1:])


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
