"""The learning stage's result files as bytes, and the CV results read back.

A CV job writes ``oof.parquet`` and ``models.pt`` (:func:`parquet_bytes`, :func:`models_bytes`)
beside ``cv.json`` (:func:`read_cv`); a ``predict`` job writes one ``models.pt`` file holding the
dataset's network and its fallbacks (:func:`models_file`).
"""

from __future__ import annotations

import io
import json
from pathlib import Path

from icrcage.errors import UserError


def parquet_bytes(frame) -> bytes:
    """``frame`` (a pandas DataFrame) as a Parquet file, without its index."""
    buf = io.BytesIO()
    frame.to_parquet(buf, index=False)
    return buf.getvalue()


def models_bytes(models, features: list[str]) -> bytes:
    """One ``torch.save`` file of fitted :class:`.train.GraspQualityRegressor` models, each
    recorded with the feature names it was trained on."""
    return models_file([m.to_bytes(features) for m in models])


def models_file(files: list[bytes]) -> bytes:
    """One ``torch.save`` file of a list of :meth:`GraspQualityRegressor.to_bytes` files."""
    import torch

    buf = io.BytesIO()
    torch.save(list(files), buf)
    return buf.getvalue()


def read_cv(folder) -> dict:
    """The ``cv.json`` of a CV job's folder; UserError when the job has not run."""
    path = Path(folder) / "cv.json"
    if not path.is_file():
        raise UserError(f"{path}: missing (run `icrcage learn cv` for it first)")
    return json.loads(path.read_text())
