"""The best grasps of an object according to trained networks (thesis §4.5.4, Figures 19–40).

A *predictions* table has one row per grasp: columns ``object``, ``i``, ``j`` (contact indices,
as in the feature table) and ``prediction`` (the network's quality in [0, 1]); other columns are
kept. :func:`best_grasps` picks one object's ``k`` best grasps, highest prediction first, ties
broken by ``i`` then ``j`` (ascending), so the choice does not depend on the row order.
:func:`best_grasps_figure` draws them on the polygon, one panel per dataset the network was
trained on: each grasp is a segment between its two contact points, coloured by its rank (1 = the
best, drawn on top), on the object's ``results/objects2d/<object>.json`` (see
:func:`icrcage.grasp2d.stage.object_json`).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np
import pandas as pd

from icrcage.errors import UserError

#: Columns a predictions table must have.
PREDICTION_COLUMNS = ("object", "i", "j", "prediction")
#: Size of one panel of :func:`best_grasps_figure` in inches (width, height), colour bar included.
PANEL_SIZE = (3.2, 3.4)
#: Panels per row of :func:`best_grasps_figure`.
MAX_COLUMNS = 5


def best_grasps(predictions: pd.DataFrame, object_name: str, k: int = 20,
                source: str = "predictions") -> pd.DataFrame:
    """The ``k`` best grasps of one object.

    Parameters
    ----------
    predictions : DataFrame
        Columns ``object``, ``i``, ``j``, ``prediction`` (more are kept); one row per grasp.
    object_name : str
        The object whose grasps are ranked.
    k : int
        How many grasps (fewer when the object has fewer predicted grasps).
    source : str
        Name of the table (a file, a dataset), used in error messages.

    Returns
    -------
    DataFrame of at most ``k`` rows of ``predictions`` (fresh index), best first: sorted by
    ``prediction`` descending, then ``i`` and ``j`` ascending; a column ``rank`` (1 = best) added.
    Rows with a NaN prediction are never chosen.

    Raises
    ------
    UserError
        A missing column, ``k`` < 1, no row for the object, no finite prediction for it, or a grasp
        listed twice for it.
    """
    missing = [c for c in PREDICTION_COLUMNS if c not in predictions.columns]
    if missing:
        raise UserError(f"{source}: missing column(s) {', '.join(missing)} "
                        f"(need {', '.join(PREDICTION_COLUMNS)})")
    if int(k) < 1:
        raise UserError(f"{source}: k must be at least 1, got {k}")
    if predictions.empty:
        raise UserError(f"{source}: no predictions (empty table)")
    rows = predictions[predictions["object"] == object_name]
    if rows.empty:
        known = sorted(map(str, predictions["object"].unique()))
        shown = ", ".join(known[:10]) + (", …" if len(known) > 10 else "")
        raise UserError(f"{source}: no predictions for object {object_name!r} "
                        f"(objects: {shown})")
    twice = rows.duplicated(["i", "j"])
    if twice.any():
        first = rows[twice].iloc[0]
        raise UserError(f"{source}: object {object_name!r}: grasp ({first['i']}, {first['j']}) "
                        "listed more than once")
    rows = rows[np.isfinite(rows["prediction"].to_numpy(dtype=np.float64))]
    if rows.empty:
        raise UserError(f"{source}: object {object_name!r}: no finite prediction")
    # mergesort is stable, and the full key (prediction, i, j) is unique per object anyway
    best = rows.sort_values(["prediction", "i", "j"], ascending=[False, True, True],
                            kind="mergesort").head(int(k)).reset_index(drop=True)
    best["rank"] = np.arange(1, len(best) + 1)
    return best


def _object_geometry(object_json: dict) -> tuple[str, str, np.ndarray, np.ndarray]:
    """Name, kind, (v, 2) vertices and (n, 2) contact points of an ``<object>.json`` dict."""
    if not isinstance(object_json, Mapping):
        raise UserError("object json: expected a mapping (results/objects2d/<object>.json)")
    name = str(object_json.get("name", "object"))
    try:
        vertices = np.asarray(object_json["vertices"], dtype=np.float64)
        points = np.asarray(object_json["contacts"]["points"], dtype=np.float64)
    except KeyError as exc:
        raise UserError(f"{name}.json: missing key {exc.args[0]!r}") from None
    except (TypeError, ValueError) as exc:
        raise UserError(f"{name}.json: vertices or contact points are not numbers ({exc})") \
            from None
    if vertices.ndim != 2 or vertices.shape[1] != 2 or len(vertices) < 3:
        raise UserError(f"{name}.json: 'vertices' must be at least 3 points (x, y)")
    if points.ndim != 2 or points.shape[1] != 2 or len(points) < 2:
        raise UserError(f"{name}.json: 'contacts.points' must be at least 2 points (x, y)")
    return name, str(object_json.get("kind", "")), vertices, points


def draw_best_grasps(object_json: dict, predictions: Mapping[str, pd.DataFrame], k: int = 20):
    """The matplotlib Figure of :func:`best_grasps_figure` (not saved); one panel per dataset.

    The panels are the figure's first ``len(predictions)`` axes, in the mapping's order; the
    remaining axes are the colour bar and hidden grid cells.
    """
    from matplotlib.collections import LineCollection
    from matplotlib.colors import BoundaryNorm, ListedColormap

    from icrcage.plotting import draw_polygon, pyplot, wrapped

    name, kind, vertices, points = _object_geometry(object_json)
    if not predictions:
        raise UserError(f"{name}: best-grasp figure: no dataset's predictions given")
    chosen = {}
    for dataset, table in predictions.items():
        best = best_grasps(table, name, k, source=f"predictions of {dataset}")
        ends = best[["i", "j"]].to_numpy()
        if ends.min() < 0 or ends.max() >= len(points):
            raise UserError(f"predictions of {dataset}: object {name!r}: contact index outside "
                            f"0..{len(points) - 1}")
        chosen[dataset] = best
    plt = pyplot()
    cols = min(len(chosen), MAX_COLUMNS)
    rows = -(-len(chosen) // cols)
    # constrained layout fits the colour bar and the two-line titles beside equal-aspect panels
    fig, axes = plt.subplots(rows, cols, figsize=(PANEL_SIZE[0] * cols, PANEL_SIZE[1] * rows),
                             squeeze=False, layout="constrained")
    panels = list(axes.ravel()[:len(chosen)])
    for ax in axes.ravel()[len(chosen):]:
        ax.axis("off")
    # dark purple (rank 1) to orange: every rank stands out on the light-blue polygon
    cmap = ListedColormap(plt.get_cmap("plasma")(np.linspace(0.0, 0.8, int(k))))
    norm = BoundaryNorm(np.arange(0.5, int(k) + 1.5), cmap.N)  # one colour per rank
    for ax, (dataset, best) in zip(panels, chosen.items()):
        draw_polygon(ax, vertices, alpha=0.6)
        ax.plot(points[:, 0], points[:, 1], ".", color="0.35", ms=2.5)
        drawn = best.iloc[::-1]  # the best grasp last, on top
        i, j = drawn["i"].to_numpy(), drawn["j"].to_numpy()
        lines = LineCollection(np.stack([points[i], points[j]], axis=1), cmap=cmap, norm=norm,
                               linewidths=1.4)
        lines.set_array(drawn["rank"].to_numpy())
        ax.add_collection(lines)
        ends = np.unique(np.r_[i, j])
        ax.plot(points[ends, 0], points[ends, 1], "o", color="white", mec="black", mew=0.6,
                ms=3.5)
        q = best["prediction"].to_numpy(dtype=np.float64)
        # grasps rated by the dataset's network trained without features they lack (f_pc)
        lacked = sorted({f for m in best.get("missing", pd.Series(dtype=str)) if m
                         for f in str(m).split(",")})
        without = f" (network without {', '.join(lacked)})" if lacked else ""
        ax.set_title(f"{name}: {dataset}{without}\n{len(best)} best, "
                     f"predicted {q.min():.3f}–{q.max():.3f}", fontsize=8)
    bar = fig.colorbar(plt.cm.ScalarMappable(norm=norm, cmap=cmap), ax=panels, shrink=0.8,
                       ticks=sorted({1, *range(5, int(k) + 1, 5), int(k)}))
    bar.set_label("rank (1 = best)", fontsize=8)
    bar.ax.invert_yaxis()  # rank 1 at the top
    label = f"{name} ({kind})" if kind else name
    # wrapped to the figure's width: one panel is narrower than the title's one line
    title = (f"{label}: the {k} best grasps by the network of each dataset "
             "(thesis Figures 19–40)")
    fig.suptitle(wrapped(title, PANEL_SIZE[0] * cols, 9), fontsize=9)
    return fig


def best_grasps_figure(object_json: dict, predictions: Mapping[str, pd.DataFrame], path,
                       k: int = 20, dpi: int = 100) -> Path:
    """Figures 19–40 for one object: its ``k`` best grasps per dataset, written atomically as PNG.

    Parameters
    ----------
    object_json : dict
        The object's ``results/objects2d/<object>.json`` (``name``, ``vertices``,
        ``contacts.points``; ``kind`` is shown when present).
    predictions : mapping of dataset name -> DataFrame
        Each dataset's predictions table (see :func:`best_grasps`); one panel per entry, in order.
    path : path-like
        The PNG to write; its size is ``PANEL_SIZE`` × (columns, rows) × ``dpi`` pixels with at
        most ``MAX_COLUMNS`` panels per row.
    k, dpi : int
        Grasps per panel; resolution.

    Returns
    -------
    ``Path(path)``.
    """
    from icrcage.plotting import save_png

    return save_png(draw_best_grasps(object_json, predictions, k), Path(path), dpi)
