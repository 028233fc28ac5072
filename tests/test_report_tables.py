"""Layout of the regenerated Tables 1 and 2, from synthetic summary.json files.

The numbers in the summaries are made up (this tests the table layout and arithmetic); the only
literal expected values are the thesis's published ones.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

import pandas as pd
import pytest

from icrcage.errors import UserError
from icrcage.report.published import load_published, report_cfg
from icrcage.report.tables import COLUMNS, NA, collect_summaries, make_tables, ply_face_count


def write_summary(root: Path, obj: str, theta: float, variant: str, *, n_tri: int = 320, h: int = 1,
                  n1: int = 4, n2: int = 4, i: int = 0, j: int = 1, total: float = 1.0,
                  best: bool = True) -> Path:
    """One summary.json in the contract's layout under root/<obj>/theta<θ>/<variant>/."""
    label = str(int(theta)) if float(theta).is_integer() else f"{theta:g}"
    folder = root / obj / f"theta{label}" / variant
    folder.mkdir(parents=True, exist_ok=True)
    backend, threads = variant.rsplit("-t", 1)
    data = {
        "n_triangles": n_tri,
        "theta_deg": float(theta),
        "backend": backend,
        "threads": int(threads),
        "levels": [{"h": h, "pairs": 1, "best": {"i": i, "j": j, "n1": n1, "n2": n2, "q": 1.0}}],
        "best": ({"h": h, "i": i, "j": j, "n1": n1, "n2": n2, "q": 1.0,
                  "contact_1": [0.0, 0.0, 1.0], "contact_2": [0.0, 0.0, -1.0]} if best else None),
        "timing_s": {"s0": 0.1 * total, "expand": 0.9 * total, "total": total},
        "peak_rss_mb": 100.0,
        "degenerate_triangles": 0,
        "saturated": False,
    }
    path = folder / "summary.json"
    path.write_text(json.dumps(data))
    return path


def published_row(name: str, theta: int) -> pd.Series:
    pub = load_published()
    row = pub[(pub["object"] == name) & (pub["theta_deg"] == theta)]
    assert len(row) == 1
    return row.iloc[0]


def row_of(df: pd.DataFrame, obj: str, theta: int) -> pd.Series:
    sel = df[(df["object"] == obj) & (df["theta_deg"] == theta)]
    assert len(sel) == 1, sel
    return sel.iloc[0]


def test_published_data_is_the_thesis_tables():
    t1, t2 = load_published("table1"), load_published("table2")
    assert len(t1) == 11 * 3 and len(t2) == 3 * 3
    assert set(t2["object"]) == {"Sphere S", "Sphere M", "Sphere L"}
    assert sorted(set(t1["theta_deg"])) == [10, 15, 20]
    # spot checks against the thesis text (section 3.2.5)
    s = published_row("Sphere S", 20)
    assert (s.triangles, s.best_h, s.best_icr_size_1, s.best_icr_size_2, s.cpu_ms) == (320, 1, 4, 4, 1.54)
    b = published_row("Banana", 15)
    assert (b.best_h, b.best_icr_size_1, b.best_icr_size_2, b.speedup_gpu) == (3, 20, 21, 23.56)
    assert published_row("Tin", 10).triangles == 19999


def test_every_default_analogue_has_published_rows():
    names = set(load_published()["object"])
    for obj, entry in report_cfg()["analogues"].items():
        if entry is not None:
            assert entry["published"] in names, obj


def test_speedups_against_reference_and_na_for_missing_cuda(tmp_path):
    root = tmp_path / "icr"
    write_summary(root, "sphere_s", 20, "reference-t1", total=2.0)
    write_summary(root, "sphere_s", 20, "cpu-t1", total=4.0)
    write_summary(root, "sphere_s", 20, "cpu-t2", total=0.5)
    tables = make_tables(root, tmp_path / "tables")
    row = row_of(tables["table2"], "sphere_s", 20)
    assert row.reference_ms == pytest.approx(2000.0)
    assert row.speedup_cpu_t1 == pytest.approx(2.0 / 4.0)
    assert row.speedup_cpu_t2 == pytest.approx(2.0 / 0.5)
    assert row.speedup_cuda == NA
    assert list(tables["table2"].columns) == COLUMNS


