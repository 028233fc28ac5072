"""Every shell command the README shows (its ```bash blocks) runs, or is checked where it cannot;
so does every command of the pages the README sends its reference sections to (``GUIDES``).

A command the README shows is a promise; issue 16 found one (``--config overrides="... 'icr.objects=
[banana,cup]'"``) that stopped with ``No closing quotation``. Here each command of every ```bash
block is checked by its kind, and a command of a kind this module does not know fails the test, so
a new README command needs a check here:

* ``.venv/bin/snakemake ...``: run with ``-n`` (a dry run: the DAG is built, the config composed
  and validated) in its own copy of the workflow, with the ``export``\\ s shown above it (as in
  one shell session that follows the README);
* ``.venv/bin/icrcage ...``: run as it is, in process (``icrcage.cli.main``), in a workflow copy;
* ``make <target> [VAR=value]``: ``make -n`` (the targets rebuild ``.venv`` or run for minutes):
  the target exists and every script its recipe calls exists;
* the set-up lines of the installation (``python3.11 -m venv``, ``pip install``): they rebuild
  ``.venv``, so only checked to be what ``scripts/bootstrap.sh`` says it runs;
* ``mlflow server ...`` (needs a PostgreSQL server): every option is one of ``mlflow server``;
* ``.venv/bin/mlflow ui ...`` (a server until Ctrl-C): every option is one of ``mlflow ui``;
* ``benchmarks/gpu_check.sh ...`` (network or a GPU): the script exists, is executable, parses
  (``bash -n``) and takes the option shown.

Placeholders become values of this machine: ``<partition>`` -> ``local``, ``/shared/scans`` -> a
folder holding one small mesh. The exports of one page hold for the commands below them on that page.
"""

from __future__ import annotations

import json
import os
import re
import shlex
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
from conftest import REPO, copy_workflow, workflow_env

BIN = Path(sys.executable).parent
PLACEHOLDERS = {"<partition>": "local"}
#: the README and the pages its sections point to for the commands it no longer shows itself
GUIDES = ("README.md", "docs/install.md", "docs/cluster.md", "docs/gpu.md")


def readme_commands(text: str) -> list[tuple[int, int, str]]:
    """(block, line, command) of every command in the ```bash blocks of ``text``: continuation
    lines joined, comments and blank lines dropped."""
    out, block, in_bash, pending, start = [], 0, False, "", 0
    for number, raw in enumerate(text.splitlines(), 1):
        line = raw.strip()
        if line.startswith("```"):
            in_bash = line == "```bash" and not in_bash
            block += in_bash
            continue
        if not in_bash:
            continue
        if not pending:
            start = number
        words = shlex.split(pending + line, comments=True) if not line.endswith("\\") else None
        if line.endswith("\\"):
            pending += line[:-1] + " "
            continue
        pending = ""
        if words:
            out.append((block, start, shlex.join(words)))
    return out


#: (page, "page:line", command) of every command of the GUIDES
COMMANDS = [(page, f"{page}:{line}", command) for page in GUIDES
            for _, line, command in readme_commands((REPO / page).read_text())]


def test_the_readme_has_commands_of_every_kind():
    kinds = {kind_of(c) for _, _, c in COMMANDS}
    assert {"snakemake", "icrcage", "make", "setup", "export"} <= kinds, kinds
    assert len(COMMANDS) >= 20


def kind_of(command: str) -> str:
    argv = shlex.split(command)
    head = argv[0]
    if head == "export":
        return "export"
    if head == ".venv/bin/snakemake":
        return "snakemake"
    if head == ".venv/bin/icrcage":
        return "icrcage"
    if head == "make":
        return "make"
    if head in ("python3.11",) or argv[:4] == [".venv/bin/python", "-m", "pip", "install"]:
        return "setup"
    if head == "mlflow" and argv[1:2] == ["server"]:
        return "mlflow-server"
    if head == ".venv/bin/mlflow" and argv[1:2] == ["ui"]:
        return "mlflow-ui"
    if head == "benchmarks/gpu_check.sh":
        return "gpu-check"
    return "unknown"


def substituted(command: str, scans: Path) -> list[str]:
    for key, value in PLACEHOLDERS.items():
        command = command.replace(key, value)
    return shlex.split(command.replace("/shared/scans", str(scans)))


