"""Objectivity: a rigid rotation superposed on a strained state changes nothing physical.

Reference: frame indifference of the total-Lagrangian formulation. Under x' = R x,
F' = R F, so E' = ½(F'ᵀF' − I) = E exactly, S' = S, the nodal forces ∫ F S ∇N dV rotate
as f' = R f, the stored energy ∫ ½ ε:D:ε dV is unchanged, the tangent transforms as
K' = Q K Qᵀ (Q = diag(R, …, R)), and a rigid spin v = W x (W skew) has Green-strain rate
sym(Fᵀ W F) = 0.
"""

from __future__ import annotations

import numpy as np
import pytest

import fourdp
from fourdp.fe.assembly import assemble_matrix

from ._helpers import RampStrain, bilayer_model, rotation, shape_difference, stored_energy


def _strained_state(element, seed=0):
    model = bilayer_model(0.1, length=12.0, nodes=(7, 5), element=element,
                          gel_viscosity=0.03)
    X = model.mesh.X
    rng = np.random.default_rng(seed)
    # a smooth bending-and-stretching field plus nodal noise: strains of a few %
    u = np.column_stack([0.03 * X[:, 0] - 0.02 * X[:, 0] * (X[:, 1] - 2.0) / 4.0,
                         0.01 * X[:, 0] ** 2 / 12.0 + 0.02 * X[:, 1]])
    u += 0.02 * rng.standard_normal(u.shape)
    return model, u


@pytest.mark.parametrize("theta", [1.0, 3.0, -2.2])
@pytest.mark.parametrize("element", ["quad9", "quad4", "tri3"])
def test_rigid_rotation_leaves_strain_energy_and_stress_unchanged(element, theta):
    model, u = _strained_state(element)
    X = model.mesh.X
    R = rotation(theta)
    x = X + u
    u_rot = (x @ R.T + np.array([3.0, -7.0])) - X      # rotate and translate
    F, E = model.kinematics(u)
    F2, E2 = model.kinematics(u_rot)
    assert np.abs(E).max() > 1e-2                       # genuinely strained
    assert np.abs(E2 - E).max() < 1e-12
    assert np.abs(F2 - np.einsum("ij,eqjk->eqik", R, F)).max() < 1e-12
    st = model.material_state(1.0)
    assert np.abs(st.e4).max() > 0.01                   # with a stimulus eigenstrain
    zero = np.zeros(model.mesh.n_elements)
    S = model.stress(st, E, np.zeros_like(E), zero)
    S2 = model.stress(st, E2, np.zeros_like(E2), zero)
    assert np.abs(S2 - S).max() < 1e-12 * np.abs(S).max()
    f = model.internal_force(F, S).reshape(-1, 2)
    f2 = model.internal_force(F2, S2).reshape(-1, 2)
    assert np.abs(f2 - f @ R.T).max() < 1e-12 * np.abs(f).max()
    W1, W2 = stored_energy(model, E, st), stored_energy(model, E2, st)
    assert W1 > 0
    assert abs(W2 - W1) < 1e-12 * W1
    # the tangent transforms as K' = Q K Qᵀ
    lam, mu = st.lam, st.mu
    K = assemble_matrix(model.tangent_blocks(F, S, lam, mu), model.edofs, model.mesh.n_dofs)
    K2 = assemble_matrix(model.tangent_blocks(F2, S2, lam, mu), model.edofs,
                         model.mesh.n_dofs)
    Q = np.kron(np.eye(model.mesh.n_nodes), R)
    diff = K2.toarray() - Q @ K.toarray() @ Q.T
    assert np.abs(diff).max() < 1e-12 * np.abs(K.toarray()).max()


@pytest.mark.parametrize("element", ["quad9", "tri3"])
def test_rigid_spin_has_zero_strain_rate(element):
    """v = ω e_z × (x − x₀) on a deformed state: the Green-strain rate sym(FᵀḞ) vanishes
    (the rate the paper integrator feeds to the viscous stress); a stretching rate does not."""
    model, u = _strained_state(element)
    x = model.mesh.X + u
    omega = 2.5
    W = np.array([[0.0, -omega], [omega, 0.0]])
    v = (x - np.array([1.0, 2.0])) @ W.T
    F, _ = model.kinematics(u)
    Edot = model.strain_rate(F, v)
    assert np.abs(Edot).max() < 1e-12 * omega * np.abs(F).max() ** 2
    v_stretch = np.column_stack([0.1 * x[:, 0], np.zeros(len(x))])
    assert np.abs(model.strain_rate(F, v_stretch)).max() > 1e-2


def turned_bilayer(angle: float) -> fourdp.Model:
    """The 20 mm TPU/gel bilayer (quad9) meshed turned by ``angle`` (rad), its gel's
    print direction turned with it; no support."""
    mesh = fourdp.strip_mesh(20.0, [("tpu", 1.0), ("gel", 1.0)], nodes=(11, 5),
                             element="quad9")
    model = fourdp.Model(mesh.with_coordinates(mesh.X @ rotation(angle).T))
    model.set_subregion("tpu", fourdp.Material("tpu", E=12.0, nu=0.3))
    model.set_subregion("gel", RampStrain("gel", [0.08, 0.02, 0.0], 1.0, E=0.3, nu=0.45,
                                          viscosity=0.01, orientation_deg=np.degrees(angle)))
    return model


def test_free_strip_printed_in_two_orientations():
    """The same free bilayer meshed along x, and meshed turned by 35° with its gel's print
    direction turned by 35° too, deforms into the same shape (after a rigid fit) under a
    quasi-static stimulus. The support is a hand-made isostatic one (the automatic support
    assumes a strip along x), so it carries no load."""
    theta = np.radians(35.0)
    shapes = []
    for angle in (0.0, theta):
        model = turned_bilayer(angle)
        mesh = model.mesh
        a = int(mesh.node_set("left_bottom")[0])
        b = int(mesh.node_set("right_bottom")[0])
        model.fix([a], [0, 1])
        model.fix([b], [1])                       # AB is not vertical: isostatic
        result = model.simulate([0.0, 1.0], fourdp.SolverOptions(rtol=1e-6, atol=1e-10))
        # reactions of an isostatic support under self-equilibrated loads vanish
        assert np.abs(result.reactions).max() < 1e-8
        shapes.append(result.final)
    X0 = fourdp.strip_mesh(20.0, [("tpu", 1.0), ("gel", 1.0)], nodes=(11, 5),
                           element="quad9").X
    moved = shape_difference(X0, shapes[0])
    assert moved > 0.3                            # it did bend
    diff = shape_difference(shapes[0], shapes[1])
    print(f"orientation: shape difference {diff:.2e} mm (deflection scale {moved:.2f} mm)")
    assert diff < 1e-7


def test_free_strip_automatic_support_is_frame_indifferent():
    """The automatic free-body support must give the same free shape whatever the frame the
    mesh is drawn in: the strip meshed turned by 35° (print direction turned with it) under
    the default quasi-static run matches the strip along x after a rigid fit."""
    theta = np.radians(35.0)
    shapes = []
    for angle in (0.0, theta):
        model = turned_bilayer(angle)
        result = model.simulate([0.0, 1.0], fourdp.SolverOptions(rtol=1e-6, atol=1e-10))
        shapes.append(result.final)
    assert shape_difference(shapes[0], shapes[1]) < 1e-7
