"""The PNIPAM/PDMS study: file, closed-form warm start against the FE, the reference
model, a reduced calibration that improves its start and never reads a test state."""

from __future__ import annotations

import builtins
import io
import math
from pathlib import Path

import numpy as np
import pytest

from fourdp.contours import descriptors, strip_line, turning_angle
from fourdp.contours.calibrate import bilayer_curvature, calibrate, warm_start
from fourdp.contours.measured import StateData, read_states
from fourdp.contours.reference import polynomial_reference
from fourdp.contours.simulator import Simulator
from fourdp.contours.studyfile import load_study
from fourdp.design.paths import with_values
from fourdp.errors import UserError
from fourdp.modelfile import build_model

from .conftest import REPO, TEST, TRAIN

STUDY = REPO / "studies" / "pnipam_pdms.toml"


@pytest.fixture
def spec(dataset):
    s = load_study(STUDY)
    s.nodes = [13, 5]                  # coarse: 6 × 2 quad9 elements, fast
    return s


def test_study_file_names_train_and_test_apart(spec):
    assert [p.name for p in spec.train] == ["C_PNIPAM_PDMS_1vs1", "D_PNIPAM_PDMS_3vs1"]
    assert [p.name for p in spec.test] == ["E_PNIPAM_PDMS_5vs1"]
    assert [p.role for p in spec.parameters] == ["strain"] * 5 + ["modulus"]
    assert [p.temperature_K for p in spec.parameters[:5]] == pytest.approx(
        [293.15, 303.15, 313.15, 323.15, 333.15])
    assert spec.reference["theta_mae_deg"] == 45.2


def test_study_file_errors(tmp_path):
    (tmp_path / "m.toml").write_text((REPO / "studies" / "pnipam_pdms_model.toml")
                                     .read_text())
    d = tmp_path / "X_1vs1"
    d.mkdir()
    text = ('[study]\nmodel = "m.toml"\ntrain = ["X_1vs1"]\ntest = ["X_1vs1"]\n'
            '[[study.parameters]]\npath = "materials.pnipam.E"\nbounds = [1, 0.1]\n')
    (tmp_path / "s.toml").write_text(text)
    with pytest.raises(UserError, match="lower bound"):
        load_study(tmp_path / "s.toml")
    (tmp_path / "s.toml").write_text(text.replace("pnipam.E", "pnipam.F"))
    with pytest.raises(UserError, match="does not exist"):
        load_study(tmp_path / "s.toml")
    (tmp_path / "s.toml").write_text(text.replace('train = ["X_1vs1"]', 'train = ["nope"]'))
    with pytest.raises(UserError, match="not found"):
        load_study(tmp_path / "s.toml")


def test_closed_form_matches_the_fe_at_small_strain(spec):
    """The warm start's Timoshenko formula and the FE agree for a slender bilayer at
    small strain, sign included (swelling PNIPAM on top: clockwise, θ < 0)."""
    sim = Simulator(spec)
    u, L, h = 2e-3, 30.0, 0.5
    data = with_values(spec.model_data, {"geometry.length": L, "materials.pnipam.E": 0.2,
                                         "geometry.layers[1].thickness": 3 * h,
                                         "materials.pnipam.table[0][1]": u})
    ms = build_model(data, spec.model_source, sim.plugins)
    res = ms.model.simulate(ms.times, ms.options)
    line = strip_line(res.final, ms.model, "mid")
    kappa = bilayer_curvature(u, h, 3 * h, 1.0, 0.2, 0.45, 0.4)
    assert kappa < 0
    # mid-length curvature (away from the free ends' boundary layers)
    k = descriptors(line[20:41])["mean_curvature"]
    assert k == pytest.approx(kappa, rel=0.02)
    assert turning_angle(line) < 0


def test_reference_model_reproduces_its_published_error(dataset):
    train = read_states(TRAIN, 1.0)
    test = read_states(TEST, 1.0)
    pred = polynomial_reference(train, test)
    mae = np.mean(np.abs(pred - [sd.measured["theta_file_deg"] for sd in test]))
    assert mae == pytest.approx(45.207, abs=1e-3)     # outputs/metrics.json: 45.2072


def test_warm_start_fits_the_closed_form(spec):
    sim = Simulator(spec)
    states = read_states(TRAIN, spec.scale)
    z = warm_start(spec, states, sim)
    values = {p.name: p.external(v) for p, v in zip(spec.parameters, z)}
    assert values["u(20C)"] > values["u(30C)"] > 0 > values["u(50C)"] > values["u(60C)"]
    assert spec.parameters[-1].lower < values["E_PNIPAM/E_PDMS"] < spec.parameters[-1].upper


def test_reduced_calibration_improves_and_never_reads_a_test_state(spec, monkeypatch):
    opened = []
    real_open, real_io_open = builtins.open, io.open

    def recording(real):
        def _open(file, *args, **kw):
            opened.append(str(file))
            return real(file, *args, **kw)
        return _open

    monkeypatch.setattr(builtins, "open", recording(real_open))
    monkeypatch.setattr(io, "open", recording(real_io_open))
    spec.warm_start = False            # the naive start of the study file
    spec.length_passes = 1
    seen = []
    cal = calibrate(spec, spec.train, max_nfev=3, progress=seen.append)
    monkeypatch.undo()
    test_root = str(TEST[0].parent)
    assert not [p for p in opened if p.startswith(test_root)]
    assert len({p for p in opened if p.endswith(".csv")}) == 10   # the train states
    assert {sd.state.ratio for sd in cal.states} == {1.0, 3.0}
    assert cal.cost < 0.5 * cal.cost_start
    assert seen and seen[-1]["simulations"] == cal.simulations or cal.simulations > 0
    assert len(cal.residuals) == 10 and np.all(np.isfinite(cal.residuals))


def test_strip_lines_of_a_built_model(spec):
    sim = Simulator(spec)
    data = with_values(spec.model_data, {"geometry.length": 10.0,
                                         "geometry.layers[1].thickness": 1.5})
    ms = build_model(data, spec.model_source, sim.plugins)
    X = ms.model.mesh.X
    assert np.allclose(strip_line(X, ms.model, "bottom")[:, 1], 0.0)
    assert np.allclose(strip_line(X, ms.model, "top")[:, 1], 2.0)
    assert np.allclose(strip_line(X, ms.model, "mid")[:, 1], 1.0)
    assert np.allclose(strip_line(X, ms.model, 0.8)[:, 1], 1.6)
    assert np.all(np.diff(strip_line(X, ms.model, "mid")[:, 0]) > 0)
    bent = X.copy()
    bent[:, 0] *= 1.0 + 0.1 * X[:, 1]             # the top face longer: it is convex
    assert np.allclose(strip_line(bent, ms.model, "convex"), strip_line(bent, ms.model, "top"))
    with pytest.raises(UserError, match="unknown strip line"):
        strip_line(X, ms.model, "middle")


def test_the_touching_ring_is_flagged(dataset):
    from fourdp.contours.predict import ends_meet as _ends_meet
    states = {sd.state.name: sd for sd in read_states(TRAIN[:1], 1.0)}
    assert _ends_meet(states["c_20C"].points, 1.0)       # the 1:1 ring at 20 °C
    assert not _ends_meet(states["c_30C"].points, 1.0)
