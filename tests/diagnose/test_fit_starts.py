"""The fit's global phase and its restart from the interior, on a problem whose answer
is known in closed form: a two-mode swelling curve u(t) = (1 − w)(1 − e^(−t/τ₁)) +
w(1 − e^(−t/τ₂)) seen at 30 times, with the "simulation" that closed form itself (no FE:
the test is of the optimiser's logic). Started on the bound w = 0 — where the curve does
not depend on τ₂, so a local method cannot move τ₂ and has no reason to leave w = 0 —
the fit must still find the true (τ₁, τ₂, w)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from fourdp.diagnose.candidates import Candidate, Parameter
from fourdp.diagnose.fitting import fit
from fourdp.diagnose.residuals import Observations

TIMES = np.linspace(0.0, 30.0, 30)
TRUE = {"tau1": 1.3, "tau2": 9.0, "weight2": 0.35}


def curve(v):
    t, w = TIMES, v["weight2"]
    return (1 - w) * (1 - np.exp(-t / v["tau1"])) + w * (1 - np.exp(-t / v["tau2"]))


class TwoModes(Candidate):
    name = "two_modes"

    def __init__(self, start_weight):
        self.start_weight = start_weight

    def parameters(self, ctx):
        return [Parameter("tau1", "s", 0.4, 10.0, 2.0, log=True),
                Parameter("tau2", "s", 0.4, 60.0, 0.4, log=True),     # start on its bound
                Parameter("weight2", "1", 0.0, 1.0, self.start_weight, nominal=0.0)]

    def apply(self, data, values, ctx):
        data["values"] = dict(values)
        return data


class ClosedForm:
    """Stands in for the FE simulator: 'markers' are the curve at the frames."""

    simulations = 0

    def run(self, data):
        self.simulations += 1
        u = curve(data["values"])
        return SimpleNamespace(markers=u[:, None, None])


def observations(sigma, seed=1):
    rng = np.random.default_rng(seed)
    values = curve(TRUE) + sigma * rng.standard_normal(TIMES.size)
    n = TIMES.size
    return Observations(values, np.zeros(n, int), np.arange(n), np.zeros(n, int),
                        np.zeros(n, int))


def test_fit_started_on_a_bound_moves_off_it_and_finds_the_truth():
    sigma = 1e-3
    ctx = SimpleNamespace(data={})
    f = fit(TwoModes(start_weight=0.0), ctx, ClosedForm(), observations(sigma), sigma,
            budget=60)
    for name, true in TRUE.items():
        assert abs(f.values[name] - true) <= 0.03 * true, (name, f.values, f.message)
    assert not f.at_bound
    assert f.rms < 1.5 * sigma
