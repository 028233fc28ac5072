"""Figures of thesis chapter 4 from the feature table (matplotlib, Agg, written atomically).

* ``fig14_known_objects.png``, ``fig15_unknown_objects.png`` (Figures 14 and 15): every known /
  unknown object of the table, drawn in a grid.
* ``fig10_<object>.png`` (Figure 10): the polygon, its vertices (black dots), its contact points
  (yellow) and their outward normals (black lines).
* ``fig13_linear_mobility.png`` (Figure 13): for a few grasps (``figures.mobility``: object, i, j,
  and a turn of the object in degrees), the N_d directions drawn as arrows from the object's centre,
  red where both contacts block the object, yellow where one does, green where none does. A turned
  copy of the square shows the rotation sensitivity of f_lm that the thesis remarks on.
* ``fig16_ds_histogram.png`` (Figure 16): the cumulative histogram of the non-zero D_S labels (the
  number of labelled grasps with quality <= x), and of every user label dataset.
* ``fig41_ds_grasps.png`` (Figure 41): D_S grasps of each object with non-zero labels as segments
  coloured by score, orange (lowest) through yellow to green (highest); a seeded random subset of
  ``figures.ds_grasps_per_object`` grasps per object.
* ``fig_smoothing.png``: for the first ``figures.smoothing_objects`` unknown objects, the raw
  OpenCV contour beside the smoothed one with their contact normals, each contact coloured by its
  curvature score f_c(S_x): what the smoothing step changes.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from icrcage.plotting import POLYGON_EDGE, draw_polygon, pyplot, save_png, wrapped

from .labels import SYNTHETIC

log = logging.getLogger("icrcage.grasp2d")

MOBILITY_COLOURS = {0: (0.10, 0.70, 0.20), 1: (0.98, 0.80, 0.05), 2: (0.90, 0.10, 0.10)}


def figure_names(section: dict, names: list[str]) -> list[str]:
    """File names (no folder) of every figure the section draws for these objects."""
    fig = section["figures"]
    chosen = fig["contacts_objects"]
    chosen = names if chosen is None else [n for n in chosen if n in names]
    out = [f"fig10_{n}.png" for n in chosen]
    out += ["fig14_known_objects.png", "fig15_unknown_objects.png"]
    out += ["fig13_linear_mobility.png"]
    if section["labels"]["synthetic"] or section["labels"]["files"]:
        out += ["fig16_ds_histogram.png"]
    if section["labels"]["synthetic"]:
        out += ["fig41_ds_grasps.png"]
    out += ["fig_smoothing.png"]
    return out


def objects_figure(objects: list, title: str, path: Path, dpi: int = 100) -> Path:
    """Figures 14 / 15: the objects in a grid, each in its own frame."""
    plt = pyplot()
    if not objects:
        fig, ax = plt.subplots(figsize=(4, 2))
        ax.text(0.5, 0.5, f"{title}:\nnone in this configuration", ha="center", va="center")
        ax.axis("off")
        return save_png(fig, path, dpi)
    cols = min(len(objects), 6)
    rows = max(1, -(-len(objects) // cols))
    fig, axes = plt.subplots(rows, cols, figsize=(2.2 * cols, 2.3 * rows), squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    for ax, obj in zip(axes.ravel(), objects):
        draw_polygon(ax, obj.vertices)
        ax.axis("on")
        ax.set_title(obj.name, fontsize=8)
    fig.suptitle(wrapped(title, 2.2 * cols, 9), fontsize=9)  # one object: a narrow figure
    fig.tight_layout()
    return save_png(fig, path, dpi)


def _normal_length(vertices: np.ndarray) -> float:
    return 0.05 * float(np.max(vertices.max(axis=0) - vertices.min(axis=0)))


def contacts_figure(obj, contacts, path: Path, dpi: int = 100) -> Path:
    """Figure 10 for one object."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(4.5, 4.5))
    v = obj.vertices
    draw_polygon(ax, v)
    length = _normal_length(v)
    P, N = contacts.points, contacts.normals
    segs = np.stack([P, P + length * N], axis=1)
    from matplotlib.collections import LineCollection

    ax.add_collection(LineCollection(segs, colors="black", linewidths=0.7))
    if len(v) <= 64:
        ax.plot(v[:, 0], v[:, 1], "o", color="black", ms=3.5)
    ax.plot(P[:, 0], P[:, 1], "o", color=(1.0, 0.85, 0.0), mec="black", mew=0.4, ms=4)
    ax.annotate("0", P[0], xytext=(3, 3), textcoords="offset points", fontsize=7)
    ax.set_title(f"{obj.name} ({obj.kind}): {contacts.n} contact points", fontsize=9)
    fig.tight_layout()
    return save_png(fig, path, dpi)


