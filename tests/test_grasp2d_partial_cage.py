"""The feature table's ninth column f_pc: the partial-cage score read from the cage stage's tables."""

import numpy as np
import pandas as pd
import pytest

from icrcage.errors import UserError
from icrcage.grasp2d.stage import build_table, parquet_bytes


def _section(tmp_path, cage_dir):
    return {"known": ["square", "circle"], "silhouettes": {"skimage": [], "folders": []},
            "figures": {"enabled": False}, "cage_dir": cage_dir}


def test_f_pc_is_nan_without_cage_tables(tmp_path):
    table, _ = build_table(_section(tmp_path, None), progress=False)
    assert "f_pc" in table.columns and table["f_pc"].isna().all()


def test_f_pc_comes_from_the_cage_tables(tmp_path):
    rng = np.random.default_rng(0)
    i = np.array([0, 3, 12, 40])
    j = np.array([1, 90, 62, 99])
    score = rng.uniform(0, 1, 4)
    cage = pd.DataFrame({"object": "square", "i": i, "j": j, "score": score})
    (tmp_path / "square.parquet").write_bytes(parquet_bytes(cage))
    table, _ = build_table(_section(tmp_path, str(tmp_path)), progress=False)
    sq = table[table.object == "square"].set_index(["i", "j"])["f_pc"]
    for a, b, s in zip(i, j, score):
        assert sq.loc[(a, b)] == pytest.approx(s)
    assert sq.notna().sum() == 4
    # the circle has no cage table: NaN
    assert table.loc[table.object == "circle", "f_pc"].isna().all()


def test_f_pc_from_a_table_of_other_contacts_is_refused(tmp_path):
    cage = pd.DataFrame({"object": "square", "i": [0], "j": [150], "score": [0.5]})
    (tmp_path / "square.parquet").write_bytes(parquet_bytes(cage))
    with pytest.raises(UserError, match="contact indices outside 0..99"):
        build_table(_section(tmp_path, str(tmp_path)), progress=False)
