"""Figures 8 and 9 of the thesis (section 3.2.5), rendered off-screen per object.

* Figure 8: the mesh semi-transparent, the best ICR's two contact regions in red and green, their
  stable sets in yellow and blue, the two contact points (and the grasp axis between them) marked.
* Figure 9: every triangle coloured by the best quality Q of the ICRs centred on it (the ICR
  stage's ``element_q``), by hue from red (lowest) through yellow and green to blue (highest);
  triangles with no ICR are grey.

Both are drawn with matplotlib's Agg backend and mplot3d (``Poly3DCollection``, painter's
algorithm, a head-light shading computed here), as two views side by side: the mesh is turned so
that the grasp axis (contact 1 -> contact 2) runs left to right, and it is seen obliquely once
from the contact-1 side and once from the contact-2 side, so that each region faces the camera in
one of the views. A 20k-triangle mesh renders in well under a few seconds.

Inputs: the processed mesh PLY (loaded with ``trimesh``, ``process=False``: face order is the
element order of the ICR outputs), and the ICR output directory: ``summary.json``,
``element_q.npz`` (array ``element_q``, (n,) float64) and the region masks, from ``regions.npz``
when the engine wrote one, else computed with ``icrcage.icr.icr_regions``.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any

import numpy as np

from icrcage.errors import UserError
from icrcage.outputs import output_set
from icrcage.plotting import pyplot, save_png
from icrcage.report.published import report_cfg

log = logging.getLogger("icrcage.report")

REGION_KEYS = ("region_1", "region_2", "stable_1", "stable_2")

GREY = (0.72, 0.72, 0.74)
#: Figure 8 colours, as in the thesis's caption; later entries are painted over earlier ones.
REGION_COLOURS = {
    "stable_1": (1.00, 0.85, 0.05),   # yellow
    "stable_2": (0.15, 0.35, 1.00),   # blue
    "region_1": (0.90, 0.05, 0.05),   # red
    "region_2": (0.05, 0.75, 0.10),   # green
}
REGION_LABELS = {
    "region_1": "contact region 1",
    "region_2": "contact region 2",
    "stable_1": "stable set 1",
    "stable_2": "stable set 2",
}


# --------------------------------------------------------------------------------------------------
# inputs


def load_mesh(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """The mesh's vertices (v, 3) float64 and faces (n, 3) int64, in file order (no processing)."""
    import trimesh

    path = Path(path)
    if not path.is_file():
        raise UserError(f"{path}: no such mesh file")
    try:
        mesh = trimesh.load(path, process=False, force="mesh")
    except Exception as exc:  # trimesh raises many kinds of errors on bad files
        raise UserError(f"{path}: cannot read mesh ({exc})") from None
    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    faces = np.asarray(mesh.faces, dtype=np.int64)
    if faces.ndim != 2 or faces.shape[1] != 3 or len(faces) == 0:
        raise UserError(f"{path}: no triangles")
    return vertices, faces


def load_summary(icr_dir: Path) -> dict[str, Any]:
    """``<icr_dir>/summary.json`` as a dict, with ``n_triangles``, ``theta_deg`` and ``best`` checked."""
    path = Path(icr_dir) / "summary.json"
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise UserError(f"{path}: no such file") from None
    except (OSError, ValueError) as exc:
        raise UserError(f"{path}: cannot read ({exc})") from None
    if not isinstance(data, dict) or "n_triangles" not in data or "theta_deg" not in data or "best" not in data:
        raise UserError(f"{path}: not an ICR summary (needs n_triangles, theta_deg, best)")
    best = data["best"]
    if best is not None:
        if not isinstance(best, dict) or not all(isinstance(best.get(k), int) for k in ("h", "i", "j")):
            raise UserError(f"{path}: 'best' needs integer h, i, j")
    return data


