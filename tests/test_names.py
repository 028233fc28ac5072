"""One object-name rule (icrcage.names), checked while the DAG is built; the mesh rule's input.

A name that would break a file name, a shell word or the Snakemake wildcard stops the workflow
with one line naming the file it came from; a user mesh is the input of its mesh job, so editing
it reruns the job.
"""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import copy_workflow, workflow_env
from icrcage.errors import UserError
from icrcage.mesh.io import write_ply
from icrcage.mesh.primitives import ico_sphere
from icrcage.mesh.sources import object_names
from icrcage.names import OBJECT_NAME, check_object_name, is_object_name

REPO = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("name,ok", [
    ("banana", True), ("bird-1", True), ("sphere_s", True), ("065-a_cups", True),
    ("v1.2", True), ("_x", True),
    ("b c", False), ("a;touch PWNED", False), ("a/b", False), (".hidden", False),
    ("-rf", False), ("", False), ("naïve", False), ("a$(id)", False), ("x" * 201, False),
])
def test_the_rule(name, ok):
    assert is_object_name(name) is ok
    if not ok:
        with pytest.raises(UserError, match=r"^where: .* cannot be an object name"):
            check_object_name(name, "where")


def test_the_workflow_wildcard_is_the_rule():
    text = (REPO / "workflow" / "rules" / "common.smk").read_text()
    constraints = text.split("wildcard_constraints:", 1)[1]
    assert re.search(r"^\s+object=OBJECT_NAME,", constraints, re.M)
    assert "from icrcage.names import OBJECT_NAME" in text


def test_mesh_folder_file_names_are_checked(tmp_path):
    write_ply(tmp_path / "fine.ply", *ico_sphere(1))
    assert object_names({"objects": {}, "folders": [str(tmp_path)]}) == ["fine"]
    write_ply(tmp_path / "b c.ply", *ico_sphere(1))
    with pytest.raises(UserError, match=re.escape(f"{tmp_path / 'b c.ply'}: 'b c' cannot be")):
        object_names({"objects": {}, "folders": [str(tmp_path)]})


def test_mesh_config_names_are_checked():
    with pytest.raises(UserError, match=r"mesh.objects.a;touch PWNED: 'a;touch PWNED' cannot"):
        object_names({"objects": {"a;touch PWNED": {"source": "icosphere", "grid": 1}}})


def test_silhouette_names_are_checked(tmp_path):
    from PIL import Image

    from icrcage.grasp2d.stage import object_names as objects2d

    Image.new("L", (8, 8)).save(tmp_path / "b c.png")
    section = {"known": ["square"], "silhouettes": {"skimage": [], "folders": [str(tmp_path)]}}
    with pytest.raises(UserError, match=re.escape(f"{tmp_path / 'b c.png'}: 'b c' cannot be")):
        objects2d(section)


def snakemake(work, *args):
    return subprocess.run([sys.executable, "-m", "snakemake", *args], cwd=work,
                          env=workflow_env(ICRCAGE_TRACKING="0"), capture_output=True, text=True,
                          timeout=300)


@pytest.fixture(scope="module")
def workflow_copy(tmp_path_factory):
    return copy_workflow(tmp_path_factory.mktemp("names-workflow"))


def test_a_bad_user_mesh_name_stops_the_dag_in_one_line(workflow_copy, tmp_path):
    scans = tmp_path / "scans"
    scans.mkdir()
    write_ply(scans / "b c.ply", *ico_sphere(1))
    res = snakemake(workflow_copy, "-n", "--config",
                    f"overrides=experiment=quick mesh.folders=[{scans}]")
    assert res.returncode != 0
    lines = [ln for ln in (res.stdout + res.stderr).splitlines()
             if ln.strip() and not ln.startswith("Using workflow specific profile")]
    assert lines == [f"error: {scans / 'b c.ply'}: 'b c' cannot be an object name (only "
                     "letters, digits, '_', '.' and '-', not starting with '.' or '-'; rename it)"]


def test_an_edited_user_mesh_reruns_its_job(workflow_copy, tmp_path):
    """The mesh job of a file in mesh.folders has that file as input: a newer file reruns it."""
    scans = tmp_path / "scans"
    scans.mkdir()
    write_ply(scans / "ball.ply", *ico_sphere(2))
    meshes = workflow_copy / "results" / "meshes"
    meshes.mkdir(parents=True, exist_ok=True)
    for ext in ("ply", "json"):  # outputs older than their source: as after editing the scan
        (meshes / f"ball.{ext}").write_text("made earlier")
        os.utime(meshes / f"ball.{ext}", (1_000_000_000, 1_000_000_000))
    res = snakemake(workflow_copy, "-n", "results/meshes/ball.ply", "--config",
                    f"overrides=experiment=quick mesh.folders=[{scans}]")
    out = res.stdout + res.stderr
    assert res.returncode == 0, out
    assert re.search(r"^rule mesh:", out, re.M), out
    assert "Updated input files" in out or "updated input files" in out.lower(), out
    assert str(scans / "ball.ply") in out
