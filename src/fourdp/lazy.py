"""Package attributes imported on first use (PEP 562).

A package that re-exports its public names eagerly makes ``import fourdp`` pay for numba,
scipy and xarray even when the caller wants one small function — ``studyctl --help`` and
every worker process start would. ``lazy_exports`` gives a package a ``__getattr__`` that
imports the module holding a name the first time the name is asked for;
``alias_moved_modules`` keeps a module importable by the path it had before it moved.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.util
import sys
import warnings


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


class _MovedModules(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Finds a module by a path it was moved from: the module at its new path, with a
    DeprecationWarning naming that path (asked last, so a real module always wins)."""

    def __init__(self, moved: dict[str, str]):
        self.moved = moved

    def find_spec(self, name, path=None, target=None):
        if name not in self.moved:
            return None
        return importlib.util.spec_from_loader(name, self)

    def create_module(self, spec):
        new = self.moved[spec.name]
        warnings.warn(f"{spec.name} moved to {new}; import it from there", DeprecationWarning,
                      stacklevel=2)
        return importlib.import_module(new)

    def exec_module(self, module):
        """The module at the new path is already executed."""


def alias_moved_modules(moved: dict[str, str]) -> None:
    """Keep ``import OLD`` working for every OLD → NEW module path in ``moved``, so that a
    user's plugin or script written against an old layout does not break."""
    if not any(isinstance(f, _MovedModules) for f in sys.meta_path):
        sys.meta_path.append(_MovedModules(moved))
