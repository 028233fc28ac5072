"""`icrcage icr MESH --theta DEG ...`: the summary layout and one-line errors."""

import json
import subprocess
import sys

import numpy as np
import pytest

from icrcage.mesh.io import write_ply
from icrcage.mesh.primitives import ico_sphere

SUMMARY_KEYS = {"n_triangles", "theta_deg", "backend", "threads", "levels", "best", "timing_s",
                "peak_rss_mb", "degenerate_triangles", "saturated"}


def icrcage(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "icrcage.cli", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=300)


@pytest.fixture(scope="module")
def sphere_m(tmp_path_factory):
    path = tmp_path_factory.mktemp("mesh") / "sphere_m.ply"
    write_ply(path, *ico_sphere(8))
    return path


def test_summary_layout_and_outputs(sphere_m, tmp_path):
    out = tmp_path / "run"
    proc = icrcage("icr", sphere_m, "--theta", 20, "--backend", "cpu", "--threads", 1,
                   "--out", out, "--repeats", 2, "--no-track")
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert SUMMARY_KEYS <= set(summary)
    assert summary["n_triangles"] == 1280 and summary["threads"] == 1
    assert set(summary["timing_s"]) == {"s0", "expand", "total"}
    assert len(summary["timing_runs_s"]) == 2
    best = summary["best"]
    assert set(best) == {"h", "i", "j", "n1", "n2", "q", "contact_1", "contact_2"}
    assert (best["h"], best["n1"], best["n2"]) == (4, 29, 29)  # Table 2, Sphere M, theta 20
    # The grasp is the two region centres, on opposite sides of the unit sphere.
    c1, c2 = np.array(best["contact_1"]), np.array(best["contact_2"])
    assert np.linalg.norm(c1 - c2) > 1.9
    for level in summary["levels"]:
        assert set(level) == {"h", "pairs", "best"} and level["pairs"] > 0
    q = np.load(out / "element_q.npz")["element_q"]
    assert q.shape == (1280,) and q.max() == pytest.approx(best["q"])
    header = (out / "best_icr.ply").read_bytes()[:400].decode("ascii", "replace")
    assert "property double x" in header and "property uchar red" in header


def test_progress_is_logged(sphere_m, tmp_path):
    proc = icrcage("icr", sphere_m, "--theta", 15, "--out", tmp_path / "r", "--no-track")
    assert proc.returncode == 0
    assert "level h=0" in proc.stderr and "level h=2" in proc.stderr


@pytest.mark.parametrize("content,reason", [
    (b"", "empty"),
    (b"\x00\x01garbage" * 50, ""),
    (b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
     b"property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
     b"0 0 0\n1 nan 0\n0 1 0\n3 0 1 2\n", "NaN"),
])
def test_bad_mesh_gives_one_line_and_no_output(tmp_path, content, reason):
    bad = tmp_path / "bad.ply"
    bad.write_bytes(content)
    out = tmp_path / "out"
    proc = icrcage("icr", bad, "--theta", 20, "--out", out, "--no-track")
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {bad}:"), proc.stderr
    assert reason in lines[0]
    assert "Traceback" not in proc.stderr
    assert not out.exists()


@pytest.mark.parametrize("args,reason", [
    (["--theta", 95], "half-angle"),
    (["--theta", 20, "--backend", "gpu"], "backend"),
    (["--theta", 20, "--threads", 0], "threads"),
])
def test_impossible_options(sphere_m, tmp_path, args, reason):
    proc = icrcage("icr", sphere_m, *args, "--out", tmp_path / "o", "--no-track")
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines()[-1].startswith("error: ")
    assert reason in proc.stderr and "Traceback" not in proc.stderr


def test_missing_file(tmp_path):
    proc = icrcage("icr", tmp_path / "nope.ply", "--theta", 20, "--no-track")
    assert proc.returncode == 2
    assert proc.stderr.strip() == f"error: {tmp_path / 'nope.ply'}: no such file"