def load_element_q(icr_dir: Path, n: int) -> np.ndarray:
    """``element_q`` from ``<icr_dir>/element_q.npz``: (n,) float64, 0 where a triangle has no ICR."""
    path = Path(icr_dir) / "element_q.npz"
    try:
        with np.load(path) as npz:
            q = np.asarray(npz["element_q"], dtype=np.float64)
    except FileNotFoundError:
        raise UserError(f"{path}: no such file") from None
    except KeyError:
        raise UserError(f"{path}: no array 'element_q'") from None
    except (OSError, ValueError) as exc:
        raise UserError(f"{path}: cannot read ({exc})") from None
    if q.shape != (n,):
        raise UserError(f"{path}: element_q has shape {q.shape}, the mesh has {n} triangles")
    return q


def check_masks(masks: dict[str, Any], n: int, source: str) -> dict[str, np.ndarray]:
    """The four region masks as (n,) bool arrays; :class:`UserError` naming ``source`` if not."""
    out = {}
    for key in REGION_KEYS:
        if key not in masks:
            raise UserError(f"{source}: no mask {key!r}")
        m = np.asarray(masks[key])
        if m.shape != (n,):
            raise UserError(f"{source}: mask {key!r} has shape {m.shape}, the mesh has {n} triangles")
        out[key] = m.astype(bool)
    return out


def load_regions(icr_dir: Path, vertices: np.ndarray, faces: np.ndarray,
                 summary: dict[str, Any]) -> dict[str, np.ndarray] | None:
    """The best ICR's masks (region_1, region_2, stable_1, stable_2: (n,) bool), or None if no ICR.

    Read from ``<icr_dir>/regions.npz`` when it exists, else computed with the engine:
    ``icr_regions(from_mesh(vertices, faces), theta_deg, h, i, j)``.
    """
    best = summary.get("best")
    if best is None:
        return None
    n = len(faces)
    path = Path(icr_dir) / "regions.npz"
    if path.is_file():
        try:
            with np.load(path) as npz:
                masks = {k: npz[k] for k in npz.files}
        except (OSError, ValueError) as exc:
            raise UserError(f"{path}: cannot read ({exc})") from None
        stale = [k for k in ("h", "i", "j") if k in masks and int(masks[k]) != int(best[k])]
        if stale:
            raise UserError(f"{path}: {', '.join(f'{k}={int(masks[k])}' for k in stale)} but summary.json's "
                            f"best ICR has {', '.join(f'{k}={best[k]}' for k in stale)} (stale regions?)")
        return check_masks(masks, n, str(path))
    from icrcage.icr import from_mesh, icr_regions  # the engine; imported only when needed

    log.info("computing the regions of h=%d (%d, %d) with the engine", best["h"], best["i"], best["j"])
    el = from_mesh(vertices, faces)
    masks = icr_regions(el, float(summary["theta_deg"]), int(best["h"]), int(best["i"]), int(best["j"]))
    return check_masks(masks, n, "icr_regions")


def contact_points(summary: dict[str, Any], vertices: np.ndarray, faces: np.ndarray,
                   source: str = "summary.json") -> np.ndarray | None:
    """The two contact points (2, 3) float64: ``best.contact_1/2``, else the centroids of i and j."""
    best = summary.get("best")
    if best is None:
        return None
    n = len(faces)
    i, j = int(best["i"]), int(best["j"])
    if not (0 <= i < n and 0 <= j < n):
        raise UserError(f"{source}: best triangles ({i}, {j}) out of range for {n} triangles")
    if "contact_1" in best and "contact_2" in best:
        try:
            pts = np.asarray([best["contact_1"], best["contact_2"]], dtype=np.float64)
        except (TypeError, ValueError):
            pts = None
        if pts is not None and pts.shape == (2, 3) and np.isfinite(pts).all():
            return pts
    return vertices[faces[[i, j]]].mean(axis=1)


# --------------------------------------------------------------------------------------------------
# geometry of the views


