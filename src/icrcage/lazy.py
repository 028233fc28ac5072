"""Packages that export names of their submodules without importing them at import time.

A package's ``__init__`` lists ``name -> submodule`` and gets the module-level ``__getattr__``
and ``__dir__`` of PEP 562 from :func:`exports`, so ``from icrcage.icr import run_icr`` works
while ``import icrcage.icr.settings`` (a schema) loads neither numpy's kernels nor the engine.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping


def exports(package: str, names: Mapping[str, str],
            namespace: Mapping[str, object]) -> tuple[list[str], Callable, Callable]:
    """``(__all__, __getattr__, __dir__)`` for ``package`` exporting ``names`` (name -> the
    submodule defining it); ``namespace`` is the package's ``globals()``."""

    def __getattr__(name: str):
        if name in names:
            return getattr(importlib.import_module(f"{package}.{names[name]}"), name)
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    public = sorted(names)

    def __dir__():
        return sorted(set(namespace) | set(public))

    return public, __getattr__, __dir__
