"""A diagnosis spread over worker processes (independent fits of a round, the columns of
a finite-difference jacobian) is the diagnosis made in one process: the same fits to the
last digit, the same simulations counted."""

from __future__ import annotations

import fourdp
from fourdp.diagnose import diagnose

from .cases import ROOT

DEMO = ROOT / "studies" / "diagnose_demo"


def test_two_workers_give_the_one_process_diagnosis():
    runs = {w: diagnose(DEMO / "model.toml", DEMO / "recording.csv", fourdp.plugin_manager(),
                        candidates=["clamp_compliance", "gravity"], refine=False,
                        combine=False, budget=6, workers=w) for w in (1, 2)}
    one, two = runs[1], runs[2]
    assert [r.name for r in one.ranking] == [r.name for r in two.ranking]
    for a, b in zip(one.ranking, two.ranking):
        assert a.fit.values == b.fit.values and a.fit.chi2 == b.fit.chi2
        assert a.fit.simulations == b.fit.simulations
        assert (a.fit.heldout or {}).get("rms_mm") == (b.fit.heldout or {}).get("rms_mm")
    assert one.simulations == two.simulations
    # the fitted model came back with the fit (rebuilt here from its tables)
    assert two.best.fit.simulated.model is not None
    assert two.best.fit.candidate.name == one.best.fit.candidate.name == "clamp_compliance"
