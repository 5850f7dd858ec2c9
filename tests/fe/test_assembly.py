"""Sparse assembly against plain COO assembly, and mass / gravity totals.

The reference for a global matrix is ``scipy.sparse.coo_matrix`` summing every entry of
every element block (duplicates add), bordered with ``scipy.sparse.bmat``.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

import fourdp
from fourdp.fe.assembly import Pattern, assemble_matrix, element_dofs
from fourdp.fe.mesh import strip_mesh


def coo_reference(Ke, edofs, n_dofs):
    nel, m = edofs.shape
    rows = np.broadcast_to(edofs[:, :, None], (nel, m, m)).ravel()
    cols = np.broadcast_to(edofs[:, None, :], (nel, m, m)).ravel()
    keep = (rows >= 0) & (cols >= 0)
    return sp.coo_matrix((Ke.ravel()[keep], (rows[keep], cols[keep])),
                         shape=(n_dofs, n_dofs)).toarray()


def bordered(K, A):
    if A is None or A.shape[1] == 0:
        return K
    return sp.bmat([[sp.csr_matrix(K), A], [A.T, None]]).toarray()


@pytest.fixture
def rng():
    return np.random.default_rng(3)


@pytest.fixture(params=["quad4", "quad9", "tri3"])
def mesh(request):
    return strip_mesh(4.0, [("a", 1.0), ("b", 1.0)], nodes=(5, 5), element=request.param)


def random_constraints(rng, n_dofs, n_con):
    """A (n_dofs × n_con): a few single-dof rows and a tie-like two-dof row."""
    rows = rng.choice(n_dofs, n_con + 1, replace=False)
    r = list(rows[:n_con]) + [rows[n_con]]
    c = list(range(n_con)) + [n_con - 1]
    v = list(rng.uniform(0.5, 2.0, n_con)) + [-1.0]
    return sp.csr_matrix((v, (r, c)), shape=(n_dofs, n_con))


def test_element_dofs_node_major():
    conn = np.array([[0, 2, 5]])
    np.testing.assert_array_equal(element_dofs(conn, 2), [[0, 1, 4, 5, 10, 11]])
    np.testing.assert_array_equal(element_dofs(conn, 3), [[0, 1, 2, 6, 7, 8, 15, 16, 17]])


def test_fill_equals_coo_assembly(mesh, rng):
    edofs = element_dofs(mesh.conn, 2)
    m = edofs.shape[1]
    Ke = rng.standard_normal((mesh.n_elements, m, m))
    pat = Pattern(edofs, mesh.n_dofs)
    K = pat.fill(Ke)
    assert isinstance(K, sp.csc_matrix)
    assert K.shape == (mesh.n_dofs, mesh.n_dofs)
    np.testing.assert_allclose(K.toarray(), coo_reference(Ke, edofs, mesh.n_dofs),
                               rtol=1e-13, atol=1e-13)
    K.check_format(full_check=True)
    assert K.has_sorted_indices


def test_fill_again_does_not_accumulate(mesh, rng):
    edofs = element_dofs(mesh.conn, 2)
    m = edofs.shape[1]
    pat = Pattern(edofs, mesh.n_dofs)
    pat.fill(rng.standard_normal((mesh.n_elements, m, m)))
    Ke = rng.standard_normal((mesh.n_elements, m, m))
    np.testing.assert_allclose(pat.fill(Ke).toarray(), coo_reference(Ke, edofs, mesh.n_dofs),
                               rtol=1e-13, atol=1e-13)


def test_fill_with_constraint_border(mesh, rng):
    edofs = element_dofs(mesh.conn, 2)
    m = edofs.shape[1]
    Ke = rng.standard_normal((mesh.n_elements, m, m))
    A = random_constraints(rng, mesh.n_dofs, 4)
    pat = Pattern(edofs, mesh.n_dofs, A)
    assert pat.n_total == mesh.n_dofs + 4
    K = pat.fill(Ke)
    expected = bordered(coo_reference(Ke, edofs, mesh.n_dofs), A)
    np.testing.assert_allclose(K.toarray(), expected, rtol=1e-13, atol=1e-13)
    np.testing.assert_array_equal(K.toarray()[mesh.n_dofs:, mesh.n_dofs:], 0.0)


def test_fill_with_border_from_real_constraints(mesh, rng):
    model = fourdp.Model(mesh)
    model.fix("left_bottom")
    model.prescribe("right_top", 1, fourdp.History.constant(1.0))
    model.tie("left_top", "right_bottom", [0])
    A = model.constraints.matrix(mesh.n_dofs)
    edofs = model.edofs
    m = edofs.shape[1]
    Ke = rng.standard_normal((mesh.n_elements, m, m))
    K = Pattern(edofs, mesh.n_dofs, A).fill(Ke)
    np.testing.assert_allclose(K.toarray(), bordered(coo_reference(Ke, edofs, mesh.n_dofs), A),
                               rtol=1e-13, atol=1e-13)


@pytest.mark.parametrize("with_border", [False, True])
def test_eliminated_dofs_give_the_reduced_slice(mesh, rng, with_border):
    """edofs with −1 for eliminated dofs (renumbered free dofs) = K_full[free][:, free]."""
    edofs = element_dofs(mesh.conn, 2)
    m = edofs.shape[1]
    Ke = rng.standard_normal((mesh.n_elements, m, m))
    eliminated = np.unique(np.concatenate([element_dofs(mesh.node_set("left")[:, None], 2)
                                           .ravel(), [7, 12]]))
    free = np.setdiff1d(np.arange(mesh.n_dofs), eliminated)
    gmap = np.full(mesh.n_dofs, -1)
    gmap[free] = np.arange(free.size)
    reduced = gmap[edofs]
    assert np.any(reduced == -1)
    A = random_constraints(rng, free.size, 3) if with_border else None
    K = Pattern(reduced, free.size, A).fill(Ke)
    full = coo_reference(Ke, edofs, mesh.n_dofs)
    np.testing.assert_allclose(K.toarray(), bordered(full[np.ix_(free, free)], A),
                               rtol=1e-13, atol=1e-13)


def test_map_matrix_places_values_exactly(mesh, rng):
    edofs = element_dofs(mesh.conn, 2)
    m = edofs.shape[1]
    A = random_constraints(rng, mesh.n_dofs, 2)
    pat = Pattern(edofs, mesh.n_dofs, A)
    model = fourdp.Model(mesh)
    model.set_subregion("all", fourdp.Material("m", E=1.0, nu=0.3, density=2.0))
    M = model.mass_matrix()
    pos, vals = pat.map_matrix(M)
    Ke = rng.standard_normal((mesh.n_elements, m, m))
    K = pat.fill(Ke, extra=(pos, vals))
    expected = bordered(coo_reference(Ke, edofs, mesh.n_dofs) + M.toarray(), A)
    np.testing.assert_allclose(K.toarray(), expected, rtol=1e-13, atol=1e-13)
    # only the mass: zero element blocks leave the border and M
    K0 = pat.fill(np.zeros_like(Ke), extra=(pos, 3.0 * vals))
    np.testing.assert_allclose(K0.toarray(), bordered(3.0 * M.toarray(), A), atol=1e-15)


def test_map_matrix_rejects_entries_outside_the_pattern():
    mesh = strip_mesh(4.0, [("a", 1.0)], nodes=(5, 3), element="quad4")
    pat = Pattern(element_dofs(mesh.conn, 2), mesh.n_dofs)
    far = sp.coo_matrix(([1.0], ([0], [mesh.n_dofs - 1])), shape=(mesh.n_dofs, mesh.n_dofs))
    with pytest.raises(ValueError, match="not contained"):
        pat.map_matrix(far)


def test_map_matrix_of_a_matrix_with_duplicate_entries():
    mesh = strip_mesh(4.0, [("a", 1.0)], nodes=(5, 3), element="quad4")
    edofs = element_dofs(mesh.conn, 2)
    pat = Pattern(edofs, mesh.n_dofs)
    n = mesh.n_dofs
    M = sp.coo_matrix(([1.0, 2.0], ([0, 0], [0, 0])), shape=(n, n))   # M[0, 0] = 3
    pos, vals = pat.map_matrix(M)
    K = pat.fill(np.zeros((mesh.n_elements, 8, 8)), extra=(pos, vals))
    assert K[0, 0] == pytest.approx(3.0)


def test_assemble_matrix_sums_shared_entries():
    edofs = np.array([[0, 1], [1, 2]])
    blocks = np.array([[[1.0, 2.0], [3.0, 4.0]], [[10.0, 20.0], [30.0, 40.0]]])
    M = assemble_matrix(blocks, edofs, 3).toarray()
    np.testing.assert_array_equal(M, [[1, 2, 0], [3, 14, 20], [0, 30, 40]])


# --- mass and gravity through the model --------------------------------------------------

RHO = {"a": 1.2e-9, "b": 3.0e-9}


def layered_model(element, width=2.0, nodes=(5, 5), dim3=False):
    if dim3:
        mesh = strip_mesh(6.0, [("a", 1.0), ("b", 3.0)], nodes=(3, 5, 3), element=element,
                          width=width)
        model = fourdp.Model(mesh)
    else:
        mesh = strip_mesh(6.0, [("a", 1.0), ("b", 3.0)], nodes=nodes, element=element)
        model = fourdp.Model(mesh, width=width)
    for name, rho in RHO.items():
        model.set_subregion(name, fourdp.Material(name, E=1.0, nu=0.3, density=rho))
    return model


def expected_mass(width):
    return (RHO["a"] * 1.0 + RHO["b"] * 3.0) * 6.0 * width


CASES = [("quad4", False), ("quad9", False), ("tri3", False), ("hex8", True), ("hex27", True)]


@pytest.mark.parametrize("element,dim3", CASES)
def test_mass_totals(element, dim3):
    model = layered_model(element, dim3=dim3)
    dim = model.mesh.dim
    M = model.mass_matrix()
    assert M.shape == (model.mesh.n_dofs,) * 2
    np.testing.assert_allclose((M - M.T).toarray(), 0.0, atol=1e-12 * abs(M).max())
    assert M.sum() / dim == pytest.approx(expected_mass(2.0), rel=1e-12)
    # mass of each axis separately (no coupling between x and y dofs)
    for i in range(dim):
        assert M[i::dim, i::dim].sum() == pytest.approx(expected_mass(2.0), rel=1e-12)
        for j in range(dim):
            if j != i:
                assert abs(M[i::dim, j::dim]).sum() == 0.0
    ML = model.mass_matrix(lumped=True)
    assert ML.nnz == model.mesh.n_dofs
    assert np.all(ML.diagonal() > 0)
    np.testing.assert_array_equal((ML - sp.diags(ML.diagonal())).toarray(), 0.0)
    assert ML.sum() / dim == pytest.approx(expected_mass(2.0), rel=1e-12)
    np.testing.assert_allclose(ML.diagonal(), np.asarray(M.sum(axis=1)).ravel(), rtol=1e-12)


def test_quad4_element_mass_is_the_textbook_matrix():
    """One a × b bilinear element: M = ρ t (b/6 [[2,1],[1,2]]) ⊗ (a/6 [[2,1],[1,2]])."""
    a, b, t, rho = 3.0, 2.0, 0.5, 4.0
    mesh = strip_mesh(a, [("s", b)], nodes=(2, 2), element="quad4")
    model = fourdp.Model(mesh, width=t)
    model.set_subregion("s", fourdp.Material("s", E=1.0, nu=0.3, density=rho))
    M1 = np.array([[2.0, 1.0], [1.0, 2.0]]) / 6
    Mn = rho * t * np.kron(b * M1, a * M1)              # node order: x fastest
    expected = np.kron(Mn, np.eye(2))                   # node-major dofs
    np.testing.assert_allclose(model.mass_matrix().toarray(), expected, rtol=1e-13)
    np.testing.assert_allclose(model.mass_matrix(lumped=True).diagonal(),
                               np.full(8, rho * a * b * t / 4), rtol=1e-13)


@pytest.mark.parametrize("element,dim3", CASES)
@pytest.mark.parametrize("lumped", [False, True])
def test_gravity_total_force(element, dim3, lumped):
    model = layered_model(element, dim3=dim3)
    dim = model.mesh.dim
    g = np.array([0.0, -9810.0, 0.0][:dim]) + np.array([1.0, 0.0, 2.0][:dim])
    model.add_gravity(g)
    f = model.external_force(0.0, lumped=lumped).reshape(-1, dim)
    np.testing.assert_allclose(f.sum(axis=0), expected_mass(2.0) * g, rtol=1e-12)


def test_nodal_forces_add_up():
    model = layered_model("quad4")
    model.add_nodal_force("right", [0.0, -2.0])
    model.add_nodal_force("right_top", [1.0, 0.0])
    f = model.external_force(0.0).reshape(-1, 2)
    right = model.mesh.node_set("right")
    assert f.sum(axis=0) == pytest.approx([1.0, -2.0 * right.size])
    np.testing.assert_allclose(f[model.mesh.node_set("right_top")[0]], [1.0, -2.0])
    others = np.setdiff1d(np.arange(model.mesh.n_nodes), right)
    np.testing.assert_array_equal(f[others], 0.0)