@pytest.fixture(scope="module")
def scans(tmp_path_factory):
    """The README's ``/shared/scans``: a folder of user meshes (one small sphere)."""
    from icrcage.mesh.io import write_ply
    from icrcage.mesh.primitives import ico_sphere

    folder = tmp_path_factory.mktemp("scans")
    write_ply(folder / "scan_sphere.ply", *ico_sphere(2))
    return folder


def test_every_readme_command_has_a_check():
    unknown = [(line, c) for _, line, c in COMMANDS if kind_of(c) == "unknown"]
    assert not unknown, f"README commands without a check in this test: {unknown}"


def test_readme_snakemake_commands_dry_run(tmp_path, scans):
    """Each snakemake command with -n, in its own workflow copy, with the exports above it on its
    page (a command shown twice runs once, with the exports of its first page); run two at a time
    (each is mostly the config compose and the DAG)."""
    envs: dict[str, dict[str, str]] = {}
    runs, seen = [], set()
    for page, line, command in COMMANDS:
        env = envs.setdefault(page, {})
        if kind_of(command) == "export":
            name, _, value = substituted(command, scans)[1].partition("=")
            env[name] = value
        elif kind_of(command) == "snakemake" and command not in seen:
            seen.add(command)
            argv = substituted(command, scans)
            work = copy_workflow(tmp_path / f"run{len(runs)}")
            runs.append((line, command, work, [str(BIN / "snakemake"), "-n", *argv[1:]],
                         workflow_env(**env)))
    assert len(runs) >= 8

    def dry_run(item):
        line, command, work, argv, env = item
        res = subprocess.run(argv, cwd=work, env=env, capture_output=True, text=True, timeout=120)
        return line, command, res

    with ThreadPoolExecutor(max_workers=2) as pool:
        results = list(pool.map(dry_run, runs))
    failed = [f"{line}: {command}\n{(res.stdout + res.stderr)[-1500:]}"
              for line, command, res in results
              if res.returncode != 0 or "This was a dry-run" not in res.stdout + res.stderr]
    assert not failed, "\n\n".join(failed)


def test_readme_icrcage_commands_run(tmp_path, monkeypatch, capsys):
    from icrcage import cli

    commands = [(line, c) for _, line, c in COMMANDS if kind_of(c) == "icrcage"]
    assert commands
    monkeypatch.chdir(copy_workflow(tmp_path))
    for key in ("ICRCAGE_CONFIG_DIR", "MLFLOW_TRACKING_URI", "ICRCAGE_PARENT_RUN_ID"):
        monkeypatch.delenv(key, raising=False)
    for line, command in commands:
        argv = shlex.split(command)
        assert cli.main(argv[1:]) == 0, f"{line}: {command}\n{capsys.readouterr().err}"
    # the ones it shows: the quick experiment's banana, remeshed to about 3000 triangles; the
    # user's mesh and point cloud of data/examples (2000 triangles in the quick experiment), the
    # ICR of that mesh where the README says it goes
    from icrcage.cluster import ply_faces

    assert abs(ply_faces(Path("results/meshes/banana.ply")) - 3000) <= 60
    for user_object in ("torus", "egg"):
        assert abs(ply_faces(Path(f"results/meshes/{user_object}.ply")) - 2000) <= 40
    summary = json.loads(Path("results/icr/torus-example/summary.json").read_text())
    assert summary["mesh"] == "results/meshes/torus.ply" and summary["best"]["n1"] > 0


def test_readme_make_commands_exist_in_the_makefile():
    for _, line, command in COMMANDS:
        if kind_of(command) != "make":
            continue
        argv = shlex.split(command)
        res = subprocess.run(["make", "-n", *argv[1:]], cwd=REPO, capture_output=True, text=True,
                             timeout=30)
        assert res.returncode == 0, f"{line}: {command}\n{res.stderr}"
        recipe = res.stdout
        assert recipe.strip(), f"{line}: {command}: empty recipe"
        for script in re.findall(r"\b(scripts/[\w./-]+\.sh|benchmarks/[\w./-]+\.py)\b", recipe):
            assert (REPO / script).is_file(), f"{line}: {command}: {script} missing"
        for value in (a.partition("=")[2] for a in argv[1:] if "=" in a):
            assert value in recipe, f"{line}: {command}: {value!r} not passed on"


