"""``studyctl``: the command line.

Every command is a click command on the :func:`studyctl` group and reaches plugins
through the shared :class:`App` (``@pass_app``). Errors a user can cause are one line on
stderr — exit 2 for a :class:`UserError`, 3 for a :class:`SolverError` — and a traceback
only with ``--debug``; the group catches them once, so commands never do. Tables and
summaries go to stdout, progress to stderr, and ``--json`` prints exactly one JSON object.
"""

from __future__ import annotations

import dataclasses
import json
import traceback
from pathlib import Path

import click
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from .errors import SolverError, UserError
from .modelfile import ModelSpec, load_model
from .plugins import Plugins, Registry, plugin_manager

EXIT_USER, EXIT_SOLVER = 2, 3


class App:
    """What every command shares: the options of the group and the plugin registries."""

    def __init__(self, debug: bool, plugin_dirs: tuple[str, ...], trace_hooks: bool):
        self.debug = debug
        self.plugin_dirs = plugin_dirs
        self.trace_hooks = trace_hooks
        self._plugins: Plugins | None = None

    @property
    def plugins(self) -> Plugins:
        """Built on first use, so commands that need no plugins never load them."""
        if self._plugins is None:
            for d in self.plugin_dirs:
                if not Path(d).is_dir():
                    raise UserError("plugin directory not found", file=d, field="--plugins")
            self._plugins = plugin_manager(self.plugin_dirs, trace=self.trace_hooks)
        return self._plugins

    def load(self, path: str) -> ModelSpec:
        return load_model(path, self.plugins)

    @staticmethod
    def out() -> Console:
        return Console(soft_wrap=True)

    @staticmethod
    def err() -> Console:
        return Console(stderr=True)


pass_app = click.make_pass_decorator(App)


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


@click.group(cls=_Group, context_settings={"help_option_names": ["-h", "--help"]})
@click.option("--debug", is_flag=True, help="Show tracebacks of errors.")
@click.option("--plugins", "plugin_dirs", multiple=True, metavar="DIR",
              help="A directory of one-file plugins (repeatable).")
@click.option("--trace-hooks", is_flag=True, help="Log every plugin hook call to stderr.")
@click.version_option(package_name="fourdp")
@click.pass_context
def studyctl(ctx: click.Context, debug: bool, plugin_dirs: tuple[str, ...],
             trace_hooks: bool) -> None:
    """Simulate and inverse-design 4D-printed structures."""
    ctx.obj = App(debug, plugin_dirs, trace_hooks)


def main() -> None:
    """Console-script entry point."""
    studyctl(prog_name="studyctl")


def _progress(console: Console) -> Progress:
    return Progress(TextColumn("{task.description}"), BarColumn(),
                    TextColumn("t = {task.fields[t]:.3g} / {task.fields[end]:.3g} s"),
                    TimeElapsedColumn(), console=console, transient=True)


@studyctl.command()
@click.argument("model_file", metavar="MODEL.toml")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object on stdout.")
@click.option("--output", "-o", type=click.Path(dir_okay=False),
              help="Result file (default runs/<name>.h5).")
@click.option("--integrator", type=click.Choice(["implicit", "paper"]),
              help="Override [solver] integrator.")
