"""The consistent tangent against central finite differences of the internal force.

Reference: K d = [f(u + h d) − f(u − h d)] / 2h + O(h²). Checked for the elastic internal
force at a stimulus state, and for the BDF residual the implicit integrator solves, in which
the viscous stress uses the rate a0 (E(u) − ε⁴ᴰ) + history, so that ∂S/∂E = (1 + τ a0) D and
the tangent kernel receives (λ(1 + τ a0), μ(1 + τ a0)). Random moderate displacements
(strains of several %, rotations), random directions; quad9, quad4, tri3; plane strain (with
and without the out-of-plane stimulus) and plane stress.
"""

from __future__ import annotations

import numpy as np
import pytest

from fourdp.fe.assembly import Pattern, assemble_matrix

from ._helpers import bilayer_model, rotation

H = 1e-6
TOL = 1e-6


def _state(element, plane, stimulus_zz, seed):
    model = bilayer_model(0.15, length=10.0, nodes=(5, 5), element=element, plane=plane,
                          gel_viscosity=0.05, tpu_viscosity=0.2)
    model.stimulus_zz = stimulus_zz
    rng = np.random.default_rng(seed)
    X = model.mesh.X
    # a finite rotation plus bending plus noise: |∂u/∂X| ~ 0.1–0.5
    u = X @ (rotation(0.4).T - np.eye(2)) + 0.05 * np.column_stack(
        [X[:, 0] * X[:, 1], X[:, 0] ** 2]) / 10.0 + 0.05 * rng.standard_normal(X.shape)
    st = model.material_state(0.6)
    assert np.abs(st.e4).max() > 0.05
    return model, u, st, rng


def _fd_check(model, u, d, force, K):
    fp = force(u + H * d)
    fm = force(u - H * d)
    fd = (fp - fm) / (2 * H)
    Kd = K @ d.ravel()
    err = np.abs(Kd - fd).max() / np.abs(fd).max()
    return err


CASES = [(el, plane, zz) for el in ("quad9", "quad4", "tri3")
         for plane, zz in (("strain", False), ("strain", True), ("stress", False))]


@pytest.mark.parametrize("element, plane, stimulus_zz", CASES)
def test_elastic_tangent(element, plane, stimulus_zz):
    model, u, st, rng = _state(element, plane, stimulus_zz, seed=3)
    nel = model.mesh.n_elements
    zero = np.zeros(nel)

    def force(v):
        F, E = model.kinematics(v)
        return model.internal_force(F, model.stress(st, E, np.zeros_like(E), zero))

    F, E = model.kinematics(u)
    S = model.stress(st, E, np.zeros_like(E), zero)
    Ke = model.tangent_blocks(F, S, st.lam, st.mu)
    K = Pattern(model.edofs, model.mesh.n_dofs).fill(Ke)
    K_coo = assemble_matrix(Ke, model.edofs, model.mesh.n_dofs)
    assert abs(K - K_coo).max() < 1e-12 * abs(K).max()
    assert abs(K - K.T).max() < 1e-12 * abs(K).max()      # hyperelastic: symmetric
    for _ in range(3):
        d = rng.standard_normal(u.shape)
        err = _fd_check(model, u, d, force, K)
        print(f"tangent {element} {plane} zz={stimulus_zz}: FD rel. error {err:.1e}")
        assert err < TOL, f"{element} {plane} zz={stimulus_zz}: rel. error {err:.2e}"


@pytest.mark.parametrize("element, plane, stimulus_zz", CASES)
def test_viscous_bdf_tangent(element, plane, stimulus_zz):
    model, u, st, rng = _state(element, plane, stimulus_zz, seed=5)
    assert np.all(st.tau > 0)
    dt, dt_prev = 0.05, 0.08
    w = dt / dt_prev                                     # variable-step BDF2
    a0 = (1 + 2 * w) / ((1 + w) * dt)
    a1 = -(1 + w) / dt
    a2 = w * w / ((1 + w) * dt)
    # history: two earlier elastic-strain states
    _, E1 = model.kinematics(0.7 * u)
    _, E2 = model.kinematics(0.4 * u)
    h_eve = a1 * (E1 - st.e4[:, None]) + a2 * (E2 - st.e4[:, None])
    zz_rate = a0 * st.zz + (a1 + a2) * st.zz

    def force(v):
        F, E = model.kinematics(v)
        eve = E - st.e4[:, None]
        return model.internal_force(F, model.stress(st, E, a0 * eve + h_eve, zz_rate))

    F, E = model.kinematics(u)
    S = model.stress(st, E, a0 * (E - st.e4[:, None]) + h_eve, zz_rate)
    scale = 1.0 + st.tau * a0
    Ke = model.tangent_blocks(F, S, st.lam * scale, st.mu * scale)
    K = Pattern(model.edofs, model.mesh.n_dofs).fill(Ke)
    for _ in range(3):
        d = rng.standard_normal(u.shape)
        err = _fd_check(model, u, d, force, K)
        print(f"tangent {element} {plane} zz={stimulus_zz}: FD rel. error {err:.1e}")
        assert err < TOL, f"{element} {plane} zz={stimulus_zz}: rel. error {err:.2e}"
    # the viscous scaling matters here: without it the tangent is clearly wrong
    K_el = Pattern(model.edofs, model.mesh.n_dofs).fill(
        model.tangent_blocks(F, S, st.lam, st.mu))
    assert _fd_check(model, u, d, force, K_el) > 1e-2
