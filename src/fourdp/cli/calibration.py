"""``studyctl fit-strain`` and ``studyctl uncertainty``: calibration on the command line — a
free-swelling law fitted to a measured strain history (:mod:`fourdp.calibration.fitstrain`),
and a calibration's scatter carried to a designed part's metric, set beside the measured
parts (:mod:`fourdp.calibration.uncertainty`)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import click
from rich.table import Table

from ..errors import UserError
from .app import App, pass_app


@click.command("fit-strain")
@click.argument("data_file", metavar="DATA.csv")
@click.option("--form", type=click.Choice(["exp", "biexp", "auto"]), default="auto",
              show_default=True, help="Which form to fit (auto: both, keep the lower BIC).")
@click.option("--material", default="gel", show_default=True,
              help="The material's name in the TOML ([materials.NAME]).")
@click.option("--output", "-o", type=click.Path(dir_okay=False),
              help="Material TOML (default: DATA_fit.toml beside the data).")
@click.option("--png", "png", type=click.Path(dir_okay=False),
              help="Figure (default: DATA_fit.png beside the data).")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object on stdout.")
@pass_app
def fit_strain_command(app: App, data_file: str, form: str, material: str, output: str | None,
                       png: str | None, as_json: bool) -> None:
    """Fit exp / biexp free-swelling kinetics to a strain-vs-time CSV (time in s, strain);
    write a hydrogel material TOML and a PNG of data and fit."""
    if "hydrogel" not in app.plugins.materials:
        raise UserError("the fitted form is the 'hydrogel' material's, and no plugin "
                        "registers it", field="--form")
    if not re.match(r"^[A-Za-z_][A-Za-z0-9_\-]*$", material):
        raise UserError(f"must be a TOML bare key (letters, digits, _ -), got {material!r}",
                        field="--material")
    from ..calibration.fitstrain import choose, material_toml, plot_fits, read_strain_csv
    data = read_strain_csv(data_file)
    chosen, fits, why = choose(data, form)
    stem = Path(data_file).with_name(Path(data_file).stem + "_fit")
    toml_path = Path(output) if output else stem.with_suffix(".toml")
    png_path = Path(png) if png else stem.with_suffix(".png")
    command = f"studyctl fit-strain {Path(data_file).name} --form {form}"
    toml_path.parent.mkdir(parents=True, exist_ok=True)
    toml_path.write_text(material_toml(chosen, data, material, why, command),
                         encoding="utf-8")
    png_path.parent.mkdir(parents=True, exist_ok=True)
    plot_fits(data, fits, chosen, png_path)
    if as_json:
        click.echo(json.dumps({"data_file": data_file, "chosen": chosen.form, "why": why,
                               "fits": {f.form: f.summary() for f in fits},
                               "material_file": str(toml_path), "png_file": str(png_path)}))
        return
    out = app.out()
    table = Table(title=f"{Path(data_file).name}: free-swelling fits ({chosen.n} points)")
    for col in ("form", "u_inf", "tau (s)", "tau2 (s)", "weight2", "RMS", "AIC", "BIC"):
        table.add_column(col, justify="right")
    for f in fits:
        cell = lambda k: (f"{f.params[k]:.5g} ± {f.sd[k]:.2g}" if k in f.params  # noqa: E731
                          else "—")
        table.add_row(("→ " if f is chosen else "") + f.form, cell("u_inf"), cell("tau"),
                      cell("tau2"), cell("weight2"), f"{f.rms:.3g}", f"{f.aic:.1f}",
                      f"{f.bic:.1f}")
    out.print(table)
    out.print(f"chosen: {why}")
    out.print(f"wrote {toml_path} and {png_path}")


@click.command("uncertainty")
@click.argument("uncertainty_file", metavar="UNCERTAINTY.toml")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object on stdout.")
@click.option("--method", type=click.Choice(["linear", "monte_carlo", "both"]),
              help="Override the file's method.")
@click.option("--samples", type=int, help="Override the Monte Carlo sample count (>= 2).")
@pass_app
def uncertainty_command(app: App, uncertainty_file: str, as_json: bool, method: str | None,
                        samples: int | None) -> None:
    """Propagate a calibration's scatter to the designed part (linearised and/or Monte
    Carlo through the FE) and compare with measured parts."""
    from ..calibration.uncertainty import format_report, load_uncertainty, propagate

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