def mobility_figure(objects: dict, section: dict, path: Path, dpi: int = 100) -> Path | None:
    """Figure 13: linear-mobility arrows of the grasps ``figures.mobility``."""
    import shapely

    from .contacts import contact_points
    from .features import FeatureSettings, linear_mobility, linear_mobility_sets, unit_directions
    from .objects import check_polygon, rotate

    settings = FeatureSettings.from_section(section)
    n, offset = section["contacts"]["n"], float(section["contacts"]["offset"])
    entries = [e for e in section["figures"]["mobility"] if e["object"] in objects]
    plt = pyplot()
    if not entries:
        fig, ax = plt.subplots(figsize=(4, 4))
        ax.text(0.5, 0.5, "no grasp of figures.mobility\nnames an object of the table",
                ha="center", va="center")
        ax.axis("off")
        return save_png(fig, path, dpi)
    fig, axes = plt.subplots(1, len(entries), figsize=(4.2 * len(entries), 4.4), squeeze=False)
    R = unit_directions(settings.directions)
    for ax, e in zip(axes[0], entries):
        obj = objects[e["object"]]
        turn = float(e["rotate_deg"])
        v = check_polygon(obj.name, rotate(obj.vertices, turn)) if turn else obj.vertices
        c = contact_points(v, n, offset, name=obj.name)
        a, b = int(e["i"]), int(e["j"])
        poly = shapely.Polygon(v)
        count = linear_mobility_sets(poly, c, settings, a, b)
        draw_polygon(ax, v)
        centre = np.array([poly.centroid.x, poly.centroid.y])
        size = float(np.max(v.max(axis=0) - v.min(axis=0)))
        for k in range(len(R)):
            d = 0.42 * size * R[k]
            ax.annotate("", xy=centre + d, xytext=centre,
                        arrowprops=dict(arrowstyle="-|>", color=MOBILITY_COLOURS[int(count[k])],
                                        lw=1.6))
        ax.plot(c.points[[a, b], 0], c.points[[a, b], 1], "o", color=(0.1, 0.8, 0.2),
                mec="black", ms=8)
        union = int((count > 0).sum())
        inter = int((count == 2).sum())
        nd = settings.directions
        f_lm = float(linear_mobility(union, inter, nd))
        title = f"{obj.name}" + (f" turned {turn:g} deg" if turn else "")
        ax.set_title(f"{title}, grasp ({a}, {b})\nblocked by 2: {inter}, by 1: {union - inter}, "
                     f"free: {nd - union}; f_lm = {f_lm:.3f}", fontsize=8)
    fig.tight_layout()
    fig.subplots_adjust(top=0.88)  # equal-aspect panels: tight_layout leaves two-line titles cut
    return save_png(fig, path, dpi)


