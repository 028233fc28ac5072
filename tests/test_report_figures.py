"""Figures 8 and 9: off-screen rendering of a small mesh with hand-made region masks."""

from __future__ import annotations

import json
import struct
import sys
import types
from pathlib import Path

import numpy as np
import pytest
import trimesh

from icrcage.errors import UserError
from icrcage.report.figures import (
    grasp_frame,
    load_mesh,
    make_figures,
    quality_colours,
    render_fig8,
    render_fig9,
)

SMALL = {"figures": {"width_px": 640, "height_px": 320, "dpi": 80}}


def png_size(path: Path) -> tuple[int, int]:
    """(width, height) from a PNG's IHDR chunk."""
    data = Path(path).read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and data[12:16] == b"IHDR"
    return struct.unpack(">II", data[16:24])


def colours(path: Path) -> dict[str, int]:
    """Pixels of a rendered PNG by colour: region red and green, blue, any saturated colour (the
    hues, the region colours), and the grey of triangles without an ICR."""
    from matplotlib.image import imread

    img = imread(path)[..., :3]
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    spread, top = img.max(-1) - img.min(-1), img.max(-1)
    sat = spread > 0.5
    return {"red": int((sat & (r > 0.6) & (g < 0.3) & (b < 0.3)).sum()),
            "green": int((sat & (g > 0.4) & (r < 0.3) & (b < 0.35)).sum()),
            "blue": int((sat & (b > 0.6) & (r < 0.3) & (g < 0.4)).sum()),
            "saturated": int(sat.sum()),
            "grey": int(((spread < 0.06) & (top > 0.45) & (top < 0.85)).sum())}


@pytest.fixture
def sphere():
    mesh = trimesh.creation.icosphere(subdivisions=2)  # 320 triangles
    return np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces, dtype=np.int64)


def masks_for(vertices, faces, axis=(1.0, 0.3, 0.2)):
    """Caps around the two ends of an axis: contact regions inside larger stable sets."""
    axis = np.asarray(axis) / np.linalg.norm(axis)
    d = vertices[faces].mean(axis=1) @ axis
    regions = {"region_1": d < -0.93, "region_2": d > 0.93, "stable_1": d > 0.8, "stable_2": d < -0.8}
    i, j = int(np.argmin(d)), int(np.argmax(d))
    return regions, i, j


def test_fig8_png_of_the_configured_size(tmp_path, sphere):
    v, f = sphere
    regions, i, j = masks_for(v, f)
    assert all(m.any() for m in regions.values())
    contacts = v[f[[i, j]]].mean(axis=1)
    out = render_fig8(v, f, regions, contacts, tmp_path / "fig8_s.png", "test", SMALL)
    assert png_size(out) == (640, 320)
    seen = colours(out)
    assert seen["grey"] > 1000 and seen["red"] > 50 and seen["green"] > 50, seen  # mesh, regions


def test_fig8_colours_the_regions(tmp_path, sphere):
    """The red and green regions appear in the picture; without them there is no red or green."""
    from matplotlib.image import imread

    v, f = sphere
    regions, i, j = masks_for(v, f)
    contacts = v[f[[i, j]]].mean(axis=1)
    img = imread(render_fig8(v, f, regions, contacts, tmp_path / "a.png", "", SMALL))[..., :3]
    red = (img[..., 0] > 0.6) & (img[..., 1] < 0.25) & (img[..., 2] < 0.25)
    green = (img[..., 1] > 0.4) & (img[..., 0] < 0.25) & (img[..., 2] < 0.3)
    assert red.sum() > 50 and green.sum() > 50
    img0 = imread(render_fig8(v, f, None, None, tmp_path / "b.png", "", SMALL))[..., :3]
    assert not ((img0[..., 0] > 0.6) & (img0[..., 1] < 0.25)).any()


def test_fig9_png_with_triangles_without_icr(tmp_path, sphere):
    v, f = sphere
    c = v[f].mean(axis=1)
    q = np.where(c[:, 0] > -0.3, 1.0 + c[:, 0], 0.0)
    out = render_fig9(v, f, q, None, tmp_path / "fig9_s.png", "test", SMALL)
    assert png_size(out) == (640, 320)
    seen = colours(out)  # the hues of the triangles with an ICR, grey for those without
    assert min(seen["red"], seen["green"], seen["blue"]) > 500 and seen["grey"] > 500, seen
    rgb, has, qmin, qmax = quality_colours(q)
    assert rgb.shape == (len(f), 3) and has.dtype == bool
    assert (qmin, qmax) == (q[q > 0].min(), q.max())
    lo, hi = int(np.argmin(np.where(has, q, np.inf))), int(np.argmax(q))
    np.testing.assert_allclose(rgb[lo], [0.95, 0.0475, 0.0475], atol=1e-6)  # red
    assert rgb[hi][2] > 0.9 and rgb[hi][0] < 0.1  # blue
    assert np.allclose(rgb[~has], rgb[~has][0])  # one grey


