"""The plugin manager and the registries it feeds.

Built by a function, never at import time, so every caller (and every test) gets a fresh
manager. Built-in plugins are found through the same ``fourdp`` entry-point group that a
pip-installed third-party plugin uses; one-file plugins are loaded from plugin
directories (``--plugins DIR`` or the ``FOURDP_PLUGINS`` path list).
"""

from __future__ import annotations

import importlib.util
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable

import pluggy

from . import hookspecs
from .errors import UserError

ENTRY_POINT_GROUP = "fourdp"


@dataclass
class Registry:
    """Named classes of one kind (materials, metrics, …) with where each came from."""

    kind: str
    key: str
    entries: dict[str, type] = field(default_factory=dict)
    sources: dict[str, str] = field(default_factory=dict)

    def add(self, cls: type, source: str) -> None:
        name = getattr(cls, self.key, None)
        if not name:
            raise UserError(f"{self.kind} class {cls.__name__} from {source} has no "
                            f"'{self.key}' name")
        if name in self.entries:
            raise UserError(f"{self.kind} {name!r} is registered twice: by "
                            f"{self.sources[name]} and by {source}")
        self.entries[name] = cls
        self.sources[name] = source

    def get(self, name: str) -> type:
        try:
            return self.entries[name]
        except KeyError:
            raise UserError(f"unknown {self.kind} {name!r}; allowed: "
                            + ", ".join(sorted(self.entries))) from None

    def __contains__(self, name: str) -> bool:
        return name in self.entries

    def names(self) -> list[str]:
        return sorted(self.entries)


class Plugins:
    """A plugin manager with the registries collected from it."""

    def __init__(self, pm: pluggy.PluginManager):
        self.pm = pm
        self.materials = self._collect("material", "kind", "fourdp_register_materials")
        self.metrics = self._collect("metric", "name", "fourdp_register_metrics")
        self.optimizers = self._collect("optimizer", "name", "fourdp_register_optimizers")
        self.terms = self._collect("term", "kind", "fourdp_register_terms")
        self.candidates = self._collect("candidate", "name", "fourdp_register_candidates")

    def _collect(self, kind: str, key: str, hook_name: str) -> Registry:
        """Call the hook one plugin at a time (through pluggy, so ``--trace-hooks`` sees
        it) to know which plugin registered which class."""
        reg = Registry(kind, key)
        impls = getattr(self.pm.hook, hook_name).get_hookimpls()
        plugins = [impl.plugin for impl in impls]
        for impl in impls:
            others = [p for p in plugins if p is not impl.plugin]
            caller = self.pm.subset_hook_caller(hook_name, remove_plugins=others)
            source = _source_of(self.pm, impl.plugin)
            for result in caller():
                for cls in result or []:
                    reg.add(cls, source)
        return reg


def _source_of(pm: pluggy.PluginManager, plugin) -> str:
    dist = dict((p, d) for p, d in pm.list_plugin_distinfo())
    name = pm.get_name(plugin) or getattr(plugin, "__name__", repr(plugin))
    if plugin in dist:
        return f"{name} (entry point of {dist[plugin].project_name})"
    path = getattr(plugin, "__file__", None)
    return f"{name} ({path})" if path else name


def plugin_manager(plugin_dirs: Iterable[str | Path] = (), *, trace: bool = False,
                   entry_points: bool = True) -> Plugins:
    """Build a fresh manager: hookspecs, entry points, then one-file plugin directories."""
    pm = pluggy.PluginManager("fourdp")
    pm.add_hookspecs(hookspecs)
    if entry_points:
        pm.load_setuptools_entrypoints(ENTRY_POINT_GROUP)
    dirs = list(plugin_dirs)
    env = os.environ.get("FOURDP_PLUGINS")
    if env:
        dirs.extend(p for p in env.split(os.pathsep) if p)
    for d in dirs:
        for path in sorted(Path(d).glob("*.py")):
            if not path.name.startswith("_"):
                pm.register(_load_file(path), name=f"file:{path}")
    try:
        pm.check_pending()
    except pluggy.PluginValidationError as exc:
        raise UserError(f"plugin {exc.plugin!r} implements an unknown hook: {exc}") from None
    if trace:
        pm.trace.root.setwriter(lambda msg: sys.stderr.write(msg))
        pm.enable_tracing()
    return Plugins(pm)


def _load_file(path: Path):
    spec = importlib.util.spec_from_file_location(f"fourdp_userplugin_{path.stem}", path)
    module = importlib.util.module_from_spec(spec)
    try:
        spec.loader.exec_module(module)
    except Exception as exc:  # a broken plugin file is the user's, say so in one line
        raise UserError(f"plugin failed to load: {type(exc).__name__}: {exc}",
                        file=str(path)) from None
    return module
