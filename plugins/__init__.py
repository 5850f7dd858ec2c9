"""fourdp's built-in plugins, one file per family, written as a third party would write them.

They reach fourdp only through ``fourdp.hookimpl`` and the public API, and are registered
through the ``fourdp`` entry-point group in pyproject.toml, exactly like an installed
third-party plugin.
"""
