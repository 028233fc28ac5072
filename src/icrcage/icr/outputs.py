"""Files of one ICR run: ``summary.json``, the per-triangle map and a coloured PLY of the best ICR."""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np

from .elements import Elements
from .engine import ICRResult
from .regions import icr_regions

#: Face colours of the best-ICR PLY (Figure 8): the regions over their stable sets over the rest.
COLOURS = {
    "rest": (200, 200, 200),
    "stable_1": (255, 220, 0),   # S_i^h, which holds region 2
    "stable_2": (40, 90, 255),   # S_j^h, which holds region 1
    "region_1": (230, 30, 30),
    "region_2": (30, 190, 60),
}


def face_colours(masks: dict, n: int) -> np.ndarray:
    """(n, 3) uint8 colours: regions drawn over stable sets, stable sets over the rest."""
    colours = np.tile(np.array(COLOURS["rest"], np.uint8), (n, 1))
    for name in ("stable_1", "stable_2", "region_1", "region_2"):
        colours[masks[name]] = COLOURS[name]
    return colours


def write_icr_outputs(result: ICRResult, elements: Elements, vertices: np.ndarray,
                      faces: np.ndarray, out_dir: str | Path, extra: dict | None = None,
                      more_files=None) -> dict:
    """Write ``summary.json``, ``element_q.npz`` and ``best_icr.ply`` (+ ``regions.npz``) to out_dir.

    Parameters
    ----------
    vertices : (v, 3) float64
    faces : (n, 3) int64
      The mesh the elements were built from, in the same face order.
    extra : dict, optional
      More keys for the summary (for example the timings of repeated runs).
    more_files : callable, optional
      ``more_files(summary) -> {name: str or bytes}``: more files of the same set (the job's
      MLflow run record, :mod:`icrcage.run_records`), written into out_dir before the summary.

    Returns
    -------
    summary : dict
    """
    from ..mesh.io import ply_bytes
    from ..outputs import atomic_write, output_set

    out = Path(out_dir)
    summary = result.summary(elements)
    summary.update(extra or {})
    b = result.best
    if b is not None:
        masks = icr_regions(elements, result.theta_deg, b["h"], b["i"], b["j"],
                            result.max_opening)
        comment = f"best ICR h={b['h']} i={b['i']} j={b['j']} theta={result.theta_deg}"
    else:
        masks = {name: np.zeros(elements.n, bool) for name in ("region_1", "region_2",
                                                                "stable_1", "stable_2")}
        comment = f"no ICR at theta={result.theta_deg}"
    # One set: a failed write leaves the old files as they were; the summary, staged last, is
    # the set's marker (its presence means the whole output is there).
    with output_set():
        buffer = io.BytesIO()
        np.savez_compressed(buffer, element_q=result.element_q)
        atomic_write(out / "element_q.npz", buffer.getvalue())
        buffer = io.BytesIO()
        np.savez_compressed(buffer, **masks, **({k: b[k] for k in ("h", "i", "j")} if b else {}))
        atomic_write(out / "regions.npz", buffer.getvalue())
        if result.triplets is not None:
            buffer = io.BytesIO()
            np.savez_compressed(buffer, **{k: v.astype(np.int32)
                                           for k, v in result.triplets.items()})
            atomic_write(out / "triplets.npz", buffer.getvalue())
        atomic_write(out / "best_icr.ply", ply_bytes(vertices, faces, comment,
                                                     face_colors=face_colours(masks, elements.n)))
        for name, data in (more_files(summary) if more_files else {}).items():
            atomic_write(out / name, data)
        atomic_write(out / "summary.json", json.dumps(summary, indent=2) + "\n")
    return summary

