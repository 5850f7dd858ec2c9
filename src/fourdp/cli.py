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
import sys
import traceback
from contextlib import ExitStack
from pathlib import Path
from typing import TYPE_CHECKING

import click
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from .errors import SolverError, UserError
from .plugin_checks import metric_value
from .plugins import Plugins, Registry, plugin_manager

if TYPE_CHECKING:
    from .modelfile import ModelSpec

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
        if self._plugins is None:       # checks --plugins and FOURDP_PLUGINS alike
            self._plugins = plugin_manager(self.plugin_dirs, trace=self.trace_hooks)
        return self._plugins

    def load(self, path: str) -> ModelSpec:
        from .modelfile import load_model      # the FE core (numba, scipy) only when needed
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
@click.option("--plugins", "plugin_dirs", multiple=True, metavar="PATH",
              help="A directory of one-file plugins, or one .py file (repeatable).")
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


def alias(command: list[str], prog: str, argv: list[str] | None = None) -> int:
    """Run ``studyctl COMMAND ARGS`` for a ``python -m`` entry point kept as an alias
    (``--debug``, a group option, may come anywhere in ARGS); the exit code."""
    args = list(sys.argv[1:] if argv is None else argv)
    debug = [a for a in args if a == "--debug"]
    try:
        studyctl.main(debug + command + [a for a in args if a != "--debug"], prog_name=prog)
    except SystemExit as exc:
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    return 0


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
        "chord_length": metric_value(metrics.get("chord_length")(), result.positions, model,
                                     result.times),
        "bending_angle_deg": metric_value(metrics.get("bending_angle")(), result.positions,
                                          model, result.times),
        "steps": int(result.stats["steps"]),
        "newton_iterations": int(result.stats["newton_iterations"]),
        "wall_time_s": float(result.stats["wall_time_s"]),
        "result_file": str(path),
    }
    terms = _term_summaries(model, result)
    if terms:
        summary["terms"] = terms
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
    rows += [(f"{t['kind']}: {key}", _figure(value)) for t in terms for key, value in t.items()
             if key != "kind"]
    for row in rows:
        table.add_row(*row)
    out = app.out()
    out.print(table)
    out.print(f"result written to {path}")


def _term_summaries(model, result) -> list[dict]:
    """What each physics term reports at the end of a run (a contact force, …)."""
    u = result.displacements[-1].ravel()
    t = float(result.times[-1])
    found = [(term.kind, term.summary(u, t)) for term in model.terms]
    return [{"kind": kind, **figures} for kind, figures in found if figures]


def _figure(value) -> str:
    if isinstance(value, list):
        return "(" + ", ".join(_figure(v) for v in value) + ")"
    return f"{value:.4g}" if isinstance(value, float) else str(value)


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
    """One row per evaluation, one column per metric (objectives, then constraints)."""
    from .design.record import metric_names
    goals = ", ".join(f"{o.name} → {o.target:g} {type(o.metric).unit}".rstrip()
                      for o in spec.objectives)
    table = Table(title=f"{spec.name}: {goals} ({spec.optimizer_name})")
    table.add_column("it", justify="right")
    for v in spec.variables:
        table.add_column(f"{v.name} ({v.unit})" if v.unit else v.name, justify="right")
    for name, metric in zip(metric_names(spec), spec.metrics):
        unit = type(metric).unit
        table.add_column(f"{name} ({unit})" if unit else name, justify="right")
    table.add_column("J", justify="right")
    table.add_column("steps", justify="right")
    table.add_column("s", justify="right")
    for ev in rows[-25:]:
        metrics = ev.metrics if ev.metrics is not None else [ev.metric]
        table.add_row(str(ev.iteration), *[f"{x:.6g}" for x in ev.x],
                      *[f"{m:.6g}" for m in metrics], f"{ev.objective:.3e}",
                      str(ev.stats.get("steps", "")), f"{ev.wall_time_s:.2f}")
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
        for path in v.paths:
            keys = _paths.parse(path)
            if any(isinstance(k, int) for k in keys) or len(keys) < 2:
                raise UserError(f"cannot write calibration for path {path!r}: only "
                                "table.key paths without list indices",
                                field="--write-calibration")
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
    console = app.err() if as_json else app.out()
    rows, live = [], None
    with ExitStack() as screen:         # the live table starts with the first evaluation
        def show(ev):
            nonlocal live
            rows.append(ev)
            if live is None:
                live = screen.enter_context(Live(_design_table(spec, rows), console=console,
                                                 transient=as_json))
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
        best = outcome.best.metrics if outcome.best.metrics is not None else [outcome.metric]
        got = ", ".join(f"{o.name} = {m:.6g} {type(o.metric).unit} (target {o.target:g})"
                        for o, m in zip(spec.objectives, best))
        out.print(f"optimum {values}: {got} after {outcome.simulations} simulations, "
                  f"{outcome.wall_time_s:.1f} s")
        out.print(f"record written to {record_path}")
    if not outcome.reached:
        click.echo(f"error: {outcome.message}", err=True)
        raise SystemExit(EXIT_OUT_OF_REACH)


