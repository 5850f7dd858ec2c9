"""``studyctl diagnose MODEL.toml RECORDING.csv``: the diagnosis on the command line.

It prints a summary (the verdict, where the mismatch lies, the ranking) on stdout, progress
on stderr, and writes ``report.md``, ``diagnosis.json`` and PNG figures to ``--out``;
``--json`` prints exactly one JSON object instead of the summary::

    {"verdict": ..., "parameters": {...}, "rms_before": ..., "rms_after": ...,
     "noise": ..., "ranking": [...], "distinguishable": ...}

``verdict`` is one of ``nothing_significant`` (the model agrees within the noise),
``discretisation`` (the residual shrinks with mesh refinement to the noise), ``physics``
(a candidate — or a pair — explains the mismatch), ``partial`` (it explains part),
``unexplained`` (significant, but no candidate explains it) or ``undetermined`` (the
noise level cannot be estimated: give ``--noise``). ``distinguishable`` is false when
other explanations fit as well (BIC within 6); ``rivals`` names them and ``suggestion``
says which measurement would tell them apart.

A traced contour as RECORDING (a Kappa export or an ``x,y`` CSV) is diagnosed by
:func:`fourdp.diagnose.contour.diagnose_contour` (``--scale``, ``--noise`` = the tracing
accuracy, ``--line``, ``--keep-length``).

User errors are :class:`fourdp.UserError` (one line, exit 2, through the group).
Registered on the ``studyctl`` group by :mod:`fourdp.cli`; ``group.add_command(
diagnose_command)`` puts it on another.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import click
from rich.console import Console
from rich.table import Table

from .app import App, pass_app


@click.command("diagnose")
@click.argument("model_file", metavar="MODEL.toml", type=click.Path(dir_okay=False))
@click.argument("recording_file", metavar="RECORDING.csv", type=click.Path(dir_okay=False))
@click.option("--out", "out_dir", type=click.Path(file_okay=False),
              help="Report directory (default runs/diagnose_<model name>).")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object on stdout.")
@click.option("--candidates", metavar="A,B,...",
              help="Candidate physics to try (default: every registered one that applies).")
@click.option("--noise", type=float, metavar="MM",
              help="Tracking noise σ per coordinate, mm (default: estimated).")
@click.option("--no-combine", is_flag=True, help="Do not fit pairs of candidates.")
@click.option("--no-refine", is_flag=True, help="Skip the discretisation check.")
@click.option("--budget", type=click.IntRange(4, 500), default=24, show_default=True,
              help="Simulations per candidate fit.")
@click.option("--no-figures", is_flag=True, help="Write the Markdown report without PNGs.")
@click.option("--workers", type=click.IntRange(min=1), metavar="N",
              help="Processes the independent fits run in (default: one per core).")
@click.option("--mesh-correction/--no-mesh-correction", default=True, show_default=True,
              help="Solution verification: when the nominal mesh is not converged "
                   "relative to the noise, correct every simulation by its mesh's own "
                   "discretisation error (towards the refined/extrapolated nominal).")
@click.option("--scale", type=float, default=1.0, show_default=True, metavar="MM",
              help="Contours: mm per image unit of the traced coordinates.")
@click.option("--line", "line", default="convex", show_default=True,
              help="Contours: the traced line of the strip (convex, top, bottom, mid or a "
                   "fraction of the thickness).")
@click.option("--keep-length", is_flag=True,
              help="Contours: keep the model's length (default: match the traced length).")
@pass_app
def diagnose_command(app: App, model_file: str, recording_file: str,
                     out_dir: str | None, as_json: bool, candidates: str | None,
                     noise: float | None, no_combine: bool, no_refine: bool, budget: int,
                     no_figures: bool, mesh_correction: bool, scale: float, line: str,
                     keep_length: bool, workers: int | None) -> None:
    """Locate the mismatch between a model and a recording, name the physics it left
    out, fit it and show the fit improve. RECORDING may also be a traced contour (a
    Kappa export or an x,y CSV: one photo, no marker identity; give --noise, the tracing
    accuracy, and --scale)."""
    from ..diagnose import diagnose
    from ..diagnose.report import write_report

    err = Console(stderr=True)
    t0 = time.perf_counter()

    def progress(message: str) -> None:
        err.print(f"[dim]{time.perf_counter() - t0:6.1f} s[/dim]  {message}", highlight=False)

    names = [n.strip() for n in candidates.split(",") if n.strip()] if candidates else None
    from ..diagnose.contour import is_contour_file
    if is_contour_file(recording_file):
        _contour(app, model_file, recording_file, out_dir, as_json, names, noise, budget,
                 scale, line, keep_length, progress)
        return
    d = diagnose(model_file, recording_file, app.plugins, candidates=names, noise=noise,
                 combine=not no_combine, refine=not no_refine, budget=budget,
                 mesh_correction=mesh_correction, progress=progress, workers=workers)
    out = Path(out_dir) if out_dir else Path("runs") / f"diagnose_{d.model_name}"
    report = write_report(d, out, figures=not no_figures)
    if as_json:
        payload = d.to_json() | {"report": str(report)}
        click.echo(json.dumps(payload, default=_default))
        return
    _summary(Console(soft_wrap=True), d, report)


def _contour(app, model_file, contour_file, out_dir, as_json, names, noise, budget, scale,
             line, keep_length, progress) -> None:
    """``diagnose`` of a traced contour (:mod:`fourdp.diagnose.contour`)."""
    from ..contours.io import read_contour
    from ..contours.simulated import LINES
    from ..errors import UserError
    from ..modelfile import read_model_data
    from ..diagnose.contour import diagnose_contour, write_contour_report

    if noise is None:
        raise UserError("a contour needs the tracing accuracy: give --noise (in the contour's "
                        "units after --scale); a smoothed trace's scatter is not its error",
                        file=contour_file, field="--noise")
    try:
        which = float(line)
    except ValueError:
        which = line
    if not (which in LINES or isinstance(which, float) and 0 <= which <= 1):
        raise UserError(f"unknown line {line!r}; allowed: {', '.join(LINES)} or a fraction "
                        "in [0, 1]", field="--line")
    contour = read_contour(contour_file, scale)
    d = diagnose_contour(read_model_data(model_file), Path(model_file), contour,
                         app.plugins, sigma=noise, line=which, candidates=names,
                         budget=budget, length_path=None if keep_length else "geometry.length",
                         progress=progress)
    out = Path(out_dir) if out_dir else Path("runs") / f"diagnose_{Path(contour_file).stem}"
    report = write_contour_report(d, out)
    if as_json:
        click.echo(json.dumps(d.to_json() | {"report": str(report)}, default=_default))
        return
    con = Console(soft_wrap=True)
    con.print(d.verdict, highlight=False)
    con.print(f"RMS distance {d.rms_before:.4g} → {d.rms_after:.4g} (σ = {d.sigma:.4g}); "
              f"{d.simulations} simulations in {d.wall_time:.1f} s; report: {report}",
              highlight=False)


def _default(o):
    try:
        return o.item()
    except AttributeError:
        return str(o)


def _summary(con: Console, d, report: Path) -> None:
    con.print(f"[bold]{d.verdict.kind.replace('_', ' ')}[/bold]: {d.verdict.text}",
              highlight=False)
    if d.verdict.suggestion:
        con.print("what would tell them apart:\n" + d.verdict.suggestion, highlight=False)
    for text in d.verdict.limits:
        con.print(f"[dim]limit of the data:[/dim] {text}", highlight=False)
    t = Table(title="where and when (nominal model)", title_justify="left")
    for col in ("group", "RMS (mm)", "× noise", "p", ""):
        t.add_column(col)
    for g in d.location.regions + d.location.windows + d.location.directions:
        t.add_row(g.name, f"{g.rms:.3g}", f"{g.ratio:.2f}", f"{g.p:.2g}",
                  "significant" if g.significant else "")
    con.print(t)
    if d.ranking:
        t = Table(title="candidates (best BIC first)", title_justify="left")
        for col in ("candidate", "parameters", "ΔBIC", "RMS (mm)", "held-out (mm)", "status"):
            t.add_column(col)
        for r in d.ranking[:8]:
            f = r.fit
            params = ", ".join(f"{k} = {v:.4g} ± {f.errors.get(k, float('nan')):.2g}"
                               for k, v in f.values.items())
            h = f.heldout or {}
            t.add_row(r.name, params, f"{r.delta_bic:.1f}", f"{f.rms:.3g}",
                      f"{h['rms_mm']:.3g}" if h.get("n") else "",
                      "explains" if r.explains else "accepted" if r.accepted else "")
        con.print(t)
    con.print(f"RMS {d.rms_before:.4g} → {d.rms_after:.4g} mm, noise {d.noise.sigma:.4g} mm; "
              f"{d.simulations} simulations in {d.wall_time:.1f} s; report: {report}",
              highlight=False)
