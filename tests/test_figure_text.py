"""Figures a person can read: no text cut off at the figure's edge, no two texts on top of each other.

Every figure kind the project draws is drawn here on small inputs; while it is saved, each text
artist that is actually drawn (visible, not empty) is recorded, and after the draw its window
extent is compared with the figure's and with every other drawn text's (matplotlib:
``Text.get_window_extent(renderer)``). Nothing is compared with stored pictures.
"""

from __future__ import annotations

import itertools
import json

import matplotlib
import numpy as np
import pandas as pd
import pytest

matplotlib.use("Agg", force=True)

from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.text import Text  # noqa: E402

#: Pixels a text may pass the figure's edge, or two texts may overlap by (anti-aliasing).
TOLERANCE_PX = 1.0


def text_problems(fig) -> list[str]:
    """Draw ``fig``; the texts that leave the figure or overlap another text ([] if none)."""
    drawn = {}
    original = Text.draw

    def recording_draw(self, renderer):
        original(self, renderer)
        if self.get_visible() and self.get_text().strip():
            # measured while drawn: a 3D text holds its projected position only then
            drawn[self] = self.get_window_extent(renderer)

    if not hasattr(fig.canvas, "get_renderer"):  # a bare Figure: give it an Agg canvas
        FigureCanvasAgg(fig)
    Text.draw = recording_draw
    try:
        fig.canvas.draw()
    finally:
        Text.draw = original
    frame = fig.bbox
    boxes = list(drawn.items())
    problems = []
    for t, b in boxes:
        if (b.x0 < frame.x0 - TOLERANCE_PX or b.y0 < frame.y0 - TOLERANCE_PX
                or b.x1 > frame.x1 + TOLERANCE_PX or b.y1 > frame.y1 + TOLERANCE_PX):
            problems.append(f"cut off at the figure's edge: {t.get_text()!r} "
                            f"(x {b.x0:.0f}..{b.x1:.0f}, y {b.y0:.0f}..{b.y1:.0f} of "
                            f"{frame.width:.0f} x {frame.height:.0f})")
    for (t1, b1), (t2, b2) in itertools.combinations(boxes, 2):
        w = min(b1.x1, b2.x1) - max(b1.x0, b2.x0)
        h = min(b1.y1, b2.y1) - max(b1.y0, b2.y0)
        if w > TOLERANCE_PX and h > TOLERANCE_PX:
            problems.append(f"overlap ({w:.0f} x {h:.0f} px): {t1.get_text()!r} and "
                            f"{t2.get_text()!r}")
    return problems


@pytest.fixture
def checked(monkeypatch):
    """Every figure saved while the test runs: file name -> its text problems."""
    found = {}
    savefig = Figure.savefig

    def checking_savefig(self, fname, *args, **kwargs):
        # save first: the figure is drawn at the dpi it is written with
        out = savefig(self, fname, *args, **kwargs)
        if "dpi" in kwargs:
            self.set_dpi(kwargs["dpi"])
        titles = [t.get_text() for t in [self._suptitle, *(ax.title for ax in self.axes)]
                  if t is not None and t.get_text()]
        found[f"figure {len(found) + 1} ({titles[0] if titles else 'untitled'})"] = \
            text_problems(self)
        return out

    monkeypatch.setattr(Figure, "savefig", checking_savefig)
    return found


def _assert_readable(found: dict, at_least: int) -> None:
    assert len(found) >= at_least, f"only {len(found)} figures drawn"
    bad = {name: p for name, p in found.items() if p}
    assert not bad, "\n".join(f"{name}: {line}" for name, p in bad.items() for line in p)


# --------------------------------------------------------------------------------------------
# the checker itself


def test_checker_sees_a_title_cut_off_and_overlapping_texts():
    fig = Figure(figsize=(2, 2))
    fig.suptitle("a title much too long for a figure two inches wide, cut at both edges")
    assert any("cut off" in p for p in text_problems(fig))
    fig = Figure(figsize=(4, 4))
    fig.text(0.5, 0.5, "first text")
    fig.text(0.5, 0.5, "second text")
    fig.text(0.1, 0.1, "apart")
    problems = text_problems(fig)
    assert len(problems) == 1 and "'first text' and 'second text'" in problems[0]
    fig = Figure(figsize=(4, 4))
    ax = fig.add_subplot()
    ax.set_title("fits")
    ax.set_xlabel("x")
    assert text_problems(fig) == []


# --------------------------------------------------------------------------------------------
# the figures


@pytest.fixture(scope="module")
def square_json():
    from icrcage.grasp2d.contacts import contact_points
    from icrcage.grasp2d.objects import load_known
    from icrcage.grasp2d.stage import object_json

    obj = load_known(["square"])[0]
    return object_json(obj, contact_points(obj.vertices, 100, 0.5, name=obj.name))


def _predictions(seed: int) -> pd.DataFrame:
    i, j = np.triu_indices(100, k=1)
    rng = np.random.default_rng(seed)
    return pd.DataFrame({"object": "square", "i": i, "j": j, "prediction": rng.random(len(i))})


@pytest.mark.parametrize("datasets", [["D_S"], ["D_S", "D_H"], ["D_S", "D_H", "D_P", "D_a^2"],
                                      [f"D_{k}" for k in range(7)]])
def test_best_grasps_figures(tmp_path, checked, square_json, datasets):
    from icrcage.learn.best_grasps import best_grasps_figure

    predictions = {d: _predictions(k) for k, d in enumerate(datasets)}
    predictions[datasets[-1]]["missing"] = "f_pc"  # the longer panel title
    best_grasps_figure(square_json, predictions, tmp_path / "best.png")
    _assert_readable(checked, 1)


