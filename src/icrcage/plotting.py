"""Off-screen matplotlib for every figure of the pipeline.

Figures are drawn with the Agg backend (no display needed, the same pixels on every machine) and
written as PNG atomically: a figure file is either complete or absent, never half-written.
matplotlib is imported when the first figure is drawn.
"""

from __future__ import annotations

import io
from pathlib import Path

#: The fill and outline of an object's polygon in every 2D figure (grasp2d, learn).
POLYGON_FACE = (0.55, 0.70, 0.95)
POLYGON_EDGE = (0.15, 0.30, 0.70)


def pyplot():
    """``matplotlib.pyplot`` on the Agg backend."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def save_png(fig, path, dpi: float) -> Path:
    """Write ``fig`` to ``path`` as PNG at ``dpi`` (atomically), close it, return the path."""
    from icrcage.outputs import atomic_write

    path = Path(path)
    buf = io.BytesIO()
    try:
        fig.savefig(buf, format="png", dpi=dpi)
    finally:
        pyplot().close(fig)
    atomic_write(path, buf.getvalue())
    return path


def draw_polygon(ax, vertices, alpha: float = 1.0) -> None:
    """Draw a closed polygon ``vertices`` : (m, 2) float filled on ``ax``, framed with a 12 % margin.

    The axes get an equal aspect and no ticks.
    """
    from matplotlib.patches import Polygon as Patch

    ax.add_patch(Patch(vertices, closed=True, facecolor=POLYGON_FACE, edgecolor=POLYGON_EDGE,
                       lw=1.0, alpha=alpha))
    ax.set_aspect("equal")
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    pad = 0.12 * float(max(hi - lo))
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(lo[1] - pad, hi[1] + pad)
    ax.set_xticks([])
    ax.set_yticks([])


def wrapped(text: str, width_in: float, fontsize: float) -> str:
    """``text`` broken into lines that fit ``width_in`` inches at ``fontsize`` points.

    For titles a figure may be too narrow for (one panel of a per-dataset row); 0.6 em per
    character bounds DejaVu Sans' mean width (about 0.55 em) from above.
    """
    import textwrap

    return textwrap.fill(text, max(20, int(width_in * 72 / (0.6 * fontsize))))
