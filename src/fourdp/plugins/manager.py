"""The plugin manager and the registries it feeds.

Built by a function, never at import time, so every caller (and every test) gets a fresh
manager. Built-in plugins are found through the same ``fourdp`` entry-point group that a
pip-installed third-party plugin uses; one-file plugins are loaded from plugin
directories or files (``--plugins DIR``, the ``FOURDP_PLUGINS`` path list, or a study
file's ``plugins = [...]``). A broken installed plugin is skipped with a one-line
warning naming it; a broken plugin the user named is a one-line error.
"""

from __future__ import annotations

import importlib.metadata
import importlib.util
import os
import sys
import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable

import pluggy

from . import hookspecs
from ..errors import UserError

ENTRY_POINT_GROUP = "fourdp"
log = logging.getLogger(__name__)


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


@dataclass(frozen=True)
class PluginFailure:
    """A plugin that could not be used: its name, where it came from, and why."""

    name: str
    origin: str
    reason: str

    def __str__(self) -> str:
        return f"plugin {self.name} ({self.origin}) {self.reason}; it is skipped"


class Plugins:
    """A plugin manager with the registries collected from it.

    ``failures`` lists installed (entry-point) plugins that failed to import or whose
    ``register`` hook raised: they are left out and reported, never allowed to stop the
    host. A plugin the user named (``--plugins``, ``FOURDP_PLUGINS``, a study's
    ``plugins = [...]``) that fails is a :class:`UserError` instead: it was asked for.
    """

    def __init__(self, pm: pluggy.PluginManager, *, paths: tuple[str, ...] = (),
                 trace: bool = False, entry_points: bool = True,
                 failures: list[PluginFailure] | None = None, on_failure=None,
                 distributions: dict | None = None, warnings: list[str] | None = None):
        self.pm = pm
        self.distributions = dict(distributions or {})    # entry-point name → distribution
        self.paths, self.trace, self.entry_points = tuple(paths), trace, entry_points
        self.failures = list(failures or [])
        self.warnings = list(warnings or [])    # e.g. a plugin file that registers no hook
        self._on_failure = on_failure
        self._user = {id(p) for p in self.pm.get_plugins()
                      if (self.pm.get_name(p) or "").startswith("file:")}
        self.materials = self._collect("material", "kind", "fourdp_register_materials")
        self.metrics = self._collect("metric", "name", "fourdp_register_metrics")
        self.optimizers = self._collect("optimizer", "name", "fourdp_register_optimizers")
        self.terms = self._collect("term", "kind", "fourdp_register_terms")
        self.candidates = self._collect("candidate", "name", "fourdp_register_candidates")

    def with_paths(self, extra) -> "Plugins":
        """A new manager with more plugin directories or files (a study's own); one that
        is already loaded — by any spelling of its path — adds nothing."""
        extra = [str(p) for p in dict.fromkeys(_resolved(p) for p in extra)
                 if str(p) not in self.paths and p.exists() and any(
                     self.pm.get_plugin(f"file:{f}") is None for f in _plugin_files(p))]
        if not extra:
            return self
        return plugin_manager(self.paths + tuple(extra), trace=self.trace,
                              entry_points=self.entry_points, on_failure=self._on_failure,
                              _env=False)

    def _collect(self, kind: str, key: str, hook_name: str) -> Registry:
        """Call the hook one plugin at a time (through pluggy, so ``--trace-hooks`` sees
        it) to know which plugin registered which class."""
        reg = Registry(kind, key)
        impls = getattr(self.pm.hook, hook_name).get_hookimpls()
        plugins = [impl.plugin for impl in impls]
        for impl in impls:
            others = [p for p in plugins if p is not impl.plugin]
            caller = self.pm.subset_hook_caller(hook_name, remove_plugins=others)
            source = _source_of(self.pm, impl.plugin, self.distributions)
            try:
                results = caller()
            except Exception as exc:            # the plugin's bug, not the host's
                name, origin = _origin_of(self.pm, impl.plugin, self.distributions)
                failure = PluginFailure(name, origin, f"raised in {hook_name}: "
                                        f"{type(exc).__name__}: {_one_line(exc)}")
                if id(impl.plugin) in self._user:
                    raise UserError(str(failure).removesuffix("; it is skipped")) from None
                self._report(failure)
                continue
            for result in results:
                for cls in result or []:
                    reg.add(cls, source)
        return reg

    def _report(self, failure: PluginFailure) -> None:
        self.failures.append(failure)
        _notify(failure, self._on_failure)


