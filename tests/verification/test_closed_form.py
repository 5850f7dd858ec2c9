"""Closed-form solutions: free swelling, the Timoshenko bilayer, Kelvin–Voigt creep and a
Kelvin–Voigt segment working against an elastic one."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import brentq

import fourdp
from fourdp_plugins.hydrogel import Hydrogel

from ._helpers import (E_GEL, E_TPU, LENGTH, NU_GEL, NU_TPU, RampStrain, StepStrain, bilayer_model,
                       composite_beam_curvature, fit_curvature, line_nodes,
                       plane_strain_modulus, rigid_fit, rotation, static_final,
                       timoshenko_curvature)


# --- a. free homogeneous swelling ---------------------------------------------------------

def _final_stress(model, result):
    """Elastic second Piola–Kirchhoff stress of the final state (rate set to zero)."""
    u = result.final - model.mesh.X
    F, E = model.kinematics(u)
    st = model.material_state(float(result.times[-1]))
    S = model.stress(st, E, np.zeros_like(E), np.zeros(model.mesh.n_elements))
    return S


def _free_block(element, material, plane="strain", stimulus_zz=False):
    mesh = fourdp.strip_mesh(8.0, [("block", 4.0)], nodes=(9, 5), element=element)
    model = fourdp.Model(mesh, plane=plane, stimulus_zz=stimulus_zz)
    model.set_subregion("block", material)
    return model


@pytest.mark.parametrize("plane", ["strain", "stress"])
@pytest.mark.parametrize("element", ["quad9", "quad4", "tri3"])
def test_free_swelling_is_uniform_stretch(element, plane):
    """A free homogeneous hydrogel block swelling by u∞ = 0.2 ends as x = (1 + u) X up to a
    rigid motion, stress free. Reference: the eigenstrain u + u²/2 is the Green strain of the
    stretch 1 + u (SPEC §2), which is compatible, so the free body takes it without stress."""
    u_inf = 0.2
    tau = 1.0
    gel = Hydrogel("gel", E=0.3, nu=0.45, viscosity=0.05, u_inf=[u_inf] * 3, tau=tau)
    model = _free_block(element, gel, plane)
    t_end = 40.0 * tau
    result = model.simulate(np.linspace(0, t_end, 5),
                            fourdp.SolverOptions(rtol=1e-6, atol=1e-10))
    u_end = u_inf * (1.0 - np.exp(-t_end / tau))
    X = model.mesh.X
    _, _, res = rigid_fit((1.0 + u_end) * X, result.final)
    assert res < 1e-9 * 8.0, f"not a uniform stretch: residual {res:.2e} mm"
    # and not merely some other uniform stretch: e.g. sqrt(1 + 2u) (eigenstrain read as Green)
    _, _, res_wrong = rigid_fit(np.sqrt(1 + 2 * u_end) * X, result.final)
    assert res_wrong > 1e-2
    S = _final_stress(model, result)
    assert np.abs(S).max() < 1e-9 * gel.E


def test_free_swelling_oriented_anisotropic():
    """Free strain u = (0.2, 0.05) (ramped over 1 s) along local axes turned by 30° (print
    direction):
    the free block ends as x = Q diag(1 + u) Qᵀ X up to a rigid motion, stress free.
    Reference: the rotated Green eigenstrain Q diag(u + u²/2) Qᵀ is the Green strain of the
    pure stretch U = Q diag(1 + u) Qᵀ."""
    u = np.array([0.2, 0.05, 0.0])
    theta = np.radians(30.0)
    gel = RampStrain("gel", u, 1.0, E=0.3, nu=0.45, viscosity=0.02, orientation_deg=30.0)
    model = _free_block("quad9", gel)
    result = model.simulate([0.0, 1.0, 2.0], fourdp.SolverOptions(rtol=1e-6, atol=1e-10))
    Q = rotation(theta)
    U = Q @ np.diag(1.0 + u[:2]) @ Q.T
    _, _, res = rigid_fit(model.mesh.X @ U.T, result.final)
    assert res < 1e-9 * 8.0
    # the unrotated stretch does not fit
    _, _, res_wrong = rigid_fit(model.mesh.X * (1.0 + u[:2]), result.final)
    assert res_wrong > 1e-2
    assert np.abs(_final_stress(model, result)).max() < 1e-9 * gel.E


def test_free_swelling_with_out_of_plane_stimulus():
    """Plane strain with the stimulus also on zz (``stimulus_zz``): ε_zz = 0 holds the
    z-swelling back, so ε^VE_zz = −ε⁴ᴰ_z. In-plane S = 0 then needs the elastic strain
    a = λ ε⁴ᴰ_z / (2(λ + μ)) = ν ε⁴ᴰ_z, i.e. the in-plane Green strain ε⁴ᴰ + ν ε⁴ᴰ_z and the
    stretch √(1 + 2(ε⁴ᴰ + ν ε⁴ᴰ_z)). Reference: that closed form."""
    u, nu = 0.1, 0.45
    gel = StepStrain("gel", [u, u, u], E=0.3, nu=nu, viscosity=0.0)
    model = _free_block("quad9", gel, stimulus_zz=True)
    result = model.simulate([0.0, 1.0], fourdp.SolverOptions(rtol=1e-6, atol=1e-10))
    e4 = u + 0.5 * u * u
    stretch = np.sqrt(1.0 + 2.0 * (e4 + nu * e4))
    _, _, res = rigid_fit(stretch * model.mesh.X, result.final)
    assert res < 1e-9 * 8.0
    S = _final_stress(model, result)
    assert np.abs(S).max() < 1e-9 * gel.E


# --- b. Timoshenko bilayer -----------------------------------------------------------------

H_TPU, H_GEL = 1.0, 3.0


def test_timoshenko_formula_matches_composite_beam():
    """The Timoshenko formula as coded here equals an independent composite-beam solution
    (force and moment balance of two bonded layers, a 2 × 2 linear system) to 1e-12,
    for the paper's bilayer and for other ratios."""
    E1, E2 = plane_strain_modulus(E_TPU, NU_TPU), plane_strain_modulus(E_GEL, NU_GEL)
    cases = [(1e-4, H_TPU, H_GEL, E1, E2), (0.01, 1.0, 1.0, 1.0, 1.0),
             (0.03, 0.5, 2.0, 3.0, 100.0), (-0.02, 2.0, 0.3, 0.1, 7.0)]
    for d, h1, h2, a, b in cases:
        kt = timoshenko_curvature(d, h1, h2, a, b)
        kc, _ = composite_beam_curvature(d, h1, h2, a, b)
        assert abs(kt - kc) <= 1e-12 * abs(kc), (d, h1, h2, a, b, kt, kc)
    # equal layers: κ = 3Δε / (2h) (classic bimetal result)
    kt = timoshenko_curvature(0.01, 1.0, 1.0, 5.0, 5.0)
    assert abs(kt - 3 * 0.01 / (2 * 2.0)) < 1e-15


