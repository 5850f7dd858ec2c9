"""``studyctl design``: one inverse design (the paper's Algorithm 1), its live table and,
for a calibration, the optimum written as a TOML file of model fields."""

from __future__ import annotations

import json
from contextlib import ExitStack
from pathlib import Path

import click
from rich.table import Table

from ..errors import EXIT_OUT_OF_REACH, SolverError, UserError
from .app import App, pass_app


def _design_table(spec, rows) -> Table:
    """One row per evaluation, one column per metric (objectives, then constraints)."""
    from ..design.record import metric_names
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
    from ..design import paths as _paths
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


@click.command("design")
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
    from ..design.designfile import load_design
    from ..design.loop import run_design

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
