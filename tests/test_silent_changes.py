"""Inputs whose meaning the pipeline changes say so with a WARNING (issue 16, item 12):
duplicated faces in an ICR mesh, a NaN that drops a feature from a dataset, a silhouette's holes.
"""

import logging

import cv2
import numpy as np
import pandas as pd

from icrcage.cli import main as icrcage_main
from icrcage.mesh.io import write_ply
from icrcage.mesh.primitives import ico_sphere


def warnings_of(caplog, logger):
    return [r.getMessage() for r in caplog.records
            if r.levelno == logging.WARNING and r.name == logger]


def test_icr_warns_about_duplicated_faces(tmp_path, caplog):
    vertices, faces = ico_sphere(2)
    mesh = tmp_path / "doubled.ply"
    write_ply(mesh, vertices, np.concatenate([faces, faces[:3][:, ::-1]]))  # 3 again, flipped
    with caplog.at_level(logging.INFO, logger="icrcage.icr"):
        assert icrcage_main(["icr", str(mesh), "--theta", "20", "--out", str(tmp_path / "o"),
                             "--no-track"]) == 0
    assert warnings_of(caplog, "icrcage.icr") == [
        f"{mesh}: 3 duplicated face(s) (the same three vertices as an earlier face) each count as "
        "a contact element, so regions grow by them; `icrcage mesh` drops them"]
    caplog.clear()
    write_ply(mesh, vertices, faces)
    with caplog.at_level(logging.INFO, logger="icrcage.icr"):
        assert icrcage_main(["icr", str(mesh), "--theta", "20", "--out", str(tmp_path / "o"),
                             "--no-track"]) == 0
    assert warnings_of(caplog, "icrcage.icr") == []


def test_a_nan_that_drops_a_feature_is_a_warning_naming_the_rows(caplog):
    from icrcage.learn.datasets import select_features

    n = 8
    table = pd.DataFrame({"object": ["square"] * n, "i": np.arange(n), "j": np.arange(n) + 10,
                          "f_fc": np.linspace(0, 1, n), "f_lm": np.linspace(1, 0, n),
                          "f_pc": np.full(n, np.nan)})
    table.loc[[2, 5], "f_lm"] = np.nan
    with caplog.at_level(logging.INFO, logger="icrcage.learn"):
        used, left_out = select_features(table, np.arange(n), "D_x")
    assert used == ["f_fc"] and left_out == ["f_lm", "f_pc"]
    # f_pc is NaN everywhere (not computed): that is no surprise, INFO only
    assert warnings_of(caplog, "icrcage.learn") == [
        "learn: dataset D_x leaves out f_lm: NaN on 2 of its 8 rows (square (2, 12), square (5, 15))"]


def test_a_silhouettes_holes_are_a_warning(caplog):
    from icrcage.grasp2d.silhouettes import silhouette_object

    ring = np.zeros((120, 120), np.uint8)
    cv2.circle(ring, (60, 60), 40, 255, -1)
    cv2.circle(ring, (60, 60), 15, 0, -1)
    with caplog.at_level(logging.INFO, logger="icrcage.grasp2d"):
        obj = silhouette_object("ring", ring)
    assert obj.extra["holes"] == 1
    assert warnings_of(caplog, "icrcage.grasp2d") == [
        "ring: 1 hole(s) in the shape dropped: an object is a simple polygon"]
