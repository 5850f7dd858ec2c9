"""``studyctl contours``: the traced-contour workflows on the one command line.

    studyctl contours study studies/pnipam_pdms.toml          # calibrate on train, predict test
    studyctl contours study --summary runs/pnipam_pdms*.json  # one table row per result
    studyctl contours diagnose studies/diagnose_pnipam/diagnose.toml
    studyctl contours diagnose --write-calibration runs/pnipam_pdms.json calibrated.toml

Errors are the command line's: one line, exit 2 (input) or 3 (solver), a traceback only
with ``studyctl --debug``.
"""

from __future__ import annotations

import json
import time

import click

from ..errors import UserError


@click.group("contours")
def contours_command() -> None:
    """Traced contours (one photo a state, no marker identity): calibrate a model on
    some states and predict the others, or diagnose states against their model."""


@contours_command.command("study")
@click.argument("files", nargs=-1, metavar="STUDY.toml | --summary RESULT.json...")
@click.option("--summary", is_flag=True,
              help="Instead of running: one table row per study result (JSON files).")
@click.option("--max-nfev", type=click.IntRange(min=1),
              help="Evaluations of the first least-squares run (default: the file's).")
@click.option("--nodes", metavar="NX,NY", help="Mesh override, e.g. 31,9.")
@click.option("--json", "as_json", is_flag=True, help="Print the outcome as one JSON object.")
def study_command(files: tuple[str, ...], summary: bool, max_nfev: int | None,
                  nodes: str | None, as_json: bool) -> None:
    """Calibrate on the study's train contours, predict its test contours."""
    from ..contours.report import (live_line, outcome_json, shapes_figure, summary_markdown,
                                   table_markdown, to_json)
    from ..contours.study import run_study
    from ..contours.studyfile import load_study
    if summary:
        if not files:
            raise UserError("give the study results to summarise (JSON files)",
                            field="--summary")
        click.echo(summary_markdown(list(files)), nl=False)
        return
    if len(files) != 1:
        raise UserError(f"give one study file (TOML), got {len(files)}", field="STUDY.toml")
    spec = load_study(files[0])
    if nodes:
        try:
            spec.nodes = [int(v) for v in nodes.split(",")]
        except ValueError:
            raise UserError(f"must be integers separated by a comma, got {nodes!r}",
                            field="--nodes") from None
    say = (lambda m: click.echo(m, err=True)) if as_json else click.echo
    say(f"{spec.name}: calibrating {len(spec.parameters)} parameters on "
        + ", ".join(p.name for p in spec.train))
    outcome = run_study(spec, max_nfev=max_nfev, progress=live_line(spec.parameters))
    md = table_markdown(outcome)
    if as_json:
        click.echo(to_json(outcome_json(outcome)))
    else:
        click.echo()
        click.echo(md)
    for path, write in ((spec.output, lambda p: p.write_text(md, encoding="utf-8")),
                        (spec.output_json, lambda p: p.write_text(
                            to_json(outcome_json(outcome), indent=1), encoding="utf-8")),
                        (spec.figure, lambda p: shapes_figure(outcome, p))):
        if path:
            path.parent.mkdir(parents=True, exist_ok=True)
            write(path)
            say(f"wrote {path}")


@contours_command.command("diagnose")
@click.argument("diagnose_file", required=False, metavar="DIAGNOSE.toml")
@click.option("--states", metavar="A,B,...", help="States to diagnose (default: the file's).")
@click.option("--write-calibration", nargs=2, metavar="RESULT.json VALUES.toml",
              help="Instead: write a calibration study's fitted values as a [values] table.")
@click.option("--json", "as_json", is_flag=True,
              help="Print one JSON object: every state's verdict and RMS before/after.")
def diagnose_command(diagnose_file: str | None, states: str | None,
                     write_calibration: tuple[str, str] | None, as_json: bool) -> None:
    """Diagnose traced states against their model: a report per state, a summary."""
    from ..diagnose.contour import load_contour_study, run_contour_study, summary_markdown
    from ..diagnose.contour import write_calibration as write_values
    if write_calibration:
        click.echo(write_values(*write_calibration))
        return
    if not diagnose_file:
        raise UserError("give a [diagnose] file", field="DIAGNOSE.toml")
    cs = load_contour_study(diagnose_file)
    if states:
        cs.states = [s.strip() for s in states.split(",") if s.strip()]
    t0 = time.perf_counter()
    results = run_contour_study(cs, progress=lambda m: click.echo(
        f"{time.perf_counter() - t0:6.1f} s  {m}", err=as_json))
    text = summary_markdown(results)
    (cs.out / "README.md").write_text("# Contour diagnoses of the PNIPAM/PDMS states\n\n"
                                      + text + "\nOne report per state in its folder.\n",
                                      encoding="utf-8")
    if as_json:
        click.echo(json.dumps({"states": [
            {"state": d.name, "verdict": d.verdict, "rms_before_mm": d.rms_before,
             "rms_after_mm": d.rms_after} for d in results], "reports": str(cs.out)}))
        return
    click.echo(text)
    for d in results:
        click.echo(f"## {d.name}\n{d.verdict}\n")
    click.echo(f"reports under {cs.out}")
