"""``icrcage survey``: the grasp survey of thesis §4.3 from the command line.

    icrcage survey plan [--table P] [--predictions P] [--out P] [KEY=VALUE ...]
    icrcage survey serve [--plan PLAN] [--db DB] [--host 127.0.0.1] [--port 8000] [--objects-dir DIR] [KEY=VALUE ...]
    icrcage survey invite NAME [--db DB] [--base-url URL]
    icrcage survey export [--db DB] [--out DIR] [--pool NAME]
    icrcage survey tables [--table P] [--predictions P] [KEY=VALUE ...]

``plan``: the grasps of the survey (survey.kind expert: grouped by the predictions of the
survey.predictions network, default learn.out_dir/predictions/D_S.parquet; volunteer: random
force-closure grasps) -> survey.out_dir/<survey.name>/plan.parquet. ``serve``: the web app on
that plan (default) and the database survey.db (default results/survey/survey.db; a path for
SQLite or an SQLAlchemy URL); the objects are read from features.objects_dir. ``invite``: adds a
rater and prints the personal link (base URL default http://<survey.host>:<survey.port>). ``export``: one label
file D_<rater>.csv per rater (+ duplicates_D_<rater>.csv) under DIR (default
survey.out_dir/<survey.name>/raters); --pool NAME: one file NAME.csv of every rater's answers
averaged (D_V). ``tables``: agreement, consistency and Krippendorff's alpha of the rater files of
survey.raters, under survey.tables_dir.

Every ``KEY=VALUE`` is a Hydra override of the whole tree (``survey.kind=volunteer``,
``experiment=quick``). A bad input prints one line ``error: <reason>`` and the exit status is 2.
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from icrcage.errors import UserError
from icrcage.schemas import compose as compose_tree

STEPS = ("plan", "serve", "invite", "export", "tables")


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, through UserError, instead of argparse's usage + exit
        raise UserError(f"icrcage survey: {message}")


def parser() -> argparse.ArgumentParser:
    p = _Parser(prog="icrcage survey", add_help=False)
    p.add_argument("step", choices=STEPS)
    p.add_argument("--table")
    p.add_argument("--predictions")
    p.add_argument("--out")
    p.add_argument("--plan")
    p.add_argument("--db")
    p.add_argument("--host")
    p.add_argument("--port", type=int)
    p.add_argument("--objects-dir")
    p.add_argument("--base-url")
    p.add_argument("--pool")
    p.add_argument("-q", "--quiet", action="store_true")
    p.add_argument("rest", nargs="*")
    return p


def main(argv: list[str] | None = None) -> int:
    """Run ``icrcage survey``; returns the exit status (0, or 2 after an ``error:`` line)."""
    from icrcage.cli import run_stage_cli

    return run_stage_cli(argv, __doc__, "icrcage.survey", _run)


def _run(argv: list[str], log: logging.Logger) -> int:
    from icrcage.cli import is_override

    if not argv:
        raise UserError(f"icrcage survey: name a step ({', '.join(STEPS)}); --help shows them")
    args = parser().parse_intermixed_args(argv)
    log.setLevel(logging.WARNING if args.quiet else logging.INFO)
    names = [a for a in args.rest if not is_override(a)]
    overrides = [a for a in args.rest if is_override(a)]
    if args.step == "invite":
        if len(names) != 1:
            raise UserError("icrcage survey invite: give exactly one rater NAME "
                            "(quote a name with spaces)")
    elif names:
        raise UserError(f"unexpected argument {names[0]!r}: expected KEY=VALUE")
    from icrcage import config

    from .settings import check_section, plan_path

    cfg = compose_tree(overrides)
    survey = check_section(config.section(cfg, "survey"))
    features, learn = config.section(cfg, "features"), config.section(cfg, "learn")
    tracking = cfg.get("tracking")
    table = args.table or str(Path(features["out_dir"]) / "features.parquet")
    predictions = args.predictions or str(Path(learn["out_dir"]) / "predictions"
                                          / f"{survey['predictions']}.parquet")
    db = args.db or survey["db"]
    if args.step == "plan":
        from .plan import run_plan

        run_plan(survey, features, table, predictions, args.out, tracking)
    elif args.step == "serve":
        serve(survey, args.plan or str(plan_path(survey)), db, args.host or survey["host"],
              args.port or survey["port"], args.objects_dir or features["objects_dir"], log)
    elif args.step == "invite":
        from .store import Store

        token = Store(db).invite(names[0])
        base_url = args.base_url or f"http://{survey['host']}:{survey['port']}"
        print(f"{base_url.rstrip('/')}/s/{token}")
    elif args.step == "export":
        from .export import answer_counts, export
        from .store import Store

        store = Store(db, create=False)
        out = Path(args.out) if args.out else Path(survey["out_dir"]) / str(survey["name"]) / "raters"
        written = export(store, out, args.pool)
        counts = answer_counts(store)
        log.info("survey export: %d raters (%s) -> %s", len(counts),
                 ", ".join(f"{k}: {v} answers" for k, v in counts.items()), out)
        for path in written:
            print(path)
    else:
        from .tables import run_tables

        run_tables(survey, features, table, predictions, tracking)
    return 0


def serve(survey: dict, plan_file, db, host: str, port: int, objects_dir, log) -> None:
    """Run the web app until interrupted (uvicorn, one process)."""
    import uvicorn

    from .app import create_app, load_objects
    from .plan import read_plan
    from .store import Store

    plan = read_plan(plan_file)
    store = Store(db)
    objects = load_objects(objects_dir, list(dict.fromkeys(plan["object"])))
    app = create_app(store, plan, survey["kind"], objects)
    if not 0 < int(port) < 65536:
        raise UserError(f"--port {port}: not a TCP port")
    _check_address(host, int(port))
    log.info("survey: %s plan %s (%d grasps), database %s, on http://%s:%d/ ; invite raters with "
             "`icrcage survey invite NAME`", survey["kind"], plan_file, len(plan), store.label,
             host, int(port))
    config = uvicorn.Config(app, host=host, port=int(port), log_level="warning", access_log=False)
    server = uvicorn.Server(config)
    try:
        server.run()
    except (OSError, SystemExit) as exc:  # uvicorn exits when it cannot bind
        reason = getattr(exc, "strerror", None) or "the server did not start"
        raise UserError(f"{host}:{port}: cannot serve ({reason})") from None
    if not server.started:
        raise UserError(f"{host}:{port}: the server did not start (is the port in use?)")


def _check_address(host: str, port: int) -> None:
    """UserError (one line) when ``host:port`` cannot be bound (in use, not an address here),
    before uvicorn tries and logs its own message."""
    import socket

    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except socket.gaierror as exc:
        raise UserError(f"--host {host}: not an address ({exc.strerror})") from None
    family, kind, proto, _, address = infos[0]
    with socket.socket(family, kind, proto) as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as uvicorn binds
        try:
            probe.bind(address)
        except OSError as exc:
            raise UserError(f"{host}:{port}: cannot serve ({exc.strerror})") from None


if __name__ == "__main__":
    sys.exit(main())
