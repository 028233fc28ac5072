"""The shared frame of the stage command lines (icrcage.cli)."""

import logging

import pytest

from icrcage.cli import parse_stage_args, run_stage_cli
from icrcage.errors import UserError

USAGE = "usage: icrcage x [object=NAME] [out=DIR] [-q] [KEY=VALUE ...]"


def test_parse_stage_args_splits_own_keys_overrides_and_quiet():
    own, overrides, quiet = parse_stage_args(
        ["object=a,b", "object=[c]", "out=/tmp/x,y", "x.k=1", "~x.j", "+x.l=[1,2]", "-q"],
        USAGE, keys=("object",), paths=("out",))
    assert own == {"object": ["a", "b", "c"], "out": "/tmp/x,y"}
    assert overrides == ["x.k=1", "~x.j", "+x.l=[1,2]"] and quiet
    own, overrides, quiet = parse_stage_args(["object=a"], USAGE)  # not a key of this stage
    assert own == {} and overrides == ["object=a"] and not quiet


@pytest.mark.parametrize("argv,message", [
    (["--bogus"], "unknown option '--bogus'"),
    (["banana"], "unexpected argument 'banana': expected KEY=VALUE"),
    (["object="], "object=: no value given"),
    (["out="], "out=: no value given"),
])
def test_parse_stage_args_errors_name_the_argument(argv, message):
    with pytest.raises(UserError, match=message):
        parse_stage_args(argv, USAGE, keys=("object",), paths=("out",))


def test_run_stage_cli_help_errors_and_log_level(capsys):
    log = logging.getLogger("icrcage.test_cli")
    log.setLevel(logging.DEBUG)
    assert run_stage_cli(["--help"], "the doc\n", log.name, None) == 0
    assert capsys.readouterr().out == "the doc\n"

    def fails(argv, log):
        log.setLevel(logging.WARNING)
        raise UserError(f"{argv[0]}: broken")

    assert run_stage_cli(["x.ply"], "", log.name, fails) == 2
    assert capsys.readouterr().err.strip().splitlines()[-1] == "error: x.ply: broken"
    assert log.level == logging.DEBUG  # restored
    assert run_stage_cli(["a"], "", log.name, lambda argv, log: 3) == 3


def test_log_handler_follows_stderr_after_the_first_stream_is_closed(monkeypatch):
    """The root handler set up once writes to the current sys.stderr, not to a stream that has
    been closed since (a test's capture, a redirected stderr)."""
    import io

    from icrcage.cli import setup_logging

    first, second = io.StringIO(), io.StringIO()
    monkeypatch.setattr("sys.stderr", first)
    setup_logging()
    logging.getLogger("icrcage.test").info("to the first stream")
    first.close()
    monkeypatch.setattr("sys.stderr", second)
    logging.getLogger("icrcage.test").info("to the second stream")
    assert second.getvalue().rstrip().endswith("INFO icrcage.test: to the second stream")


# ---- one CLI style (issue 17): one usage line per stage ------------------------------------


def test_every_stage_help_starts_with_its_one_usage_line(capsys):
    """`icrcage <stage> --help` opens with the STAGES table's usage line, rc 0; `icrcage --help`
    lists that same line for every stage; a stage module's own USAGE (its error messages') is
    the same line."""
    import importlib

    from icrcage import cli

    assert cli.main(["--help"]) == 0
    overview = capsys.readouterr().out
    for name, command in cli.STAGES.items():
        assert command.usage.startswith(f"icrcage {name} ")
        assert command.usage in overview
        assert cli.main([name, "--help"]) == 0, name
        assert capsys.readouterr().out.splitlines()[0] == f"usage: {command.usage}"
    own = {"mesh": "USAGE", "icr": "USAGE", "cage": "USAGE", "physics": "USAGE",
           "features": "USAGE", "tables": "TABLES_USAGE", "figures": "FIGURES_USAGE",
           "report": "REPORT_USAGE",
           "sweep": "USAGE"}
    for name, constant in own.items():
        module = importlib.import_module(cli.STAGES[name].module)
        assert getattr(module, constant) == f"usage: {cli.STAGES[name].usage}", name