@studyctl.command()
@click.argument("record_file", metavar="RECORD.h5")
@click.option("--outdir", type=click.Path(file_okay=False),
              help="Where the PNG files go (default: beside the record).")
@click.option("--times", metavar="T1,T2,...",
              help="A result: the times (s) whose shapes are drawn (default: four, spread).")
@click.option("--field", type=click.Choice(["displacement", "material"]),
              default="displacement", show_default=True,
              help="A result: what colours the elements.")
@click.option("--animate", "animation", type=click.Path(dir_okay=False), metavar="OUT.gif",
              help="A result: also write an animation of every output frame (.gif; .mp4 "
                   "with ffmpeg).")
@pass_app
def plot(app: App, record_file: str, outdir: str | None, times: str | None, field: str,
         animation: str | None) -> None:
    """Draw a design record (convergence of the variable and J, initial and final shapes)
    or a simulation result (deformed shapes coloured by a field, tip trajectories and,
    with --animate, the part moving)."""
    from .records import record_kind
    base = Path(outdir) if outdir else Path(record_file).parent
    stem = Path(record_file).stem
    if record_kind(record_file) == "result":
        from .results import open_result
        from .viz.result_plots import animate, frames_at, plot_frames, plot_trajectories
        ds = open_result(record_file)
        try:
            wanted = [float(v) for v in times.split(",")] if times else None
        except ValueError:
            raise UserError(f"must be numbers separated by commas, got {times!r}",
                            field="--times") from None
        frames = frames_at(ds, wanted)
        base.mkdir(parents=True, exist_ok=True)
        written = [plot_frames(ds, base / f"{stem}_shapes.png", frames, field),
                   plot_trajectories(ds, base / f"{stem}_trajectories.png")]
        if animation:
            path, n = animate(ds, Path(animation), field)
            written.append(f"{path} ({n} frames)")
        for path in written:
            app.out().print(f"wrote {path}")
        return
    if times or animation:
        raise UserError("--times and --animate draw a simulation result, not a design record",
                        file=record_file)
    from .design.record import open_design
    from .viz.design_plots import plot_convergence, plot_shapes

    ds = open_design(record_file)
    base.mkdir(parents=True, exist_ok=True)
    for path in (plot_convergence(ds, base / f"{stem}_convergence.png"),
                 plot_shapes(ds, base / f"{stem}_shapes.png")):
        app.out().print(f"wrote {path}")


@studyctl.command("export")
@click.argument("result_file", metavar="RESULT.h5 | DESIGN.h5 | STUDY.h5")
@click.option("--format", "fmt", type=click.Choice(["xdmf", "vtu"]), default="xdmf",
              show_default=True, help="XDMF + HDF5, or a .pvd beside one .vtu per time.")
@click.option("--out", "out_dir", type=click.Path(file_okay=False),
              help="Where the files go (default: beside the result).")
@click.option("--model", "model_file", type=click.Path(dir_okay=False), metavar="MODEL.toml",
              help="The model file the result was run with (default: the one it names).")
@pass_app
def export_command(app: App, result_file: str, fmt: str, out_dir: str | None,
                   model_file: str | None) -> None:
    """Write a simulation result's fields for ParaView (displacement, Green–Lagrange and
    free strain, PK2 and Cauchy stress, von Mises, material, at every output time), or the
    evaluations of a design or study record (as printed, displaced to the final shape,
    design values)."""
    from .export import export, export_design, export_study, model_of
    from .records import record_kind
    where, stem = Path(out_dir) if out_dir else Path(result_file).parent, Path(result_file).stem
    kind = record_kind(result_file)
    if kind == "result":
        from .results import open_result
        ds = open_result(result_file)
        files = export(ds, model_of(ds, app.plugins, result_file, model_file), where, stem,
                       fmt)
    elif kind == "study":
        from .study.record import open_study
        files = export_study(open_study(result_file), where, stem)
    elif kind == "design":
        from .design.record import open_design
        files = export_design(open_design(result_file), where, stem)
    elif not Path(result_file).exists():
        raise UserError("file not found", file=result_file)
    else:
        raise UserError("neither a simulation result (studyctl simulate) nor a design or "
                        "study record (studyctl design, studyctl run)", file=result_file)
    opened = [p for p in files if p.suffix in (".xdmf", ".pvd")]
    app.out().print(f"wrote {', '.join(map(str, opened))} (open in ParaView) and "
                    f"{len(files) - len(opened)} data files")


