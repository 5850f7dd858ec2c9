"""Patch test on distorted meshes: an affine displacement u = H X imposed on the boundary
must be reproduced exactly at every interior node.

Reference: the patch test of Irons & Razzaque (1972) — any conforming element that
represents the affine fields exactly and integrates the internal force of a constant stress
state exactly passes it on any (non-inverted) mesh. Under u = H X the deformation gradient
F = I + H is constant, so the Green strain and the St. Venant–Kirchhoff stress are constant
and the interior nodal forces cancel identically — also at finite H (the total-Lagrangian
patch test holds beyond linear theory).
"""

from __future__ import annotations

import numpy as np
import pytest

import fourdp
from fourdp import History

ELEMENTS = {"quad4": (7, 6), "tri3": (7, 6), "quad9": (9, 7)}

H_CASES = {
    "small": np.array([[1.0e-3, -0.7e-3], [0.4e-3, -1.2e-3]]),
    # finite: stretches, shears and a rotation of ~0.3 rad, det(I + H) > 0
    "finite": np.array([[0.15, -0.30], [0.25, -0.10]]),
}


def distorted_mesh(element, seed=1):
    """A 10 × 6 mm block whose interior nodes are moved randomly.

    quad4/tri3: every interior node moves by up to 0.3 grid spacings. quad9: the interior
    element-corner nodes move, then the edge-mid nodes go back to the middle of their edge
    and the centre nodes to the mean of their four corners, so edges stay straight and each
    element is a distorted (non-parallelogram) quadrilateral.
    """
    nx, ny = ELEMENTS[element]
    mesh = fourdp.strip_mesh(10.0, [("block", 6.0)], nodes=(nx, ny), element=element)
    X = mesh.X.copy().reshape(ny, nx, 2)          # node index = i + nx*j
    hx, hy = 10.0 / (nx - 1), 6.0 / (ny - 1)
    rng = np.random.default_rng(seed)
    step = mesh.family.order
    for j in range(step, ny - 1, step):
        for i in range(step, nx - 1, step):
            X[j, i] += rng.uniform(-0.3, 0.3, 2) * np.array([hx, hy]) * step
    if step == 2:
        for j in range(0, ny, 2):
            for i in range(1, nx, 2):
                X[j, i] = 0.5 * (X[j, i - 1] + X[j, i + 1])
        for j in range(1, ny, 2):
            for i in range(0, nx, 2):
                X[j, i] = 0.5 * (X[j - 1, i] + X[j + 1, i])
        for j in range(1, ny, 2):
            for i in range(1, nx, 2):
                X[j, i] = 0.25 * (X[j - 1, i - 1] + X[j - 1, i + 1] + X[j + 1, i - 1]
                                  + X[j + 1, i + 1])
    moved = mesh.with_coordinates(X.reshape(-1, 2))
    # the distortion is real: interior nodes moved by a sizeable fraction of the spacing
    assert np.abs(moved.X - mesh.X).max() > 0.1 * min(hx, hy)
    return moved


@pytest.mark.parametrize("plane", ["strain", "stress"])
@pytest.mark.parametrize("h_case", list(H_CASES))
@pytest.mark.parametrize("element", list(ELEMENTS))
def test_affine_patch(element, h_case, plane):
    """Interior nodes reproduce u = H X to 1e-10 relative (reference: exactness of the
    affine field, Irons' patch test)."""
    H = H_CASES[h_case]
    mesh = distorted_mesh(element)
    model = fourdp.Model(mesh, plane=plane)
    model.set_subregion("block", fourdp.Material("m", E=2.0, nu=0.3))
    boundary = np.unique(np.concatenate([mesh.node_set(s) for s in
                                         ("left", "right", "bottom", "top")]))
    exact = mesh.X @ H.T
    for n in boundary:
        for axis in range(2):
            model.prescribe([n], axis, History.constant(exact[n, axis]))
    result = model.simulate([0.0, 1.0], fourdp.SolverOptions(rtol=1e-8, atol=1e-12))
    interior = np.setdiff1d(np.arange(mesh.n_nodes), boundary)
    assert interior.size >= 15
    u = result.final - mesh.X
    err = np.abs(u[interior] - exact[interior]).max() / np.abs(exact).max()
    assert err < 1e-10, f"{element} {h_case} {plane}: patch error {err:.2e}"
    # the prescribed boundary values are honoured exactly
    assert np.abs(u[boundary] - exact[boundary]).max() < 1e-12 * np.abs(exact).max()