def test_stage_mode_runs_every_object_theta_and_variant_of_the_config(tmp_path):
    """`icrcage icr key=value ...` = the ICR stage of the config tree, into results/icr."""
    assert icrcage("mesh", "experiment=quick", "object=sphere_s", cwd=tmp_path).returncode == 0
    proc = icrcage("icr", "experiment=quick", "icr.objects=[sphere_s]", "icr.thetas=[10,20]",
                   "icr.timing.backends=[reference-t1]", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    found = sorted(p.relative_to(tmp_path / "results/icr").parent.as_posix()
                   for p in (tmp_path / "results/icr").rglob("summary.json"))
    assert found == ["sphere_s/theta10/cpu-t2", "sphere_s/theta10/reference-t1",
                     "sphere_s/theta20/cpu-t2", "sphere_s/theta20/reference-t1"]
    best = json.loads((tmp_path / "results/icr/sphere_s/theta20/reference-t1/summary.json")
                      .read_text())["best"]
    assert (best["h"], best["n1"], best["n2"]) == (1, 4, 4)  # Table 2, Sphere S, theta 20


def test_stage_mode_without_meshes_says_what_to_run(tmp_path):
    proc = icrcage("icr", "experiment=quick", cwd=tmp_path)
    assert proc.returncode == 2
    assert "run `icrcage mesh` first" in proc.stderr and "Traceback" not in proc.stderr


# ---- key=value forms (one CLI style, issue 17) ----------------------------------------------


def error_lines(capsys) -> list[str]:
    return capsys.readouterr().err.strip().splitlines()


def test_single_mesh_key_value_sets_what_its_flag_sets(sphere_m, tmp_path, monkeypatch):
    """`icr.max_opening=D` / `icr.threads=N` after the flags run as `--max-opening D` /
    `--threads N`; a flag given wins over its key."""
    from icrcage import cli

    monkeypatch.setenv("ICRCAGE_TRACKING", "0")
    base = ["icr", str(sphere_m), "--theta", "20", "--no-track"]
    assert cli.main([*base, "--threads", "1", "--max-opening", "1.5", "--out",
                     str(tmp_path / "flag")]) == 0
    assert cli.main([*base, "--out", str(tmp_path / "key"), "icr.max_opening=1.5",
                     "icr.threads=1", "icr.backend=cpu"]) == 0
    assert cli.main([*base, "--threads", "1", "--out", str(tmp_path / "both"),
                     "icr.threads=2"]) == 0
    flag, key, both = (json.loads((tmp_path / d / "summary.json").read_text())
                       for d in ("flag", "key", "both"))
    assert key["max_opening"] == flag["max_opening"] == 1.5
    assert key["threads"] == flag["threads"] == both["threads"] == 1
    drop = ("timing_s", "peak_rss_mb", "timing_runs_s", "mesh")
    assert {k: v for k, v in key.items() if k not in drop} == \
        {k: v for k, v in flag.items() if k not in drop}


@pytest.mark.parametrize("override,message", [
    ("icr.thetas=[10]", "icr.thetas=[10]: not a setting of one mesh's run"),
    ("icr.threads=0", "icr.threads"),
    ("icr.backend=gpu", "icr.backend"),
])
def test_single_mesh_bad_key_is_one_error_line(sphere_m, tmp_path, capsys, override, message):
    from icrcage import cli

    out = tmp_path / "o"
    assert cli.main(["icr", str(sphere_m), "--theta", "20", "--out", str(out), "--no-track",
                     override]) == 2
    lines = error_lines(capsys)
    assert len(lines) == 1 and lines[0].startswith("error: ") and message in lines[0], lines
    assert not out.exists()


def test_stage_mode_reads_and_writes_the_configured_folders(tmp_path, monkeypatch, capsys):
    """`icrcage icr mesh.out_dir=M icr.out_dir=O ...`: the stage reads M/<object>.ply and writes
    O/<object>/theta<θ>/<variant>/ (and nothing under the default results/icr)."""
    from icrcage import cli

    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("ICRCAGE_TRACKING", "0")
    write_ply(tmp_path / "meshes" / "sphere_s.ply", *ico_sphere(1))
    args = ["icr", "mesh.out_dir=meshes", "icr.out_dir=icr_out", "icr.objects=[sphere_s]",
            "icr.thetas=[20]", "icr.threads=1", "icr.timing.backends=[cpu-t1]"]
    assert cli.main([*args, "-q"]) == 0
    found = [p.relative_to(tmp_path).as_posix() for p in tmp_path.rglob("summary.json")]
    assert found == ["icr_out/sphere_s/theta20/cpu-t1/summary.json"]
    assert "ICR at theta" not in capsys.readouterr().err  # -q: warnings only
    assert cli.main([*args, "icr.nonsense=1"]) == 2
    lines = error_lines(capsys)
    assert len(lines) == 1 and lines[0].startswith("error: ") and "icr.nonsense" in lines[0]
    assert cli.main(["icr", "icr.thetas=[20]", "banana.ply"]) == 2
    assert "required: --theta" in capsys.readouterr().err  # a MESH: the single-mesh flags apply
