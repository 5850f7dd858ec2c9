"""``studyctl uncertainty FILE``: calibration scatter carried to a designed part's metric
(:mod:`fourdp.uncertainty`), set beside the measured parts."""

from __future__ import annotations

import json

import click

from .errors import UserError


@click.command("uncertainty")
@click.argument("uncertainty_file", metavar="UNCERTAINTY.toml")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object on stdout.")
@click.option("--method", type=click.Choice(["linear", "monte_carlo", "both"]),
              help="Override the file's method.")
@click.option("--samples", type=int, help="Override the Monte Carlo sample count (>= 2).")
@click.pass_obj
def uncertainty_command(app, uncertainty_file: str, as_json: bool, method: str | None,
                        samples: int | None) -> None:
    """Propagate a calibration's scatter to the designed part (linearised and/or Monte
    Carlo through the FE) and compare with measured parts."""
    from .uncertainty import format_report, load_uncertainty, propagate

    spec = load_uncertainty(uncertainty_file, app.plugins)
    if method:
        spec.method = method
    if samples is not None:
        if samples < 2:
            raise UserError(f"must be >= 2, got {samples}", field="--samples")
        spec.samples = samples
    err = app.err()
    result = propagate(spec, app.plugins, progress=lambda m: err.print(m, highlight=False))
    if as_json:
        click.echo(json.dumps(result.summary()))
    else:
        click.echo(format_report(result))
