"""``python -m icrcage.mesh.cli`` / ``icrcage mesh``: one ``error:`` line and status 2 per bad file."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from icrcage.errors import UserError
from icrcage.mesh import cli

SRC = str(Path(__file__).resolve().parents[1] / "src")

NAN_PLY = """ply
format ascii 1.0
element vertex 3
property double x
property double y
property double z
element face 1
property list uchar int vertex_indices
end_header
0 0 0
1 nan 0
0 1 0
3 0 1 2
"""


def run_cli(*args, cwd=None):
    env = dict(os.environ)
    env["PYTHONPATH"] = SRC + os.pathsep + env.get("PYTHONPATH", "")
    return subprocess.run([sys.executable, "-m", "icrcage.mesh.cli", *map(str, args)],
                          capture_output=True, text=True, env=env, cwd=cwd, timeout=120)


def error_lines(stderr):
    return [line for line in stderr.splitlines() if line.startswith("error:")]


@pytest.fixture
def bad_folder(tmp_path):
    d = tmp_path / "bad"
    d.mkdir()
    (d / "empty.stl").write_bytes(b"")
    (d / "noise.stl").write_bytes(np.random.default_rng(3).bytes(2000))
    (d / "text.ply").write_text("I am not a PLY file\n")
    (d / "nan.ply").write_text(NAN_PLY)
    return d


def test_subprocess_bad_file_one_error_line_exit_2(bad_folder, tmp_path):
    out = tmp_path / "out"
    r = run_cli("object=empty", f"out={out}", f"mesh.folders=[{bad_folder}]")
    assert r.returncode == 2, r.stderr
    assert error_lines(r.stderr) == [f"error: {bad_folder / 'empty.stl'}: file is empty"]
    assert "Traceback" not in r.stderr and r.stdout == ""
    assert not out.exists() or not any(out.iterdir())


def test_subprocess_each_bad_file_named_once(bad_folder, tmp_path):
    out = tmp_path / "out"
    r = run_cli("object=empty,noise,text,nan", f"out={out}", f"mesh.folders=[{bad_folder}]")
    assert r.returncode == 2
    errors = error_lines(r.stderr)
    assert len(errors) == 4, r.stderr
    for stem, name in (("empty", "empty.stl"), ("noise", "noise.stl"), ("text", "text.ply"),
                       ("nan", "nan.ply")):
        assert sum(e.startswith(f"error: {bad_folder / name}: ") for e in errors) == 1, stem
    assert "Traceback" not in r.stderr
    assert not out.exists() or not any(out.iterdir())


def test_subprocess_success(tmp_path):
    r = run_cli("object=sphere_s", f"out={tmp_path}")
    assert r.returncode == 0, r.stderr
    assert error_lines(r.stderr) == []
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sphere_s.json", "sphere_s.ply"]
    assert "sphere_s" in r.stderr  # progress lines


def test_main_in_process(tmp_path, capsys, bad_folder):
    assert cli.main(["object=sphere_s", f"out={tmp_path}", "-q"]) == 0
    assert (tmp_path / "sphere_s.ply").is_file()
    capsys.readouterr()
    assert cli.main(["object=nan", f"out={tmp_path}", f"mesh.folders=[{bad_folder}]"]) == 2
    err = capsys.readouterr().err
    assert error_lines(err) == [
        f"error: {bad_folder / 'nan.ply'}: 1 vertices have NaN or infinite coordinates"]


@pytest.mark.parametrize("args,message", [
    (["--frobnicate"], "unknown option"),
    (["banana"], "expected KEY=VALUE"),
    (["object="], "object=: no value given"),
    (["object=no_such_object"], "unknown object 'no_such_object'"),
])
def test_main_usage_errors(capsys, args, message):
    assert cli.main(args) == 2
    errors = error_lines(capsys.readouterr().err)
    assert len(errors) == 1 and message in errors[0]


def test_help(capsys):
    assert cli.main(["--help"]) == 0
    assert "object=" in capsys.readouterr().out


def test_parse_args():
    objects, out, overrides, quiet = cli.parse_args(
        ["object=a,b", "object=c", "out=/x", "mesh.target_faces=10", "~mesh.objects.cube", "-q"])
    assert objects == ["a", "b", "c"] and out == "/x" and quiet
    assert overrides == ["mesh.target_faces=10", "~mesh.objects.cube"]


