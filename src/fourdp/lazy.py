"""Package attributes imported on first use (PEP 562).

A package that re-exports its public names eagerly makes ``import fourdp`` pay for numba,
scipy and xarray even when the caller wants one small function — ``studyctl --help`` and
every worker process start would. ``lazy_exports`` gives a package a ``__getattr__`` that
imports the module holding a name the first time the name is asked for.
"""

from __future__ import annotations

import importlib


def lazy_exports(package: str, where: dict[str, str]):
    """``(__getattr__, __dir__)`` for ``package`` whose public names live in the submodules
    ``where`` gives (name → module path relative to the package)."""
    namespace = importlib.import_module(package).__dict__

    def __getattr__(name: str):
        if name not in where:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(f".{where[name]}", package), name)
        namespace[name] = value
        return value

    def __dir__() -> list[str]:
        return sorted(set(namespace) | set(where))

    return __getattr__, __dir__
