"""All-or-nothing outputs (icrcage.outputs): a failed write leaves the old set and no temp file.

Disk full is a fault-injected writer (``OSError(ENOSPC)`` on the n-th file); a read-only folder is
a read-only tmpfs where this process may mount one (root in a container with CAP_SYS_ADMIN),
else an injected ``EROFS`` (root writes into a chmod 0555 folder, so chmod proves nothing).
"""

import contextlib
import errno
import json
import os
import subprocess
import uuid
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from icrcage import outputs
from icrcage.cli import main as icrcage_main
from icrcage.errors import UserError
from icrcage.mesh.io import write_ply
from icrcage.mesh.primitives import ico_sphere


def files_in(folder: Path) -> dict[str, bytes]:
    """Every file below ``folder`` (hidden temporary files included) -> its bytes."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file()}


@pytest.fixture
def disk_full_after(monkeypatch):
    """``disk_full_after(n)``: the n+1-th file written gets half its bytes, then ENOSPC."""
    def arm(n_ok: int):
        calls = {"n": 0}
        real = outputs._write_all

        def write(fd, data):
            calls["n"] += 1
            if calls["n"] > n_ok:
                os.write(fd, data[: len(data) // 2])
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
            real(fd, data)

        monkeypatch.setattr(outputs, "_write_all", write)
    return arm


@contextlib.contextmanager
def read_only_folder(tmp_path: Path, monkeypatch):
    """A folder that nobody (root included) can write: a read-only tmpfs, or injected EROFS."""
    folder = tmp_path / f"ro-{uuid.uuid4().hex[:6]}"
    folder.mkdir()
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "ro,size=64k", "tmpfs", str(folder)],
                             capture_output=True).returncode == 0 if os.geteuid() == 0 else False
    if not mounted:
        real = outputs.tempfile.mkstemp

        def mkstemp(*args, dir=None, **kwargs):
            if dir is not None and Path(dir).resolve().is_relative_to(folder.resolve()):
                raise OSError(errno.EROFS, os.strerror(errno.EROFS), str(dir))
            return real(*args, dir=dir, **kwargs)

        monkeypatch.setattr(outputs.tempfile, "mkstemp", mkstemp)
    try:
        yield folder
    finally:
        if mounted:
            subprocess.run(["umount", str(folder)], check=True)


def test_a_set_is_put_in_place_whole(tmp_path):
    out = tmp_path / "new" / "deeper"
    with outputs.output_set():
        outputs.atomic_write(out / "a.txt", "A")
        outputs.atomic_write(out / "b.bin", b"B")
        assert not (out / "a.txt").exists()  # staged, not yet visible
    assert files_in(tmp_path / "new") == {"deeper/a.txt": b"A", "deeper/b.bin": b"B"}
    umask = os.umask(0)
    os.umask(umask)
    assert (out / "a.txt").stat().st_mode & 0o777 == 0o666 & ~umask


def test_disk_full_keeps_the_old_set(tmp_path, disk_full_after):
    (tmp_path / "a.txt").write_text("old a")
    (tmp_path / "b.txt").write_text("old b")
    before = files_in(tmp_path)
    disk_full_after(1)
    with pytest.raises(UserError, match=r"b\.txt: cannot write \(no space left on device\)"):
        with outputs.output_set():
            outputs.atomic_write(tmp_path / "a.txt", "new a")
            outputs.atomic_write(tmp_path / "b.txt", "new b")
    assert files_in(tmp_path) == before


def test_an_error_in_the_block_removes_what_it_staged(tmp_path):
    with pytest.raises(RuntimeError):
        with outputs.output_set():
            outputs.atomic_write(tmp_path / "made" / "a.txt", "A")
            raise RuntimeError("the stage failed after its first file")
    assert list(tmp_path.iterdir()) == []  # neither the file nor the folder it made


def test_a_folder_named_like_a_file(tmp_path):
    (tmp_path / "taken").write_text("a file")
    with pytest.raises(UserError, match="taken: exists and is not a folder"):
        outputs.atomic_write(tmp_path / "taken" / "x.txt", "x")
    with pytest.raises(UserError, match="is a folder, not a file"):
        outputs.atomic_write(tmp_path, "x")


def test_report_tables_share_the_writer(tmp_path, disk_full_after):
    """Tables 1-2 write through icrcage.outputs: same file mode, the csv/md pair all or nothing."""
    from icrcage.report.tables import write_table

    frame = pd.DataFrame({"object": ["sphere"], "best_h": [1]})
    csv, md = write_table(frame, tmp_path, "table1", "Table 1")
    umask = os.umask(0)
    os.umask(umask)
    assert csv.stat().st_mode & 0o777 == 0o666 & ~umask  # mkstemp alone gives 0600
    before = files_in(tmp_path)
    disk_full_after(1)
    with pytest.raises(UserError, match="no space left"):
        write_table(frame.assign(best_h=[2]), tmp_path, "table1", "Table 1")
    assert files_in(tmp_path) == before


# ---- `icrcage icr MESH --out D`: the case --------------------------------------------


@pytest.fixture(scope="module")
def sphere_s(tmp_path_factory):
    path = tmp_path_factory.mktemp("mesh") / "s320.ply"
    write_ply(path, *ico_sphere(4))
    return path


def icr(mesh, out, theta, capsys):
    code = icrcage_main(["icr", str(mesh), "--theta", str(theta), "--out", str(out),
                         "--no-track"])
    return code, capsys.readouterr().err


def error_lines(err: str) -> list[str]:
    return [line for line in err.splitlines() if "error" in line.lower() or "Traceback" in line]


def test_icr_on_a_full_disk_keeps_the_old_output(sphere_s, tmp_path, capsys, disk_full_after):
    out = tmp_path / "D"
    assert icr(sphere_s, out, 20, capsys)[0] == 0
    before = files_in(out)
    disk_full_after(2)  # element_q.npz and regions.npz staged, then the disk is full
    code, err = icr(sphere_s, out, 10, capsys)
    assert code == 2
    assert error_lines(err) == [f"error: {out / 'best_icr.ply'}: cannot write "
                                "(no space left on device)"]
    assert files_in(out) == before
    assert json.loads((out / "summary.json").read_text())["theta_deg"] == 20


def test_icr_into_a_read_only_folder(sphere_s, tmp_path, capsys, monkeypatch):
    with read_only_folder(tmp_path, monkeypatch) as folder:
        code, err = icr(sphere_s, folder, 20, capsys)
        assert code == 2
        lines = error_lines(err)
        assert len(lines) == 1 and lines[0].startswith(f"error: {folder}/")
        assert "read-only file system" in lines[0]
        assert files_in(folder) == {}


def test_icr_out_naming_a_file(sphere_s, tmp_path, capsys):
    taken = tmp_path / "taken.txt"
    taken.write_text("keep me")
    code, err = icr(sphere_s, taken, 20, capsys)
    assert code == 2
    assert error_lines(err) == [f"error: {taken}: exists and is not a folder"]
    assert taken.read_text() == "keep me"


def test_icr_a_second_set_replaces_the_first(sphere_s, tmp_path, capsys):
    out = tmp_path / "D"
    assert icr(sphere_s, out, 20, capsys)[0] == 0
    assert icr(sphere_s, out, 10, capsys)[0] == 0
    assert json.loads((out / "summary.json").read_text())["theta_deg"] == 10
    assert sorted(files_in(out)) == ["best_icr.ply", "element_q.npz", "regions.npz",
                                     "summary.json"]  # no temporary file left
    q = np.load(out / "element_q.npz")["element_q"]
    assert q.shape == (320,)


def test_mesh_stage_on_a_full_disk(tmp_path, capsys, disk_full_after, monkeypatch):
    """The mesh stage's .json and .ply are one set: neither appears when the second fails."""
    from icrcage.mesh.cli import main as mesh_main

    monkeypatch.setenv("ICRCAGE_TRACKING", "0")
    disk_full_after(1)
    code = mesh_main(["object=sphere_s", f"out={tmp_path}", "experiment=quick", "-q"])
    err = capsys.readouterr().err
    assert code == 2
    assert error_lines(err) == [f"error: {tmp_path / 'sphere_s.ply'}: cannot write "
                                "(no space left on device)"]
    assert files_in(tmp_path) == {}


