"""Calibration uncertainty propagated to the designed gripper finger (fourdp.calibration.uncertainty).

References: exact identities (no scatter → no spread; the linearisation reproduces each
Monte Carlo sample to first order; the shape of a load-free quasi-static eigenstrain
problem does not depend on a common E) and sampling statistics (the Monte Carlo sd of n
normal samples has standard error sd/√(2(n − 1))). A coarse 11 × 11 gripper mesh keeps
them cheap; the full study is studies/gripper_uncertainty.toml.
"""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import fourdp
from fourdp.design import paths
from fourdp.design.designfile import load_design
from fourdp.calibration.uncertainty import (Input, UncertaintyResult, UncertaintySpec,
                                            format_report, load_uncertainty, propagate)

STUDIES = Path(__file__).resolve().parents[1] / "studies"
E_PATHS = tuple(f"materials.eap_{k}.E" for k in range(1, 6))
MEASURED = np.array([14.592, 15.104, 14.180, 15.184, 15.738, 14.414])


@pytest.fixture(scope="module")
def plugins():
    return fourdp.plugin_manager()


def _coarse_spec(plugins, d_sd, E_sd, **kw) -> UncertaintySpec:
    specs = []
    for name in ("gripper_calibrate.toml", "gripper_design.toml"):
        s = load_design(STUDIES / name, plugins)
        s.model_data = paths.with_values(s.model_data, {"mesh.nodes": [11, 11]},
                                         numbers_only=False)
        specs.append(s)
    inputs = [Input("d_measured", d_sd), Input("E", E_sd, E_PATHS)]
    args = dict(design_x=np.array([33.0]), method="both", samples=32, seed=7,
                measured=MEASURED)
    args.update(kw)
    return UncertaintySpec("coarse", specs[0], specs[1], inputs, **args)


def test_zero_scatter_gives_zero_spread(plugins):
    """With no scatter in the inputs, every sample is the nominal one: both spreads are 0
    and the Monte Carlo values equal the nominal prediction."""
    res = propagate(_coarse_spec(plugins, 0.0, 0.0, samples=4), plugins)
    assert res.linear_sd == 0.0
    assert res.mc_sd == 0.0
    assert np.all(res.mc_values == res.nominal)
    assert np.all(res.mc_c == res.c_nominal)
    assert res.comparison()["within_calibration_uncertainty"] is False


@pytest.fixture(scope="module")
def both(plugins):
    return propagate(_coarse_spec(plugins, 0.0212, 0.0822), plugins)


def test_linearised_and_monte_carlo_spreads_agree(both):
    """The Monte Carlo sd (32 seeded samples, each recalibrated) agrees with the
    linearised one within 3 standard errors of a sample sd, and the mean with the nominal
    value within 3 standard errors of a mean."""
    n = len(both.mc_values)
    se_sd = both.linear_sd / math.sqrt(2 * (n - 1))
    assert both.linear_sd > 0.1
    assert abs(both.mc_sd - both.linear_sd) < 3 * se_sd
    assert abs(both.mc_mean - both.nominal) < 3 * both.linear_sd / math.sqrt(n)


def test_linearisation_reproduces_each_sample_to_first_order(both):
    """Sample by sample, D ≈ D0 + Σ (∂D/∂p_i σ_i) z_i: the FE Monte Carlo values differ
    from their linearisation by < 5% of the spread (the design is mildly nonlinear in c_g
    over ±3 sd); each sample was recalibrated to its own c_g."""
    p0 = np.array([both.nominal_inputs[i.name] for i in both.inputs])
    sig = np.array([i.relative_sd for i in both.inputs]) * p0
    z = (both.mc_samples - p0) / sig
    sens = np.array([both.sensitivities[i.name] for i in both.inputs])
    lin = both.nominal + z @ sens
    assert np.max(np.abs(both.mc_values - lin)) < 0.05 * both.linear_sd
    assert np.ptp(both.mc_c) > 0


