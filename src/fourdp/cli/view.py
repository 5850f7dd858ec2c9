"""``studyctl plot``, ``export`` and ``serve``: looking at what was recorded — PNG figures,
fields for ParaView, a live dashboard. Each takes whichever record it is given (a result,
a design or a study record: :func:`fourdp.records.record_kind`)."""

from __future__ import annotations

from pathlib import Path

import click

from ..errors import UserError
from .app import App, pass_app


@click.command("plot")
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
    from ..records import record_kind
    base = Path(outdir) if outdir else Path(record_file).parent
    stem = Path(record_file).stem
    if record_kind(record_file) == "result":
        from ..fe.results import open_result
        from ..viz.result_plots import animate, frames_at, plot_frames, plot_trajectories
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
    from ..design.record import open_design
    from ..viz.design_plots import plot_convergence, plot_shapes

    ds = open_design(record_file)
    base.mkdir(parents=True, exist_ok=True)
    for path in (plot_convergence(ds, base / f"{stem}_convergence.png"),
                 plot_shapes(ds, base / f"{stem}_shapes.png")):
        app.out().print(f"wrote {path}")


@click.command("export")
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
    from ..records.export import export, export_design, export_study, model_of
    from ..records import record_kind
    where, stem = Path(out_dir) if out_dir else Path(result_file).parent, Path(result_file).stem
    kind = record_kind(result_file)
    if kind == "result":
        from ..fe.results import open_result
        ds = open_result(result_file)
        files = export(ds, model_of(ds, app.plugins, result_file, model_file), where, stem,
                       fmt)
    elif kind == "study":
        from ..study.record import open_study
        files = export_study(open_study(result_file), where, stem)
    elif kind == "design":
        from ..design.record import open_design
        files = export_design(open_design(result_file), where, stem)
    elif not Path(result_file).exists():
        raise UserError("file not found", file=result_file)
    else:
        raise UserError("neither a simulation result (studyctl simulate) nor a design or "
                        "study record (studyctl design, studyctl run)", file=result_file)
    opened = [p for p in files if p.suffix in (".xdmf", ".pvd")]
    app.out().print(f"wrote {', '.join(map(str, opened))} (open in ParaView) and "
                    f"{len(files) - len(opened)} data files")


@click.command("serve")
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

    from ..dashboard.app import make_app
    click.echo(f"serving {runs} at http://{host}:{port}/ (Ctrl-C stops)", err=True)
    uvicorn.run(make_app(runs), host=host, port=port, log_level="warning")
