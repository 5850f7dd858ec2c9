"""Defect correction of the mesh's own error (``mesh_correction``, the default): the
reference the corrections aim at, against hand-made levels whose convergence is known,
and the correction of a mesh the discretisation check never ran (a candidate that
refines the mesh), against the nominal model simulated on that mesh."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from fourdp.diagnose.ranking import DiscretisationCheck


def _level(value):
    return SimpleNamespace(markers=np.full((2, 3, 2), value))


def test_two_levels_take_the_finest_as_reference():
    """Two levels: no observed order, so no extrapolation — the reference is the finest
    level, and its own error bound is the last change (first order, 0.3 mm)."""
    check = DiscretisationCheck([[5, 3], [9, 5]], [_level(1.0), _level(1.3)])
    check.levels = [SimpleNamespace(change_rms=0.0), SimpleNamespace(change_rms=0.3)]
    assert np.allclose(check.reference, 1.3)
    assert np.isclose(check.reference_error, 0.3)


def test_three_regular_levels_use_the_richardson_limit():
    """Three levels converging with order 2 (errors 0.4, 0.1, 0.025 from a limit of 2.0):
    with the observed order and its extrapolation the reference is the limit, and the
    finest level's distance from it (0.025) bounds the reference's own error."""
    sims = [_level(1.6), _level(1.9), _level(1.975)]
    check = DiscretisationCheck([[5, 3], [9, 5], [17, 9]], sims)
    d1, d2 = 0.3, 0.075
    check.order = np.log2(d1 / d2)
    check.converged = sims[-1].markers + (sims[-1].markers - sims[-2].markers) / (2 ** check.order - 1)
    assert np.allclose(check.reference, 2.0)
    assert np.isclose(check.reference_error, 0.025)
