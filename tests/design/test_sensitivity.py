"""Direct sensitivities through the implicit integration, against independent references.

References: central finite differences of whole simulations (the same step schedule
replayed, so both differentiate the same discrete solution; and with free adaptive
steps, which adds the step choice's own dependence), the closed form of free swelling
(u_x(L) = L·u(t) for an elastic block), and the differencing fallback of
:meth:`fourdp.Metric.gradient` for every closed-form metric gradient.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import fourdp
from fourdp.design import paths
from fourdp.design.sensitivity import (finite_difference_check, metric_sensitivity,
                                       residual_sensitivity, simulate_with_sensitivities)
from fourdp.errors import UserError
from fourdp.modelfile import build_model, read_model_data

STUDIES = Path(__file__).resolve().parents[2] / "studies"
U_INF = 0.30729739


@pytest.fixture(scope="module")
def plugins():
    return fourdp.plugin_manager()


def builder(plugins, source, variables, nodes):
    """x → ModelSpec of a study model file on a coarse mesh, variables set by path."""
    data = paths.with_values(read_model_data(source), {"mesh.nodes": nodes},
                             numbers_only=False)

    def at(x):
        values = {p: s * xi for (p, s), xi in zip(variables, x)}
        return build_model(paths.with_values(data, values), source, plugins)
    return at


def metric(plugins, name, **options):
    return plugins.metrics.get(name)(**options)


def relative_error(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return np.abs(a - b) / np.maximum(np.abs(b), 1e-12)


@pytest.fixture(scope="module")
def bilayer(plugins):
    """Fig. 2(c) (fixed part) at 11 × 5 nodes: length, hydrogel thickness, u∞, E_gel."""
    variables = [("geometry.length", 1.0), ("geometry.layers[1].thickness", 1.0),
                 ("materials.gel.u_inf", 1.0), ("materials.gel.E", 1.0)]
    at = builder(plugins, STUDIES / "fig2c_forward.toml", variables, [11, 5])
    x = np.array([34.87, 3.0, U_INF, 0.3])
    ms = at(x)
    sens = simulate_with_sensitivities(lambda z: at(z).model, x, ms.times, ms.options)
    metrics = [metric(plugins, "bending_angle"), metric(plugins, "chord_fixed"),
               metric(plugins, "displacement", point="right_top")]
    return at, x, ms, sens, metrics


@pytest.mark.parametrize("k", range(4), ids=["length", "thickness", "u_inf", "E_gel"])
def test_direct_sensitivities_match_finite_differences_of_whole_runs(bilayer, k):
    """d(θ, l_c, |u_tip|)/dp by the direct method equals central differences of two
    whole simulations on the same step schedule to < 1e-5 relative (shape through the
    mesh mapping, a layer thickness, a swelling strain, a modulus)."""
    at, x, ms, sens, metrics = bilayer
    direct = np.array([metric_sensitivity(m, sens)[k] for m in metrics])
    fd = finite_difference_check(lambda z: at(z).model, x, ms.times, ms.options, metrics, k,
                                 schedule=sens.schedule)
    assert np.all(np.abs(fd) > 1e-3)              # every derivative is a real one
    assert relative_error(direct, fd).max() < 1e-5


def test_free_adaptive_steps_differ_only_by_the_step_choice(bilayer):
    """Without the replayed schedule the finite differences also see the adaptive step
    sizes move with p; near the steady state (t = 20 s ≫ τ) that is small: < 1e-3."""
    at, x, ms, sens, metrics = bilayer
    for k in (0, 2):
        direct = np.array([metric_sensitivity(m, sens)[k] for m in metrics])
        fd = finite_difference_check(lambda z: at(z).model, x, ms.times, ms.options,
                                     metrics, k)
        assert relative_error(direct, fd).max() < 1e-3


def test_every_output_time_has_its_sensitivity(bilayer):
    """du/dp at an intermediate output time (interpolated like the displacements) agrees
    with finite differences of that frame."""
    at, x, ms, sens, _ = bilayer
    frame = len(ms.times) // 2
    h = 1e-4 * x[2]
    runs = []
    for sign in (1.0, -1.0):
        z = x.copy()
        z[2] += sign * h
        runs.append(at(z).model.simulate(ms.times, ms.options, schedule=sens.schedule))
    fd = (runs[0].positions[frame] - runs[1].positions[frame]) / (2 * h)
    direct = sens.d_positions(frame)[..., 2]
    assert np.abs(direct - fd).max() < 1e-5 * np.abs(fd).max()


def test_free_swelling_sensitivity_is_the_closed_form(plugins):
    """An elastic (no viscosity) block swelling freely stretches to 1 + u(t), so its right
    end moves by L·u(t) with u = u∞(1 − e^(−t/τ)): d/du∞ = L(1 − e^(−t/τ)), d/dL = u(t)."""
    L, tau, t_end = 10.0, 2.0, 3.0

    def at(x):
        mesh = fourdp.strip_mesh(x[0], [("gel", 2.0)], nodes=(5, 3))
        model = fourdp.Model(mesh)
        gel = plugins.materials.get("hydrogel")("gel", E=0.3, nu=0.45, u_inf=x[1], tau=tau)
        model.set_subregion("gel", gel)
        model.fix("left", [0])
        model.fix("left_bottom", [1])
        return model

    x = np.array([L, 0.1])
    opts = fourdp.SolverOptions(rtol=1e-6)
    sens = simulate_with_sensitivities(at, x, [0.0, t_end], opts)
    node = at(x).mesh.node_set("right_bottom")[0]
    d = sens.d_positions()[node, 0]                    # d x_tip / d(L, u∞)
    s = 1.0 - np.exp(-t_end / tau)
    assert d[1] == pytest.approx(L * s, rel=1e-8)
    assert d[0] == pytest.approx(1.0 + x[1] * s, rel=1e-8)   # X moves by 1, u by u(t)


def test_segment_fractions_match_finite_differences(plugins):
    """The per-segment active fractions of the material-distribution model (8 segments,
    one element each at 17 × 5 nodes) against whole-run finite differences of the
    shape distance to a target (< 1e-5 relative)."""
    variables = [(f"materials.seg{k}.u_inf", U_INF) for k in range(8)]
    at = builder(plugins, STUDIES / "material_distribution_model.toml", variables, [17, 5])
    x = np.array([0.1, 0.9, 0.3, 0.0, 0.2, 0.6, 0.7, 0.4])
    ms = at(x)
    sens = simulate_with_sensitivities(lambda z: at(z).model, x, ms.times, ms.options)
    target = [[0.0, 0.0], [15.0, -2.0], [30.0, -9.0], [40.0, -20.0], [45.0, -30.0]]
    m = metric(plugins, "shape_distance", points=target)
    direct = metric_sensitivity(m, sens)
    for k in (0, 3, 6):
        fd = finite_difference_check(lambda z: at(z).model, x, ms.times, ms.options, [m], k,
                                     schedule=sens.schedule)
        assert relative_error(direct[k], fd[0]) < 1e-5


def test_shape_residual_sensitivities_match_finite_differences(plugins, bilayer):
    """d(signed point distances)/dp of shape_distance — what least_squares fits — against
    whole-run central differences on the same steps (< 1e-5 of the largest entry)."""
    at, x, ms, sens, _ = bilayer
    m = metric(plugins, "shape_distance", points=[[5.0, 0.5], [15.0, 2.0], [25.0, 6.0]])
    direct = residual_sensitivity(m, sens)
    for k in (0, 2):
        runs = []
        for sign in (1.0, -1.0):
            z = x.copy()
            z[k] += sign * 1e-4 * x[k]
            mk = at(z).model
            runs.append(m.residuals(mk.simulate(ms.times, ms.options,
                                                schedule=sens.schedule).positions, mk))
        fd = (runs[0] - runs[1]) / (2e-4 * x[k])
        assert np.abs(direct[:, k] - fd).max() < 1e-5 * np.abs(fd).max()


def test_the_paper_integrator_has_no_sensitivities(plugins, bilayer):
    at, x, ms, _, _ = bilayer
    opts = fourdp.SolverOptions(integrator="paper")
    with pytest.raises(UserError, match="implicit"):
        simulate_with_sensitivities(lambda z: at(z).model, x, ms.times, opts)


# --- metric gradients: closed forms against the differencing fallback --------------------

@pytest.fixture(scope="module")
def deformed(plugins):
    """A bent Fig. 2(c) strip at 11 × 5 (history of positions) and its model."""
    at = builder(plugins, STUDIES / "fig2c_forward.toml", [("geometry.length", 1.0)], [11, 5])
    ms = at([34.87])
    r = ms.model.simulate(ms.times, ms.options)
    return r.positions, ms.model


CASES = [("chord_length", {}), ("chord_fixed", {}), ("bending_angle", {}),
         ("bending_angle", {"anchor": "left_bottom"}), ("displacement", {}),
         ("displacement", {"point": "right_top", "component": "y"}),
         ("shape_distance", {"points": [[0.0, 0.0], [10.0, 1.0], [20.0, 5.0], [25.0, 15.0]]})]


@pytest.mark.parametrize("name,options", CASES, ids=[f"{n}{'+' if o else ''}" for n, o in CASES])
def test_metric_gradients_match_differences(plugins, deformed, name, options):
    """Each closed-form gradient d(metric)/d(final positions) equals the base class's
    central differences node by node (< 1e-6 of its largest entry)."""
    positions, model = deformed
    m = metric(plugins, name, **options)
    analytic = m.gradient(positions, model)
    reference = fourdp.Metric.gradient(m, positions, model)
    assert np.abs(reference).max() > 1e-3
    assert np.abs(analytic - reference).max() < 1e-6 * np.abs(reference).max()


def test_free_strip_angle_gradient_includes_the_base_edge(plugins):
    """A free strip's angle is measured from its first bottom edge: moving that edge
    changes θ, and the gradient says so (against differences)."""
    mesh = fourdp.strip_mesh(20.0, [("a", 1.0)], nodes=(5, 3))
    model = fourdp.Model(mesh)
    rng = np.random.default_rng(0)
    P = mesh.X + 0.3 * rng.standard_normal(mesh.X.shape)
    m = metric(plugins, "bending_angle")
    bottom = mesh.node_set("left_bottom")
    g = m.gradient(P, model)
    ref = fourdp.Metric.gradient(m, P, model)
    assert np.abs(ref[bottom]).max() > 1e-2
    assert np.abs(g - ref).max() < 1e-6 * np.abs(ref).max()


def test_shape_residuals_are_the_metric_and_their_gradient_is_exact(plugins, deformed):
    """shape_distance = ‖residuals‖ (signed distances / √m), and residuals_gradient equals
    central differences of the residuals node by node (points on both sides, and one past
    an end of the row)."""
    positions, model = deformed
    m = metric(plugins, "shape_distance",
               points=[[-1.0, 0.5], [10.0, 1.0], [20.0, 5.0], [25.0, 15.0], [12.0, -2.0]])
    P = positions[-1]
    r = m.residuals(P, model)
    assert np.linalg.norm(r) == pytest.approx(m.evaluate(positions, model)[-1], rel=1e-12)
    assert (r > 0).any() and (r < 0).any()
    G = m.residuals_gradient(P, model)
    h = 1e-6
    fd = np.zeros_like(G)
    for idx in np.ndindex(*P.shape):
        Q, R = P.copy(), P.copy()
        Q[idx] += h
        R[idx] -= h
        fd[(slice(None),) + idx] = (m.residuals(Q, model) - m.residuals(R, model)) / (2 * h)
    assert np.abs(G - fd).max() < 1e-6 * np.abs(fd).max()