def test_fig9_all_zero_and_constant_quality(tmp_path, sphere):
    v, f = sphere
    seen = colours(render_fig9(v, f, np.zeros(len(f)), None, tmp_path / "z.png", "", SMALL))
    assert seen["saturated"] == 0 and seen["grey"] > 1000, seen  # all grey, no colour bar
    rgb, has, _, _ = quality_colours(np.full(len(f), 0.5))
    assert has.all() and np.allclose(rgb, rgb[0]) and rgb[0][0] > 0.9  # all red
    seen = colours(render_fig9(v, f, np.full(len(f), 0.5), None, tmp_path / "c.png", "", SMALL))
    assert seen["red"] > 20 * (seen["green"] + seen["blue"]) and seen["grey"] < 2000, seen


def test_20k_triangles_render(tmp_path):
    mesh = trimesh.creation.icosphere(subdivisions=5)  # 20480 triangles
    v, f = np.asarray(mesh.vertices), np.asarray(mesh.faces)
    regions, i, j = masks_for(v, f)
    render_fig8(v, f, regions, v[f[[i, j]]].mean(axis=1), tmp_path / "big.png", "", None)
    assert png_size(tmp_path / "big.png") == (1600, 800)


def test_grasp_frame_puts_the_axis_on_x():
    rng = np.random.default_rng(0)
    v = rng.normal(size=(50, 3))
    contacts = np.array([[0.0, 0.0, 0.0], [1.0, 2.0, 0.5]])
    rot, centre = grasp_frame(v, contacts)
    np.testing.assert_allclose(rot @ rot.T, np.eye(3), atol=1e-12)
    a = (contacts[1] - contacts[0]) @ rot.T
    assert a[0] > 0 and abs(a[1]) < 1e-12 and abs(a[2]) < 1e-12
    rot2, _ = grasp_frame(v, np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 1.0]]))  # vertical axis
    np.testing.assert_allclose(rot2 @ rot2.T, np.eye(3), atol=1e-12)


def test_mask_shapes_are_checked(tmp_path, sphere):
    v, f = sphere
    regions, _, _ = masks_for(v, f)
    regions["stable_2"] = regions["stable_2"][:-1]
    with pytest.raises(UserError, match="stable_2"):
        render_fig8(v, f, regions, None, tmp_path / "x.png", "", SMALL)
    with pytest.raises(UserError, match="element_q"):
        render_fig9(v, f, np.zeros(3), None, tmp_path / "y.png", "", SMALL)


# --------------------------------------------------------------------------------------------------
# make_figures on an ICR output folder


def write_icr_dir(folder: Path, v, f, *, regions=None, best=True, theta=20.0) -> dict:
    folder.mkdir(parents=True, exist_ok=True)
    masks, i, j = masks_for(v, f)
    c = v[f].mean(axis=1)
    summary = {
        "n_triangles": len(f),
        "theta_deg": theta,
        "best": ({"h": 2, "i": i, "j": j, "n1": int(masks["region_1"].sum()),
                  "n2": int(masks["region_2"].sum()), "q": 1.0,
                  "contact_1": c[i].tolist(), "contact_2": c[j].tolist()} if best else None),
        "timing_s": {"s0": 0.0, "expand": 0.0, "total": 0.0},
    }
    (folder / "summary.json").write_text(json.dumps(summary))
    np.savez(folder / "element_q.npz", element_q=np.abs(c[:, 0]))
    if regions:
        np.savez(folder / "regions.npz", **masks)
    return {"masks": masks, "i": i, "j": j, "summary": summary}


def test_make_figures_from_an_icr_folder(tmp_path, sphere):
    v, f = sphere
    ply = tmp_path / "sphere_s.ply"
    trimesh.Trimesh(v, f, process=False).export(ply)
    write_icr_dir(tmp_path / "icr", v, f, regions=True)
    p8, p9 = make_figures("sphere_s", ply, tmp_path / "icr", tmp_path / "figs", SMALL)
    assert (p8.name, p9.name) == ("fig8_sphere_s.png", "fig9_sphere_s.png")
    assert png_size(p8) == png_size(p9) == (640, 320)
    seen8, seen9 = colours(p8), colours(p9)
    assert seen8["red"] > 50 and seen8["green"] > 50, seen8  # regions.npz drawn
    assert min(seen9["red"], seen9["green"], seen9["blue"]) > 200, seen9  # element_q's hues
    assert sorted(p.name for p in (tmp_path / "figs").iterdir()) == ["fig8_sphere_s.png", "fig9_sphere_s.png"]


