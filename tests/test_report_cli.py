"""``icrcage tables`` / ``icrcage figures`` through ``icrcage.report.cli.main``."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
import trimesh

from icrcage.report import cli
from test_report_figures import png_size, write_icr_dir
from test_report_tables import write_summary


def one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    errors = [ln for ln in err if ln.startswith("error: ")]
    assert len(errors) == 1, err
    return errors[0]


def test_tables_cli_writes_four_files(tmp_path):
    root, out = tmp_path / "icr", tmp_path / "tables"
    write_summary(root, "sphere_s", 20, "reference-t1", total=2.0)
    write_summary(root, "sphere_s", 20, "cpu-t2", total=1.0)
    write_summary(root, "banana", 20, "reference-t1", n_tri=20000)
    assert cli.main(["tables", "--summaries", str(root), "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["table1.csv", "table1.md", "table2.csv", "table2.md"]
    t2 = pd.read_csv(out / "table2.csv", keep_default_na=False)
    assert float(t2.loc[0, "speedup_cpu_t2"]) == pytest.approx(2.0)


def test_tables_cli_hydra_override(tmp_path):
    """Overrides go through icrcage.config.compose (the repository's config tree)."""
    root, out = tmp_path / "icr", tmp_path / "tables"
    write_summary(root, "sphere_s", 20, "reference-t1")
    write_summary(root, "banana", 20, "reference-t1", n_tri=20000)
    code = cli.main(["tables", "--summaries", str(root), "--out", str(out),
                     "report.tables.table2.objects=[sphere_s,banana]"])
    assert code == 0
    assert sorted(pd.read_csv(out / "table2.csv")["object"]) == ["banana", "sphere_s"]
    assert len(pd.read_csv(out / "table1.csv")) == 0


def test_tables_cli_title_override_and_other_sections(tmp_path):
    root, out = tmp_path / "icr", tmp_path / "tables"
    write_summary(root, "sphere_s", 20, "reference-t1")
    code = cli.main(["tables", "--summaries", str(root), "--out", str(out),
                     "report.tables.table2.title=Spheres", "icr.thetas=[10]"])
    assert code == 0
    assert (out / "table2.md").read_text().startswith("# Table 2 (regenerated): Spheres")


def test_tables_cli_bad_inputs(tmp_path, capsys):
    assert cli.main(["tables", "--summaries", str(tmp_path / "missing"), "--out", str(tmp_path / "o")]) == 2
    assert "missing" in one_error_line(capsys)
    root = tmp_path / "icr"
    path = write_summary(root, "sphere_s", 20, "reference-t1")
    path.write_text("{")
    assert cli.main(["tables", "--summaries", str(root), "--out", str(tmp_path / "o")]) == 2
    assert one_error_line(capsys).startswith(f"error: {path}: not valid JSON")
    assert cli.main(["tables", "--summaries", str(root), "notanoverride"]) == 2
    assert "expected KEY=VALUE" in one_error_line(capsys)
    assert not (tmp_path / "o").exists()


def test_figures_cli(tmp_path, capsys):
    mesh = trimesh.creation.icosphere(subdivisions=2)
    v, f = np.asarray(mesh.vertices), np.asarray(mesh.faces)
    ply = tmp_path / "sphere_s.ply"
    trimesh.Trimesh(v, f, process=False).export(ply)
    write_icr_dir(tmp_path / "icr", v, f, regions=True)
    out = tmp_path / "figures"
    args = ["figures", "--object", "sphere_s", "--mesh", str(ply), "--icr", str(tmp_path / "icr"),
            "--out", str(out), "report.figures.width_px=500", "report.figures.height_px=250",
            "report.figures.dpi=50"]
    assert cli.main(args) == 0
    assert png_size(out / "fig8_sphere_s.png") == (500, 250)
    assert png_size(out / "fig9_sphere_s.png") == (500, 250)
    (tmp_path / "icr" / "summary.json").write_text(json.dumps({"n_triangles": 1}))
    assert cli.main(args) == 2
    assert "summary.json: not an ICR summary" in one_error_line(capsys)


def test_usage(capsys):
    assert cli.main([]) == 2
    assert cli.main(["nope"]) == 2
    with pytest.raises(SystemExit):
        cli.main(["figures", "--help"])


# ---- key=value forms (one CLI style, issue 17) ----------------------------------------------


@pytest.fixture
def no_tracking(monkeypatch):
    """No MLflow runs: these tests are about which files the forms read and write."""
    monkeypatch.setenv("ICRCAGE_TRACKING", "0")


def test_tables_key_value_form_equals_the_flags(tmp_path, capsys, no_tracking):
    """`icrcage tables icr.out_dir=S report.tables_dir=O` writes what `--summaries S --out O`
    writes; the key form checks the triangle counts against mesh.out_dir when it exists."""
    from icrcage.mesh.io import write_ply
    from icrcage.mesh.primitives import ico_sphere

    root = tmp_path / "icr"
    write_summary(root, "sphere_s", 20, "reference-t1", total=2.0)
    write_summary(root, "sphere_s", 20, "cpu-t2", total=1.0)
    write_summary(root, "banana", 20, "reference-t1", n_tri=20000)
    no_meshes = f"mesh.out_dir={tmp_path / 'no_meshes'}"
    assert cli.main(["tables", "--summaries", str(root), "--out", str(tmp_path / "flags")]) == 0
    assert cli.main(["tables", f"icr.out_dir={root}", f"report.tables_dir={tmp_path / 'keys'}",
                     no_meshes, "-q"]) == 0
    for name in ("table1.csv", "table1.md", "table2.csv", "table2.md"):
        assert (tmp_path / "keys" / name).read_bytes() == (tmp_path / "flags" / name).read_bytes()
    meshes = tmp_path / "meshes"
    write_ply(meshes / "sphere_s.ply", *ico_sphere(1))  # 80 faces, the summaries say 320
    capsys.readouterr()
    assert cli.main(["tables", f"icr.out_dir={root}", f"report.tables_dir={tmp_path / 'o'}",
                     f"mesh.out_dir={meshes}"]) == 2
    assert "n_triangles 320" in one_error_line(capsys)
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("args,message", [
    (["report.nonsense=1"], "report.nonsense"),
    (["report.tables_dir="], "report.tables_dir"),
    (["--bogus"], "--bogus"),
    (["object=sphere_s"], "object"),  # a key of figures, not of tables
])
def test_tables_bad_key_is_one_error_line(tmp_path, capsys, no_tracking, args, message):
    root = tmp_path / "icr"
    write_summary(root, "sphere_s", 20, "reference-t1")
    out = tmp_path / "o"
    assert cli.main(["tables", f"icr.out_dir={root}", f"report.tables_dir={out}", *args]) == 2
    line = one_error_line(capsys)
    assert message in line, line
    assert not out.exists()


def test_figures_key_value_form_equals_the_flags(tmp_path, capsys, no_tracking):
    """`icrcage figures object=NAME` finds mesh.out_dir/NAME.ply and the main variant's ICR folder
    at icr.figure_theta under icr.out_dir, draws into report.figures_dir: the same PNGs as the
    flags naming those files; --mesh with more than one object is refused."""
    from matplotlib.image import imread

    mesh = trimesh.creation.icosphere(subdivisions=2)
    v, f = np.asarray(mesh.vertices), np.asarray(mesh.faces)
    meshes = tmp_path / "meshes"
    meshes.mkdir()
    trimesh.Trimesh(v, f, process=False).export(meshes / "sphere_s.ply")
    icr_dir = tmp_path / "icr" / "sphere_s" / "theta15" / "cpu-t1"
    write_icr_dir(icr_dir, v, f, regions=True, theta=15.0)
    small = ["report.figures.width_px=400", "report.figures.height_px=200", "report.figures.dpi=50"]
    assert cli.main(["figures", "--object", "sphere_s", "--mesh", str(meshes / "sphere_s.ply"),
                     "--icr", str(icr_dir), "--out", str(tmp_path / "flags"), *small]) == 0
    keys = ["object=sphere_s", f"mesh.out_dir={meshes}", f"icr.out_dir={tmp_path / 'icr'}",
            "icr.thetas=[15]", "icr.figure_theta=15", "icr.backend=cpu", "icr.threads=1",
            f"report.figures_dir={tmp_path / 'keys'}", *small]
    assert cli.main(["figures", *keys]) == 0
    for n in (8, 9):
        name = f"fig{n}_sphere_s.png"
        assert png_size(tmp_path / "keys" / name) == (400, 200)
        assert np.array_equal(imread(tmp_path / "keys" / name), imread(tmp_path / "flags" / name))
    capsys.readouterr()
    assert cli.main(["figures", "object=sphere_s,banana", "--mesh", str(meshes / "sphere_s.ply"),
                     f"report.figures_dir={tmp_path / 'two'}"]) == 2
    assert "name one with object=NAME" in one_error_line(capsys)
    assert cli.main(["figures", *keys, "icr.threads=2"]) == 2  # no cpu-t2 folder
    assert "cpu-t2: no such ICR output directory" in one_error_line(capsys)
    assert not (tmp_path / "two").exists()