def _one_line(exc) -> str:
    return " ".join(str(exc).split())


def _notify(failure: PluginFailure, on_failure) -> None:
    """One line on the ``fourdp.plugins`` logger (stderr when logging is not set up)."""
    if on_failure is not None:
        on_failure(failure)
    else:
        log.warning("warning: %s", failure)


def _origin_of(pm: pluggy.PluginManager, plugin, distributions: dict) -> tuple[str, str]:
    """(name, origin) of a registered plugin: its entry point's distribution or file."""
    name = pm.get_name(plugin) or getattr(plugin, "__name__", repr(plugin))
    if name in distributions:
        return name, f"entry point of {distributions[name]}"
    return name, getattr(plugin, "__file__", None) or ""


def _source_of(pm: pluggy.PluginManager, plugin, distributions: dict) -> str:
    name, origin = _origin_of(pm, plugin, distributions)
    return f"{name} ({origin})" if origin else name


def plugin_manager(plugin_dirs: Iterable[str | Path] = (), *, trace: bool = False,
                   entry_points: bool = True, on_failure=None, _env: bool = True) -> Plugins:
    """Build a fresh manager: hookspecs, entry points, then one-file plugins.

    ``plugin_dirs`` are directories of one-file plugins or single ``.py`` files (the
    command line's ``--plugins``); the ``FOURDP_PLUGINS`` path list adds more. Both are
    checked the same way (one that does not exist is a :class:`UserError` naming it and
    where it was given) and compared by resolved path, so one file reached twice — relative
    and absolute, through a directory and by name — is loaded once. A file that
    registers no hook is a warning line naming it (``Plugins.warnings``).
    ``on_failure(PluginFailure)`` hears of each skipped entry-point plugin (default: a
    warning on the ``fourdp.plugins`` logger).
    """
    pm = pluggy.PluginManager("fourdp")
    pm.add_hookspecs(hookspecs)
    failures: list[PluginFailure] = []
    distributions: dict[str, str] = {}
    if entry_points:
        for failure in _load_entry_points(pm, distributions):
            failures.append(failure)
            _notify(failure, on_failure)
    given = [(d, "--plugins") for d in plugin_dirs]
    env = os.environ.get("FOURDP_PLUGINS") if _env else None
    if env:
        given.extend((p, "FOURDP_PLUGINS") for p in env.split(os.pathsep) if p)
    dirs = list(dict.fromkeys(_plugin_path(d, where) for d, where in given))
    warnings: list[str] = []
    for d in dirs:
        for path in _plugin_files(d):
            name = f"file:{path}"
            if pm.get_plugin(name) is None:
                module = _load_file(path)
                pm.register(module, name=name)
                if not pm.get_hookcallers(module):
                    warnings.append(_no_hooks(path))
    try:
        pm.check_pending()
    except pluggy.PluginValidationError as exc:
        raise UserError(f"plugin {exc.plugin!r} implements an unknown hook: {exc}") from None
    if trace:
        pm.trace.root.setwriter(lambda msg: sys.stderr.write(msg))
        pm.enable_tracing()
    return Plugins(pm, paths=tuple(str(d) for d in dirs), trace=trace,
                   entry_points=entry_points, failures=failures, on_failure=on_failure,
                   distributions=distributions, warnings=warnings)


def _resolved(path) -> Path:
    return Path(path).expanduser().resolve()


def _plugin_files(d: Path) -> list[Path]:
    """The plugin files a resolved directory or file stands for: the file itself, or every
    ``*.py`` in the directory not starting with ``_``, resolved."""
    if d.is_file():
        return [d]
    return [_resolved(p) for p in sorted(d.glob("*.py")) if not p.name.startswith("_")]


