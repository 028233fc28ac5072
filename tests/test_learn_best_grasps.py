"""The k best grasps of an object and their figure (thesis Figures 19-40)."""

from __future__ import annotations

import struct

import numpy as np
import pandas as pd
import pytest
from matplotlib.collections import LineCollection

from icrcage.errors import UserError
from icrcage.grasp2d.contacts import contact_points
from icrcage.grasp2d.objects import load_known
from icrcage.grasp2d.stage import object_json
from icrcage.learn.best_grasps import (MAX_COLUMNS, PANEL_SIZE, best_grasps, best_grasps_figure,
                                       draw_best_grasps)

# Hand-made table: two objects; on "square" the grasps (1, 5) and (0, 9) tie, and so do (2, 3)
# and (2, 4); one prediction is NaN.
TABLE = pd.DataFrame({
    "object": ["square", "square", "square", "square", "square", "square", "circle"],
    "i": [2, 1, 0, 2, 3, 0, 0],
    "j": [4, 5, 9, 3, 7, 1, 1],
    "prediction": [0.4, 0.9, 0.9, 0.4, np.nan, 0.7, 1.0],
    "extra": list("abcdefg"),
})


def test_k_best_sorted_with_ties_broken_by_i_then_j():
    best = best_grasps(TABLE, "square", k=4)
    assert list(zip(best["i"], best["j"])) == [(0, 9), (1, 5), (0, 1), (2, 3)]
    assert best["rank"].tolist() == [1, 2, 3, 4]
    assert best["prediction"].tolist() == [0.9, 0.9, 0.7, 0.4]
    assert best["extra"].tolist() == ["c", "b", "f", "d"]  # other columns travel with the rows
    assert set(best["object"]) == {"square"}


def test_choice_does_not_depend_on_row_order():
    reference = best_grasps(TABLE, "square", k=3)
    for seed in range(5):
        shuffled = TABLE.sample(frac=1.0, random_state=seed)
        pd.testing.assert_frame_equal(best_grasps(shuffled, "square", k=3), reference)


def test_fewer_grasps_than_k_and_nan_never_chosen():
    best = best_grasps(TABLE, "square", k=20)
    assert len(best) == 5  # six rows, one NaN
    assert (3, 7) not in set(zip(best["i"], best["j"]))


@pytest.mark.parametrize("table, name, k, message", [
    (TABLE.drop(columns="prediction"), "square", 20, r"^D_a: missing column\(s\) prediction"),
    (TABLE.iloc[:0], "square", 20, r"^D_a: no predictions \(empty table\)"),
    (TABLE, "teapot", 20, r"^D_a: no predictions for object 'teapot' \(objects: circle, square\)"),
    (TABLE.assign(prediction=np.nan), "square", 20, "^D_a: object 'square': no finite"),
    (pd.concat([TABLE, TABLE.iloc[:1]]), "square", 20, r"grasp \(2, 4\) listed more than once"),
    (TABLE, "square", 0, "^D_a: k must be at least 1"),
])
def test_errors_name_the_input(table, name, k, message):
    with pytest.raises(UserError, match=message):
        best_grasps(table, name, k=k, source="D_a")


@pytest.fixture(scope="module")
def square_json():
    obj = load_known(["square"])[0]
    return object_json(obj, contact_points(obj.vertices, 100, 0.5, name=obj.name))


def predictions_of(seed: int) -> pd.DataFrame:
    i, j = np.triu_indices(100, k=1)
    rng = np.random.default_rng(seed)
    return pd.DataFrame({"object": "square", "i": i, "j": j, "prediction": rng.random(len(i))})


def png_size(data: bytes) -> tuple[int, int]:
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    return struct.unpack(">II", data[16:24])


def test_figure_draws_k_best_segments_per_dataset(square_json):
    preds = {"D_S": predictions_of(0), "D_a": predictions_of(1), "D_abc": predictions_of(2)}
    fig = draw_best_grasps(square_json, preds, k=7)
    panels = fig.axes[:len(preds)]
    points = np.asarray(square_json["contacts"]["points"])
    for ax, (dataset, table) in zip(panels, preds.items()):
        assert ax.get_title().startswith(f"square: {dataset}")
        (lines,) = [c for c in ax.collections if isinstance(c, LineCollection)]
        segments = np.array(lines.get_segments())
        best = best_grasps(table, "square", k=7)
        # drawn worst first so that the best lies on top
        expected = np.stack([points[best["i"]], points[best["j"]]], axis=1)[::-1]
        np.testing.assert_allclose(segments, expected)
        assert lines.get_array().tolist() == list(range(7, 0, -1))
    assert "square" in fig.get_suptitle()
    import matplotlib.pyplot as plt

    plt.close(fig)


@pytest.mark.parametrize("datasets", [1, 3, MAX_COLUMNS + 2])
def test_figure_png_has_one_panel_per_dataset(tmp_path, square_json, datasets):
    preds = {f"D_{n}": predictions_of(n) for n in range(datasets)}
    path = best_grasps_figure(square_json, preds, tmp_path / "fig19_square.png", k=5, dpi=40)
    assert path == tmp_path / "fig19_square.png"
    cols = min(datasets, MAX_COLUMNS)
    rows = -(-datasets // cols)
    width, height = png_size(path.read_bytes())
    assert (width, height) == (round(PANEL_SIZE[0] * cols * 40), round(PANEL_SIZE[1] * rows * 40))
    assert [p.name for p in tmp_path.iterdir()] == ["fig19_square.png"]


def test_figure_errors(tmp_path, square_json):
    out = tmp_path / "fig.png"
    with pytest.raises(UserError, match="no dataset's predictions"):
        best_grasps_figure(square_json, {}, out)
    with pytest.raises(UserError, match="^predictions of D_b: no predictions for object 'square'"):
        best_grasps_figure(square_json, {"D_b": TABLE.assign(object="circle")}, out)
    with pytest.raises(UserError, match="contact index outside 0..99"):
        best_grasps_figure(square_json, {"D_b": TABLE.assign(j=TABLE["j"] + 100)}, out)
    broken = {k: v for k, v in square_json.items() if k != "contacts"}
    with pytest.raises(UserError, match="^square.json: missing key 'contacts'"):
        best_grasps_figure(broken, {"D_b": TABLE}, out)
    assert not out.exists()
