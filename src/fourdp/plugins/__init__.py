"""The plugin system: the hooks a plugin implements (:mod:`.hookspecs`), the manager that
finds plugins and the registries it fills (:mod:`.manager`), and the checks of what a
plugin returns where the core calls it (:mod:`.checks`).

It knows no material, metric or term by name — only the hooks — so every layer above
(the FE core, the design loop, the diagnosis) can ask it for plugins.
"""

from __future__ import annotations

from .manager import (ENTRY_POINT_GROUP, PluginFailure, Plugins, Registry, plugin_manager,
                      plugin_paths_of, worker_plugins)

__all__ = ["ENTRY_POINT_GROUP", "PluginFailure", "Plugins", "Registry", "plugin_manager",
           "plugin_paths_of", "worker_plugins"]
