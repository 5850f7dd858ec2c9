"""Parsimony that survives model-form error (issue 13 item 4): a recording whose truth
is ONE concealed effect (a stimulus onset 0.8 s late) plus a systematic model-form error
of 2σ RMS that no candidate can represent (a wave of three half-periods along the strip,
growing with the stimulus, normal to it — a stand-in for physics outside the library).
BIC alone names a partner for it (with ~200 observations a partner that soaks up a
little of the wave wins by far more than 10); the rule names the single effect alone and
says how much is left unexplained. Reference: the effect and the error put in."""

from __future__ import annotations

import numpy as np
import pytest

import fourdp
from fourdp.diagnose import diagnose
from fourdp.diagnose.recording import Recording
from fourdp.diagnose.synthetic import ConcealedCase, concealed_recording

from .cases import FRAMES, MODEL

SIGMA = 0.03
CANDIDATES = ["onset_delay", "viscous_retardation", "swelling_scale", "stiffness_scale",
              "swelling_anisotropy"]


def with_model_form_error(rec: Recording, rms_error: float) -> Recording:
    X = rec.reference[:, 0]
    L = float(X.max())
    shape = np.sin(3 * np.pi * X / L)[None, :] * (1 - np.exp(-rec.times / 5.0))[:, None]
    shape *= rms_error / np.sqrt(np.mean(shape ** 2) / 2)       # RMS over both axes
    positions = rec.positions.copy()
    positions[..., 1] += shape[None]
    return Recording(rec.times, rec.markers, rec.reference, positions, rec.trials,
                     rec.metadata)


@pytest.fixture(scope="module")
def diagnosis():
    plugins = fourdp.plugin_manager()
    case = ConcealedCase("delay", (("onset_delay", {"delay": 0.8}),))
    rec = concealed_recording(case, MODEL, plugins, noise=SIGMA, seed=5,
                              frames=np.array(FRAMES))
    rec = with_model_form_error(rec, 2 * SIGMA)
    return diagnose(MODEL, rec, plugins, candidates=CANDIDATES, noise=SIGMA, refine=False)


def test_a_single_effect_with_2_sigma_of_model_form_error_stays_single(diagnosis):
    d = diagnosis
    assert d.best is not None and d.best.name == "onset_delay"
    assert abs(d.best.fit.values["delay"] - 0.8) < 0.1 * 0.8
    pairs = [r for r in d.ranking if " + " in r.name]
    # the rule is what decides: a pair was fitted and BIC alone would have taken it
    assert pairs and min(r.fit.bic for r in pairs) < d.best.fit.bic - 10
    assert d.verdict.kind == "partial"
    assert "remain that no candidate explains cleanly" in d.verdict.text
