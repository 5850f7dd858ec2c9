"""Solution verification's defect correction (the diagnosis default), against a much
finer mesh: a model changed by a candidate's physics and simulated on the coarse nominal
mesh, corrected by that mesh's own error (converged nominal − nominal on the same mesh),
lands close to the same changed model on the fine mesh — also on a mesh that the
discretisation check never ran (a candidate that refines through the thickness), whose
correction is made when first needed."""

from __future__ import annotations

import copy

import numpy as np
import pytest

import fourdp
from fourdp.diagnose import Simulator, strip_markers, synthesize
from fourdp.diagnose.ranking import refined
from fourdp.diagnose.residuals import rms
from fourdp.modelfile import read_model_data

from .cases import MODEL

TIMES = np.array([0.0, 1.0, 2.0, 4.0, 8.0, 20.0])


def _stiffer_gel(data, factor=1.4):
    out = copy.deepcopy(data)
    out["materials"]["gel"]["E"] = out["materials"]["gel"]["E"] * factor
    return out


@pytest.fixture(scope="module")
def setup():
    plugins = fourdp.plugin_manager()
    data = read_model_data(MODEL)
    rec = synthesize(data, MODEL, plugins, strip_markers(30.0, 4.0, 8, start=0.3), TIMES)
    return plugins, data, rec


def test_corrected_coarse_simulations_approach_the_fine_mesh(setup):
    """Reference: the nominal model on 81 × 33 nodes (8× finer each way). The changed
    model (gel E × 1.4) on 11 × 5, corrected, must be at least 5× closer to the changed
    model on 81 × 33 than uncorrected, on the nominal mesh and on 11 × 9 (a mesh only a
    candidate uses)."""
    plugins, data, rec = setup
    sim = Simulator(rec, MODEL, plugins)
    fine = refined(data, 8)
    reference = sim.run(fine).markers
    truth = sim.run(_stiffer_gel(fine)).markers
    raw = {}
    for nodes in ([11, 5], [11, 9]):
        coarse = copy.deepcopy(data)
        coarse["mesh"]["nodes"] = nodes
        raw[tuple(nodes)] = sim.run(_stiffer_gel(coarse)).markers
    sim.correct_towards(reference, data)
    for nodes, uncorrected in raw.items():
        coarse = copy.deepcopy(data)
        coarse["mesh"]["nodes"] = list(nodes)
        corrected = sim.run(_stiffer_gel(coarse)).markers
        before, after = rms(uncorrected - truth), rms(corrected - truth)
        assert before > 0.05, (nodes, before)             # the coarse mesh's error is real
        assert after < before / 5, (nodes, before, after)