def test_readme_setup_lines_are_what_the_bootstrap_runs():
    """The manual set-up rebuilds .venv: checked against scripts/bootstrap.sh, which runs it."""
    bootstrap = (REPO / "scripts" / "bootstrap.sh").read_text()
    header = " ".join(line.lstrip("# ").strip() for line in bootstrap.splitlines()
                      if line.startswith("#"))
    lines = [c for _, _, c in COMMANDS if kind_of(c) == "setup"]
    assert len(lines) == 4
    for command in lines:
        assert command in header, command
    assert 'PIP_VERSION=26.3.1' in bootstrap and 'install -q "pip==$PIP_VERSION"' in bootstrap
    assert '-m venv --clear "$venv"' in bootstrap
    assert "--require-hashes -r \"$lock\"" in bootstrap
    assert "--no-deps --no-build-isolation -e \"$root\"" in bootstrap


def test_readme_mlflow_server_options_exist():
    from mlflow.cli import server

    options = {opt for p in server.params for opt in p.opts}
    commands = [c for _, _, c in COMMANDS if kind_of(c) == "mlflow-server"]
    assert commands
    for command in commands:
        used = {a for a in shlex.split(command) if a.startswith("--")}
        assert used and used <= options, used - options


def test_readme_mlflow_ui_options_exist():
    from mlflow.cli import cli

    ui = cli.get_command(None, "ui")  # mlflow's alias of `mlflow server`
    assert ui is not None
    options = {opt for p in ui.params for opt in p.opts}
    commands = [c for _, _, c in COMMANDS if kind_of(c) == "mlflow-ui"]
    assert commands
    for command in commands:
        used = {a for a in shlex.split(command) if a.startswith("--")}
        assert used <= options, used - options


def test_readme_gpu_check_commands():
    script = REPO / "benchmarks" / "gpu_check.sh"
    assert os.access(script, os.X_OK)
    assert subprocess.run(["bash", "-n", str(script)], capture_output=True).returncode == 0
    text = script.read_text()
    for _, _, command in COMMANDS:
        if kind_of(command) == "gpu-check":
            for option in (a for a in shlex.split(command)[1:] if a.startswith("--")):
                assert option in text, option


@pytest.mark.parametrize("given,words", [
    # what snakemake hands the Snakefile: its --config strips quotes at both ends of a value
    ("mesh.target_faces=5000 'icr.objects=[banana,cup]", ["mesh.target_faces=5000",
                                                          "icr.objects=[banana,cup]"]),
    ("icr.objects=[banana,cup]' icr.thetas=[10,20]", ["icr.objects=[banana,cup]",
                                                      "icr.thetas=[10,20]"]),
    ("experiment=quick 'report.title=a b", ["experiment=quick", "report.title=a b"]),
    ('a=1 "b=[x, y]', ["a=1", "b=[x, y]"]),
    ("experiment=quick 'icr.thetas=[10]'", ["experiment=quick", "icr.thetas=[10]"]),
])
def test_split_overrides_puts_back_the_quote_snakemake_strips(given, words):
    from icrcage.config import split_overrides

    assert split_overrides(given) == words


def test_split_overrides_that_cannot_be_mended_are_one_line():
    from icrcage.config import split_overrides
    from icrcage.errors import UserError

    # a quote missing in the middle: no end to put it back at gives one override per word
    with pytest.raises(UserError, match="No closing quotation") as exc:
        split_overrides("a=1 'b=2 c=3 d=4")
    assert "\n" not in str(exc.value)


@pytest.mark.parametrize("page", GUIDES)
def test_readme_command_forms_are_the_stage_clis(page):
    """The command forms of the README's stage table (code spans ``icrcage <stage> ...``): the
    stage exists and its --help has every option and sub-command shown (as docs/CONTRACT.md's)."""
    from test_contract import command_lines, test_documented_command_line_is_the_stage_cli

    for command in command_lines((REPO / page).read_text()):
        test_documented_command_line_is_the_stage_cli(command)
