"""Off-screen matplotlib for every figure of the pipeline.

Figures are drawn with the Agg backend (no display needed, the same pixels on every machine) and
written as PNG atomically: a figure file is either complete or absent, never half-written.
matplotlib is imported when the first figure is drawn.
"""

from __future__ import annotations

import io
from pathlib import Path


def pyplot():
    """``matplotlib.pyplot`` on the Agg backend."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def save_png(fig, path, dpi: float) -> Path:
    """Write ``fig`` to ``path`` as PNG at ``dpi`` (atomically), close it, return the path."""
    from icrcage.mesh.io import atomic_write

    path = Path(path)
    buf = io.BytesIO()
    try:
        fig.savefig(buf, format="png", dpi=dpi)
    finally:
        pyplot().close(fig)
    atomic_write(path, buf.getvalue())
    return path
