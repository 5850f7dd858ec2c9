"""3D self-contact (issue 18, item 3): node-to-face against the boundary's triangles.

* The boundary triangles of a hex8 and a hex27 box are its surface: their areas sum to
  its area, and the divergence theorem over them gives its volume (so every normal
  points out).
* The residual is the exact gradient of the penalty energy ½ k Σ g² (central differences
  of the energy), equal and opposite on node and triangle, and the tangent matches
  central differences of the residual.

* A whole run: the Fig. 2(b) bilayer made 80 mm long curls past a closed ring; meshed in
  3D (hex27, u_z = 0) it is the 2D plane-strain strip (with the zz swelling) to round-off
  without contact, and with self-contact it stops at its own surface as the 2D strip does.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp

import fourdp
from fourdp.fe.contact import interpenetration
from fourdp.fe.contact3d import boundary_triangles
from fourdp.modelfile import build_model, read_model_data
from shapes import self_penetrating_curl

STUDIES = Path(__file__).resolve().parents[1] / "studies"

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


def fig2b_80mm(dim, contact, nodes=(21, 5)):
    """studies/fig2b_{forward,contact}.toml made 80 mm long on a 21 × 5 grid (3D: × 3
    along z over 2 mm, every node held in z, the free-body support on every z copy):
    (mesh, final positions, the contact term or None, the result). bench/contact.py
    times it."""
    data = read_model_data(STUDIES / ("fig2b_contact.toml" if contact else "fig2b_forward.toml"))
    data["geometry"]["length"] = 80.0
    data["mesh"]["nodes"] = list(nodes)
    data["model"]["stimulus_zz"] = True             # 3D swells along z too
    if dim == 3:
        data["mesh"]["nodes"] = [*nodes, 3]
        data["mesh"]["element"] = "hex27"
        data["model"]["width"] = 2.0
    spec = build_model(data, STUDIES / "fig2b_contact.toml", fourdp.plugin_manager())
    model = spec.model
    if dim == 3:
        X = model.mesh.X
        support = model.rigid_body_supports().groups
        model.fix(np.arange(model.mesh.n_nodes), [2], "plane strain")
        for group, axes in zip(support[:2], ([0, 1], [0])):
            node = group.dofs[0, 0] // 3
            model.fix(np.flatnonzero(np.all(np.abs(X[:, :2] - X[node, :2]) < 1e-9, axis=1)),
                      axes, group.label)
    res = model.simulate(spec.times, spec.options)
    return model.mesh, res.positions[-1], (model.terms[0] if contact else None), res


def slices(mesh3, x3, mesh2):
    """The 3D positions (x, y) of each z layer in the 2D mesh's node order."""
    X2, X3 = mesh2.X, mesh3.X
    order2 = np.lexsort((X2[:, 1], X2[:, 0]))
    for z in np.unique(X3[:, 2]):
        on = np.flatnonzero(np.abs(X3[:, 2] - z) < 1e-9)
        y = np.empty((mesh2.n_nodes, 2))
        y[order2] = x3[on[np.lexsort((X3[on, 1], X3[on, 0]))], :2]
        yield y


def test_a_3d_strip_curling_into_itself_stops_at_its_surface_as_in_plane_strain():
    """Without contact the 80 mm strip passes 1.6 mm through itself in 2D and 3D alike
    (same nodes to 1e-9 mm: the 3D model with u_z = 0 is plane strain). With
    self-contact (k = 10 N/mm per node) no z layer of the 3D strip penetrates the part
    by more than 0.1% of its 4 mm thickness (measured by the element-inclusion test of
    :func:`interpenetration`, not by the contact search), its total contact force is the
    2D one × the 2 mm width to 3%, and its nodes are within 0.5 mm (1.3% of the ring's
    38 mm) of the 2D ones, up to a translation. Not closer: the ends meet corner to corner, and the 2D strip
    stays in the mirror-symmetric state (both top corners just inside each other, 2 nodes
    in contact) while the 3D one, whose triangles are not mirror-symmetric, settles with
    one end's top edge on the other's end face (measured: 0.43 mm, force +2%)."""
    mesh2, free2, _, _ = fig2b_80mm(2, contact=False)
    mesh3, free3, _, _ = fig2b_80mm(3, contact=False)
    assert interpenetration(mesh2, free2, 6.0) > 1.0         # measured: 1.59 mm
    for y in slices(mesh3, free3, mesh2):
        assert np.abs(y - free2).max() < 1e-9
    _, x2, term2, res2 = fig2b_80mm(2, contact=True)
    _, x3, term3, res3 = fig2b_80mm(3, contact=True)
    for y in slices(mesh3, x3, mesh2):
        assert interpenetration(mesh2, y, 6.0) < 0.001 * 4.0
        shift = (y - x2).mean(axis=0)                # the free ring's position is arbitrary
        assert np.abs(y - x2 - shift).max() < 0.5
    f2 = term2.contact(res2.displacements[-1].ravel())["force"] * 2.0
    c3 = term3.contact(res3.displacements[-1].ravel())
    assert c3["force"] == pytest.approx(f2, rel=0.03)
    assert np.abs(c3["forces"].sum(axis=0)).max() < 1e-10 * c3["force"]
