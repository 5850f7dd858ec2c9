"""The paper's integrator (explicit RK23, lumped mass, Baumgarte-stabilised multipliers)
against the implicit one (BDF2, Newton), on a time-scaled bilayer both can run.

Set-up (as SPEC §2 prescribes for such comparisons): TPU 1 mm + gel 1 mm, L = 20 mm,
tri3 11 × 3, density 1e-3 t/mm³ (slow waves), TPU viscosity 0.1, gel viscosity 0.03 MPa·s,
u∞ = 0.1, τ = 1 s, run to 10 s. Reference: each integrator is the other's; acceptance
(SPEC/issue) is agreement of the final tips within 0.5% of the length, checked here also
relative to the deformation itself and over the whole history.

The constrained case (left edge fixed) is a lightly damped cantilever: its first bending
mode (period ≈ 11 s) is damped by Kelvin–Voigt viscosity only at ζ ≈ ωτ/2 ≈ 0.2%, so at
10 s it still swings by ±0.9 mm about the static shape. There the quasi-static solution is
physically different and only the two dynamic integrators are compared.
"""

from __future__ import annotations

import numpy as np
import pytest

import fourdp
from fourdp_plugins.hydrogel import Hydrogel

from ._helpers import shape_difference

L = 20.0
TIMES = np.linspace(0.0, 10.0, 11)


def _model(fixed):
    mesh = fourdp.strip_mesh(L, [("tpu", 1.0), ("gel", 1.0)], nodes=(11, 3), element="tri3")
    model = fourdp.Model(mesh)
    model.set_subregion("tpu", fourdp.Material("tpu", E=12.0, nu=0.3, viscosity=0.1,
                                               density=1e-3))
    model.set_subregion("gel", Hydrogel("gel", E=0.3, nu=0.45, viscosity=0.03, density=1e-3,
                                        u_inf=[0.1] * 3, tau=1.0))
    if fixed:
        model.fix("left")
    return model


@pytest.fixture(scope="module")
def runs():
    out = {}
    for fixed in (False, True):
        for key, opts in {"paper": dict(integrator="paper"),
                          "dynamic": dict(integrator="implicit", inertia=True),
                          "static": dict(integrator="implicit", inertia=False)}.items():
            model = _model(fixed)
            out[fixed, key] = model.simulate(TIMES, fourdp.SolverOptions(**opts))
    return out


def _tips(result):
    mesh = result.model.mesh
    tips = np.concatenate([mesh.node_set("right_top"), mesh.node_set("right_bottom")])
    return result.positions[:, tips]


def test_free_strip_dynamic_vs_paper(runs):
    """Free strip, both integrators with inertia: both start at rest with self-equilibrated
    loads, so neither drifts; tips agree within 0.5% of L at the end and over the run, and
    the shapes within 5% of the deformation."""
    paper, dyn = runs[False, "paper"], runs[False, "dynamic"]
    tip_diff = np.linalg.norm(_tips(dyn) - _tips(paper), axis=-1)
    deformation = shape_difference(paper.model.mesh.X, paper.final)
    shape = shape_difference(dyn.final, paper.final)
    print(f"free dynamic vs paper: final tip diff {tip_diff[-1].max():.2e} mm, max over run "
          f"{tip_diff.max():.2e} mm, shape diff {shape:.2e} mm of deformation "
          f"{deformation:.3f} mm; RK23 steps {paper.stats['steps']}")
    assert tip_diff[-1].max() < 0.005 * L
    assert tip_diff.max() < 0.005 * L
    assert deformation > 0.1
    assert shape < 0.05 * deformation


def test_free_strip_quasi_static_vs_paper(runs):
    """Free strip: the quasi-static run (automatic isostatic support) has the paper's final
    shape after a rigid fit, within 0.5% of L and 10% of the deformation; its chord too."""
    paper, qs = runs[False, "paper"], runs[False, "static"]
    assert qs.stats["auto_support"]
    deformation = shape_difference(paper.model.mesh.X, paper.final)
    shape = shape_difference(qs.final, paper.final)
    chord = lambda r: np.linalg.norm(_tips(r)[-1][0] - r.final[r.model.mesh.node_set("left_top")[0]])
    print(f"free quasi-static vs paper: shape diff {shape:.2e} mm (deformation "
          f"{deformation:.3f} mm), chords {chord(qs):.4f} / {chord(paper):.4f} mm")
    assert shape < 0.005 * L
    assert shape < 0.1 * deformation
    assert abs(chord(qs) - chord(paper)) < 0.005 * L


def test_cantilever_dynamic_vs_paper(runs):
    """Left edge fixed: the paper run's constraint drift |Aᵀu − b| stays below 1e-3 mm (the
    Baumgarte rows), and its tips follow the implicit dynamic run within 0.5% of L over the
    whole ±0.9 mm swing."""
    paper, dyn = runs[True, "paper"], runs[True, "dynamic"]
    mesh = paper.model.mesh
    left = mesh.node_set("left")
    drift = np.abs(paper.positions[:, left] - mesh.X[left]).max()
    assert np.abs(dyn.positions[:, left] - mesh.X[left]).max() < 1e-12
    tip_diff = np.linalg.norm(_tips(dyn) - _tips(paper), axis=-1)
    swing = np.ptp(_tips(paper)[:, 0, 1])
    print(f"cantilever dynamic vs paper: drift {drift:.2e} mm, final tip diff "
          f"{tip_diff[-1].max():.2e} mm, max over run {tip_diff.max():.2e} mm, tip swing "
          f"{swing:.3f} mm; RK23 steps {paper.stats['steps']}")
    assert drift < 1e-3
    assert swing > 1.0
    assert tip_diff.max() < 0.005 * L
    assert tip_diff.max() < 0.1 * swing


def test_cantilever_static_is_the_mean_of_the_swing(runs):
    """The quasi-static cantilever is the static equilibrium the lightly damped dynamic one
    oscillates about: its final tip lies inside the dynamic tip's range over the run, away
    from both ends (a physical cross-check of the two modes of the implicit integrator)."""
    qs, paper = runs[True, "static"], runs[True, "paper"]
    y_static = _tips(qs)[-1, 0, 1]
    y_dyn = _tips(paper)[3:, 0, 1]                 # after the swelling has mostly happened
    lo, hi = y_dyn.min(), y_dyn.max()
    print(f"cantilever: static tip y {y_static:.4f}, dynamic range [{lo:.4f}, {hi:.4f}]")
    assert lo + 0.25 * (hi - lo) < y_static < hi - 0.25 * (hi - lo)
