"""Defect correction of the mesh's own error (``mesh_correction``): the reference the
corrections aim at, against hand-made levels whose convergence is known."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from fourdp.diagnose.ranking import DiscretisationCheck


def _level(n_nodes, value):
    mesh = SimpleNamespace(X=np.zeros((n_nodes, 2)))
    return SimpleNamespace(markers=np.full((2, 3, 2), value), model=SimpleNamespace(mesh=mesh))


def test_two_levels_take_the_finest_as_reference():
    """Two levels: no observed order, so no extrapolation — the correction of each mesh
    is the finest level minus it (0 on the finest)."""
    check = DiscretisationCheck([[5, 3], [9, 5]], [_level(15, 1.0), _level(45, 1.3)])
    c = check.corrections()
    assert np.allclose(c[15], 0.3) and np.allclose(c[45], 0.0)


def test_three_regular_levels_use_the_richardson_limit():
    """Three levels converging with order 2 (errors 0.4, 0.1, 0.025 from a limit of 2.0):
    with the observed order and its extrapolation the corrections reach the limit."""
    sims = [_level(15, 1.6), _level(45, 1.9), _level(153, 1.975)]
    check = DiscretisationCheck([[5, 3], [9, 5], [17, 9]], sims)
    d1, d2 = 0.3, 0.075
    check.order = np.log2(d1 / d2)
    check.converged = sims[-1].markers + (sims[-1].markers - sims[-2].markers) / (2 ** check.order - 1)
    c = check.corrections()
    assert np.allclose(check.converged, 2.0)
    assert np.allclose(c[15], 0.4) and np.allclose(c[45], 0.1) and np.allclose(c[153], 0.025)