def histogram_figure(table, path: Path, dpi: int = 100) -> Path:
    """Figure 16: cumulative histograms of the non-zero labels of every dataset."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 4))
    x = np.linspace(0, 1, 101)
    for col in [c for c in table.columns if c.startswith("label_")]:
        values = table[col].to_numpy()
        values = values[np.isfinite(values)]
        name = col[len("label_"):]
        zeros = int((values == 0).sum())
        if name == SYNTHETIC:
            # As in the thesis: the zero-score (same-edge) grasps are left out of the curve.
            values = values[values > 0]
        cum = np.searchsorted(np.sort(values), x, side="right")
        extra = f", {zeros} zero-score grasps not drawn" if name == SYNTHETIC else ""
        ax.step(x, cum, where="post", label=f"{name}: {len(values)} grasps{extra}")
    ax.set_xlabel("grasp quality")
    ax.set_ylabel("labelled grasps with quality <= x")
    ax.set_xlim(0, 1)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper left")
    ax.set_title("Quality of the labelled grasps (thesis Figure 16)", fontsize=9)
    fig.tight_layout()
    return save_png(fig, path, dpi)


def ds_grasps_figure(table, objects: dict, section: dict, path: Path, dpi: int = 100) -> Path:
    """Figure 41: D_S grasps coloured by score."""
    from matplotlib.collections import LineCollection
    from matplotlib.colors import LinearSegmentedColormap

    plt = pyplot()
    col = f"label_{SYNTHETIC}"
    scored = table[table[col] > 0]
    names = [n for n in objects if n in set(scored["object"])]
    cmap = LinearSegmentedColormap.from_list(
        "ds", [(1.0, 0.5, 0.0), (1.0, 0.9, 0.1), (0.1, 0.75, 0.2)])
    if not names:
        fig, ax = plt.subplots(figsize=(4, 4))
        ax.text(0.5, 0.5, "no non-zero D_S grasps", ha="center", va="center")
        ax.axis("off")
        return save_png(fig, path, dpi)
    rng = np.random.default_rng(int(section["figures"]["seed"]))
    per = int(section["figures"]["ds_grasps_per_object"])
    fig, axes = plt.subplots(1, len(names), figsize=(3.4 * len(names), 3.8), squeeze=False)
    for ax, name in zip(axes[0], names):
        rows = scored[scored["object"] == name]
        if len(rows) > per:
            rows = rows.iloc[np.sort(rng.choice(len(rows), per, replace=False))]
        rows = rows.sort_values(col)  # best grasps drawn last, on top
        draw_polygon(ax, objects[name].vertices, alpha=0.6)
        segs = np.stack([rows[["pa_x", "pa_y"]].to_numpy(), rows[["pb_x", "pb_y"]].to_numpy()],
                        axis=1)
        lc = LineCollection(segs, cmap=cmap, linewidths=0.8)
        lc.set_array(rows[col].to_numpy())
        lc.set_clim(0, 1)
        ax.add_collection(lc)
        ax.set_title(f"{name}: {len(scored[scored['object'] == name])} scored", fontsize=8)
    fig.colorbar(lc, ax=list(axes[0]), shrink=0.8, label="D_S score")
    return save_png(fig, path, dpi)


def _turns_deg(normals: np.ndarray) -> np.ndarray:
    """(n,) float64 angle in degrees between each contact normal and the next one."""
    nxt = np.roll(normals, -1, axis=0)
    cross = normals[:, 0] * nxt[:, 1] - normals[:, 1] * nxt[:, 0]
    return np.degrees(np.abs(np.arctan2(cross, (normals * nxt).sum(axis=1))))


def smoothing_figure(objects: dict, section: dict, path: Path, dpi: int = 100) -> Path:
    """What smoothing changes: raw against smoothed contours, normals and features.

    Per unknown object (the first ``figures.smoothing_objects``), three panels: the whole outline
    (raw in grey, smoothed in blue) with the zoomed window; the zoom, where the raw staircase and
    its contact normals (red, multiples of 45 degrees) lie beside the smoothed outline and its
    normals (black); the turn between consecutive contact normals, raw against smoothed, with the
    mean change of f_fc, f_hfc, f_a and f_c over all grasps.
    """
    import shapely
    from matplotlib.collections import LineCollection
    from matplotlib.patches import Rectangle

    from .contacts import contact_points
    from .features import FeatureSettings, compute_features

    plt = pyplot()
    count = int(section["figures"]["smoothing_objects"])
    chosen = [o for o in objects.values() if o.kind == "unknown" and "raw_vertices" in o.extra]
    chosen = chosen[:count]
    if not chosen:
        fig, ax = plt.subplots(figsize=(4, 4))
        ax.text(0.5, 0.5, "no unknown (silhouette) objects", ha="center", va="center")
        ax.axis("off")
        return save_png(fig, path, dpi)
    settings = FeatureSettings.from_section(section)
    n, offset = section["contacts"]["n"], float(section["contacts"]["offset"])
    fig, axes = plt.subplots(3, len(chosen), figsize=(3.6 * len(chosen), 10.5), squeeze=False)
    for col, obj in enumerate(chosen):
        raw, smooth = obj.extra["raw_vertices"], obj.vertices
        c_raw = contact_points(raw, n, offset, name=obj.name)
        c_s = contact_points(smooth, n, offset, name=obj.name)
        f_raw = compute_features(shapely.Polygon(raw), c_raw, settings)
        f_s = compute_features(shapely.Polygon(smooth), c_s, settings)
        size = float(np.max(raw.max(axis=0) - raw.min(axis=0)))
        # Zoom on the contact where the raw normals turn most: the zig-zag is clearest there.
        k = int(np.argmax(_turns_deg(c_raw.normals)))
        half = 0.09 * size
        centre = c_raw.points[k]

        ax = axes[0, col]
        draw_polygon(ax, smooth, alpha=0.35)
        ax.plot(np.r_[raw[:, 0], raw[0, 0]], np.r_[raw[:, 1], raw[0, 1]], color="0.4", lw=0.6)
        ax.add_patch(Rectangle(centre - half, 2 * half, 2 * half, fill=False, ec="red", lw=1))
        ax.set_title(f"{obj.name}: {len(raw)} raw / {len(smooth)} smoothed vertices", fontsize=8)

        ax = axes[1, col]
        length = 0.35 * half
        ax.plot(np.r_[raw[:, 0], raw[0, 0]], np.r_[raw[:, 1], raw[0, 1]], color="0.45", lw=1.0,
                label="raw contour")
        ax.plot(np.r_[smooth[:, 0], smooth[0, 0]], np.r_[smooth[:, 1], smooth[0, 1]],
                color=POLYGON_EDGE, lw=1.2, label="smoothed")
        for c, colour in ((c_raw, "red"), (c_s, "black")):
            segs = np.stack([c.points, c.points + length * c.normals], axis=1)
            ax.add_collection(LineCollection(segs, colors=colour, linewidths=1.0))
            ax.plot(c.points[:, 0], c.points[:, 1], "o", color=colour, ms=3)
        ax.set_xlim(centre[0] - half, centre[0] + half)
        ax.set_ylim(centre[1] - half, centre[1] + half)
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_title("zoom: contact normals raw (red), smoothed (black)", fontsize=8)
        if col == 0:
            ax.legend(fontsize=7, loc="lower left")

        ax = axes[2, col]
        bins = np.linspace(0, 180, 37)
        ax.hist(_turns_deg(c_raw.normals), bins=bins, alpha=0.6, color="red", label="raw")
        ax.hist(_turns_deg(c_s.normals), bins=bins, alpha=0.6, color="black", label="smoothed")
        ax.set_xlabel("turn between consecutive contact normals (deg)", fontsize=7)
        ax.set_ylabel("contacts", fontsize=7)
        ax.legend(fontsize=7)
        delta = "  ".join(f"{f}: {np.abs(f_raw[f] - f_s[f]).mean():.3f}"
                          for f in ("f_fc", "f_hfc", "f_a", "f_c"))
        ax.set_title(f"mean |raw - smoothed| over grasps\n{delta}", fontsize=7)
    fig.tight_layout()
    return save_png(fig, path, dpi)


def draw_all(table, info: dict, section: dict) -> list[Path]:
    """Every figure of :func:`figure_names`; returns the paths written."""
    folder = Path(section["figures_dir"])
    dpi = int(section["figures"]["dpi"])
    objects = {o.name: o for o in info["objects"]}
    names = figure_names(section, list(objects))
    out = []
    for name in names:
        path = folder / name
        if name.startswith("fig10_"):
            obj = objects[name[len("fig10_"):-len(".png")]]
            out.append(contacts_figure(obj, info["contacts"][obj.name], path, dpi))
        elif name in ("fig14_known_objects.png", "fig15_unknown_objects.png"):
            kind = "known" if name.startswith("fig14") else "unknown"
            title = ("Known objects (thesis Figure 14)" if kind == "known"
                     else "Unknown objects: silhouettes (thesis Figure 15)")
            out.append(objects_figure([o for o in objects.values() if o.kind == kind], title,
                                      path, dpi))
        elif name == "fig13_linear_mobility.png":
            out.append(mobility_figure(objects, section, path, dpi))
        elif name == "fig16_ds_histogram.png":
            out.append(histogram_figure(table, path, dpi))
        elif name == "fig41_ds_grasps.png":
            out.append(ds_grasps_figure(table, objects, section, path, dpi))
        elif name == "fig_smoothing.png":
            out.append(smoothing_figure(objects, section, path, dpi))
        log.info("features: figure %s", path)
    return out