@studyctl.command("serve")
@click.argument("runs", required=False, default="runs", metavar="[RUNS_DIR]")
@click.option("--port", type=click.IntRange(1, 65535), default=8765, show_default=True)
@click.option("--host", default="127.0.0.1", show_default=True,
              help="Where to listen; anything but this machine has to be asked for.")
def serve_command(runs: str, port: int, host: str) -> None:
    """A live dashboard of the studies in RUNS_DIR (default: runs): cases, convergence
    plots, results tables, also as JSON (/api/studies). Reads, never writes."""
    if not Path(runs).is_dir():
        raise UserError("not a folder", file=runs)
    import uvicorn

    from .dashboard.app import make_app
    click.echo(f"serving {runs} at http://{host}:{port}/ (Ctrl-C stops)", err=True)
    uvicorn.run(make_app(runs), host=host, port=port, log_level="warning")


# -- design studies (fourdp.study) --------------------------------------------------------

EXIT_CASES_FAILED, EXIT_INTERRUPTED = 5, 130


@studyctl.command("run")
@click.argument("study_file", metavar="STUDY.toml")
@click.option("--output", "-o", type=click.Path(dir_okay=False),
              help="Study record (default runs/<name>.h5); an unfinished one is resumed.")
@click.option("--executor", type=click.Choice(["serial", "processes", "dask"]),
              help="Override [study] executor.")
@click.option("--workers", type=click.IntRange(min=1), help="Worker processes (default: cores).")
@click.option("--scheduler", metavar="tcp://HOST:PORT",
              help="Run on this Dask scheduler (implies --executor dask).")
@click.option("--restart", is_flag=True,
              help="Discard an earlier record of this study (OUTPUT) and start again.")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object on stdout.")
@pass_app
def run_study_command(app: App, study_file: str, output: str | None, executor: str | None,
                      workers: int | None, scheduler: str | None, restart: bool,
                      as_json: bool) -> None:
    """Run a design study: every case of its sweep, every iteration recorded.

    Exit codes: 0 every case done; 4 some targets out of reach (every other case done);
    5 some case failed otherwise (solver, error) or a worker died; 130 interrupted —
    run the same command again to resume.
    """
    from .study import load_study, run_study
    from .study.progress import RichProgress
    from .study.status import study_status

    spec = load_study(study_file, app.plugins)
    result = run_study(spec, output=output, executor=executor, workers=workers,
                       scheduler=scheduler, restart=restart,
                       reporter=RichProgress(app.err()), plugin_dirs=app.plugin_dirs)
    status = study_status(result.output)
    summary = {"study": spec.name, "study_file": str(spec.source),
               "record_file": str(result.output), "executor": result.executor,
               "nothing_to_do": result.nothing_to_do, "interrupted": result.interrupted,
               "worker_lost": result.lost, "simulations_run": result.simulated,
               "cases_resumed": result.resumed, "wall_time_s": round(result.wall_time_s, 3),
               "counts": status["counts"], "failures": result.failures(),
               "exit_code": result.exit_code, "cases": status["cases"]}
    if result.results:          # a chained study: its named results, also at the top level
        summary |= {"results": result.results} | {k: r["value"] for k, r in
                                                   result.results.items()}
    if as_json:
        click.echo(json.dumps(summary))
    else:
        _print_status(app.out(), status)
        out = app.out()
        if result.nothing_to_do:
            out.print(f"nothing to do: the study in {result.output} is complete "
                      "(--restart runs it again)")
        else:
            out.print(f"{result.simulated} simulations in {result.wall_time_s:.1f} s "
                      f"({result.executor}); record written to {result.output}")
        if result.results:
            from .study.stages import results_table
            from .study.tables import to_rich
            out.print(to_rich(results_table(result.record)))
    if result.interrupted:
        click.echo(f"interrupted: the record is resumable — run `studyctl run {study_file}` "
                   "again to continue", err=True)
    elif result.lost:
        click.echo(f"error: {result.lost}; the record is resumable — run the same command "
                   "again", err=True)
    elif result.failures():
        kinds = ", ".join(f"{n} {k.replace('_', ' ')}" for k, n in result.failures().items())
        click.echo(f"error: {sum(result.failures().values())} of {len(spec.cases)} cases "
                   f"failed ({kinds}); `studyctl table {result.output}` shows why", err=True)
    if result.exit_code:
        raise SystemExit(result.exit_code)