def grasp_frame(vertices: np.ndarray, contacts: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """A rotation R (3, 3) and centre c (3,) so that ``(x - c) @ R.T`` puts the grasp axis on +x.

    The third axis (up, z) is the world axis least aligned with the grasp axis, made orthogonal to
    it. Without contacts R is the identity. c is the centre of the mesh's bounding box.
    """
    centre = 0.5 * (vertices.min(axis=0) + vertices.max(axis=0))
    if contacts is None:
        return np.eye(3), centre
    axis = contacts[1] - contacts[0]
    norm = np.linalg.norm(axis)
    if not np.isfinite(norm) or norm < 1e-12:
        return np.eye(3), centre
    x = axis / norm
    # world z is "up" unless the axis is close to vertical; then the world axis least aligned with it
    world = np.array([0.0, 0.0, 1.0]) if abs(x[2]) < 0.9 else np.eye(3)[int(np.argmin(np.abs(x)))]
    z = world - x * (world @ x)
    z /= np.linalg.norm(z)
    y = np.cross(z, x)
    return np.stack([x, y, z]), centre


def _camera_dir(elev_deg: float, azim_deg: float) -> np.ndarray:
    e, a = np.radians(elev_deg), np.radians(azim_deg)
    return np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])


def _shade(rgb: np.ndarray, normals: np.ndarray, light: np.ndarray) -> np.ndarray:
    """Two-sided head-light shading of (n, 3) colours by unit normals (n, 3)."""
    lam = np.abs(normals @ light)
    return rgb * (0.45 + 0.55 * lam)[:, None]


# --------------------------------------------------------------------------------------------------
# drawing


def _render(tris: np.ndarray, rgb: np.ndarray, alpha: np.ndarray, out_path: Path, title: str,
            cfg: dict[str, Any], contacts: np.ndarray | None, legend: list | None = None,
            colorbar: tuple | None = None) -> Path:
    """Draw triangles (n, 3, 3) float64 with colours (n, 3) and opacities (n,) in two views."""
    plt = pyplot()
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    fcfg = cfg["figures"]
    dpi = float(fcfg["dpi"])
    width, height = int(fcfg["width_px"]), int(fcfg["height_px"])
    if width < 50 or height < 50 or dpi <= 0:
        raise UserError(f"report.figures: width_px/height_px must be >= 50 and dpi > 0 "
                        f"(have {width}x{height} at {dpi})")
    fig = plt.figure(figsize=(width / dpi, height / dpi), dpi=dpi)
    font = float(np.clip(10.0 * width / 1600.0 * 100.0 / dpi, 5.0, 12.0))  # text scales with the width
    try:
        normals = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
        lengths = np.linalg.norm(normals, axis=1, keepdims=True)
        normals = np.divide(normals, lengths, out=np.zeros_like(normals), where=lengths > 0)
        lo, hi = tris.reshape(-1, 3).min(axis=0), tris.reshape(-1, 3).max(axis=0)
        mid, half = 0.5 * (lo + hi), 0.5 * float(np.max(hi - lo)) or 1.0
        elev, offset = float(fcfg["elev_deg"]), float(fcfg["azim_offset_deg"])
        views = [(-90.0 - offset, "seen from the contact-1 side"), (-90.0 + offset, "seen from the contact-2 side")]
        for k, (azim, label) in enumerate(views):
            ax = fig.add_axes([k * 0.5, 0.09, 0.5, 0.78], projection="3d")
            ax.computed_zorder = False
            light = _camera_dir(elev, azim)
            colours = np.concatenate([_shade(rgb, normals, light), alpha[:, None]], axis=1)
            ax.add_collection3d(Poly3DCollection(tris, facecolors=colours, edgecolors="none",
                                                 linewidths=0.0, antialiased=False))
            if contacts is not None:
                ax.plot(contacts[:, 0], contacts[:, 1], contacts[:, 2], color="black", lw=0.12 * font,
                        ls="--", zorder=5)
                ax.scatter(contacts[:, 0], contacts[:, 1], contacts[:, 2], s=70.0 * (font / 10.0) ** 2, c="black",
                           edgecolors="white", linewidths=0.15 * font, depthshade=False, zorder=6)
                for idx, p in enumerate(contacts, start=1):
                    ax.text(p[0], p[1], p[2], f"  c{idx}", color="black", fontsize=1.1 * font, zorder=7)
            ax.set_xlim(mid[0] - half, mid[0] + half)
            ax.set_ylim(mid[1] - half, mid[1] + half)
            ax.set_zlim(mid[2] - half, mid[2] + half)
            ax.set_box_aspect((1, 1, 1), zoom=1.35)
            ax.view_init(elev=elev, azim=azim)
            ax.set_proj_type("ortho")
            ax.set_axis_off()
            fig.text(k * 0.5 + 0.25, 0.885, label, ha="center", va="bottom", fontsize=font)
        fig.suptitle(title, fontsize=1.3 * font, y=0.97)
        if legend:
            where = "lower left" if colorbar is not None else "lower center"
            ncol = 1 if colorbar is not None else len(legend)
            fig.legend(handles=legend, loc=where, ncol=ncol, frameon=False, fontsize=font)
        if colorbar is not None:
            cmap, vmin, vmax, cb_label = colorbar
            from matplotlib.cm import ScalarMappable
            from matplotlib.colors import Normalize

            cax = fig.add_axes([0.3, 0.085, 0.4, 0.022])
            sm = ScalarMappable(norm=Normalize(vmin=vmin, vmax=vmax), cmap=cmap)
            cb = fig.colorbar(sm, cax=cax, orientation="horizontal")
            cb.set_label(cb_label, fontsize=font)
            cb.ax.tick_params(labelsize=0.9 * font)
            if vmax - vmin <= 1e-9 * max(1.0, abs(vmin)):
                # one distinct value: one tick, not an offset label over the bar's title
                cb.set_ticks([vmin], labels=[f"{vmin:.4g}"])
        path = save_png(fig, out_path, dpi)
        log.info("wrote %s", path)
        return path
    finally:
        plt.close(fig)




