"""Shape-memory polymer: the frozen-fraction phase model and its recovery.

References: the model's closed forms (plugins/smp.py, after Liu et al. 2006): the limits of
φ_f and E(T), the thermal-strain integral (against quadrature), the free recovery of a
uniform block (exact: a free block takes its free stretch, stress-free), and the demo
bilayer of studies/smp_demo.toml.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from scipy import integrate

import fourdp
from fourdp.cli import studyctl
from fourdp_plugins.smp import (Programme, ShapeMemoryPolymer, frozen_fraction, modulus,
                                thermal_strain)

STUDIES = Path(__file__).resolve().parents[1] / "studies"
TG, W = 333.15, 6.0


def _smp(programme, **kw):
    args = dict(E_glassy=1000.0, E_rubbery=5.0, nu=0.4, T_g=TG, transition_width=W,
                pre_strain=(0.2, -0.0871, -0.0871), alpha_glassy=1e-4, alpha_rubbery=2.5e-4)
    args.update(kw)
    return ShapeMemoryPolymer("smp", programme=programme, **args)


def test_frozen_fraction_and_modulus_limits():
    """φ_f → 1 (glassy) far below T_g, 0 (rubbery) far above, ½ at T_g, decreasing;
    E → E_glassy and E_rubbery at the limits, the series (harmonic) mean at T_g."""
    assert frozen_fraction(TG - 20 * W, TG, W) == pytest.approx(1.0, abs=1e-15)
    assert frozen_fraction(TG + 20 * W, TG, W) == pytest.approx(0.0, abs=1e-15)
    assert frozen_fraction(TG, TG, W) == 0.5
    T = np.linspace(TG - 50, TG + 50, 101)
    assert np.all(np.diff(frozen_fraction(T, TG, W)) < 0)
    Eg, Er = 1000.0, 5.0
    assert modulus(TG - 20 * W, Eg, Er, TG, W) == pytest.approx(Eg, rel=1e-12)
    assert modulus(TG + 20 * W, Eg, Er, TG, W) == pytest.approx(Er, rel=1e-12)
    assert modulus(TG, Eg, Er, TG, W) == pytest.approx(2.0 / (1 / Eg + 1 / Er))
    # the material reports E(t) through moduli(t), the hook the core reads
    mat = _smp(Programme([0.0, 100.0], [TG - 20 * W, TG + 20 * W]))
    assert mat.moduli(0.0)[0] == pytest.approx(Eg)
    assert mat.moduli(50.0)[0] == pytest.approx(2.0 / (1 / Eg + 1 / Er))
    assert mat.moduli(100.0)[0] == pytest.approx(Er)


def test_thermal_strain_closed_form_matches_quadrature():
    """ε_th = ∫ [φ_f α_g + (1 − φ_f) α_r] dT: the closed form against scipy quadrature."""
    ag, ar, T0 = 1e-4, 2.5e-4, 298.15
    for T in (300.0, TG, 350.0, 400.0):
        ref, _ = integrate.quad(lambda x: frozen_fraction(x, TG, W) * ag
                                + (1 - frozen_fraction(x, TG, W)) * ar, T0, T)
        assert thermal_strain(T, T0, ag, ar, TG, W) == pytest.approx(ref, rel=1e-10)


def test_recovery_is_irreversible_and_thermal_strain_is_not():
    """Heating to T_g releases half the stored strain; cooling back stores none again
    (u is then the pure thermal contraction of the released state): u after the cycle =
    (1 + 0)(1 + ε_pre φ(T_g)/φ(T0))/(1 + ε_pre) − 1 with ε_th back to 0."""
    T0 = TG - 20 * W
    mat = _smp(Programme([0.0, 10.0, 20.0], [T0, TG, T0]), alpha_glassy=1e-4,
               alpha_rubbery=1e-4)
    pre = mat.pre_strain
    assert mat.stimulus_strain(0.0) == pytest.approx(np.zeros(3), abs=1e-15)
    at_tg = (1 + 1e-4 * (TG - T0)) * (1 + 0.5 * pre) / (1 + pre) - 1
    assert mat.stimulus_strain(10.0) == pytest.approx(at_tg, rel=1e-9)
    assert mat.stimulus_strain(20.0) == pytest.approx((1 + 0.5 * pre) / (1 + pre) - 1,
                                                      rel=1e-9)


@pytest.mark.parametrize("T_end,stored", [(TG + 20 * W, 0.0), (TG, 0.5)])
def test_free_block_recovers_the_closed_form_stretch(T_end, stored):
    """A free, uniform SMP block heated from far below T_g to T_end takes the stretch
    λ_i = (1 + α ΔT)(1 + s ε_pre,i)/(1 + ε_pre,i), s = 1 − recovered fraction (0: full
    recovery above T_g, ½ at T_g); a free block is stress-free, so exact (plane strain,
    stimulus in x and y)."""
    T0, alpha = TG - 20 * W, 2e-4
    mat = _smp(Programme([0.0, 50.0, 60.0], [T0, T_end, T_end]), alpha_glassy=alpha,
               alpha_rubbery=alpha, viscosity=0.05)
    mesh = fourdp.strip_mesh(10.0, [("smp", 2.0)], nodes=(5, 5))
    model = fourdp.Model(mesh)
    model.set_subregion("smp", mat)
    r = model.simulate([0.0, 30.0, 60.0])
    pre = mat.pre_strain
    lam = (1 + alpha * (T_end - T0)) * (1 + stored * pre) / (1 + pre)
    X = mesh.X
    span = r.final.max(axis=0) - r.final.min(axis=0)
    assert span[0] / np.ptp(X[:, 0]) == pytest.approx(lam[0], rel=1e-7)
    assert span[1] / np.ptp(X[:, 1]) == pytest.approx(lam[1], rel=1e-7)
    assert lam[0] < 1.0 < lam[1]            # it contracts along the print direction


def test_bilayer_demo_curls_once_the_transition_is_crossed(tmp_path):
    """studies/smp_demo.toml runs: flat at room temperature (first 10 s), within 1° while
    glassy (up to 318 K, where only the SMP's thermal expansion bends it, slightly down),
    then curling toward the SMP side as it recovers through T_g (30–60 s), the angle
    growing throughout, to well past 60° once rubbery."""
    spec = fourdp.load_model(STUDIES / "smp_demo.toml")
    r = spec.model.simulate(spec.times, spec.options)
    theta = fourdp.plugin_manager().metrics.get("bending_angle")().evaluate(r.positions,
                                                                          spec.model)
    theta = theta - theta[0]           # the chord to the top corner starts at 2.1°
    t = spec.times
    tip = r.positions[:, spec.model.mesh.node_set("right_top")[0]]
    assert np.all(np.abs(theta[t <= 10.0]) < 0.05)
    assert np.all(np.abs(theta[t <= 30.0]) < 1.0)
    assert np.all(np.diff(theta[(t >= 30.0) & (t <= 60.0)]) > 0)
    assert 60.0 < theta[-1] < 180.0
    assert tip[-1, 1] > 5.0                 # curled up: the SMP is on top
    res = CliRunner().invoke(studyctl, ["simulate", str(STUDIES / "smp_demo.toml"), "--json",
                                        "-o", str(tmp_path / "smp.h5")])
    assert res.exit_code == 0, res.output


SMALL_MODEL = """
[materials.smp]
model = "smp"
E_glassy = {E_glassy}
E_rubbery = 5.0
nu = 0.4
T_g = 333.15
transition_width = 6.0
pre_strain = 0.1
{programme}

[geometry]
length = 10.0
layers = [ {{ name = "smp", thickness = 1.0, material = "smp" }} ]

[mesh]
nodes = [5, 3]

[time]
end = 60.0
"""


@pytest.mark.parametrize("programme,E_glassy,field,message", [
    ("programme = [[0.0, 298.15], [60.0, 358.15], [30.0, 358.15]]", 1000.0, "programme",
     "strictly increasing"),
    ("programme = [[0.0, 298.15], [60.0, 318.15]]", 1000.0, "T_g", "outside the programme"),
    ("T_start = 298.15\nramps = [ { to = 358.15, rate = -1.0 } ]", 1000.0, "ramps",
     "rate must be > 0"),
    ("programme = [[0.0, 298.15], [60.0, 358.15]]", 2.0, "E_rubbery",
     "must not exceed E_glassy"),
])
def test_bad_smp_input_is_one_line_exit_2(tmp_path, programme, E_glassy, field, message):
    """A programme out of order, a T_g the programme never reaches, a negative heating
    rate, a rubbery phase stiffer than the glassy: one line naming the file and the field,
    exit code 2 (issue 5 acceptance)."""
    model = tmp_path / "smp.toml"
    model.write_text(SMALL_MODEL.format(programme=programme, E_glassy=E_glassy))
    res = CliRunner().invoke(studyctl, ["simulate", str(model), "-o", str(tmp_path / "r.h5")])
    assert res.exit_code == 2, res.output
    err = res.stderr.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in res.output
    assert str(model) in err and f"materials.smp.{field}" in err and message in err


def test_good_small_model_runs(tmp_path):
    """The same small file with a valid programme runs (the bad cases above are bad only
    in the field they name)."""
    model = tmp_path / "smp.toml"
    model.write_text(SMALL_MODEL.format(programme="programme = [[0.0, 298.15], [60.0, 358.15]]",
                                        E_glassy=1000.0))
    res = CliRunner().invoke(studyctl, ["simulate", str(model), "--json",
                                        "-o", str(tmp_path / "r.h5")])
    assert res.exit_code == 0, res.output