def _print_status(console: Console, status: dict) -> None:
    table = Table(title=f"{status['name']}: {status['counts']['done']} done, "
                        f"{status['counts']['failed']} failed, "
                        f"{status['counts']['running']} running, "
                        f"{status['counts']['pending']} pending")
    for col in ("case", "status", "iterations", "sim. time (s)", "result"):
        table.add_column(col, justify="left" if col in ("case", "result") else "right")
    running = "interrupted" if status["interrupted"] else "running"
    for c in status["cases"]:
        result = ""
        if c["optimum"] is not None:
            result = ", ".join(f"{v:.6g}" for v in c["optimum"]) + f" → {c['metric']:.6g}"
        if c["status"] == "failed":
            kind = c["failure"].replace("_", " ")
            result = f"{kind}: closest {result}" if result else f"{kind}: {c['reason']}"
        shown = running if c["status"] == "running" else c["status"]
        style = {"failed": "red", "running": "yellow", "pending": "dim"}.get(c["status"])
        table.add_row(c["label"], shown, str(c["iterations"]),
                      f"{c['simulation_time_s']:.1f}", result, style=style)
    console.print(table)


@studyctl.command("status")
@click.argument("record_file", metavar="RUN.h5")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object on stdout.")
@pass_app
def status_command(app: App, record_file: str, as_json: bool) -> None:
    """Where a study stands: cases done / running / failed, iterations, time."""
    from .study.status import study_status

    status = study_status(record_file)
    if as_json:
        click.echo(json.dumps(status))
        return
    out = app.out()
    _print_status(out, status)
    state = ("running now" if status["live"] else
             "interrupted — `studyctl run` resumes it" if status["interrupted"] else
             "complete" if status["complete"] else "not finished — `studyctl run` resumes it")
    out.print(f"{status['iterations']} iterations, {status['simulation_time_s']:.1f} s of "
              f"simulation, {status['elapsed_s']:.1f} s over {status['sessions']} run "
              f"session(s); {state}")


@studyctl.command("table")
@click.argument("record_file", metavar="RUN.h5")
@click.option("--measured", type=click.Path(dir_okay=False),
              help="CSV of measured values: the sweep axes' columns and 'measured'.")
@click.option("--csv", "csv_out", type=click.Path(dir_okay=False), help="Write the table as CSV.")
@click.option("--markdown", "md_out", type=click.Path(dir_okay=False),
              help="Write the table as Markdown.")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object on stdout.")
@pass_app
def table_command(app: App, record_file: str, measured: str | None, csv_out: str | None,
                  md_out: str | None, as_json: bool) -> None:
    """Print a study's paper-style table (e.g. Table 1) and write it as CSV / Markdown."""
    from .study import open_study
    from .study.tables import case_table, read_measured, to_csv, to_json, to_markdown, to_rich

    ds = open_study(record_file)
    values = read_measured(measured, ds) if measured else None
    table = case_table(ds, measured=values)
    out = app.err() if as_json else app.out()
    if as_json:
        click.echo(json.dumps(to_json(table)))
    else:
        out.print(to_rich(table))
    for path, text in ((csv_out, to_csv(table) if csv_out else ""),
                       (md_out, to_markdown(table) if md_out else "")):
        if path:
            Path(path).parent.mkdir(parents=True, exist_ok=True)
            Path(path).write_text(text, encoding="utf-8")
            out.print(f"wrote {path}")
    if not ds.attrs.get("complete"):
        click.echo(f"note: the study is not finished ({ds.attrs['cases_done']} of "
                   f"{sum(ds.attrs[f'cases_{s}'] for s in ('pending', 'running', 'done', 'failed'))}"
                   " cases done)", err=True)


def _register_subcommands() -> None:
    """Commands that live with their own module (``studyctl diagnose``, ``uncertainty``,
    ``fit-strain``, ``contours``)."""
    from .diagnose.command import diagnose_command
    studyctl.add_command(diagnose_command)
    from .uncertainty_command import uncertainty_command
    studyctl.add_command(uncertainty_command)
    from .fitstrain import fit_strain_command
    studyctl.add_command(fit_strain_command)
    from .contours.command import contours_command
    studyctl.add_command(contours_command)


_register_subcommands()