@pytest.mark.parametrize("fibre", ["bottom", "mid-plane"])
def test_timoshenko_bilayer_curvature(fibre):
    """Plane-strain gel 3 mm on TPU 1 mm, L = 73.81, 31 × 9 quad9, free strain 1e-4 in x and
    y of the gel: the curvature of the central third is within 2% of Timoshenko's
    κ = 6Δε(1+m)² / (h[3(1+m)² + (1+mn)(m² + 1/(mn))]) with E' = E/(1−ν²) and Δε = u
    (σ_yy = 0 and ε_zz = 0 make the free mismatch along x exactly u). The strain used is
    the Green eigenstrain u + u²/2 (a 5e-5 relative difference). Reference: Timoshenko 1925."""
    u = 1e-4
    model = bilayer_model(u, nodes=(31, 9), element="quad9")
    result = static_final(model)
    E1, E2 = plane_strain_modulus(E_TPU, NU_TPU), plane_strain_modulus(E_GEL, NU_GEL)
    kappa_ref = timoshenko_curvature(u + 0.5 * u * u, H_TPU, H_GEL, E1, E2)
    y = 0.0 if fibre == "bottom" else 2.0
    nodes = line_nodes(model.mesh, y, (LENGTH / 3, 2 * LENGTH / 3))
    kappa, _ = fit_curvature(result.final[nodes])
    err = kappa / kappa_ref - 1.0
    print(f"Timoshenko {fibre}: kappa {kappa:.6e} ref {kappa_ref:.6e} rel.err {err:+.2e}")
    assert abs(err) < 0.02
    # the gel swells on top: the strip curls downwards (centre of curvature below)
    mid = line_nodes(model.mesh, y, (0.45 * LENGTH, 0.55 * LENGTH))
    ends = line_nodes(model.mesh, y)[[0, -1]]
    sag = result.final[mid, 1].mean() - result.final[ends, 1].mean()
    assert sag > 0


