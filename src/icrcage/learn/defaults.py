"""The learning stage's defaults, read from ``config/learn/default.yaml``: the one source.

The Python API (:func:`icrcage.learn.stage.merged`, :class:`icrcage.learn.train.TrainSettings`)
fills what a caller leaves out from this file, so the values a stage CLI, a Snakemake job and a
notebook get cannot drift apart (they did: ``learn.train.dtype`` was float32 in the YAML and
float64 in ``TrainSettings``). The file is found through :func:`icrcage.config.config_dir`
(``$ICRCAGE_CONFIG_DIR``, else the repository's ``config/``) and read once per modification.
"""

from __future__ import annotations

import copy
import functools
from pathlib import Path

from icrcage.errors import UserError


def defaults_file() -> Path:
    """``<config dir>/learn/default.yaml``."""
    from icrcage.config import config_dir

    return config_dir() / "learn" / "default.yaml"


@functools.lru_cache(maxsize=4)
def _read(path: str, mtime_ns: int) -> dict:
    import yaml

    try:
        with open(path, encoding="utf-8") as fh:
            data = yaml.safe_load(fh)
    except (OSError, yaml.YAMLError) as exc:
        raise UserError(f"{path}: cannot read the learn section's defaults "
                        f"({type(exc).__name__}: {exc})") from None
    if not isinstance(data, dict) or not isinstance(data.get("train"), dict):
        raise UserError(f"{path}: expected the learn section (a mapping with a 'train' mapping)")
    return data


def learn_defaults() -> dict:
    """The whole ``learn`` section of ``config/learn/default.yaml`` (a fresh copy)."""
    path = defaults_file()
    try:
        mtime = path.stat().st_mtime_ns
    except OSError:
        raise UserError(f"{path}: missing (the learn section's defaults; set "
                        "ICRCAGE_CONFIG_DIR to the project's config/ folder)") from None
    return copy.deepcopy(_read(str(path), mtime))


def train_default(key: str):
    """One key of ``learn.train`` in ``config/learn/default.yaml``."""
    train = learn_defaults()["train"]
    if key not in train:
        raise UserError(f"{defaults_file()}: learn.train has no key {key!r}")
    return train[key]
