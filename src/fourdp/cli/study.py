"""``studyctl run``, ``status`` and ``table``: design studies — run or resume one, see where
it stands, print its paper-style table."""

from __future__ import annotations

import json
from pathlib import Path

import click
from rich.console import Console
from rich.table import Table

from .app import App, pass_app


@click.command("run")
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
    from ..study import load_study, run_study
    from ..study.progress import RichProgress
    from ..study.status import study_status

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
            from ..study.stages import results_table
            from ..study.tables import to_rich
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


@click.command("status")
@click.argument("record_file", metavar="RUN.h5")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object on stdout.")
@pass_app
def status_command(app: App, record_file: str, as_json: bool) -> None:
    """Where a study stands: cases done / running / failed, iterations, time."""
    from ..study.status import study_status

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


@click.command("table")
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
    from ..study import open_study
    from ..study.tables import case_table, read_measured, to_csv, to_json, to_markdown, to_rich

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