@pass_app
def simulate(app: App, model_file: str, as_json: bool, output: str | None,
             integrator: str | None) -> None:
    """Run one forward simulation and summarise the final shape."""
    spec = app.load(model_file)
    options = spec.options
    if integrator:
        options = dataclasses.replace(options, integrator=integrator)
    t0, t_end = float(spec.times[0]), float(spec.times[-1])
    with _progress(app.err()) as bar:
        task = bar.add_task(spec.name, total=t_end - t0, t=t0, end=t_end)
        try:
            result = spec.model.simulate(
                spec.times, options,
                progress=lambda t, _: bar.update(task, completed=t - t0, t=t))
        except SolverError as exc:
            raise SolverError(f"{model_file}: {exc}", time=exc.time) from exc
    result.attrs["model_file"] = str(spec.source)
    path = result.write(output or Path("runs") / f"{spec.name}.h5")

    model = spec.model
    metrics = app.plugins.metrics
    summary = {
        "model": spec.name,
        "model_file": str(spec.source),
        "integrator": result.integrator,
        "tip": result.final[model.mesh.node_set("right_top")[0]].tolist(),
        "chord_length": float(metrics.get("chord_length")().evaluate(result.positions,
                                                                     model)[-1]),
        "bending_angle_deg": float(metrics.get("bending_angle")().evaluate(result.positions,
                                                                          model)[-1]),
        "steps": int(result.stats["steps"]),
        "newton_iterations": int(result.stats["newton_iterations"]),
        "wall_time_s": float(result.stats["wall_time_s"]),
        "result_file": str(path),
    }
    if as_json:
        click.echo(json.dumps(summary))
        return
    table = Table(title=f"{spec.name} at t = {t_end:g} s", show_header=False)
    table.add_column(style="bold")
    table.add_column(justify="right")
    rows = [
        ("tip position (right_top)", "(" + ", ".join(f"{v:.3f}" for v in summary["tip"])
         + ") mm"),
        ("chord length", f"{summary['chord_length']:.4g} mm"),
        ("bending angle", f"{summary['bending_angle_deg']:.2f}°"),
        ("steps", str(summary["steps"])),
        ("Newton iterations", str(summary["newton_iterations"])),
        ("wall time", f"{summary['wall_time_s']:.2f} s"),
        ("integrator", summary["integrator"]),
    ]
    for row in rows:
        table.add_row(*row)
    out = app.out()
    out.print(table)
    out.print(f"result written to {path}")


@studyctl.command("plugins")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object on stdout.")
@pass_app
def list_plugins(app: App, as_json: bool) -> None:
    """List every registered material, metric, … and where it came from."""
    registries = {name: reg for name, reg in vars(app.plugins).items()
                  if isinstance(reg, Registry)}
    listing = {
        name: [{"name": n, "unit": getattr(reg.entries[n], "unit", ""),
                "description": getattr(reg.entries[n], "description", ""),
                "source": reg.sources[n]} for n in reg.names()]
        for name, reg in registries.items()
    }
    if as_json:
        click.echo(json.dumps(listing))
        return
    table = Table(title="fourdp plugins")
    for col in ("kind", "name", "unit", "from"):
        table.add_column(col)
    for name, reg in registries.items():
        for entry in listing[name]:
            table.add_row(reg.kind, entry["name"], entry["unit"], entry["source"])
    app.out().print(table)


EXIT_OUT_OF_REACH = 4


def _design_table(spec, rows) -> Table:
    table = Table(title=f"{spec.name}: {spec.metric_name} → {spec.target:g} "
                        f"{type(spec.metric).unit} ({spec.optimizer_name})")
    table.add_column("it", justify="right")
    for v in spec.variables:
        table.add_column(f"{v.name} ({v.unit})" if v.unit else v.name, justify="right")
    table.add_column(f"{spec.metric_name}", justify="right")
    table.add_column("J", justify="right")
    table.add_column("steps", justify="right")
    table.add_column("s", justify="right")
    for ev in rows[-25:]:
        table.add_row(str(ev.iteration), *[f"{x:.6g}" for x in ev.x], f"{ev.metric:.6g}",
                      f"{ev.objective:.3e}", str(ev.stats.get("steps", "")),
                      f"{ev.wall_time_s:.2f}")
    return table


