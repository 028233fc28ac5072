"""Figures of the partial-cage stage, as thesis Figures 2 and 3 (matplotlib, Agg, atomic writes).

* ``fig2_cage_<object>.png`` (Figure 2): the workspace: the polygon O (red), for three grasps of
  the object (the best, the median and the lower-quartile score among the computed grasps) the fingers at
  s0 (green) and up to ``figures.paths`` escape paths, drawn as the trajectory of the formation's
  centre with the fingers' final positions (hollow); one panel per grasp, titled with its score.
* ``fig3_cage_<object>.png`` (Figure 3's question, "which formation cages better", over all
  grasps): the score on the contact-index plane (i, j), mirrored to j < i, grey where not computed.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from icrcage.plotting import pyplot, save_png, wrapped

from .model import Formation, interpolate


def _pick(table) -> list[int]:
    """Rows of the best, median and worst finite score (distinct, in that order)."""
    scores = table["score"].to_numpy(dtype=np.float64)
    ok = np.flatnonzero(np.isfinite(scores))
    if len(ok) == 0:
        return []
    order = ok[np.argsort(-scores[ok], kind="stable")]
    # the lowest scores are trivial (both fingers on one edge: out of cage at s0)
    picks = [order[0], order[len(order) // 2], order[(3 * (len(order) - 1)) // 4]]
    return list(dict.fromkeys(int(p) for p in picks))


def workspace_figure(table, info: dict, section: dict, path: Path) -> Path:
    """Figure 2 for one object (module docs)."""
    plt = pyplot()
    obj = info["object"]
    rows = _pick(table)
    panels = max(len(rows), 1)
    # constrained layout keeps the tick labels and the (wrapped) title inside the figure
    fig, axes = plt.subplots(1, panels, figsize=(4.2 * panels, 4.4), squeeze=False,
                             layout="constrained")
    radius = float(section["fingers"]["radius"])
    for ax, row in zip(axes[0], rows or [None]):
        v = np.vstack([obj.vertices, obj.vertices[:1]])
        ax.fill(v[:, 0], v[:, 1], color=(0.95, 0.55, 0.55), ec=(0.7, 0.1, 0.1), lw=1.2)
        if row is None:
            continue
        r = table.iloc[row]
        fing = np.array([[r.fa_x, r.fa_y], [r.fb_x, r.fb_y]])
        f = Formation.from_fingers(obj, fing, radius)
        paths = info["paths"].get((int(r.i), int(r.j)), [])[: section["figures"]["paths"]]
        colours = plt.cm.viridis(np.linspace(0.1, 0.8, max(len(paths), 1)))
        for esc, col in zip(paths, colours):
            dense = [interpolate(esc[k], esc[k + 1], np.linspace(0, 1, 12))
                     for k in range(len(esc) - 1)] or [esc]
            dense = np.vstack(dense)
            centre = np.array([f.fingers_at(s).mean(axis=0) for s in dense])
            ax.plot(centre[:, 0], centre[:, 1], "-", color=col, lw=1.2)
            end = f.fingers_at(esc[-1])
            ax.plot(end[:, 0], end[:, 1], "o", mfc="none", mec=col, ms=6)
            ax.plot(end[:, 0], end[:, 1], "-", color=col, lw=0.6, alpha=0.6)
        ax.plot(fing[:, 0], fing[:, 1], "o", color=(0.1, 0.65, 0.2), ms=7, zorder=5)
        ax.plot(fing[:, 0], fing[:, 1], "-", color=(0.1, 0.65, 0.2), lw=0.8)
        ax.set_title(f"grasp ({int(r.i)}, {int(r.j)}): score {r.score:.2f}\n"
                     f"planner {int(r.plan_escapes)}/{int(r.plan_queries)} escapes, physics "
                     f"{int(r.phys_escapes)}/{int(r.phys_trials)}", fontsize=9)
        ax.set_aspect("equal")
        b = 2.2 * obj.radius  # the same window on every panel
        ax.set_xlim(obj.centroid[0] - b, obj.centroid[0] + b)
        ax.set_ylim(obj.centroid[1] - b, obj.centroid[1] + b)
    fig.suptitle(wrapped(f"{obj.name}: fingers at s0 (green) and escape paths of their centre "
                         "(end positions hollow)", 4.2 * panels, 10), fontsize=10)
    return save_png(fig, path, section["figures"]["dpi"])


def heatmap_figure(table, info: dict, section: dict, path: Path) -> Path:
    """Figure 3 (heat map) for one object (module docs)."""
    plt = pyplot()
    n = info["contacts"].n
    grid = np.full((n, n), np.nan)
    i, j = table["i"].to_numpy(), table["j"].to_numpy()
    grid[i, j] = table["score"].to_numpy(dtype=np.float64)
    grid[j, i] = grid[i, j]
    fig, ax = plt.subplots(figsize=(5.4, 4.6))
    cmap = plt.cm.magma.with_extremes(bad=(0.85, 0.85, 0.85))
    im = ax.imshow(np.ma.masked_invalid(grid), origin="lower", cmap=cmap, vmin=0, vmax=1,
                   interpolation="nearest" if len(table) < n * (n - 1) // 2 else "antialiased")
    fig.colorbar(im, ax=ax, label="partial-cage score")
    ax.set_xlabel("contact j")
    ax.set_ylabel("contact i")
    ax.set_title(f"{info['object'].name}: partial-cage score of {len(table)} grasps", fontsize=10)
    fig.tight_layout()
    return save_png(fig, path, section["figures"]["dpi"])


def draw_object(table, info: dict, section: dict) -> list[Path]:
    """Both figures of one object; returns their paths."""
    folder = Path(section["figures_dir"])
    name = info["object"].name
    return [workspace_figure(table, info, section, folder / f"fig2_cage_{name}.png"),
            heatmap_figure(table, info, section, folder / f"fig3_cage_{name}.png")]
