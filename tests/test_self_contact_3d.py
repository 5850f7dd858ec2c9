"""3D self-contact (issue 18, item 3): node-to-face against the boundary's triangles.

* The boundary triangles of a hex8 and a hex27 box are its surface: their areas sum to
  its area, and the divergence theorem over them gives its volume (so every normal
  points out).
* The residual is the exact gradient of the penalty energy ½ k Σ g² (central differences
  of the energy), equal and opposite on node and triangle, and the tangent matches
  central differences of the residual.

Not yet verified (issue 18 keeps it open): a whole 3D run of a strip curling into
itself. The Fig. 2(b) strip made 80 mm long, meshed in 3D (hex27, u_z = 0), closes its
ring end face against end face, and Newton there cycles between two pairings of the
same nodes (an end face's triangle and the top face's across their shared edge), so
the steps shrink without end.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

import fourdp
from fourdp.fe.contact3d import boundary_triangles
from shapes import self_penetrating_curl

@pytest.mark.parametrize("element, nodes", [("hex8", (3, 3, 3)), ("hex27", (5, 3, 5))])
def test_the_boundary_triangles_are_the_surface_facing_out(element, nodes):
    mesh = fourdp.strip_mesh(4.0, [("a", 2.0)], nodes=nodes, element=element, width=3.0)
    tri = boundary_triangles(mesh)
    X = mesh.X
    n = np.cross(X[tri[:, 1]] - X[tri[:, 0]], X[tri[:, 2]] - X[tri[:, 0]])
    assert 0.5 * np.linalg.norm(n, axis=1).sum() == pytest.approx(2 * (8 + 12 + 6))
    volume = np.einsum("td,td->t", X[tri].mean(axis=1), n).sum() / 6
    assert volume == pytest.approx(4.0 * 2.0 * 3.0)


def test_the_residual_is_the_energys_gradient_and_the_tangent_its_derivative():
    term, u = self_penetrating_curl(dim=3)
    pair, gap = term.pairs(u)
    assert np.count_nonzero(pair >= 0) >= 6 and gap.min() < -0.05
    R, i, j, v = term.evaluate(u, 0.0)
    assert np.abs(R.reshape(-1, 3).sum(axis=0)).max() < 1e-12 * np.abs(R).max()
    rng = np.random.default_rng(2)
    h = 1e-6
    for _ in range(3):
        d = rng.normal(size=u.size)
        dE = (term.energy(u + h * d, 0.0) - term.energy(u - h * d, 0.0)) / (2 * h)
        assert R @ d == pytest.approx(dE, rel=1e-6)
        K = sp.coo_matrix((v, (i, j)), shape=(u.size,) * 2)
        fd = (term.evaluate(u + h * d, 0.0)[0] - term.evaluate(u - h * d, 0.0)[0]) / (2 * h)
        assert np.allclose(K @ d, fd, rtol=1e-5, atol=1e-6 * np.abs(fd).max())
