"""Labels: D_S of thesis Appendix D, and the validation of user label files."""

from __future__ import annotations

import logging
import math

import numpy as np
import pytest

from icrcage.errors import UserError
from icrcage.grasp2d.contacts import contact_points, grasp_pairs
from icrcage.grasp2d.labels import (ds_report, label_column, pair_index,
                                    read_label_file, read_label_files, synthetic_labels)
from icrcage.grasp2d.objects import KNOWN_OBJECTS, load_known

I, J = grasp_pairs(100)
LD, LE = math.sqrt(800), 20.0


@pytest.fixture(scope="module")
def ds():
    out = {}
    for obj in load_known(KNOWN_OBJECTS):
        c = contact_points(obj.vertices, 100)
        out[obj.name] = (obj, c, synthetic_labels(obj, c, I, J))
    return out


def label(ds, name, a, b):
    return float(ds[name][2][pair_index(np.array([min(a, b)]), np.array([max(a, b)]), 100)[0]])


def test_square_best_and_worst(ds):
    assert label(ds, "square", 12, 62) == pytest.approx(1.0)      # centres of opposing edges
    worst = 1 - (math.hypot(19.2, 20) - LE) / (LD - LE)           # next to opposite corners
    assert label(ds, "square", 0, 50) == pytest.approx(worst)
    scores = ds["square"][2]
    assert np.nanmin(scores[scores > 0]) == pytest.approx(worst)
    # square and diamond: 2 x 25 x 25 opposing-edge grasps, 4 x C(25, 2) same-edge zeros
    for name in ("square", "diamond"):
        s = ds[name][2]
        assert (s > 0).sum() == 1250 and (s == 0).sum() == 1200
        assert np.isnan(s).sum() == 4950 - 2450
    assert np.allclose(ds["square"][2], ds["diamond"][2], equal_nan=True)


def test_same_edge_is_zero_on_every_known_object(ds):
    for name, (obj, c, s) in ds.items():
        same = (c.edges[I][:, :, None] == c.edges[J][:, None, :]).any(axis=(1, 2))
        assert (s[same] == 0).all() and same.any(), name
        if obj.synthetic is None:
            assert np.isnan(s[~same]).all(), name            # other grasps unlabelled


def test_circle_rule(ds):
    obj, c, s = ds["circle"]
    n = c.normals
    dot = (n[I] * n[J]).sum(axis=1)
    scored = s > 0
    assert (dot[scored] < 0).all()
    # antipodal grasp (0, 50): normals opposite; each contact 0.42 L_e from its edge's start
    v = obj.vertices
    le = np.linalg.norm(v[1] - v[0])
    d0 = min(np.linalg.norm(c.points[0] - v[0]), np.linalg.norm(c.points[0] - v[1]))
    assert label(ds, "circle", 0, 50) == pytest.approx(0.5 * 1 + 0.5 * 2 * d0 / le)
    # normals exactly 90 degrees apart (edges four apart) are not "more than 90 degrees"
    right = np.isclose(dot, 0.0, atol=1e-9)
    assert right.any() and np.isnan(s[right]).all()


def test_concave_rule(ds):
    obj, c, s = ds["hConcaveSmall"]
    # notch apexes: d_s ~ 0.03 from the x axis
    d = abs(c.points[36, 1]) * abs(c.points[86, 1])
    assert label(ds, "hConcaveSmall", 36, 86) == pytest.approx(0.3 + 0.7 * (1 - d / 16.0))
    # notch openings: d_s ~ 3.7 each -> near the 0.3 floor
    d = abs(c.points[30, 1]) * abs(c.points[80, 1])
    assert label(ds, "hConcaveSmall", 30, 80) == pytest.approx(0.3 + 0.7 * (1 - d / 16.0))
    # top/bottom edges scored as the square: centres of the two edges
    bottom = int(np.argmin(np.linalg.norm(c.points - [0, -10], axis=1)))
    top = int(np.argmin(np.linalg.norm(c.points - [0, 10], axis=1)))
    assert label(ds, "hConcaveSmall", bottom, top) == pytest.approx(1.0, abs=0.05)
    # vConcaveSmall is its turned copy, with the same labels
    assert np.allclose(s, ds["vConcaveSmall"][2], equal_nan=True)


def published_ds() -> dict:
    """D_S as the thesis publishes it (§4.5.1), from the transcription shipped with the report
    package (icrcage/report/data/dataset_counts.csv), parsed here independently of THESIS_DS."""
    import csv
    import re
    from importlib import resources

    text = resources.files("icrcage.report").joinpath("data", "dataset_counts.csv").read_text()
    [row] = [r for r in csv.DictReader(line for line in text.splitlines()
                                       if not line.startswith("#")) if r["dataset"] == "D_s"]
    m = re.fullmatch(r"([\d,]+) non-zero-score grasps on (\w+) objects \(([^)]*)\) \+ ([\d,]+) "
                     r"zero-score grasps.*", row["note"])
    assert m, row["note"]
    return {"total": int(row["grasps"]), "nonzero": int(m[1].replace(",", "")),
            "zero": int(m[4].replace(",", "")), "objects": m[3].replace(" ", "").split(",")}


