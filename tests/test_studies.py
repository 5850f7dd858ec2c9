"""Every study file reproduces its headline number (regression against the paper).

References: the paper's Fig. 2 values (l* = 73.81 mm for the ring, 34.87 mm for 60°) and
the independent plane-strain computations quoted in SPEC §4 and issue 3 (u∞ ≈ 0.307 closes
the 73.81 mm strip on 31 × 9 nodes; θ = 60° at 34.87 mm with 40% fixed, 31.96 mm with 30%).
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

import fourdp
from fourdp.design.designfile import load_design
from fourdp.design.loop import run_design

STUDIES = Path(__file__).resolve().parents[1] / "studies"


@pytest.fixture(scope="module")
def plugins():
    return fourdp.plugin_manager()


def test_calibrated_strain_is_what_the_calibration_finds(plugins):
    """Re-running studies/calibrate_ring.toml reproduces studies/calibrated.toml, and the
    value agrees with the cross-code reference u∞ ≈ 0.307 (31 × 9 nodes) within 0.5%."""
    spec = load_design(STUDIES / "calibrate_ring.toml", plugins)
    out = run_design(spec, plugins)
    stored = tomllib.loads((STUDIES / "calibrated.toml").read_text())["materials"]["gel"]["u_inf"]
    assert out.reached
    assert out.x[0] == pytest.approx(stored, abs=2e-6)
    assert stored == pytest.approx(0.307, rel=5e-3)


def test_fig2_free_gives_the_papers_ring_length(plugins):
    """Fig. 2(b): with the calibrated strain the ring forms at l* = 73.81 mm (paper), by
    newton_scalar (exact derivatives) as by the paper's fminbnd (bounded_scalar) within
    1e-3 mm, in at most a third of its simulations."""
    spec = load_design(STUDIES / "fig2_free.toml", plugins)
    out = run_design(spec, plugins)
    spec.optimizer = plugins.optimizers.get("bounded_scalar")()
    golden = run_design(spec, plugins)
    assert out.reached and golden.reached
    assert out.x[0] == pytest.approx(73.81, abs=0.01)
    assert abs(out.x[0] - golden.x[0]) < 1e-3
    assert 3 * out.simulations <= golden.simulations


def test_fig2_fixed_predicts_the_papers_length_and_bracketing_is_cheaper(plugins):
    """Fig. 2(c), a prediction: l* within 3% of the paper's 34.87 mm (40% fixed), and
    bracket_root agrees with bounded_scalar (fminbnd) within 0.01 mm using fewer
    simulations."""
    spec = load_design(STUDIES / "fig2_fixed.toml", plugins)
    root = run_design(spec, plugins)
    spec.optimizer = plugins.optimizers.get("bounded_scalar")()
    golden = run_design(spec, plugins)
    assert root.reached and golden.reached
    assert root.x[0] == pytest.approx(34.87, rel=0.03)
    assert abs(root.x[0] - golden.x[0]) < 0.01
    assert root.simulations < golden.simulations


def test_paper_triangles_lock_and_shorten_the_fixed_design(plugins):
    """The paper's own element (tri3), calibrated on the same ring (u∞ = 0.520 in
    studies/calibrated_tri3.toml, far above quad9's 0.307 — the signature of bending
    locking: tests/verification/test_convergence.py measures tri3 55% too stiff at 31 × 9),
    predicts a Fig. 2(c) length more than 15% shorter than the non-locking quad9 one:
    locking depends on element aspect ratio, so a strain calibrated on the long ring does
    not carry over to the short fixed strip."""
    stored = tomllib.loads((STUDIES / "calibrated_tri3.toml").read_text())["materials"]["gel"]
    assert stored["u_inf"] > 1.5 * 0.307
    tri = run_design(load_design(STUDIES / "fig2_fixed_tri3.toml", plugins), plugins)
    quad = run_design(load_design(STUDIES / "fig2_fixed.toml", plugins), plugins)
    assert tri.reached and quad.reached
    assert tri.x[0] < 0.85 * quad.x[0]