def test_cuda_column_filled_when_a_cuda_summary_exists(tmp_path):
    root = tmp_path / "icr"
    write_summary(root, "sphere_m", 10, "reference-t1", n_tri=1280, total=3.0)
    write_summary(root, "sphere_m", 10, "cuda-t1", n_tri=1280, total=0.25)
    row = row_of(make_tables(root, tmp_path / "t")["table2"], "sphere_m", 10)
    assert row.speedup_cuda == pytest.approx(12.0)
    assert row.speedup_cpu_t1 == NA and row.speedup_cpu_t2 == NA


def test_missing_reference_gives_na_times_but_keeps_the_result(tmp_path):
    root = tmp_path / "icr"
    write_summary(root, "sphere_s", 10, "cpu-t2", h=0, n1=1, n2=1, total=1.0)
    row = row_of(make_tables(root, tmp_path / "t")["table2"], "sphere_s", 10)
    assert row.reference_ms == NA and row.speedup_cpu_t2 == NA
    assert (row.best_h, row.best_icr_size_1, row.best_icr_size_2) == (0, 1, 1)
    assert row.variants_agree == NA  # a single variant: nothing to compare


def test_published_columns_beside_the_right_rows_and_match(tmp_path):
    root = tmp_path / "icr"
    for theta in (10, 15, 20):
        pub = published_row("Sphere L", theta)
        # theta 10 and 20 reproduce the thesis, theta 15 does not
        n2 = pub.best_icr_size_2 + (1 if theta == 15 else 0)
        write_summary(root, "sphere_l", theta, "reference-t1", n_tri=5120, h=int(pub.best_h),
                      n1=int(pub.best_icr_size_1), n2=int(n2))
    write_summary(root, "cube", 20, "reference-t1", n_tri=20000, h=13, n1=287, n2=287)
    tables = make_tables(root, tmp_path / "t")
    t2 = tables["table2"]
    assert set(t2["object"]) == {"sphere_l"} and len(t2) == 3
    for theta in (10, 15, 20):
        row, pub = row_of(t2, "sphere_l", theta), published_row("Sphere L", theta)
        assert row.published_object == "Sphere L"
        assert row.published_triangles == pub.triangles
        assert row.published_best_h == pub.best_h
        assert row.published_cpu_ms == pytest.approx(pub.cpu_ms)
        assert row.published_speedup_omp4 == pytest.approx(pub.speedup_omp4)
        assert row.published_speedup_gpu == pytest.approx(pub.speedup_gpu)
        assert row.match == ("no" if theta == 15 else "yes")
        assert row.comparison == "same object"
    cube = row_of(tables["table1"], "cube", 20)
    assert cube.published_object == "Cube" and cube.match == "yes"


def test_sizes_match_as_an_unordered_pair(tmp_path):
    root = tmp_path / "icr"
    pub = published_row("Banana", 15)  # 20, 21
    write_summary(root, "banana", 15, "reference-t1", n_tri=20000, h=int(pub.best_h),
                  n1=int(pub.best_icr_size_2), n2=int(pub.best_icr_size_1))
    row = row_of(make_tables(root, tmp_path / "t")["table1"], "banana", 15)
    assert row.match == "yes"
    assert row.comparison == "different object (YCB analogue of Artec Banana)"


def test_analogue_names_and_objects_without_one(tmp_path):
    root = tmp_path / "icr"
    for obj in ("mustard_bottle", "bleach_cleanser", "orange", "tomato_soup_can", "pitcher_base",
                "power_drill", "sphere"):
        write_summary(root, obj, 20, "reference-t1", n_tri=20000, h=3, n1=10, n2=11)
    t1 = make_tables(root, tmp_path / "t")["table1"]
    assert row_of(t1, "mustard_bottle", 20).published_object == "Shower Gel"
    assert row_of(t1, "bleach_cleanser", 20).published_object == "Deodorant"
    assert row_of(t1, "orange", 20).published_object == "Melon"
    assert row_of(t1, "tomato_soup_can", 20).published_object == "Tin"
    assert row_of(t1, "pitcher_base", 20).comparison == "different object (YCB analogue of KIT Pitcher)"
    sphere = row_of(t1, "sphere", 20)
    assert sphere.published_object == "Sphere" and sphere.comparison == "same object"
    assert sphere.match == "no"
    drill = row_of(t1, "power_drill", 20)
    assert drill.match == NA
    assert all(pd.isna(drill[c]) for c in COLUMNS if c.startswith("published_"))


