"""The ``studyctl`` group: its options, the :class:`App` every command shares, and the one
place where a user's mistake becomes one line and an exit code.

Errors a user can cause are one line on stderr — exit 2 for a :class:`UserError`, 3 for
a :class:`SolverError` — and a traceback only with ``--debug``; the group catches them
once, so commands never do. Tables and summaries go to stdout, progress to stderr, and
``--json`` prints exactly one JSON object.
"""

from __future__ import annotations

import signal
import traceback
from typing import TYPE_CHECKING

import click
from rich.console import Console

from ..errors import EXIT_INTERRUPTED, EXIT_SOLVER, EXIT_USER, SolverError, UserError
from ..plugins import Plugins, plugin_manager

if TYPE_CHECKING:
    from ..modelfile import ModelSpec


class App:
    """What every command shares: the options of the group and the plugin registries."""

    def __init__(self, debug: bool = False, plugin_dirs: tuple[str, ...] = (),
                 trace_hooks: bool = False):
        self.debug = debug
        self.plugin_dirs = plugin_dirs
        self.trace_hooks = trace_hooks
        self._plugins: Plugins | None = None

    @property
    def plugins(self) -> Plugins:
        """Built on first use, so commands that need no plugins never load them."""
        if self._plugins is None:       # checks --plugins and FOURDP_PLUGINS alike
            self._plugins = plugin_manager(self.plugin_dirs, trace=self.trace_hooks)
        return self._plugins

    def load(self, path: str) -> ModelSpec:
        from ..modelfile import load_model      # the FE core (numba, scipy) only when needed
        return load_model(path, self.plugins)

    @staticmethod
    def out() -> Console:
        return Console(soft_wrap=True)

    @staticmethod
    def err() -> Console:
        return Console(stderr=True)


#: a command invoked on its own (a test's CliRunner, another group) gets a default App
pass_app = click.make_pass_decorator(App, ensure=True)


class _Group(click.Group):
    """Turns user and solver errors from any command into one line and an exit code."""

    def invoke(self, ctx: click.Context):
        try:
            return super().invoke(ctx)
        except (UserError, SolverError) as exc:
            if ctx.params.get("debug"):
                traceback.print_exc()
            message = " ".join(str(exc).split())
            click.echo(f"error: {message}", err=True)
            ctx.exit(EXIT_USER if isinstance(exc, UserError) else EXIT_SOLVER)
        except KeyboardInterrupt:     # Ctrl-C or SIGTERM in a command without its own say
            click.echo("interrupted", err=True)
            ctx.exit(EXIT_INTERRUPTED)


@click.group(cls=_Group, context_settings={"help_option_names": ["-h", "--help"]})
@click.option("--debug", is_flag=True, help="Show tracebacks of errors.")
@click.option("--plugins", "plugin_dirs", multiple=True, metavar="PATH",
              help="A directory of one-file plugins, or one .py file (repeatable).")
@click.option("--trace-hooks", is_flag=True, help="Log every plugin hook call to stderr.")
@click.version_option(package_name="fourdp")
@click.pass_context
def studyctl(ctx: click.Context, debug: bool, plugin_dirs: tuple[str, ...],
             trace_hooks: bool) -> None:
    """Simulate and inverse-design 4D-printed structures."""
    ctx.obj = App(debug, plugin_dirs, trace_hooks)


def _terminated(signum, frame):
    raise KeyboardInterrupt


def main() -> None:
    """Console-script entry point. SIGTERM (``kill``, a batch scheduler's time limit)
    stops a run as Ctrl-C does — its worker processes ended, a study's record left
    resumable — instead of killing this process alone and leaving its workers running."""
    signal.signal(signal.SIGTERM, _terminated)
    studyctl(prog_name="studyctl")
