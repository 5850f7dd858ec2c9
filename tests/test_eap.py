"""EAP hydrogel gripper (paper Figs. 4-5): the five-layer gradient model, its calibration
and the finger design.

References: the layer formula's closed form (plugins/eap.py); the paper's Step 1/2
measurement (d = 9.549 mm on the 25 × 5 × 10 mm sample) and its Step 3 design
(l* = 33.3 mm, Fig. 5 a); the independent plane-strain check of issue 5 (strains
0–4 × c_g in five 2 mm layers, linear over 90 s, clamped end: c_g ≈ 0.071, l* ≈ 32.8 mm).
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest
from scipy import optimize
from click.testing import CliRunner

import fourdp
from fourdp.cli import studyctl
from fourdp.design import paths
from fourdp.design.designfile import load_design
from fourdp.design.loop import run_design
from fourdp.modelfile import build_model, load_model, read_model_data
from fourdp_plugins.eap import EAPHydrogel, layer_strain, same_condition

STUDIES = Path(__file__).resolve().parents[1] / "studies"
PAPER_C_G = 0.0484
PAPER_L_STAR = 33.3


@pytest.fixture(scope="module")
def plugins():
    return fourdp.plugin_manager()


@pytest.fixture(scope="module")
def calibration(plugins):
    spec = load_design(STUDIES / "gripper_calibrate.toml", plugins)
    return spec, run_design(spec, plugins)


def _layer(k, c_g=0.05, T=90.0):
    return EAPHydrogel(f"eap_{k}", E=0.07385, nu=0.45, c_g=c_g, layer=k, duration=T,
                       voltage=20.0, temperature=298.15)


def test_layer_strain_closed_form():
    """Closed form u_k(t) = (k − 1) c_g min(t, T)/T, isotropic, held after T; the core's
    eigenstrain is its Green strain u + ½u², the rate (k − 1) c_g/T during the stimulus."""
    c_g, T = 0.05, 90.0
    for k in range(1, 6):
        mat = _layer(k, c_g, T)
        for t, expected in ((0.0, 0.0), (30.0, (k - 1) * c_g / 3), (45.0, (k - 1) * c_g / 2),
                            (90.0, (k - 1) * c_g), (200.0, (k - 1) * c_g)):
            u = mat.stimulus_strain(t)
            assert u == pytest.approx(np.full(3, expected), abs=1e-15)
            eps, _ = mat.eigenstrain(t)
            assert eps == pytest.approx(u + 0.5 * u * u, abs=1e-15)
        assert mat.stimulus_strain_rate(45.0) == pytest.approx(np.full(3, (k - 1) * c_g / T))
        assert mat.stimulus_strain_rate(120.0) == pytest.approx(np.zeros(3))
    # the gradient: neighbouring layers differ by c_g at the end of the stimulus
    top = [float(layer_strain(90.0, k, c_g, T)) for k in range(1, 6)]
    assert np.diff(top) == pytest.approx(np.full(4, c_g))
    assert "c_g" in _layer(3).describe()["gradient"]


def test_model_layers_share_one_gel_and_condition(plugins):
    """The five layer tables of the gripper model are layers 1–5 of one gel: one c_g,
    one E, one condition (20 V, 90 s, 298.15 K), strain growing toward the cathode (top)."""
    ms = load_model(STUDIES / "gripper_model.toml", plugins)
    mats = ms.model.materials
    c_g, condition = same_condition(mats)
    assert condition == (20.0, 90.0, 298.15)
    assert [m.layer for m in mats] == [1, 2, 3, 4, 5]
    assert mats[0].E == pytest.approx(0.07385)
    ys = [ms.model.mesh.centroids()[ms.model.element_material == i, 1].mean()
          for i in range(5)]
    assert np.all(np.diff(ys) > 0)        # layer 1 at the bottom (anode), 5 at the top
    mats[2].c_g *= 1.01
    with pytest.raises(fourdp.UserError, match="disagree on c_g"):
        same_condition(mats)


def test_finger_bends_toward_the_anode_face(plugins):
    """Fig. 4(a): water follows the hydrogen ions to the cathode (top face), which swells
    most, so the clamped finger bends away from it: its tip moves toward −y, and the
    measured lower-right corner is on the concave (anode) side."""
    ms = load_model(STUDIES / "gripper_model.toml", plugins)
    r = ms.model.simulate(ms.times, ms.options)
    u = r.final - ms.model.mesh.X
    corner = ms.model.mesh.node_set("right_bottom")[0]
    assert u[corner, 1] < -5.0
    d = plugins.metrics.get("displacement")().evaluate(r.positions, ms.model)
    assert np.all(np.diff(d) > 0)         # grows throughout the 90 s stimulus


def test_calibration_reproduces_the_measured_displacement(calibration):
    """Step 2: the calibrated c_g moves the 25 mm sample's lower-right corner by the
    measured 9.549 mm (paper), the same value in all five layers, and it is the value in
    studies/gripper_calibrated.toml. With our definition (u_k = (k − 1) c_g t/T) it is
    c_g ≈ 0.071 (the independent check: 0.071), not the paper's 0.0484, whose gradient
    definition the paper does not give."""
    spec, out = calibration
    assert out.reached
    assert out.metric == pytest.approx(9.549, abs=1e-3)
    assert list(spec.variables[0].paths) == [f"materials.eap_{k}.c_g" for k in range(1, 6)]
    stored = tomllib.loads((STUDIES / "gripper_calibrated.toml").read_text())["materials"]
    assert {stored[f"eap_{k}"]["c_g"] for k in range(1, 6)} == {stored["eap_1"]["c_g"]}
    assert out.x[0] == pytest.approx(stored["eap_1"]["c_g"], rel=1e-6)
    assert out.x[0] == pytest.approx(0.071, rel=0.02)
    assert out.x[0] / PAPER_C_G == pytest.approx(1.46, abs=0.03)   # reported beside 0.0484


def test_gripper_design_within_3_percent_of_the_paper(plugins, calibration):
    """Regression against the paper (Fig. 5 a, Step 3): with the calibrated c_g the finger
    length whose corner moves 16 mm is within 3% of l* = 33.3 mm (and within 0.5% of the
    independent check's 32.8 mm)."""
    spec = load_design(STUDIES / "gripper_design.toml", plugins)
    c_g = calibration[1].x[0]
    spec.model_data = paths.with_values(spec.model_data,
                                        {f"materials.eap_{k}.c_g": c_g for k in range(1, 6)})
    out = run_design(spec, plugins)
    assert out.reached
    assert out.metric == pytest.approx(16.0, abs=1e-3)
    assert out.x[0] == pytest.approx(PAPER_L_STAR, rel=0.03)
    assert out.x[0] == pytest.approx(32.8, rel=0.005)


def test_one_variable_sets_every_layer(plugins):
    """The calibration's single variable names all five layers' c_g (paths = [...]), so the
    five tables always carry one value."""
    spec = load_design(STUDIES / "gripper_calibrate.toml", plugins)
    assert len(spec.variables) == 1
    assert spec.variables[0].paths == tuple(f"materials.eap_{k}.c_g" for k in range(1, 6))


@pytest.mark.parametrize("field,value,message", [
    ("c_g", -0.01, "must be >= 0"),
    ("layer", 6, "between 1 and layers = 5"),
    ("duration", 0.0, "must be > 0"),
])
def test_bad_eap_input_is_one_line_exit_2(tmp_path, field, value, message):
    """A negative c_g, a layer beyond the count or a zero duration: one line naming the
    file and the field, exit code 2 (issue 5 acceptance)."""
    model = tmp_path / "gripper_model.toml"
    base = (STUDIES / "gripper_model.toml").as_posix()
    model.write_text(f'include = ["{base}"]\n[materials.eap_3]\n{field} = {value}\n')
    res = CliRunner().invoke(studyctl, ["simulate", str(model), "-o", str(tmp_path / "r.h5")])
    assert res.exit_code == 2, res.output
    err = res.stderr.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in res.output
    assert f"materials.eap_3.{field}" in err and message in err


def test_plane_stress_and_plane_strain_calibrate_apart_but_design_alike(plugins):
    """Plane stress (the model's choice: width 5 < thickness 10) and plane strain, each
    calibrated on the measured 9.549 mm, differ by about 1% in c_g but give the same l*
    within 0.1 mm: l* is the robust number (issue 5; coarse 21 × 11 mesh)."""
    data = read_model_data(STUDIES / "gripper_model.toml")
    data = paths.with_values(data, {"mesh.nodes": [21, 11]}, numbers_only=False)
    metric = plugins.metrics.get("displacement")()
    cg_paths = [f"materials.eap_{k}.c_g" for k in range(1, 6)]

    def d(plane, c_g, length):
        values = {p: c_g for p in cg_paths} | {"geometry.length": length}
        new = paths.with_values(paths.with_values(data, {"model.plane": plane},
                                                  numbers_only=False), values)
        ms = build_model(new, STUDIES / "gripper_model.toml", plugins)
        return metric.final(ms.model.simulate(ms.times, ms.options).positions, ms.model)

    found = {}
    for plane in ("stress", "strain"):
        c_g = optimize.brentq(lambda c: d(plane, c, 25.0) - 9.549, 0.06, 0.08, xtol=1e-6)
        found[plane] = c_g, optimize.brentq(lambda x: d(plane, c_g, x) - 16.0, 30.0, 36.0,
                                            xtol=1e-3)
    (c_s, l_s), (c_e, l_e) = found["stress"], found["strain"]
    assert abs(c_s / c_e - 1) > 0.005
    assert abs(l_s - l_e) < 0.1