def test_common_modulus_does_not_move_the_design(both):
    """E scales out of a load-free quasi-static eigenstrain problem when every material
    shares it (stress ∝ E, the shape is E-free); only the viscous lag τ = c/E remains.
    So the E scatter (8.22%) contributes nothing visible next to d's (2.12%)."""
    assert abs(both.sensitivities["E"]) < 1e-3 * abs(both.sensitivities["d_measured"])
    assert abs(both.sensitivities["d_measured"]) == pytest.approx(both.linear_sd, rel=1e-3)


def test_comparison_with_measurements():
    """Measured mean ± sd (ddof 1) against the prediction: the paper's six fingers
    (14.869 ± 0.578 mm, the paper: 14.86 ± 0.57) lie 4 sd of a 0.28 mm prediction below 16 mm, outside; two
    fingers at 16 ± 0.1 lie inside."""
    res = UncertaintyResult("x", "c", 0.07, np.array([33.0]), 16.0, "mm",
                            [Input("d", 0.02)], {"d": 9.549}, linear_sd=0.28)
    res.measured = MEASURED
    cmp = res.comparison()
    assert cmp["measured_mean"] == pytest.approx(MEASURED.mean())
    assert cmp["measured_sd"] == pytest.approx(0.5776, abs=1e-4)
    assert cmp["difference"] == pytest.approx(MEASURED.mean() - 16.0)
    assert cmp["z_prediction"] == pytest.approx(cmp["difference"] / 0.28)
    assert not cmp["within_calibration_uncertainty"]
    res.measured = np.array([15.9, 16.1])
    assert res.comparison()["within_calibration_uncertainty"]
    assert "within the calibration's uncertainty" in format_report(res)


def test_study_file_reads_and_bad_files_are_one_line_exit_2(tmp_path, plugins):
    """studies/gripper_uncertainty.toml reads (two inputs, six measurements); a path that
    is not in the model is one line naming the field, exit code 2."""
    spec = load_uncertainty(STUDIES / "gripper_uncertainty.toml", plugins)
    assert [i.name for i in spec.inputs] == ["d_measured", "E"]
    assert spec.inputs[1].paths == E_PATHS and spec.inputs[0].is_target
    assert len(spec.measured) == 6
    text = (STUDIES / "gripper_uncertainty.toml").read_text().replace(
        '"materials.eap_5.E"', '"materials.eap_6.E"')
    bad = tmp_path / "u.toml"
    bad.write_text(text.replace('"gripper_', f'"{STUDIES.as_posix()}/gripper_'))
    proc = subprocess.run([sys.executable, "-m", "fourdp", "uncertainty", str(bad)],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "uncertainty.inputs[1].paths" in lines[0] and "eap_6" in lines[0]


def test_studyctl_uncertainty_command(tmp_path):
    """`studyctl uncertainty FILE --json` on a coarse copy of the gripper files: one JSON
    object whose comparison holds the paper's six fingers (mean 14.869 mm, sd 0.578 mm,
    arithmetic on the published values) against the nominal prediction at the given
    design; a bad --samples is one line, exit 2."""
    import json
    import shutil
    from click.testing import CliRunner
    from fourdp.cli import studyctl
    for f in STUDIES.glob("gripper_*.toml"):
        shutil.copy(f, tmp_path / f.name)
    model = tmp_path / "gripper_model.toml"
    model.write_text(model.read_text().replace("nodes = [31, 21]", "nodes = [11, 11]"))
    u = tmp_path / "gripper_uncertainty.toml"
    u.write_text(u.read_text().replace("# design_value = 32.85", "design_value = 33.0"))
    res = CliRunner().invoke(studyctl, ["uncertainty", str(u), "--json", "--method", "linear"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    cmp = out["comparison"]
    assert cmp["measured_mean"] == pytest.approx(14.8687, abs=1e-4)
    assert cmp["measured_sd"] == pytest.approx(0.5776, abs=1e-4)
    assert cmp["difference"] == pytest.approx(cmp["measured_mean"] - out["nominal"])
    assert out["mc_sd"] is None and out["linear_sd"] > 0
    assert out["design_x"] == [33.0]
    res = CliRunner().invoke(studyctl, ["uncertainty", str(u), "--samples", "1"])
    assert res.exit_code == 2
    assert len(res.stderr.strip().splitlines()) == 1 and "--samples" in res.stderr
