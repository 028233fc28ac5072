"""Label-source comparison (thesis Tables 3-5, 8-10, Figure 17): classes, confusion matrix, F1."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from icrcage.errors import UserError
from icrcage.learn.compare import (CLASS_VALUES, CLASSES, CSV_COLUMNS, class_counts,
                                   class_histogram_figure, compare_sources, quality_classes,
                                   read_comparison, write_comparison)

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"

# Hand-made example: ten grasps, the last two labelled by one source only.
#            worst worst bad  med  med  good best  best  -     -
A = np.array([0.0, 0.05, 0.2, 0.5, 0.5, 0.8, 0.95, 1.0, np.nan, 0.3])
#            worst bad   bad  good med  good good  best  -     -
B = np.array([0.0, 0.3, 0.2, 0.7, 0.4, 0.8, 0.85, 1.0, 0.5, np.nan])


def test_classes_at_and_around_the_boundaries():
    def below(x):
        return np.nextafter(x, 0.0)

    def above(x):
        return np.nextafter(x, 1.0)

    q = np.array([0.0, below(0.1), 0.1, above(0.1), below(0.35), 0.35, 0.5, 0.65, above(0.65),
                  0.9, above(0.9), 1.0])
    expected = [0, 0, 1, 1, 1, 2, 2, 2, 3, 3, 4, 4]
    got = quality_classes(q)
    assert got.dtype == np.int8
    assert got.tolist() == expected


def test_survey_answers_fall_in_their_own_classes():
    assert quality_classes(CLASS_VALUES).tolist() == list(range(len(CLASSES)))
    assert CLASSES == ("worst", "bad", "mediocre", "good", "best")


def test_nan_is_minus_one_and_counts_skip_it():
    q = np.array([np.nan, 0.05, np.nan, 0.95])
    assert quality_classes(q).tolist() == [-1, 0, -1, 4]
    assert class_counts(q).tolist() == [1, 0, 0, 0, 1]


@pytest.mark.parametrize("bad", [1.2, -0.1, np.inf, -np.inf])
def test_values_outside_unit_interval_name_the_source(bad):
    with pytest.raises(UserError, match=r"^D_a: 1 value\(s\) outside \[0, 1\]"):
        quality_classes([0.5, bad], source="D_a")
    with pytest.raises(UserError, match="^P_b: "):
        compare_sources([0.5, 0.5], [0.5, bad], "D_b", "P_b")


def test_shape_errors():
    with pytest.raises(UserError, match="1-D"):
        quality_classes(np.zeros((2, 2)), source="D_c")
    with pytest.raises(UserError, match="different numbers of grasps"):
        compare_sources([0.1, 0.2], [0.1], "D_a", "D_b")
    with pytest.raises(UserError, match="no common labelled grasps"):
        compare_sources([0.1, np.nan], [np.nan, 0.2], "D_a", "D_b")


def test_hand_made_confusion_matrix_and_f1():
    res = compare_sources(A, B, "D_a", "D_b")
    assert res["n"] == 8 and res["names"] == ("D_a", "D_b")
    conf = res["confusion"]
    assert list(conf.index) == list(CLASSES) and list(conf.columns) == list(CLASSES)
    assert conf.index.name == "D_a" and conf.columns.name == "D_b"
    # rows: classes of A; columns: classes of B (counted by hand from the comments above)
    expected = np.array([[1, 1, 0, 0, 0],
                         [0, 1, 0, 0, 0],
                         [0, 0, 1, 1, 0],
                         [0, 0, 0, 1, 0],
                         [0, 0, 0, 1, 1]])
    np.testing.assert_array_equal(conf.to_numpy(), expected)
    f1 = res["f1"].set_index("class")
    assert list(f1.index) == list(CLASSES)
    # A is the reference: precision = diagonal / column total, recall = diagonal / row total
    np.testing.assert_allclose(f1["precision"], [1, 1 / 2, 1, 1 / 3, 1])
    np.testing.assert_allclose(f1["recall"], [1 / 2, 1, 1 / 2, 1, 1 / 2])
    np.testing.assert_allclose(f1["f1"], [2 / 3, 2 / 3, 2 / 3, 1 / 2, 2 / 3])
    assert f1["support"].tolist() == [2, 1, 2, 1, 2]
    assert res["macro_f1"] == pytest.approx((4 * 2 / 3 + 1 / 2) / 5)
    assert res["accuracy"] == pytest.approx(5 / 8)
    assert res["rmse"] == pytest.approx(math.sqrt((0.25**2 + 0.2**2 + 0.1**2 + 0.1**2) / 8))
    assert res["rmse_class_values"] == pytest.approx(math.sqrt(3 * 0.25**2 / 8))


def test_only_common_rows_are_compared():
    both = ~np.isnan(A) & ~np.isnan(B)
    full = compare_sources(A, B, "D_a", "D_b")
    cut = compare_sources(A[both], B[both], "D_a", "D_b")
    pd.testing.assert_frame_equal(full["confusion"], cut["confusion"])
    pd.testing.assert_frame_equal(full["f1"], cut["f1"])
    assert full["rmse"] == cut["rmse"] and full["n"] == cut["n"] == int(both.sum())


def test_swapping_sources_transposes_and_keeps_f1():
    ab, ba = compare_sources(A, B, "D_a", "D_b"), compare_sources(B, A, "D_b", "D_a")
    np.testing.assert_array_equal(ab["confusion"].to_numpy(), ba["confusion"].to_numpy().T)
    np.testing.assert_allclose(ab["f1"]["f1"], ba["f1"]["f1"])
    np.testing.assert_allclose(ab["f1"]["precision"], ba["f1"]["recall"])
    assert ab["rmse"] == pytest.approx(ba["rmse"])


def test_thesis_table3_is_reproduced_from_its_confusion_matrix():
    # Input: Table 3's counts (D_a rows, D_b columns). The F1 column, Avg. F1 and the RMSE printed
    # beside it follow, so the thesis used this module's conventions (macro F1, class values).
    counts = np.array([[290, 70, 29, 9, 0], [0, 76, 115, 46, 1], [0, 68, 116, 118, 6],
                       [0, 21, 64, 89, 50], [0, 0, 0, 17, 115]])
    rows, cols = np.indices(counts.shape).reshape(2, -1)
    a = np.repeat(CLASS_VALUES[rows], counts.ravel())
    b = np.repeat(CLASS_VALUES[cols], counts.ravel())
    res = compare_sources(a, b, "D_a", "D_b")
    np.testing.assert_array_equal(res["confusion"].to_numpy(), counts)
    np.testing.assert_allclose(res["f1"]["f1"], [0.8430, 0.3214, 0.3671, 0.3539, 0.7566],
                               atol=5e-5)
    assert res["macro_f1"] == pytest.approx(0.5284, abs=5e-5)
    assert res["rmse"] == pytest.approx(0.2193, abs=5e-5)


def test_written_files_reload_and_match(tmp_path):
    res = compare_sources(A, B, "D_a^2", "P_a")
    paths = write_comparison(res, tmp_path / "tables", "table8")
    assert [p.name for p in paths] == ["table8.csv", "table8.md"]
    assert sorted(p.name for p in (tmp_path / "tables").iterdir()) == ["table8.csv", "table8.md"]
    frame = pd.read_csv(paths[0])
    assert tuple(frame.columns) == CSV_COLUMNS
    assert len(frame) == 25 + 5 * 4 + 5
    assert set(frame["source_a"]) == {"D_a^2"} and set(frame["source_b"]) == {"P_a"}
    conf = frame[frame["kind"] == "confusion"].pivot(index="row", columns="column",
                                                      values="value")
    conf = conf.loc[list(CLASSES), list(CLASSES)]
    np.testing.assert_array_equal(conf.to_numpy(), res["confusion"].to_numpy())
    back = read_comparison(paths[0])
    pd.testing.assert_frame_equal(back["confusion"], res["confusion"])
    pd.testing.assert_frame_equal(back["f1"], res["f1"])
    for key in ("rmse", "rmse_class_values", "accuracy", "macro_f1"):
        assert back[key] == pytest.approx(res[key], rel=1e-12)
    assert back["n"] == res["n"] and back["names"] == res["names"]
    md = paths[1].read_text()
    assert md.startswith("# D_a^2 against P_a")
    rows = [[c.strip() for c in line.strip("|").split("|")]
            for line in md.splitlines() if line.startswith("|")]  # cells, padding aside
    assert ["D_a^2 \\ P_a", "worst", "bad", "mediocre", "good", "best", "total"] in rows
    assert ["worst", "1", "1", "0", "0", "0", "2"] in rows
    assert ["good", "0.3333", "1.0000", "0.5000", "1"] in rows
    assert f"RMSE of the values: {res['rmse']:.4f}" in md and "n (common grasps): 8" in md


def test_read_comparison_rejects_other_tables(tmp_path):
    path = tmp_path / "other.csv"
    path.write_text("a,b\n1,2\n")
    with pytest.raises(UserError, match="other.csv: not a comparison table"):
        read_comparison(path)


def test_class_histogram_figure(tmp_path):
    path = class_histogram_figure({"D_S": np.array([0.0, 0.0, 0.95, np.nan]), "D_a": A},
                                  tmp_path / "fig17.png", dpi=50)
    assert path == tmp_path / "fig17.png"
    assert path.read_bytes()[:8] == PNG_SIGNATURE
    assert [p.name for p in tmp_path.iterdir()] == ["fig17.png"]
    with pytest.raises(UserError, match="no label sources"):
        class_histogram_figure({}, tmp_path / "none.png")
    with pytest.raises(UserError, match="^D_c: "):
        class_histogram_figure({"D_c": [1.5]}, tmp_path / "bad.png")
    assert not (tmp_path / "bad.png").exists()