def _frame(vertices: np.ndarray, faces: np.ndarray, contacts: np.ndarray | None):
    rot, centre = grasp_frame(vertices, contacts)
    v = (vertices - centre) @ rot.T
    c = (contacts - centre) @ rot.T if contacts is not None else None
    return v[faces], c


def render_fig8(vertices: np.ndarray, faces: np.ndarray, regions: dict[str, np.ndarray] | None,
                contacts: np.ndarray | None, out_path: Path, title: str,
                cfg: dict[str, Any] | None = None) -> Path:
    """Figure 8 to ``out_path`` (PNG, ``width_px`` x ``height_px``).

    vertices (v, 3) float64, faces (n, 3) int64, regions: the four (n,) bool masks or None (no ICR:
    the mesh alone), contacts (2, 3) float64 or None.
    """
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    cfg = report_cfg(cfg)
    n = len(faces)
    rgb = np.tile(np.asarray(GREY), (n, 1))
    alpha = np.full(n, float(cfg["figures"]["mesh_alpha"]))
    legend = []
    if regions is not None:
        regions = check_masks(regions, n, "regions")
        for key in ("stable_1", "stable_2", "region_1", "region_2"):
            m = regions[key]
            rgb[m] = REGION_COLOURS[key]
            alpha[m] = float(cfg["figures"]["region_alpha"])
        legend = [Patch(color=REGION_COLOURS[k], label=f"{REGION_LABELS[k]} ({int(regions[k].sum())})")
                  for k in ("region_1", "region_2", "stable_1", "stable_2")]
        legend.append(Line2D([], [], marker="o", ls="none", color="black", markeredgecolor="white",
                             markersize=8, label="contact points"))
    tris, c = _frame(vertices, faces, contacts)
    return _render(tris, rgb, alpha, out_path, title, cfg, c, legend=legend)


def quality_colours(element_q: np.ndarray) -> tuple[np.ndarray, np.ndarray, float, float]:
    """Hue colours for element_q (n,) float64: returns rgb (n, 3), has_icr (n,) bool, qmin, qmax.

    Triangles with q > 0 go linearly from red (hue 0, qmin) via yellow and green to blue (hue 2/3,
    qmax); the rest are grey. With a single distinct value everything with an ICR is red.
    """
    from matplotlib.colors import hsv_to_rgb

    q = np.asarray(element_q, dtype=np.float64)
    has = np.isfinite(q) & (q > 0)
    rgb = np.tile(np.asarray(GREY), (len(q), 1))
    if not has.any():
        return rgb, has, 0.0, 0.0
    qmin, qmax = float(q[has].min()), float(q[has].max())
    t = (q[has] - qmin) / (qmax - qmin) if qmax > qmin else np.zeros(int(has.sum()))
    hsv = np.stack([t * (2.0 / 3.0), np.full_like(t, 0.95), np.full_like(t, 0.95)], axis=1)
    rgb[has] = hsv_to_rgb(hsv)
    return rgb, has, qmin, qmax