def test_make_figures_asks_the_engine_for_regions(tmp_path, sphere, monkeypatch):
    v, f = sphere
    ply = tmp_path / "m.ply"
    trimesh.Trimesh(v, f, process=False).export(ply)
    info = write_icr_dir(tmp_path / "icr", v, f, regions=False, theta=15.0)
    calls = []

    def from_mesh(vertices, faces):
        assert vertices.shape == v.shape and faces.shape == f.shape
        np.testing.assert_array_equal(faces, f)  # face order kept
        return "elements"

    def icr_regions(el, theta_deg, h, i, j):
        calls.append((el, theta_deg, h, i, j))
        return info["masks"]

    fake = types.ModuleType("icrcage.icr")
    fake.from_mesh, fake.icr_regions = from_mesh, icr_regions
    monkeypatch.setitem(sys.modules, "icrcage.icr", fake)
    make_figures("m", ply, tmp_path / "icr", tmp_path / "figs", SMALL)
    assert calls == [("elements", 15.0, 2, info["i"], info["j"])]


def test_make_figures_without_an_icr(tmp_path, sphere):
    v, f = sphere
    ply = tmp_path / "m.ply"
    trimesh.Trimesh(v, f, process=False).export(ply)
    write_icr_dir(tmp_path / "icr", v, f, best=False)
    p8, p9 = make_figures("m", ply, tmp_path / "icr", tmp_path / "figs", SMALL)
    seen8 = colours(p8)
    assert seen8["saturated"] == 0 and seen8["grey"] > 1000, seen8  # the grey mesh, no regions
    assert colours(p9)["saturated"] > 1000  # element_q is drawn all the same


def test_load_mesh_keeps_face_order(tmp_path, sphere):
    v, f = sphere
    perm = np.random.default_rng(1).permutation(len(f))
    ply = tmp_path / "p.ply"
    trimesh.Trimesh(v, f[perm], process=False).export(ply)
    v2, f2 = load_mesh(ply)
    assert f2.dtype == np.int64 and v2.dtype == np.float64
    np.testing.assert_array_equal(f2, f[perm])


def test_make_figures_bad_inputs(tmp_path, sphere):
    v, f = sphere
    ply = tmp_path / "m.ply"
    trimesh.Trimesh(v, f, process=False).export(ply)
    icr = tmp_path / "icr"
    with pytest.raises(UserError, match="no such ICR output directory"):
        make_figures("m", ply, icr, tmp_path / "o", SMALL)
    write_icr_dir(icr, v, f, regions=True)
    with pytest.raises(UserError, match="no such mesh"):
        make_figures("m", tmp_path / "none.ply", icr, tmp_path / "o", SMALL)
    small = tmp_path / "small.ply"
    trimesh.Trimesh(v, f[:100], process=False).export(small)
    with pytest.raises(UserError, match="n_triangles 320 but"):
        make_figures("m", small, icr, tmp_path / "o", SMALL)
    np.savez(icr / "element_q.npz", element_q=np.zeros(5))
    with pytest.raises(UserError, match="element_q.npz: element_q has shape"):
        make_figures("m", ply, icr, tmp_path / "o", SMALL)
    np.savez(icr / "element_q.npz", other=np.zeros(len(f)))
    with pytest.raises(UserError, match="no array 'element_q'"):
        make_figures("m", ply, icr, tmp_path / "o", SMALL)
    (icr / "summary.json").write_text("{oops")
    with pytest.raises(UserError, match="summary.json: cannot read"):
        make_figures("m", ply, icr, tmp_path / "o", SMALL)
    assert not (tmp_path / "o").exists() or not any((tmp_path / "o").iterdir())


def test_best_triangles_out_of_range(tmp_path, sphere):
    v, f = sphere
    ply = tmp_path / "m.ply"
    trimesh.Trimesh(v, f, process=False).export(ply)
    info = write_icr_dir(tmp_path / "icr", v, f, regions=True)
    summary = dict(info["summary"], best=dict(info["summary"]["best"], j=len(f)))
    (tmp_path / "icr" / "summary.json").write_text(json.dumps(summary))
    with pytest.raises(UserError, match=r"summary.json: best triangles .* out of range"):
        make_figures("m", ply, tmp_path / "icr", tmp_path / "o", SMALL)


def test_stale_regions_npz(tmp_path, sphere):
    v, f = sphere
    ply = tmp_path / "m.ply"
    trimesh.Trimesh(v, f, process=False).export(ply)
    info = write_icr_dir(tmp_path / "icr", v, f, regions=False)
    np.savez(tmp_path / "icr" / "regions.npz", **info["masks"], h=2, i=info["i"], j=info["j"])
    make_figures("m", ply, tmp_path / "icr", tmp_path / "o", SMALL)  # same h, i, j: fine
    np.savez(tmp_path / "icr" / "regions.npz", **info["masks"], h=5, i=info["i"], j=info["j"])
    with pytest.raises(UserError, match=r"regions.npz: h=5 but .* h=2"):
        make_figures("m", ply, tmp_path / "icr", tmp_path / "o", SMALL)