def test_learn_figures(tmp_path, checked, square_json):
    from icrcage.learn.compare import class_histogram_figure
    from icrcage.learn.figures import _unrated_figure

    _unrated_figure(square_json, ["D_S", "D_H"], tmp_path / "unrated.png", 100)
    rng = np.random.default_rng(1)
    class_histogram_figure({"D_S": rng.random(300), "P_D_S": rng.random(300),
                            "D_H": rng.random(100)}, tmp_path / "hist.png")
    _assert_readable(checked, 2)


def test_icr_figures(tmp_path, checked):
    from icrcage.icr import from_mesh, icr_regions, run_icr
    from icrcage.report.figures import render_fig8, render_fig9

    import trimesh

    mesh = trimesh.creation.icosphere(subdivisions=2)  # 320 triangles
    v = np.asarray(mesh.vertices, dtype=np.float64)
    f = np.asarray(mesh.faces, dtype=np.int64)
    el = from_mesh(v, f)
    res = run_icr(el, 20.0)
    b = res.best
    regions = icr_regions(el, 20.0, b["h"], b["i"], b["j"])
    contacts = el.centres[[b["i"], b["j"]]]
    small = {"figures": {"width_px": 640, "height_px": 320, "dpi": 80}}
    render_fig8(v, f, regions, contacts, tmp_path / "fig8.png", "sphere: h=1, theta=20", small)
    render_fig9(v, f, res.element_q, contacts, tmp_path / "fig9.png", "sphere: quality", small)
    _assert_readable(checked, 2)


def test_feature_stage_figures(tmp_path, checked, monkeypatch):
    """Figures 10-15, 41, the histograms, mobility and smoothing of `icrcage features`."""
    from icrcage import tracking
    from icrcage.cli import main
    from icrcage.config import ENV_CONFIG_DIR

    for var in (tracking.ENV_URI, tracking.ENV_PARENT, ENV_CONFIG_DIR):
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setenv(tracking.ENV_ENABLED, "0")
    monkeypatch.chdir(tmp_path)
    labels = tmp_path / "D_a.csv"
    labels.write_text("object,i,j,label\nsquare,12,62,1\ncircle,50,0,0.75\n")
    # skimage's horse: one silhouette, so Figure 15 and the smoothing figure show an object
    assert main(["features", "features.known=[square,circle,hConcaveSmall]",
                 "features.silhouettes.skimage=[horse]", "features.silhouettes.folders=[]",
                 f"features.labels.files=[{labels}]", "-q"]) == 0
    _assert_readable(checked, 5)


def test_icr_figure_of_varied_quality_and_without_icr(tmp_path, checked):
    import trimesh

    from icrcage.report.figures import render_fig8, render_fig9

    mesh = trimesh.creation.icosphere(subdivisions=2)
    v = np.asarray(mesh.vertices, dtype=np.float64)
    f = np.asarray(mesh.faces, dtype=np.int64)
    q = np.linspace(0.0, 40.0, len(f))  # some triangles without an ICR (q = 0)
    small = {"figures": {"width_px": 640, "height_px": 320, "dpi": 80}}
    render_fig9(v, f, q, None, tmp_path / "fig9.png", "sphere: quality", small)
    render_fig8(v, f, None, None, tmp_path / "fig8.png", "sphere: no ICR", small)
    _assert_readable(checked, 2)


def test_cage_figures(tmp_path, checked):
    from icrcage.cage.figures import heatmap_figure, workspace_figure
    from icrcage.cage.settings import check_section
    from icrcage.cage.stage import compute_object

    section = check_section({"planning": {"queries": 2, "budget": 150},
                             "physics": {"trials": 4, "max_steps": 200}, "grasps": None,
                             "figures": {"enabled": False}})
    grasps = (np.array([0, 10, 25]), np.array([50, 60, 75]))
    table, info = compute_object(section, "square", grasps=grasps, keep_paths=True,
                                 progress=False)
    workspace_figure(table, info, section, tmp_path / "fig2.png")  # three panels
    workspace_figure(table.iloc[:1], info, section, tmp_path / "fig2_one.png")  # one panel
    heatmap_figure(table, info, section, tmp_path / "fig3.png")
    _assert_readable(checked, 3)


def test_loss_figure(tmp_path, checked):
    from icrcage.learn.figures import loss_figure

    rng = np.random.default_rng(2)
    results = {name: {"loss_curves": [list(np.sort(rng.random(30))[::-1] + 0.01)
                                      for _ in range(3)]}
               for name in ("N_t3", "N_t5", "N_t5d", "N_m3", "N_m5", "N_m5d")}
    loss_figure(results, tmp_path / "loss.png")
    _assert_readable(checked, 1)


def test_physics_correlation_figures(tmp_path, checked):
    from icrcage.grasp2d.features import FEATURES
    from icrcage.physics.correlations import KINDS, binned_figure, correlation_figure

    rng = np.random.default_rng(4)
    frame = pd.DataFrame([{"feature": f, "objects": kind, "rho": rng.uniform(-1, 1),
                           "grasps": 300} for kind in KINDS for f in FEATURES])
    frame.loc[frame.index[:2], "rho"] = np.nan  # the "n/a" marks
    correlation_figure(frame, tmp_path / "rho.png", 100)
    table = pd.DataFrame({"f_pc": rng.random(400), "f_is": rng.random(400),
                          "label_D_P": rng.random(400)})
    binned_figure(table, 8, tmp_path / "binned.png", 100)
    _assert_readable(checked, 2)