# --- c. Kelvin–Voigt time constants ---------------------------------------------------------

def _log_fit_tau(t, gap, lo=1e-3):
    """τ of gap(t) = g₀ e^(−t/τ), fitted log-linearly where gap > lo·gap(0⁺)."""
    keep = (t > 0) & (gap > lo * gap[t > 0][0])
    slope, _ = np.polyfit(t[keep], np.log(gap[keep]), 1)
    return -1.0 / slope, int(keep.sum())


def test_kelvin_voigt_creep():
    """A KV bar (E = 2, c = 3, ν = 0, plane stress: exactly 1D) under a step axial traction
    T at its right edge creeps as u(t) = u∞ (1 − e^(−t/τ)), τ = c/E. u∞ from the closed form
    of the St. Venant–Kirchhoff bar, T = E (1 + ε)(ε + ε²/2) (first Piola stress of the
    Green strain). The traction is applied with the consistent quad9 edge loads (1/6, 4/6,
    1/6 of T·h per element edge). Reference: the KV creep solution; fitted τ within 1%."""
    E, c = 2.0, 3.0
    L, Hb = 20.0, 2.0
    mesh = fourdp.strip_mesh(L, [("bar", Hb)], nodes=(11, 5), element="quad9")
    model = fourdp.Model(mesh, plane="stress")
    model.set_subregion("bar", fourdp.Material("bar", E=E, nu=0.0, viscosity=c))
    model.fix("left", [0])
    model.fix("left_bottom", [1])
    T = 2e-5 * E
    right = mesh.node_set("right")
    right = right[np.argsort(mesh.X[right, 1])]
    y = mesh.X[right, 1]
    loads = np.zeros(right.size)
    for k in range(0, right.size - 1, 2):            # each quad9 edge: nodes k, k+1, k+2
        h = y[k + 2] - y[k]
        loads[k:k + 3] += T * h * np.array([1, 4, 1]) / 6.0
    for n, f in zip(right, loads):
        model.add_nodal_force([n], [f, 0.0])
    tau = c / E
    times = np.concatenate([np.linspace(0.0, 6 * tau, 241), [10 * tau, 20 * tau]])
    result = model.simulate(times, fourdp.SolverOptions(rtol=1e-6, atol=1e-12))
    eps_inf = brentq(lambda e: E * (1 + e) * (e + 0.5 * e * e) - T, 0.0, 1e-3, xtol=1e-18)
    u_inf = eps_inf * L
    tip = result.positions[:, right, 0] - mesh.X[right, 0]
    assert np.ptp(tip[-1]) < 1e-9 * u_inf            # the right edge moves as a plane
    ut = tip.mean(axis=1)
    tau_fit, n = _log_fit_tau(times[:-2], u_inf - ut[:-2])
    print(f"KV creep: tau_fit {tau_fit:.6f} c/E {tau:.6f} rel {tau_fit / tau - 1:+.2e} "
          f"({n} points); steps {result.stats['steps']}")
    assert n > 50
    assert abs(tau_fit / tau - 1.0) < 0.01
    # the elastic limit (e^(−20) of the transient is left at 20τ)
    print(f"KV creep: u(20 tau)/u_inf - 1 = {ut[-1] / u_inf - 1:+.2e}")
    assert abs(ut[-1] / u_inf - 1.0) < 1e-6
    # no instantaneous elastic response: a KV solid starts from rest
    assert ut[1] < 1.1 * u_inf * (1 - np.exp(-times[1] / tau))