def test_learn_cv_on_a_full_disk_keeps_the_old_set(tmp_path, disk_full_after):
    """run_cv's cv.json, oof.parquet and models.pt: a failed second run leaves the first's."""
    from icrcage.learn import cv as stage  # run_cv, and cv_dir through settings

    rng = np.random.default_rng(0)
    n = 60
    table = pd.DataFrame({"object": ["a"] * n, "kind": ["known"] * n, "i": np.arange(n),
                          "j": np.arange(n) + 1})
    for f in ("f_fc", "f_lm", "f_oc"):
        table[f] = rng.uniform(0, 1, n)
    table["label_D_S"] = np.clip(0.6 * table["f_lm"] + 0.3 * table["f_oc"], 0, 1)
    path = tmp_path / "features.parquet"
    table.to_parquet(path)
    section = {"structures": ["N_t1"], "best": "N_t1", "folds": 2, "seed": 0,
               "out_dir": str(tmp_path / "learn"),
               "train": {"generations": 2, "population": 4, "iterations": 5, "fitness_rows": 32}}
    features = {"labels": {"synthetic": True, "files": []}}
    stage.run_cv(section, features, path, "D_S", "N_t1", tracking={"enabled": False})
    folder = stage.cv_dir(section, "D_S", "N_t1")
    before = files_in(folder)
    assert sorted(before) == ["cv.json", "models.pt", "oof.parquet"]
    disk_full_after(2)
    with pytest.raises(UserError, match="cv.json: cannot write"):
        stage.run_cv({**section, "seed": 1}, features, path, "D_S", "N_t1",
                     tracking={"enabled": False})
    assert files_in(folder) == before
