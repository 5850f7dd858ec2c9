"""``studyctl simulate`` and ``studyctl plugins``: one model's forward run, and the plugins
models are built from."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import click
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from ..errors import SolverError
from ..plugins import Registry
from ..plugins.checks import metric_value
from .app import App, pass_app


def _progress(console: Console) -> Progress:
    return Progress(TextColumn("{task.description}"), BarColumn(),
                    TextColumn("t = {task.fields[t]:.3g} / {task.fields[end]:.3g} s"),
                    TimeElapsedColumn(), console=console, transient=True)


@click.command("simulate")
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


@click.command("plugins")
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
