"""Both integrators converge, as their tolerances tighten, to one common reference.

Reference: the paper's RK23 at RelTol 1e-6, AbsTol 1e-9 (stability holds it to steps far
below what its error control asks, so it is time-converged; checked here by its default
run lying within 1e-6 mm of it). The implicit BDF2 integrator must approach the same tips
as its rtol goes 1e-3 → 1e-4 → 1e-5 → 1e-7, by at least 3× per decade (BDF2 with
local-error control: global error ~ rtol^(2/3), 4.6× per decade), ending within 1e-4 mm.

Why: the two used to differ in the semi-discrete equations, not only in time error — the
implicit one had the consistent mass, the paper's eq. 10 the lumped one. Its tips then
stalled 0.03–0.04 mm from the reference here however tight rtol was (0.3 mm on the
time-scaled Fig. 2(b), bench/forward.py). Same bilayer as test_cross_integrator.py.
"""

from __future__ import annotations

import numpy as np
import pytest

import fourdp

from .test_cross_integrator import L, TIMES, _model, _tips

RTOLS = (1e-3, 1e-4, 1e-5, 1e-7)


@pytest.fixture(scope="module", params=[False, True], ids=["free", "cantilever"])
def errors(request):
    """Tip distances (max over the run, mm) to the tight RK23 reference: the paper's
    default run, then the implicit one at each of RTOLS (atol 1e-3 rtol)."""
    fixed = request.param
    run = lambda **kw: _tips(_model(fixed).simulate(TIMES, fourdp.SolverOptions(**kw)))
    ref = run(integrator="paper", rtol=1e-6, atol=1e-9)
    dist = lambda tips: float(np.linalg.norm(tips - ref, axis=-1).max())
    paper = dist(run(integrator="paper"))
    implicit = [dist(run(integrator="implicit", inertia=True, rtol=r, atol=1e-3 * r))
                for r in RTOLS]
    print(f"{'cantilever' if fixed else 'free'}: paper default {paper:.1e} mm; implicit "
          + ", ".join(f"rtol {r:.0e}: {e:.1e}" for r, e in zip(RTOLS, implicit)) + " mm")
    return paper, implicit


def test_paper_default_is_time_converged(errors):
    """RK23 at its defaults already sits on the reference (stability-limited steps)."""
    paper, _ = errors
    assert paper < 1e-6 * L


def test_implicit_converges_to_the_paper_reference(errors):
    """The implicit tips approach the RK23 reference at BDF2's rate and end within 1e-4
    mm of it: the same equations of motion, not merely close ones."""
    _, implicit = errors
    assert implicit[0] < 1e-3 * L                         # defaults: 0.1% of the length
    for coarse, fine in zip(implicit[:2], implicit[1:3]):  # one decade each
        assert fine < coarse / 3.0
    assert implicit[-1] < 1e-4
