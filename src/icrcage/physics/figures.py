"""``fig_physics_<object>.png``: a few trials of a few grasps, as thesis Figure 2 draws grasps.

One panel per grasp (the best, the median and the worst D_P among the grasps whose fingers can
start; ``figures.grasps`` of them): the polygon (red), for ``figures.trials`` of its trials the
perturbed finger starts and the finger axis coloured by the trial's outcome, and, for trials that
reached the shake, the object's outline at the end of the shake in the gripper's frame (dashed).
The trials are recomputed for the drawn grasps only: a grasp's trials depend on its seed alone.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from icrcage.plotting import pyplot, save_png

from .labels import label_grasps
from .simulate import DROPPED, HELD, LOST, SLIPPED

OUTCOMES = {HELD: ("held", (0.1, 0.6, 0.2)), SLIPPED: ("slipped", (0.95, 0.55, 0.05)),
            DROPPED: ("dropped", (0.5, 0.2, 0.7)), LOST: ("lost", (0.85, 0.1, 0.1))}


def pick(table, count: int) -> list[int]:
    """Rows of the best label, the one nearest 0.5 and the worst, then the quartiles, among the
    grasps with a trial that started; distinct, at most ``count``."""
    ok = np.flatnonzero(table["blocked"].to_numpy() < table["trials"].to_numpy())
    if len(ok) == 0:
        ok = np.arange(len(table))
    if len(ok) == 0:
        return []
    label = table["label"].to_numpy()[ok]
    order = ok[np.argsort(-label, kind="stable")]
    middle = ok[np.argmin(np.abs(label - 0.5))]
    at = [order[0], middle, order[-1], order[(len(order) - 1) // 4],
          order[(3 * (len(order) - 1)) // 4]]
    return list(dict.fromkeys(int(a) for a in at))[:count]


def trials_figure(table, info: dict, section: dict, features, path: Path) -> Path:
    """The figure of one object (module docs)."""
    plt = pyplot()
    obj, s = info["object"], info["settings"]
    rows = pick(table, section["figures"]["grasps"])
    keep = min(section["figures"]["trials"], s.trials)
    i = table["i"].to_numpy()[rows]
    j = table["j"].to_numpy()[rows]
    r = label_grasps(obj, s, info["contacts"].arc, i, j, section["seed"], keep=keep)
    panels = max(len(rows), 1)
    fig, axes = plt.subplots(1, panels, figsize=(4.2 * panels, 4.6), squeeze=False)
    outline = np.vstack([obj.vertices, obj.vertices[:1]])
    shape = obj.vertices - obj.centroid
    for p, ax in enumerate(axes[0]):
        ax.fill(outline[:, 0], outline[:, 1], color=(0.95, 0.6, 0.6), ec=(0.7, 0.1, 0.1), lw=1.0)
        ax.set_aspect("equal")
        b = 1.6 * obj.radius
        ax.set_xlim(obj.centroid[0] - b, obj.centroid[0] + b)
        ax.set_ylim(obj.centroid[1] - b, obj.centroid[1] + b)
        if p >= len(rows):
            continue
        pl = r["placements"]
        for t in range(keep):
            code = int(r["outcome"][p, t])
            colour = OUTCOMES[code][1]
            fa, fb = pl["fa"][p, t], pl["fb"][p, t]
            ax.plot([fa[0], fb[0]], [fa[1], fb[1]], "-", color=colour, lw=0.6, alpha=0.7)
            for centre in (fa, fb):
                ax.add_patch(plt.Circle(centre, s.radius, fc="none", ec=colour, lw=1.0))
            start, end = r["poses"][p, t]
            if np.isfinite(end).all():
                # the end pose relative to the start pose, both in the gripper frame
                drawn = obj.vertices + _place(shape, end) - _place(shape, start)
                loop = np.vstack([drawn, drawn[:1]])
                ax.plot(loop[:, 0], loop[:, 1], "--", color=colour, lw=0.8)
        counts = ", ".join(f"{table.iloc[rows[p]][name]} {name}"
                           for name in ("slipped", "dropped", "lost") if table.iloc[rows[p]][name])
        ax.set_title(f"grasp ({i[p]}, {j[p]}): D_P = {table.iloc[rows[p]]['label']:.2f}\n"
                     f"{table.iloc[rows[p]]['successes']}/{table.iloc[rows[p]]['trials']} held"
                     + (f"; {counts}" if counts else ""), fontsize=9)
    handles = [plt.Line2D([], [], color=c, lw=2, label=n) for n, c in OUTCOMES.values()]
    fig.legend(handles=handles, loc="lower center", ncol=4, fontsize=8, frameon=False,
               bbox_to_anchor=(0.5, 0.0))
    fig.suptitle(f"{obj.name}: {keep} trials per grasp (fingers at their perturbed starts; "
                 "dashed: the object after the shake)", fontsize=10)
    fig.tight_layout(rect=(0, 0.07, 1, 0.94))
    return save_png(fig, path, section["figures"]["dpi"])


def _place(points: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """(v, 2) points (relative to the centroid) at pose (x, y, angle)."""
    c, s = np.cos(pose[2]), np.sin(pose[2])
    return points @ np.array([[c, s], [-s, c]]) + pose[:2]