def _plugin_path(path, where: str) -> Path:
    """A plugin directory or ``.py`` file, resolved; one that is neither is a one-line
    error naming it and where it was given (``--plugins`` or ``FOURDP_PLUGINS``)."""
    full = _resolved(path)
    if not (full.is_dir() or (full.is_file() and full.suffix == ".py")):
        raise UserError("not found: give a plugin directory or a .py file", file=str(path),
                        field=where)
    return full


#: plugin files already warned about in this process (a study's manager rebuilds the
#: command line's with its own paths: the same file is not reported twice)
_WARNED: set[str] = set()


def _no_hooks(path: Path) -> str:
    """Warn, once per process, that a plugin file registers nothing."""
    message = (f"warning: plugin file {path} registers no hook: no function in it is "
               "decorated @fourdp.hookimpl and named after a hook of fourdp.plugins.hookspecs "
               "(e.g. fourdp_register_materials); it adds nothing")
    if str(path) not in _WARNED:
        _WARNED.add(str(path))
        log.warning("%s", message)
    return message


_PER_PROCESS: dict[tuple, Plugins] = {}


def worker_plugins(plugin_dirs: tuple = ()) -> Plugins:
    """One plugin manager per process and set of plugin folders, built once and reused —
    by every case a study worker runs, and by a design problem unpickled in a worker."""
    key = tuple(plugin_dirs)
    if key not in _PER_PROCESS:
        _PER_PROCESS[key] = plugin_manager(plugin_dirs)
    return _PER_PROCESS[key]


def _load_entry_points(pm: pluggy.PluginManager, distributions: dict) -> list[PluginFailure]:
    """Register every ``fourdp`` entry point, one at a time: one that fails to import is
    a :class:`PluginFailure`, not an exception (pluggy's ``load_setuptools_entrypoints``
    would stop at the first broken one and take the host down with it)."""
    failures = []
    for dist in importlib.metadata.distributions():
        for ep in dist.entry_points:
            if ep.group != ENTRY_POINT_GROUP:
                continue
            if pm.get_plugin(ep.name) or pm.is_blocked(ep.name):
                continue
            try:
                plugin = ep.load()
            except Exception as exc:   # ImportError, SyntaxError, or whatever it raised
                failures.append(PluginFailure(
                    ep.name, f"entry point {ep.value} of {dist.metadata['name']}",
                    f"failed to import: {type(exc).__name__}: {_one_line(exc)}"))
                continue
            pm.register(plugin, name=ep.name)
            distributions[ep.name] = dist.metadata["name"]
    return failures


def plugin_paths_of(table, base_dir: str | Path, key: str = "plugins") -> tuple[str, ...]:
    """``plugins = ["dir-or-file.py", ...]`` of a study (or model) file's table, resolved
    relative to ``base_dir`` (the file's folder); one-line errors name the field."""
    raw = table.raw(key, [])
    raw = [raw] if isinstance(raw, str) else raw
    if not isinstance(raw, list) or not all(isinstance(p, str) for p in raw):
        raise table.error(key, f"must be a list of plugin directories or .py files, got "
                          f"{raw!r}")
    out = []
    for p in raw:
        full = (Path(base_dir) / p).resolve()
        if not (full.is_dir() or (full.is_file() and full.suffix == ".py")):
            raise table.error(key, f"{p!r} is neither a directory nor a .py file (looked "
                              f"for {full})")
        out.append(str(full))
    return tuple(out)


def _load_file(path: Path):
    spec = importlib.util.spec_from_file_location(f"fourdp_userplugin_{path.stem}", path)
    module = importlib.util.module_from_spec(spec)
    try:
        spec.loader.exec_module(module)
    except Exception as exc:  # a broken plugin file is the user's, say so in one line
        raise UserError(f"plugin failed to load: {type(exc).__name__}: {_one_line(exc)}",
                        file=str(path)) from None
    return module
