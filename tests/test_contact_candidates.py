"""The self-contact diagnosis candidate (plugins/contact_candidates.py): registered
through the entry point, tried only when the recording shows the part meeting itself,
and recovering a concealed self-contact from a noisy recording."""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np

import fourdp
from fourdp.diagnose import ModelContext, Observations, Simulator, fit, strip_markers, synthesize
from fourdp.diagnose.diagnosis import active_materials
from fourdp.modelfile import build_model, read_model_data

SOURCE = Path(__file__).resolve().parents[1] / "studies" / "fig2b_forward.toml"
NOISE = 0.03                   # mm
TIMES = np.array([10.0, 20.0])


def _case(length):
    plugins = fourdp.plugin_manager()
    data = read_model_data(SOURCE)
    data["geometry"]["length"] = length
    data["mesh"]["nodes"] = [21, 5]                 # coarse: the fit runs a dozen simulations
    spec = build_model(data, SOURCE, plugins)
    cand = plugins.candidates.get("self_contact")()
    true = cand.apply(copy.deepcopy(dict(data)), {"stiffness": 10.0}, None)
    markers = strip_markers(length, 4.0, n=10, start=0.0)
    rec = synthesize(true, SOURCE, plugins, markers, TIMES, noise=NOISE, seed=1)
    ctx = ModelContext(data, SOURCE, spec, plugins, active_materials(spec, 20.0),
                       float(TIMES[0]), float(TIMES[-1]), rec)
    return plugins, cand, ctx, rec, data


def test_self_contact_is_registered_and_skipped_when_the_part_never_meets_itself():
    """A 40 mm strip curls only half-way round: its far-apart markers stay apart, so the
    candidate says why it does not apply instead of spending simulations."""
    plugins, cand, ctx, rec, _ = _case(40.0)
    assert "entry point" in plugins.candidates.sources["self_contact"]
    assert "cannot have touched itself" in cand.applies(ctx)


def test_concealed_self_contact_is_recovered():
    """An 80 mm strip (curls past a full ring) recorded with self-contact and σ = 0.03 mm
    noise: the nominal model (passes through itself) misses by ~10σ rms; the fitted
    self-contact brings the residual down to the noise (reference: the noise itself)."""
    plugins, cand, ctx, rec, data = _case(80.0)
    assert cand.applies(ctx) is None
    nominal = synthesize(data, SOURCE, plugins, rec.reference, TIMES)
    miss = np.sqrt(np.mean((rec.positions - nominal.positions) ** 2))
    assert miss > 5 * NOISE
    fitted = fit(cand, ctx, Simulator(rec, SOURCE, plugins), Observations.of(rec), NOISE,
                 budget=10)
    assert fitted.rms < 1.2 * NOISE