def test_kelvin_voigt_series_relaxation():
    """Segment A (KV: E, c, step free strain e along x) of length L_A and segment B
    (elastic E_B) of length L_B, outer ends held in x, ν = 0 (exactly 1D).

    Derivation (small strain): compatibility L_A ε_A + L_B ε_B = 0; equal axial stress
    E(ε_A − e) + c(ε̇_A − ė) = E_B ε_B = −k ε_A with k = E_B L_A / L_B. For t > 0 (ė = 0):
    c ε̇_A + (E + k) ε_A = E e, so ε_A(t) = ε∞ + (ε_A(0⁺) − ε∞) e^(−t/τ'), with
    ε∞ = E e / (E + k) and τ' = c / (E + k). At t = 0 the step ė = e δ(t) meets the dashpot,
    which keeps ε^VE = ε_A − e continuous: ε_A(0⁺) = e (the segment first takes its free
    strain, then the elastic neighbour pushes it back). Finite strain changes ε∞ by O(e):
    the exact St. Venant–Kirchhoff end state solves (1 + ε_A) E (E_A − ε⁴ᴰ) = (1 + ε_B) E_B E_B
    with Green strains E = ε + ε²/2, and that root is the 1e-6 reference.
    Reference: that derivation; τ' within 1%, ε∞ within 1e-6 of the exact root."""
    E, c, EB = 1.0, 2.0, 3.0
    LA, LB, Hb = 10.0, 20.0, 2.0
    e = 1e-5
    mesh = fourdp.strip_mesh(LA + LB, [("bar", Hb)], nodes=(13, 3), element="quad9")
    model = fourdp.Model(mesh, plane="strain")
    seg_a = mesh.elements_in_box([0.0, 0.0], [LA, Hb])
    seg_b = mesh.elements_in_box([LA, 0.0], [LA + LB, Hb])
    assert seg_a.size + seg_b.size == mesh.n_elements and seg_a.size > 0
    model.set_subregion(seg_a, StepStrain("A", [e, 0.0, 0.0], E=E, nu=0.0, viscosity=c))
    model.set_subregion(seg_b, fourdp.Material("B", E=EB, nu=0.0))
    model.fix("left", [0])
    model.fix("right", [0])
    model.fix("left_bottom", [1])
    k = EB * LA / LB
    tau_p = c / (E + k)
    eps_inf_lin = E * e / (E + k)
    times = np.concatenate([np.linspace(0.0, 6 * tau_p, 241), [10 * tau_p, 20 * tau_p]])
    result = model.simulate(times, fourdp.SolverOptions(rtol=1e-6, atol=1e-12))
    interface = mesh.nodes_in_box([LA, -1.0], [LA, Hb + 1.0])
    ux = result.positions[:, interface, 0] - mesh.X[interface, 0]
    assert np.ptp(ux[-1]) < 1e-9 * e * LA
    eps_a = ux.mean(axis=1) / LA

    def end_state(ea):
        eb = -LA * ea / LB
        g = lambda s: s + 0.5 * s * s
        return (1 + ea) * E * (g(ea) - g(e)) - (1 + eb) * EB * g(eb)

    eps_inf = brentq(end_state, 0.0, e, xtol=1e-20)
    assert abs(eps_inf / eps_inf_lin - 1) < 1e-4       # linear theory is O(e) off
    tau_fit, n = _log_fit_tau(times[:-2], eps_a[:-2] - eps_inf)
    print(f"KV series: tau' fit {tau_fit:.6f} ref {tau_p:.6f} rel {tau_fit / tau_p - 1:+.2e}; "
          f"eps_inf {eps_a[-1]:.9e} (t = 20 tau') ref {eps_inf:.9e}; eps_A(first frame) "
          f"{eps_a[1]:.4e} vs e = {e:g}")
    assert n > 50
    assert abs(tau_fit / tau_p - 1.0) < 0.01
    # the end value (e^(−20) of the transient is left at 20τ')
    assert abs(eps_a[-1] / eps_inf - 1) < 1e-6
    gap0 = e - eps_inf
    # the first frame (t = τ'/40) sits on the analytic curve: started at e, not at 0
    expect1 = eps_inf + gap0 * np.exp(-times[1] / tau_p)
    assert abs(eps_a[1] / expect1 - 1) < 0.01
