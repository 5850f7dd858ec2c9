"""`studyctl fit-strain`: free-swelling kinetics fitted to a strain-vs-time CSV.

References: synthetic data from known curves — a bi-exponential (u∞ = 0.3, τ = 1.5 s,
τ₂ = 12 s, w = 0.35, the two-time-constant form of Momeni et al., the paper's ref. 19)
and a single exponential (u∞ = 0.25, τ = 4 s) — with seeded Gaussian noise of
σ = 5e-4; the fit must recover the known parameters within 4 of its own standard errors,
and the written material, built by the hydrogel plugin in a model, must reproduce the fit.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

import fourdp
from fourdp.cli import studyctl
from fourdp.calibration.fitstrain import choose, fit, read_strain_csv, swelling
from fourdp.modelfile import load_model

STUDIES = Path(__file__).resolve().parents[1] / "studies"
BI = {"u_inf": 0.3, "tau": 1.5, "tau2": 12.0, "weight2": 0.35}
ONE = {"u_inf": 0.25, "tau": 4.0}
SIGMA = 5e-4


def write_csv(path: Path, params: dict, seed: int = 1, n: int = 81, end: float = 60.0):
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, end, n)
    u = swelling(t, params["u_inf"], params["tau"], params.get("tau2"),
                 params.get("weight2", 0.0)) + rng.normal(0.0, SIGMA, n)
    path.write_text("# units: s, -\ntime,strain\n"
                    + "".join(f"{float(a)!r},{float(b)!r}\n" for a, b in zip(t, u)))
    return path


def test_biexponential_parameters_are_recovered(tmp_path):
    """Both time constants, the weight and u∞ come back within 4 standard errors (and 3%)
    of the values that made the data; the residual is the noise (RMS ≈ σ)."""
    data = read_strain_csv(write_csv(tmp_path / "bi.csv", BI))
    f = fit(data, "biexp")
    for name, true in BI.items():
        assert abs(f.params[name] - true) < 4 * f.sd[name], (name, f.params, f.sd)
        assert f.params[name] == pytest.approx(true, rel=0.03)
    assert f.rms == pytest.approx(SIGMA, rel=0.25)
    chosen, fits, why = choose(data, "auto")
    assert chosen.form == "biexp" and "BIC is lower" in why and len(fits) == 2


def test_single_exponential_is_recovered_and_auto_keeps_it(tmp_path):
    """A one-time-constant curve: exp recovers u∞ and τ; auto keeps exp, because the two
    extra parameters of biexp do not lower the BIC."""
    data = read_strain_csv(write_csv(tmp_path / "one.csv", ONE, seed=2))
    f = fit(data, "exp")
    for name, true in ONE.items():
        assert abs(f.params[name] - true) < 4 * f.sd[name]
        assert f.params[name] == pytest.approx(true, rel=0.01)
    chosen, fits, why = choose(data, "auto")
    assert chosen.form == "exp" and "does not pay" in why
    assert fits[1].bic > fits[0].bic


def test_written_material_reproduces_the_fit_in_a_model(tmp_path):
    """The TOML the command writes, included after studies/materials.toml, gives the
    gel a swelling history equal to the fitted curve (the hydrogel plugin's own
    stimulus_strain), close to the true curve; the PNG is a PNG."""
    csv = write_csv(tmp_path / "bi.csv", BI)
    res = CliRunner().invoke(studyctl, ["fit-strain", str(csv), "--json"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert out["chosen"] == "biexp"
    toml = Path(out["material_file"])
    assert toml == tmp_path / "bi_fit.toml"
    assert Path(out["png_file"]).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    model = tmp_path / "model.toml"
    model.write_text(f'include = ["{(STUDIES / "fig2b_forward.toml").as_posix()}", '
                     f'"{toml.as_posix()}"]\n')
    ms = load_model(model, fourdp.plugin_manager())
    gel = next(m for m in ms.model.materials if m.name == "gel")
    p = out["fits"]["biexp"]["params"]
    for t in (0.5, 3.0, 20.0, 60.0):
        expected = swelling(np.array(t), p["u_inf"], p["tau"], p["tau2"], p["weight2"])
        assert gel.stimulus_strain(t) == pytest.approx(np.full(3, float(expected)), rel=1e-7)
        true = swelling(np.array(t), **BI)
        assert gel.stimulus_strain(t)[0] == pytest.approx(float(true), abs=3 * SIGMA)


def test_exp_form_turns_a_second_mode_off(tmp_path):
    """--form exp writes weight2 = 0, so it also replaces a base material with two modes."""
    csv = write_csv(tmp_path / "one.csv", ONE)
    res = CliRunner().invoke(studyctl, ["fit-strain", str(csv), "--form", "exp",
                                        "-o", str(tmp_path / "m.toml"),
                                        "--png", str(tmp_path / "m.png")])
    assert res.exit_code == 0, res.output
    text = (tmp_path / "m.toml").read_text()
    assert "weight2 = 0.0" in text and "tau2" not in text
    assert (tmp_path / "m.png").is_file()


@pytest.mark.parametrize("content,field,message", [
    ("time,u\n0,0\n1,0.1\n2,0.15\n3,0.17\n", "strain", "missing 'strain'"),
    ("time,strain\n0,0\n1,0.1\n1,0.15\n3,0.17\n", "time", "strictly increasing"),
    ("time,strain\n0,0\n1,0.1\n2,0.15\n3,0.17\n", "strain", "too few points for the biexp"),
    ("time,strain\n0,0\n1,x\n", "strain", "'x' is not a number"),
])
def test_bad_data_is_one_line_exit_2(tmp_path, content, field, message):
    """A missing column, a time that does not increase, too few points for the form
    asked, a non-number: one line naming the file and column, exit code 2."""
    csv = tmp_path / "bad.csv"
    csv.write_text(content)
    res = CliRunner().invoke(studyctl, ["fit-strain", str(csv), "--form", "biexp"])
    assert res.exit_code == 2, res.output
    err = res.stderr.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in res.output
    assert str(csv) in err and f"'{field}'" in err and message in err