def write_calibration_file(path: Path, spec, outcome, command: str) -> Path:
    """A TOML file holding the calibrated values at their model paths, for inclusion."""
    from .design import paths as _paths
    lines = [f"# Calibrated values, written by `{command}`.",
             f"# {spec.metric_name} target {spec.target:g} {type(spec.metric).unit}, "
             f"reached {outcome.metric:.6g} after {outcome.simulations} simulations.",
             "# Calibrated, not assumed: include this file after the assumed materials."]
    tables: dict[str, list[str]] = {}
    for v, x in zip(spec.variables, outcome.x):
        keys = _paths.parse(v.path)
        if any(isinstance(k, int) for k in keys) or len(keys) < 2:
            raise UserError(f"cannot write calibration for path {v.path!r}: only "
                            "table.key paths without list indices", field="--write-calibration")
        tables.setdefault(".".join(keys[:-1]), []).append(f"{keys[-1]} = {x:.8g}")
    for head, entries in tables.items():
        lines += ["", f"[{head}]", *entries]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


@studyctl.command()
@click.argument("design_file", metavar="DESIGN.toml")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object on stdout.")
@click.option("--output", "-o", type=click.Path(dir_okay=False),
              help="Record file (default runs/<name>.h5).")
@click.option("--optimizer", help="Override the design's optimiser (a registered name).")
@click.option("--write-calibration", type=click.Path(dir_okay=False),
              help="Write the optimum as a TOML file of model fields (calibration).")
@pass_app
def design(app: App, design_file: str, as_json: bool, output: str | None,
           optimizer: str | None, write_calibration: str | None) -> None:
    """Run one inverse design (the paper's Algorithm 1) and record every iteration."""
    from rich.live import Live
    from .design.designfile import load_design
    from .design.loop import run_design

    spec = load_design(design_file, app.plugins)
    if optimizer:
        spec.optimizer = app.plugins.optimizers.get(optimizer)()
        spec.optimizer_name = optimizer
    record_path = Path(output or Path("runs") / f"{spec.name}.h5")
    record_path.parent.mkdir(parents=True, exist_ok=True)
    console = app.err() if as_json else app.out()
    rows = []
    with Live(_design_table(spec, rows), console=console, transient=as_json) as live:
        def show(ev):
            rows.append(ev)
            live.update(_design_table(spec, rows))
        try:
            outcome = run_design(spec, app.plugins, record_path, on_evaluation=show)
        except SolverError as exc:
            raise SolverError(f"{design_file}: {exc}", time=exc.time) from exc
    summary = outcome.summary(spec) | {"record_file": str(record_path)}
    if write_calibration:
        written = write_calibration_file(
            Path(write_calibration), spec, outcome,
            f"studyctl design {design_file} --write-calibration {write_calibration}")
        summary["calibration_file"] = str(written)
    if as_json:
        click.echo(json.dumps(summary))
    else:
        out = app.out()
        values = ", ".join(f"{v.name} = {x:.6g} {v.unit}".rstrip() for v, x in
                           zip(spec.variables, outcome.x))
        out.print(f"optimum {values}: {spec.metric_name} = {outcome.metric:.6g} "
                  f"{type(spec.metric).unit} (target {spec.target:g}) after "
                  f"{outcome.simulations} simulations, {outcome.wall_time_s:.1f} s")
        out.print(f"record written to {record_path}")
    if not outcome.reached:
        click.echo(f"error: {outcome.message}", err=True)
        raise SystemExit(EXIT_OUT_OF_REACH)


@studyctl.command()
@click.argument("record_file", metavar="RECORD.h5")
@click.option("--outdir", type=click.Path(file_okay=False),
              help="Where the PNG files go (default: beside the record).")
@pass_app
def plot(app: App, record_file: str, outdir: str | None) -> None:
    """Draw a design record: convergence of the variable and J, initial and final shapes."""
    from .design.record import open_design
    from .viz.design_plots import plot_convergence, plot_shapes

    ds = open_design(record_file)
    base = Path(outdir) if outdir else Path(record_file).parent
    base.mkdir(parents=True, exist_ok=True)
    stem = Path(record_file).stem
    for path in (plot_convergence(ds, base / f"{stem}_convergence.png"),
                 plot_shapes(ds, base / f"{stem}_shapes.png")):
        app.out().print(f"wrote {path}")