def hue_cmap():
    """The red -> yellow -> green -> blue colour map of Figure 9 (for its colour bar)."""
    from matplotlib.colors import ListedColormap, hsv_to_rgb

    t = np.linspace(0.0, 1.0, 256)
    return ListedColormap(hsv_to_rgb(np.stack([t * 2 / 3, np.full(256, 0.95), np.full(256, 0.95)], 1)),
                          name="icr_hue")


def render_fig9(vertices: np.ndarray, faces: np.ndarray, element_q: np.ndarray,
                contacts: np.ndarray | None, out_path: Path, title: str,
                cfg: dict[str, Any] | None = None) -> Path:
    """Figure 9 to ``out_path``: element_q (n,) float64 by hue, grey where no ICR (q <= 0)."""
    from matplotlib.patches import Patch

    cfg = report_cfg(cfg)
    n = len(faces)
    q = np.asarray(element_q, dtype=np.float64)
    if q.shape != (n,):
        raise UserError(f"element_q has shape {q.shape}, the mesh has {n} triangles")
    rgb, has, qmin, qmax = quality_colours(q)
    alpha = np.where(has, float(cfg["figures"]["region_alpha"]), float(cfg["figures"]["mesh_alpha"]))
    legend = [Patch(color=GREY, label=f"no ICR ({int((~has).sum())})")]
    colorbar = (hue_cmap(), qmin, qmax if qmax > qmin else qmin + 1e-12, "best Q of the ICRs centred on a triangle")
    tris, c = _frame(vertices, faces, contacts)
    return _render(tris, rgb, alpha, out_path, title, cfg, c, legend=None if has.all() else legend,
                   colorbar=colorbar if has.any() else None)


def make_figures(name: str, mesh_path: Path, icr_dir: Path, out_dir: Path,
                 cfg: dict[str, Any] | None = None) -> tuple[Path, Path]:
    """Render ``<out_dir>/fig8_<name>.png`` and ``fig9_<name>.png`` for one object's ICR output."""
    cfg = report_cfg(cfg)
    icr_dir = Path(icr_dir)
    if not icr_dir.is_dir():
        raise UserError(f"{icr_dir}: no such ICR output directory")
    vertices, faces = load_mesh(Path(mesh_path))
    summary = load_summary(icr_dir)
    n = len(faces)
    if summary["n_triangles"] != n:
        raise UserError(f"{icr_dir / 'summary.json'}: n_triangles {summary['n_triangles']} but "
                        f"{mesh_path} has {n} triangles (ICR output of another mesh?)")
    element_q = load_element_q(icr_dir, n)
    contacts = contact_points(summary, vertices, faces, str(icr_dir / "summary.json"))
    regions = load_regions(icr_dir, vertices, faces, summary)
    theta = float(summary["theta_deg"])
    best = summary["best"]
    if best is None:
        head8 = f"Figure 8: {name}, θ = {theta:g}°: no ICR found"
    else:
        head8 = (f"Figure 8: {name}, θ = {theta:g}°: best ICR at h = {best['h']}, "
                 f"regions of {best.get('n1', '?')} and {best.get('n2', '?')} triangles")
    out_dir = Path(out_dir)
    head9 = f"Figure 9: {name}, θ = {theta:g}°: relative quality Q of the best ICR at each triangle"
    with output_set():  # both figures, or neither
        p8 = render_fig8(vertices, faces, regions, contacts, out_dir / f"fig8_{name}.png", head8,
                         cfg)
        p9 = render_fig9(vertices, faces, element_q, contacts, out_dir / f"fig9_{name}.png", head9,
                         cfg)
    return p8, p9