def test_variants_disagreeing_on_the_best_icr(tmp_path):
    root = tmp_path / "icr"
    write_summary(root, "sphere_s", 20, "reference-t1", i=3, j=7)
    write_summary(root, "sphere_s", 20, "cpu-t1", i=3, j=7)
    write_summary(root, "sphere_s", 20, "cpu-t2", i=3, j=8)
    write_summary(root, "sphere_s", 10, "reference-t1", h=0, n1=1, n2=1)
    write_summary(root, "sphere_s", 10, "cpu-t1", h=0, n1=1, n2=1)
    t2 = make_tables(root, tmp_path / "t")["table2"]
    assert row_of(t2, "sphere_s", 20).variants_agree == "no"
    assert row_of(t2, "sphere_s", 10).variants_agree == "yes"


def test_files_written_csv_and_markdown(tmp_path):
    root, out = tmp_path / "icr", tmp_path / "tables"
    write_summary(root, "sphere_s", 20, "reference-t1", total=0.00154)
    write_summary(root, "sphere_s", 20, "cpu-t2", total=0.001)
    write_summary(root, "banana", 20, "reference-t1", n_tri=20000, h=4, n1=35, n2=35, total=4.0)
    make_tables(root, out)
    assert sorted(p.name for p in out.iterdir()) == ["table1.csv", "table1.md", "table2.csv", "table2.md"]
    csv = pd.read_csv(out / "table2.csv", keep_default_na=False)
    assert list(csv.columns) == COLUMNS
    assert csv.loc[0, "speedup_cuda"] == NA and csv.loc[0, "speedup_cpu_t1"] == NA
    assert float(csv.loc[0, "speedup_cpu_t2"]) == pytest.approx(1.54)
    md = (out / "table2.md").read_text()
    assert md.startswith("# Table 2 (regenerated): ")
    lines = [ln for ln in md.splitlines() if ln.startswith("|")]
    assert len(lines) == 3  # header, rule, one row
    assert "| sphere_s" in lines[2] and "Sphere S" in lines[2] and "1.54" in lines[2]
    md1 = (out / "table1.md").read_text()
    assert "banana" in md1 and "Banana" in md1
    assert not any(p.name.startswith(".") for p in out.iterdir())  # no temp files left


def test_empty_table_still_written(tmp_path, caplog):
    root, out = tmp_path / "icr", tmp_path / "tables"
    write_summary(root, "banana", 20, "reference-t1", n_tri=20000)
    with caplog.at_level(logging.WARNING, logger="icrcage.report"):
        tables = make_tables(root, out)
    assert len(tables["table2"]) == 0
    assert list(pd.read_csv(out / "table2.csv").columns) == COLUMNS
    assert "sphere_s" in caplog.text  # the objects of table 2 with no summaries are named


def test_config_lists_and_objects_in_no_table(tmp_path, caplog):
    root = tmp_path / "icr"
    write_summary(root, "banana", 20, "reference-t1", n_tri=20000)
    write_summary(root, "my_mug", 20, "reference-t1", n_tri=900)
    section = {"tables": {"table1": {"objects": ["banana"]}, "table2": {"objects": ["sphere_s"]}},
               "figures": {"objects": None, "dpi": 150}}
    with caplog.at_level(logging.WARNING, logger="icrcage.report"):
        tables = make_tables(root, tmp_path / "t", section)
    assert list(tables["table1"]["object"]) == ["banana"]
    assert "my_mug" in caplog.text
    cfg = report_cfg(section)
    assert cfg["tables"]["table1"]["title"] == report_cfg()["tables"]["table1"]["title"]
    assert cfg["analogues"] == report_cfg()["analogues"]


def test_analogue_mapping_is_config(tmp_path):
    root = tmp_path / "icr"
    write_summary(root, "my_mug", 10, "reference-t1", n_tri=900, h=3, n1=20, n2=20)
    section = {"analogues": {"my_mug": {"published": "Cup", "same_object": False, "origin": "KIT"},
                             "banana": None}}
    row = row_of(make_tables(root, tmp_path / "t", section)["table1"], "my_mug", 10)
    assert row.published_object == "Cup" and row.match == "yes"
    assert row.published_cpu_ms == pytest.approx(published_row("Cup", 10).cpu_ms)


