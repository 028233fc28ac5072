"""Unknown objects: silhouettes -> polygons with OpenCV, the largest shape, smoothing."""

from __future__ import annotations

import logging
from pathlib import Path

import cv2
import numpy as np
import pytest
import shapely

from icrcage.errors import UserError
from icrcage.grasp2d.contacts import contact_points
from icrcage.grasp2d.silhouettes import (load_silhouettes, silhouette_object, silhouette_sources)

REPO = Path(__file__).resolve().parents[1]
#: the paper preset's ten unknown objects, carried in the repository (data/mpeg7/README.md)
MPEG7 = REPO / "data" / "mpeg7"


def disk(shape=(120, 160), centre=(80, 60), r=40, value=255):
    img = np.zeros(shape, np.uint8)
    cv2.circle(img, centre, r, value, -1)
    return img


def turns(normals):
    nxt = np.roll(normals, -1, axis=0)
    return np.degrees(np.arccos(np.clip((normals * nxt).sum(axis=1), -1, 1)))


def test_a_disk_becomes_a_ccw_polygon_of_the_right_shape():
    obj = silhouette_object("disk", disk())
    poly = obj.polygon
    assert obj.kind == "unknown" and poly.is_valid and poly.exterior.is_ccw
    # scaled so that the longer side is 40: a disk of diameter 40
    assert np.ptp(obj.vertices, axis=0).max() == pytest.approx(40.0, rel=0.03)
    assert poly.area == pytest.approx(np.pi * 20**2, rel=0.05)


def test_black_on_white_and_white_on_black_agree():
    a = silhouette_object("a", disk())
    b = silhouette_object("b", 255 - disk())
    assert np.allclose(a.vertices, b.vertices)


def test_not_mirrored():
    # an L: the foot points right, at the bottom of the image
    img = np.zeros((100, 100), np.uint8)
    img[10:90, 10:30] = 255
    img[70:90, 10:80] = 255
    v = silhouette_object("L", img, {"smoothing": {"enabled": False}}).vertices
    poly = shapely.Polygon(v)
    foot = shapely.box(0, -20, 20, -10)   # lower right, after centring
    assert poly.intersection(foot).area > 50


def test_several_shapes_keep_the_largest_and_warn(caplog):
    img = disk()
    cv2.circle(img, (10, 10), 5, 255, -1)
    with caplog.at_level(logging.WARNING, logger="icrcage.grasp2d"):
        obj = silhouette_object("two", img)
    assert "two: 2 disconnected shapes" in caplog.text
    assert obj.polygon.area == pytest.approx(np.pi * 20**2, rel=0.05)


def test_no_shape_is_an_error():
    with pytest.raises(UserError, match=r"^blank: no shape in the image"):
        silhouette_object("blank", np.zeros((50, 50), np.uint8))
    with pytest.raises(UserError, match=r"^dot: the shape is too small"):
        img = np.zeros((50, 50), np.uint8)
        img[20, 20] = 255
        silhouette_object("dot", img)


def test_smoothing_removes_the_zig_zag():
    img = disk(shape=(400, 400), centre=(200, 200), r=150)
    raw = silhouette_object("raw", img, {"smoothing": {"enabled": False}})
    smooth = silhouette_object("smooth", img)
    assert len(smooth.vertices) < len(raw.vertices) / 3
    c_raw = contact_points(raw.vertices, 100)
    c_s = contact_points(smooth.vertices, 100)
    # on a circle consecutive normals turn by 3.6 degrees; the staircase's by 0, 45 or 90
    assert turns(c_s.normals).max() < 10.0
    assert turns(c_raw.normals).max() >= 44.0
    assert smooth.polygon.area == pytest.approx(raw.polygon.area, rel=0.01)
    assert "raw_vertices" in smooth.extra


def test_skimage_horse():
    [horse] = load_silhouettes({"skimage": ["horse"], "folders": []})
    assert horse.name == "horse" and horse.source == "skimage.data.horse"
    assert horse.polygon.is_valid and len(horse.vertices) > 50
    with pytest.raises(UserError, match="no image skimage.data.nothing"):
        load_silhouettes({"skimage": ["nothing"], "folders": []})


def test_folders(tmp_path, caplog):
    for k, r in enumerate((20, 30, 25)):
        cv2.imwrite(str(tmp_path / f"shape-{k}.png"), disk(r=r))
    (tmp_path / "notes.txt").write_text("not an image")
    names = [n for n, _, _ in silhouette_sources(
        {"skimage": [], "folders": [{"path": str(tmp_path), "first": 2}]})]
    assert names == ["shape-0", "shape-1"]
    with pytest.raises(UserError, match="no such folder of silhouette images"):
        silhouette_sources({"skimage": [], "folders": [{"path": str(tmp_path / "none")}]})
    with caplog.at_level(logging.WARNING, logger="icrcage.grasp2d"):
        for _ in range(2):
            assert silhouette_sources({"skimage": [], "folders": [
                {"path": str(tmp_path / "none"), "required": False}]}) == []
    assert caplog.text.count("skipped") == 1
    (tmp_path / "broken.png").write_bytes(b"not a png")
    with pytest.raises(UserError, match="broken.png: cannot read the image"):
        load_silhouettes({"skimage": [], "folders": [str(tmp_path)]})


def test_the_paper_presets_ten_mpeg7_silhouettes():
    """The paper preset's unknown objects: ten files of the repository, one per class, each the
    file its provenance (data/mpeg7/SHA256SUMS, README.md) names, read into valid polygons."""
    import hashlib

    from icrcage import config as icfg

    section = icfg.section(icfg.compose([], config_dir=REPO / "config"), "features")
    [entry] = section["silhouettes"]["folders"]
    assert entry["path"] == "data/mpeg7" and entry["required"] is True
    sums = dict(reversed(line.split()) for line in (MPEG7 / "SHA256SUMS").read_text().splitlines())
    assert sorted(entry["files"]) == sorted(sums)
    readme = (MPEG7 / "README.md").read_text()
    for name, digest in sums.items():
        assert hashlib.sha256((MPEG7 / name).read_bytes()).hexdigest() == digest, name
        assert f"| `{name}` |" in readme and digest in readme, name
    objs = load_silhouettes({**section["silhouettes"], "skimage": [],
                             "folders": [{**entry, "path": str(MPEG7)}]})
    names = [o.name for o in objs]
    assert names == [Path(f).stem for f in entry["files"]]
    assert len({n.split("-")[0] for n in names}) == 10  # ten different classes
    for o in objs:
        assert o.polygon.is_valid and o.polygon.exterior.is_ccw and len(o.vertices) > 20


def test_a_listed_silhouette_that_is_missing_is_one_error_line(tmp_path):
    cv2.imwrite(str(tmp_path / "a.png"), disk(r=20))
    folder = {"path": str(tmp_path), "files": ["a.png", "b.png"], "required": True}
    with pytest.raises(UserError, match=r"b.png: no such silhouette image") as exc:
        silhouette_sources({"skimage": [], "folders": [folder]})
    assert "\n" not in str(exc.value)
    with pytest.raises(UserError, match="'files' must be a list of file names"):
        silhouette_sources({"skimage": [], "folders": [{**folder, "files": "a.png"}]})
    assert [n for n, _, _ in silhouette_sources(
        {"skimage": [], "folders": [{**folder, "files": ["a.png"]}]})] == ["a"]