def test_ds_report_against_the_thesis(ds):
    """The report's thesis side equals the published D_S; its own side is the labels' counts, with
    the fully specified objects at their closed-form values and the same five labelled objects."""
    per = {name: {"zero": int((s == 0).sum()), "nonzero": int((s > 0).sum())}
           for name, (_, _, s) in ds.items()}
    rep = ds_report(per)
    pub = published_ds()
    assert pub["zero"] + pub["nonzero"] == pub["total"] == 18863  # the transcription is consistent
    assert rep["thesis"] == {"nonzero": pub["nonzero"], "zero": pub["zero"], "total": pub["total"],
                             "nonzero_objects": len(pub["objects"])}
    # ours: every labelled grasp counted once, zero or not; the objects the thesis labelled
    labelled = sum(int(np.isfinite(s).sum()) for _, _, s in ds.values())
    assert rep["ours"]["total"] == labelled
    assert rep["ours"]["nonzero"] == sum(int(np.nansum(s > 0)) for _, _, s in ds.values())
    nonzero_objects = sorted(name for name, (_, _, s) in ds.items() if np.nanmax(s) > 0)
    assert nonzero_objects == sorted(pub["objects"]) and rep["ours"]["nonzero_objects"] == 5
    # the square and the diamond are fully specified: 4 C(25, 2) same-edge zeros, 2 x 25 x 25
    # opposing-edge grasps (the figures the explanation quotes)
    for name in ("square", "diamond"):
        assert rep["per_object"][name] == {"zero": 4 * math.comb(25, 2), "nonzero": 2 * 25 * 25}
    assert f"{rep['ours']['zero']:,} here against {pub['zero']:,}" in rep["explanation"][0]
    assert f"{rep['ours']['nonzero']:,} here against {pub['nonzero']:,}" in rep["explanation"][1]
    assert f"Our D_S is {labelled:,} grasps against {pub['total']:,}" in rep["explanation"][2]


# ---- label files ---------------------------------------------------------------------------

N = {"square": 100, "circle": 100}


def write(tmp_path, text, name="D_a.csv"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_a_good_label_file(tmp_path):
    p = write(tmp_path, "object,i,j,label\nsquare,12,62,1\nsquare,50,0,0.25\n\n"
                        "circle,3,4,0\nsquare,62,12,1\n")
    labels = read_label_file(p, N)
    assert labels == {("square", 12, 62): 1.0, ("square", 0, 50): 0.25, ("circle", 3, 4): 0.0}
    col = label_column(labels, {"square": (0, 100), "circle": (4950, 100)}, 9900)
    assert col[pair_index(np.array([12]), np.array([62]), 100)[0]] == 1.0
    assert col[4950 + pair_index(np.array([3]), np.array([4]), 100)[0]] == 0.0
    assert np.isfinite(col).sum() == 3
    assert list(read_label_files([p], N)) == ["D_a"]


def test_a_byte_order_mark_and_an_empty_file(tmp_path, caplog):
    """A spreadsheet's UTF-8 BOM is no part of the first column; a header alone warns."""
    p = tmp_path / "D_bom.csv"
    p.write_bytes(b"\xef\xbb\xbfobject,i,j,label\r\nsquare,12,62,1\r\n")
    assert read_label_file(p, N) == {("square", 12, 62): 1.0}
    empty = write(tmp_path, "object,i,j,label\n", name="D_none.csv")
    with caplog.at_level(logging.WARNING, logger="icrcage.grasp2d"):
        assert read_label_file(empty, N) == {}
    assert [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING] == [
        f"{empty}: no label rows after the header: its dataset is empty"]


@pytest.mark.parametrize("body, message", [
    ("object,i,j,label\nsquare,1,2,0.5\nbanana,1,2,0.5\n", r":3: unknown object 'banana'"),
    ("object,i,j,label\nsquare,1,100,0.5\n", r":2: j=100 out of range 0..99"),
    ("object,i,j,label\nsquare,-1,3,0.5\n", r":2: i=-1 out of range"),
    ("object,i,j,label\nsquare,7,7,0.5\n", r":2: i = j = 7 is not a grasp"),
    ("object,i,j,label\nsquare,1,2,1.5\n", r":2: label 1.5 outside \[0, 1\]"),
    ("object,i,j,label\nsquare,1,2,-0.25\n", r":2: label -0.25 outside"),
    ("object,i,j,label\nsquare,1,2,nan\n", r":2: label nan outside"),
    ("object,i,j,label\nsquare,1,2,good\n", r":2: label='good' is not a number"),
    ("object,i,j,label\nsquare,1.5,2,0\n", r":2: i='1.5' is not an integer"),
    ("object,i,j,label\nsquare,1,2,0.5\nsquare,4,5,1\nsquare,2,1,0.75\n",
     r":4: grasp \(square, 1, 2\) is labelled 0.75 here and 0.5 on line 2"),
    ("object,i,label\nsquare,1,0.5\n", r":1: missing column\(s\) j"),
    ("", r":1: empty file"),
    ("object,i,j,label\nsquare,1\n", r":2: 2 fields, the header has 4"),
    ("object,i,j,label\nsquare,1,2,0.5\nsquare,1,3,0.5,0.25\n", r":3: 5 fields, the header has 4"),
])
def test_label_file_errors_name_file_and_line(tmp_path, body, message):
    p = write(tmp_path, body)
    with pytest.raises(UserError, match=f"^{p}{message}"):
        read_label_file(p, N)


def test_label_file_names(tmp_path):
    with pytest.raises(UserError, match="no such label file"):
        read_label_files([tmp_path / "missing.csv"], N)
    p = write(tmp_path, "object,i,j,label\n", name="D_S.csv")
    with pytest.raises(UserError, match="reserved"):
        read_label_files([p], N)
    a = write(tmp_path, "object,i,j,label\n", name="x.csv")
    (tmp_path / "sub").mkdir()
    b = write(tmp_path / "sub", "object,i,j,label\n", name="x.csv")
    with pytest.raises(UserError, match="already taken"):
        read_label_files([a, b], N)