def test_no_best_icr(tmp_path):
    root = tmp_path / "icr"
    write_summary(root, "sphere_s", 10, "reference-t1", best=False)
    row = row_of(make_tables(root, tmp_path / "t")["table2"], "sphere_s", 10)
    assert row.best_h == NA and row.match == "no"


@pytest.mark.parametrize(
    "content, reason",
    [
        ("{not json", "not valid JSON"),
        ("[1, 2]", "expected a JSON object"),
        (json.dumps({"theta_deg": 20, "best": None, "timing_s": {"total": 1}}), "n_triangles"),
        (json.dumps({"n_triangles": 3, "theta_deg": 20, "best": None, "timing_s": {}}), "timing_s.total"),
        (json.dumps({"n_triangles": 3, "theta_deg": 20, "timing_s": {"total": 1},
                     "best": {"h": 1, "i": 0, "j": "x", "n1": 1, "n2": 1}}), "best.j"),
    ],
)
def test_malformed_summary_names_the_file(tmp_path, content, reason):
    root = tmp_path / "icr"
    path = write_summary(root, "sphere_s", 20, "reference-t1")
    path.write_text(content)
    with pytest.raises(UserError) as err:
        make_tables(root, tmp_path / "t")
    msg = str(err.value)
    assert msg.startswith(str(path)) and reason in msg and "\n" not in msg
    assert not (tmp_path / "t").exists()


def test_bad_inputs(tmp_path):
    with pytest.raises(UserError, match="no such directory"):
        make_tables(tmp_path / "missing", tmp_path / "t")
    (tmp_path / "empty").mkdir()
    with pytest.raises(UserError, match="no summary.json"):
        make_tables(tmp_path / "empty", tmp_path / "t")
    root = tmp_path / "icr"
    path = write_summary(root, "sphere_s", 20, "reference-t1")
    data = json.loads(path.read_text())
    data["theta_deg"] = 15.0
    path.write_text(json.dumps(data))
    with pytest.raises(UserError, match="disagrees with its directory"):
        make_tables(root, tmp_path / "t")


def test_unknown_variant_dirs_are_ignored(tmp_path):
    root = tmp_path / "icr"
    write_summary(root, "sphere_s", 20, "reference-t1", total=1.0)
    write_summary(root, "sphere_s", 20, "cpu-t4", total=0.1)
    df = collect_summaries(root, report_cfg()["variants"])
    assert list(df["role"]) == ["reference"]


def _write_ply(path: Path, n_faces: int) -> None:
    import numpy as np
    import trimesh

    mesh = trimesh.creation.icosphere(subdivisions=2)
    assert len(mesh.faces) >= n_faces
    trimesh.Trimesh(np.asarray(mesh.vertices), np.asarray(mesh.faces)[:n_faces], process=False).export(path)


def test_meshes_check_triangle_counts(tmp_path):
    root, meshes = tmp_path / "icr", tmp_path / "meshes"
    meshes.mkdir()
    _write_ply(meshes / "sphere_s.ply", 320)
    assert ply_face_count(meshes / "sphere_s.ply") == 320
    write_summary(root, "sphere_s", 20, "reference-t1", n_tri=320)
    make_tables(root, tmp_path / "t", meshes_dir=meshes)
    write_summary(root, "sphere_s", 10, "reference-t1", n_tri=1280)
    with pytest.raises(UserError, match="1280 but .*320 faces"):
        make_tables(root, tmp_path / "t", meshes_dir=meshes)
    with pytest.raises(UserError, match="no such directory"):
        make_tables(root, tmp_path / "t", meshes_dir=tmp_path / "nope")


def test_listed_tables_keep_the_list_order(tmp_path):
    root = tmp_path / "icr"
    for obj, n in (("sphere_l", 5120), ("sphere_m", 1280), ("sphere_s", 320)):
        for theta in (20, 10):
            write_summary(root, obj, theta, "reference-t1", n_tri=n)
    write_summary(root, "cube", 10, "reference-t1", n_tri=20000)
    write_summary(root, "banana", 10, "reference-t1", n_tri=20000)
    tables = make_tables(root, tmp_path / "t")
    t2 = tables["table2"]
    assert list(zip(t2["object"], t2["theta_deg"])) == [
        ("sphere_s", 10), ("sphere_s", 20), ("sphere_m", 10), ("sphere_m", 20),
        ("sphere_l", 10), ("sphere_l", 20)]
    assert list(tables["table1"]["object"]) == ["banana", "cube"]
