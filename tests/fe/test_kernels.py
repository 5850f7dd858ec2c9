"""Every fast kernel against a slow, obviously correct NumPy reference.

The references below are written straight from the formulas (einsum over named indices,
``np.add.at`` for scattering) and share no code with :mod:`fourdp.fe.kernels`. The data
are small random arrays: the kernels are pure algebra on ``dNdX`` and ``wdet``, so random
gradients exercise every index without needing a mesh.

``make test`` runs this file a second time with ``NUMBA_DISABLE_JIT=1``, so the sizes are
kept tiny (a few elements).
"""

from __future__ import annotations

import numpy as np
import pytest

from fourdp.fe import kernels
from fourdp.fe.constitutive import kelvin_voigt_stress, lame
from fourdp.fe.elements import FAMILIES, reference_geometry

# (dim, nodes per element, quadrature points): quad4, quad9, tri3, hex8 shapes
CASES = [(2, 4, 4), (2, 9, 9), (2, 3, 1), (3, 8, 8)]
IDS = [f"dim{d}-nen{n}" for d, n, _ in CASES]
NEL = 3


# --- naive references ----------------------------------------------------------------------

def naive_deformation(u, conn, dNdX):
    """F = I + Σ_a u_a ⊗ ∇N_a,  E = ½(FᵀF − I)."""
    dim = u.shape[1]
    I = np.eye(dim)
    ue = u[conn]                                              # (nel, nen, dim)
    F = I + np.einsum("eai,eqaJ->eqiJ", ue, dNdX)
    E = 0.5 * (np.einsum("eqkI,eqkJ->eqIJ", F, F) - I)
    return F, E


def naive_strain_rate(v, conn, dNdX, F):
    """Ė = ½(FᵀḞ + ḞᵀF),  Ḟ = Σ_a v_a ⊗ ∇N_a."""
    Fdot = np.einsum("eai,eqaJ->eqiJ", v[conn], dNdX)
    FtFd = np.einsum("eqkI,eqkJ->eqIJ", F, Fdot)
    return 0.5 * (FtFd + np.swapaxes(FtFd, -1, -2))


def naive_element_forces(F, S, dNdX, wdet):
    """f_a = Σ_q w F S ∇N_a per element (nel, nen, dim)."""
    return np.einsum("eq,eqiK,eqKJ,eqaJ->eai", wdet, F, S, dNdX)


def naive_internal_force(F, S, conn, dNdX, wdet, n_nodes):
    fe = naive_element_forces(F, S, dNdX, wdet)
    f = np.zeros((n_nodes, F.shape[-1]))
    np.add.at(f, conn, fe)
    return f


def svk_stress(E, lam, mu):
    """S = λ tr(E) I + 2μE, λ and μ per element."""
    dim = E.shape[-1]
    tr = np.trace(E, axis1=-2, axis2=-1)
    return (lam[:, None, None, None] * tr[..., None, None] * np.eye(dim)
            + 2.0 * mu[:, None, None, None] * E)


def naive_tangent(F, S, dNdX, wdet, lam, mu):
    """K_{aibk} = Σ_q w[(F_iI ∇N_aJ) C_IJKL (F_kK ∇N_bL) + δ_ik ∇N_a·S·∇N_b],
    C_IJKL = λ δ_IJ δ_KL + μ(δ_IK δ_JL + δ_IL δ_JK), node-major dof order."""
    nel, nq, nen, dim = dNdX.shape
    d = np.eye(dim)
    K = np.zeros((nel, nen, dim, nen, dim))
    for e in range(nel):
        C = (lam[e] * np.einsum("IJ,KL->IJKL", d, d)
             + mu[e] * (np.einsum("IK,JL->IJKL", d, d) + np.einsum("IL,JK->IJKL", d, d)))
        for q in range(nq):
            Fq, g, w = F[e, q], dNdX[e, q], wdet[e, q]
            mat = np.einsum("iI,aJ,IJKL,kK,bL->aibk", Fq, g, C, Fq, g)
            geo = np.einsum("aJ,JL,bL->ab", g, S[e, q], g)
            K[e] += w * (mat + np.einsum("ab,ik->aibk", geo, d))
    return K.reshape(nel, nen * dim, nen * dim)


# --- random data -------------------------------------------------------------------------

def random_case(rng, dim, nen, nq, nel=NEL):
    nn = nen + 4                                  # fewer nodes than slots: shared nodes
    conn = np.array([rng.permutation(nn)[:nen] for _ in range(nel)], dtype=np.int64)
    dNdX = rng.standard_normal((nel, nq, nen, dim))
    wdet = rng.uniform(0.5, 2.0, (nel, nq))
    u = 0.2 * rng.standard_normal((nn, dim))
    v = rng.standard_normal((nn, dim))
    return conn, dNdX, wdet, u, v


def random_symmetric(rng, shape):
    A = rng.standard_normal(shape)
    return 0.5 * (A + np.swapaxes(A, -1, -2))


def random_F(rng, nel, nq, dim):
    return np.eye(dim) + 0.3 * rng.standard_normal((nel, nq, dim, dim))


@pytest.fixture
def rng():
    return np.random.default_rng(20240611)


# --- deformation -------------------------------------------------------------------------

@pytest.mark.parametrize("dim,nen,nq", CASES, ids=IDS)
def test_deformation_matches_reference(rng, dim, nen, nq):
    conn, dNdX, _, u, _ = random_case(rng, dim, nen, nq)
    F = np.full((NEL, nq, dim, dim), np.nan)      # the kernel must overwrite everything
    E = np.full_like(F, np.nan)
    kernels.deformation(u, conn, dNdX, F, E)
    F_ref, E_ref = naive_deformation(u, conn, dNdX)
    np.testing.assert_allclose(F, F_ref, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(E, E_ref, rtol=1e-13, atol=1e-13)


@pytest.mark.parametrize("name", sorted(FAMILIES))
def test_deformation_of_affine_field_is_exact_on_real_elements(rng, name):
    """u = H X on a distorted mesh element: F = I + H at every quadrature point."""
    fam = FAMILIES[name]
    dim = fam.dim
    X = fam.ref_nodes @ (np.eye(dim) + 0.1 * rng.standard_normal((dim, dim))).T
    X = X + 0.02 * rng.standard_normal(X.shape) * (fam.order > 1)   # curved sides
    conn = np.arange(fam.nodes_per_element, dtype=np.int64)[None]
    g = reference_geometry(fam, X, conn)
    H = 0.3 * rng.standard_normal((dim, dim))
    u = X @ H.T
    nq = g.dNdX.shape[1]
    F, E = np.empty((1, nq, dim, dim)), np.empty((1, nq, dim, dim))
    kernels.deformation(u, conn, g.dNdX, F, E)
    Fx = np.eye(dim) + H
    np.testing.assert_allclose(F, np.broadcast_to(Fx, F.shape), atol=1e-12)
    np.testing.assert_allclose(E, np.broadcast_to(0.5 * (Fx.T @ Fx - np.eye(dim)), E.shape),
                               atol=1e-12)


def test_deformation_rigid_rotation_has_zero_strain():
    c, s = np.cos(0.7), np.sin(0.7)
    R = np.array([[c, -s], [s, c]])
    fam = FAMILIES["quad9"]
    X = fam.ref_nodes * [3.0, 1.0]
    conn = np.arange(9, dtype=np.int64)[None]
    g = reference_geometry(fam, X, conn)
    u = X @ R.T - X
    F, E = np.empty((1, 9, 2, 2)), np.empty((1, 9, 2, 2))
    kernels.deformation(u, conn, g.dNdX, F, E)
    np.testing.assert_allclose(F, np.broadcast_to(R, F.shape), atol=1e-12)
    np.testing.assert_allclose(E, 0.0, atol=1e-12)


# --- green_strain_rate -------------------------------------------------------------------

@pytest.mark.parametrize("dim,nen,nq", CASES, ids=IDS)
def test_green_strain_rate_matches_reference(rng, dim, nen, nq):
    conn, dNdX, _, u, v = random_case(rng, dim, nen, nq)
    F, _ = naive_deformation(u, conn, dNdX)
    Edot = np.full_like(F, np.nan)
    kernels.green_strain_rate(v, conn, dNdX, F, Edot)
    np.testing.assert_allclose(Edot, naive_strain_rate(v, conn, dNdX, F),
                               rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(Edot, np.swapaxes(Edot, -1, -2), atol=1e-14)


@pytest.mark.parametrize("dim,nen,nq", CASES, ids=IDS)
def test_green_strain_rate_is_time_derivative_of_strain(rng, dim, nen, nq):
    """Ė(u, v) = d/dt E(u + t v) at t = 0, by a central difference."""
    conn, dNdX, _, u, v = random_case(rng, dim, nen, nq)
    F, _ = naive_deformation(u, conn, dNdX)
    Edot = np.empty_like(F)
    kernels.green_strain_rate(v, conn, dNdX, F, Edot)
    h = 1e-6
    Ep = naive_deformation(u + h * v, conn, dNdX)[1]
    Em = naive_deformation(u - h * v, conn, dNdX)[1]
    np.testing.assert_allclose(Edot, (Ep - Em) / (2 * h), rtol=1e-6, atol=1e-7)


# --- internal_force ----------------------------------------------------------------------

@pytest.mark.parametrize("dim,nen,nq", CASES, ids=IDS)
def test_internal_force_matches_reference(rng, dim, nen, nq):
    conn, dNdX, wdet, _, _ = random_case(rng, dim, nen, nq)
    nn = int(conn.max()) + 1
    F = random_F(rng, NEL, nq, dim)
    S = random_symmetric(rng, (NEL, nq, dim, dim))
    f = np.zeros((nn, dim))
    kernels.internal_force(F, S, conn, dNdX, wdet, f)
    np.testing.assert_allclose(f, naive_internal_force(F, S, conn, dNdX, wdet, nn),
                               rtol=1e-12, atol=1e-12)


def test_internal_force_of_shared_node_is_the_sum_of_both_elements(rng):
    """Two elements sharing node 0: its force is the sum of both element contributions."""
    dim, nen, nq = 2, 4, 4
    conn = np.array([[0, 1, 2, 3], [4, 0, 5, 6]], dtype=np.int64)
    dNdX = rng.standard_normal((2, nq, nen, dim))
    wdet = rng.uniform(0.5, 2.0, (2, nq))
    F = random_F(rng, 2, nq, dim)
    S = random_symmetric(rng, (2, nq, dim, dim))
    f = np.zeros((7, dim))
    kernels.internal_force(F, S, conn, dNdX, wdet, f)
    fe = naive_element_forces(F, S, dNdX, wdet)
    np.testing.assert_allclose(f[0], fe[0, 0] + fe[1, 1], rtol=1e-12)
    np.testing.assert_allclose(f[4], fe[1, 0], rtol=1e-12)


# --- tangent_blocks ----------------------------------------------------------------------

@pytest.mark.parametrize("dim,nen,nq", CASES, ids=IDS)
def test_tangent_matches_index_formula_with_arbitrary_stress(rng, dim, nen, nq):
    """The kernel takes S and (λ, μ) separately: with an arbitrary symmetric S (not the
    SVK stress of F) it must still be the index formula term by term."""
    _, dNdX, wdet, _, _ = random_case(rng, dim, nen, nq)
    F = random_F(rng, NEL, nq, dim)
    S = random_symmetric(rng, (NEL, nq, dim, dim))
    lam = rng.uniform(0.5, 3.0, NEL)
    mu = rng.uniform(0.2, 1.0, NEL)
    Ke = np.full((NEL, nen * dim, nen * dim), np.nan)    # must be zeroed by the kernel
    kernels.tangent_blocks(F, S, dNdX, wdet, lam, mu, Ke)
    K_ref = naive_tangent(F, S, dNdX, wdet, lam, mu)
    np.testing.assert_allclose(Ke, K_ref, rtol=1e-12, atol=1e-12 * np.abs(K_ref).max())


@pytest.mark.parametrize("dim,nen,nq", CASES, ids=IDS)
def test_tangent_material_and_geometric_parts_separately(rng, dim, nen, nq):
    """S = 0 leaves the material part only; λ = μ = 0 the geometric part only."""
    _, dNdX, wdet, _, _ = random_case(rng, dim, nen, nq)
    F = random_F(rng, NEL, nq, dim)
    S = random_symmetric(rng, (NEL, nq, dim, dim))
    lam = rng.uniform(0.5, 3.0, NEL)
    mu = rng.uniform(0.2, 1.0, NEL)
    zeros = np.zeros(NEL)
    Ke = np.empty((NEL, nen * dim, nen * dim))
    kernels.tangent_blocks(F, np.zeros_like(S), dNdX, wdet, lam, mu, Ke)
    np.testing.assert_allclose(Ke, naive_tangent(F, 0 * S, dNdX, wdet, lam, mu),
                               rtol=1e-12, atol=1e-12)
    kernels.tangent_blocks(F, S, dNdX, wdet, zeros, zeros, Ke)
    np.testing.assert_allclose(Ke, naive_tangent(F, S, dNdX, wdet, zeros, zeros),
                               rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("dim,nen,nq", CASES, ids=IDS)
def test_tangent_is_derivative_of_internal_force_for_svk(rng, dim, nen, nq):
    """Finite differences of the naive element force with S = λ tr(E) I + 2μE."""
    conn, dNdX, wdet, u, _ = random_case(rng, dim, nen, nq)
    lam = rng.uniform(0.5, 3.0, NEL)
    mu = rng.uniform(0.2, 1.0, NEL)

    def element_forces(ue):                        # ue (nel, nen, dim) → (nel, nen·dim)
        F = np.eye(dim) + np.einsum("eai,eqaJ->eqiJ", ue, dNdX)
        E = 0.5 * (np.einsum("eqkI,eqkJ->eqIJ", F, F) - np.eye(dim))
        return naive_element_forces(F, svk_stress(E, lam, mu), dNdX, wdet).reshape(NEL, -1)

    ue = u[conn]
    F, E = naive_deformation(u, conn, dNdX)
    Ke = np.empty((NEL, nen * dim, nen * dim))
    kernels.tangent_blocks(F, svk_stress(E, lam, mu), dNdX, wdet, lam, mu, Ke)

    h = 1e-6
    K_fd = np.zeros_like(Ke)
    for a in range(nen):
        for i in range(dim):
            d = np.zeros_like(ue)
            d[:, a, i] = h
            K_fd[:, :, a * dim + i] = (element_forces(ue + d) - element_forces(ue - d)) / (2 * h)
    scale = np.abs(K_fd).max()
    np.testing.assert_allclose(Ke, K_fd, rtol=0, atol=1e-6 * scale)
    np.testing.assert_allclose(Ke, np.swapaxes(Ke, 1, 2), rtol=0, atol=1e-12 * scale)


# --- scatter_add -------------------------------------------------------------------------

@pytest.mark.parametrize("shape", [(7,), (3, 4, 4), (2, 6, 6)])
def test_scatter_add_matches_np_add_at_and_skips_minus_one(rng, shape):
    values = rng.standard_normal(shape)
    n_out = 5
    index = rng.integers(-1, n_out, values.size).astype(np.int64)
    index[:2] = -1                                 # make sure some are skipped
    index[2:4] = 3                                 # and some collide
    start = rng.standard_normal(n_out)             # it accumulates onto what is there
    out = start.copy()
    kernels.scatter_add(values, index, out)
    ref = start.copy()
    keep = index >= 0
    np.add.at(ref, index[keep], values.ravel()[keep])
    np.testing.assert_allclose(out, ref, rtol=1e-14, atol=1e-14)


def test_scatter_add_all_skipped_leaves_out_unchanged():
    out = np.ones(3)
    kernels.scatter_add(np.arange(4.0), np.full(4, -1, np.int64), out)
    np.testing.assert_array_equal(out, 1.0)


# --- csc_pattern, csc_positions -------------------------------------------------------------

def naive_pattern(edofs, n, extra_rows, extra_cols):
    """Every (row, col) pair as a column-major key, made unique and sorted by np.unique."""
    m = edofs.shape[1]
    rows = np.concatenate([np.repeat(edofs, m, axis=1).ravel(), extra_rows])
    cols = np.concatenate([np.tile(edofs, (1, m)).ravel(), extra_cols])
    keep = (rows >= 0) & (cols >= 0)
    keys, inverse = np.unique(cols[keep] * n + rows[keep], return_inverse=True)
    indptr = np.searchsorted(keys // n, np.arange(n + 1))
    index = np.full(rows.size, -1)
    index[keep] = inverse
    n_el = edofs.size * m
    return indptr, keys % n, index[:n_el], index[n_el:]


@pytest.mark.parametrize("nel,m,n", [(1, 3, 4), (6, 4, 15), (9, 6, 30)])
def test_csc_pattern_matches_unique_keys(rng, nel, m, n):
    """Random element dofs with eliminated ones (−1), repeated elements and extra pairs
    (a constraint border); also a dof no element touches."""
    edofs = np.stack([rng.choice(n - 1, m, replace=False) for _ in range(nel)])
    edofs[rng.random(edofs.shape) < 0.2] = -1
    edofs[-1] = edofs[0]                                     # a repeated element
    extra_rows = rng.integers(0, n, 5)
    extra_cols = rng.integers(0, n, 5)
    extra_cols[0] = n - 1                                    # the untouched dof's column
    element_index = np.empty(edofs.size * m, np.int64)
    extra_index = np.empty(5, np.int64)
    indptr, indices = kernels.csc_pattern(edofs, n, extra_rows, extra_cols, element_index,
                                          extra_index)
    ref = naive_pattern(edofs, n, extra_rows, extra_cols)
    np.testing.assert_array_equal(indptr, ref[0])
    np.testing.assert_array_equal(indices, ref[1])
    np.testing.assert_array_equal(element_index, ref[2])
    np.testing.assert_array_equal(extra_index, ref[3])


def test_csc_positions_finds_every_entry_and_rejects_others(rng):
    n = 6
    dense = rng.random((n, n)) < 0.4
    cols, rows = np.nonzero(dense.T)                          # column-major: CSC order
    indptr = np.searchsorted(cols, np.arange(n + 1))
    pos = kernels.csc_positions(rows, cols, indptr, rows)
    np.testing.assert_array_equal(pos, np.arange(rows.size))
    absent_c, absent_r = np.nonzero(~dense.T)
    assert np.all(kernels.csc_positions(absent_r, absent_c, indptr, rows) == -1)


# --- constitutive: Kelvin–Voigt SVK and Lamé ----------------------------------------------

def hand_kelvin_voigt(eve, rate, lam, mu, tau, zz=None, zz_rate=None):
    nel, nq, d, _ = eve.shape
    S = np.zeros_like(eve)
    for e in range(nel):
        for q in range(nq):
            tr = sum(eve[e, q, k, k] for k in range(d)) + (zz[e] if zz is not None else 0.0)
            trd = sum(rate[e, q, k, k] for k in range(d)) + (zz_rate[e] if zz is not None else 0.0)
            for i in range(d):
                for j in range(d):
                    delta = 1.0 if i == j else 0.0
                    el = lam[e] * tr * delta + 2 * mu[e] * eve[e, q, i, j]
                    vi = lam[e] * trd * delta + 2 * mu[e] * rate[e, q, i, j]
                    S[e, q, i, j] = el + tau[e] * vi
    return S


# zz is the 2D plane-strain out-of-plane strain: only with dim 2
@pytest.mark.parametrize("dim,with_zz", [(2, False), (2, True), (3, False)])
def test_kelvin_voigt_stress_matches_hand_formula(rng, dim, with_zz):
    nel, nq = 3, 2
    eve = random_symmetric(rng, (nel, nq, dim, dim))
    rate = random_symmetric(rng, (nel, nq, dim, dim))
    lam, mu, tau = rng.uniform(0.1, 2, nel), rng.uniform(0.1, 2, nel), rng.uniform(0, 1, nel)
    zz = rng.standard_normal(nel) if with_zz else None
    zzr = rng.standard_normal(nel) if with_zz else None
    S = kelvin_voigt_stress(eve, rate, lam, mu, tau, zz, zzr)
    np.testing.assert_allclose(S, hand_kelvin_voigt(eve, rate, lam, mu, tau, zz, zzr),
                               rtol=1e-13, atol=1e-14)


def test_kelvin_voigt_without_viscosity_ignores_the_rate(rng):
    eve = random_symmetric(rng, (2, 1, 2, 2))
    lam, mu = np.array([1.0, 2.0]), np.array([0.5, 0.3])
    S0 = kelvin_voigt_stress(eve, np.zeros_like(eve), lam, mu, np.zeros(2))
    S1 = kelvin_voigt_stress(eve, random_symmetric(rng, eve.shape), lam, mu, np.zeros(2))
    np.testing.assert_array_equal(S0, S1)


@pytest.mark.parametrize("E,nu", [(1.0, 0.25), (12.0, 0.3), (0.3, 0.45), (5.0, 0.0)])
def test_lame_hand_formulas(E, nu):
    lam, mu = lame(E, nu)
    assert lam == pytest.approx(E * nu / ((1 + nu) * (1 - 2 * nu)), rel=1e-14)
    assert mu == pytest.approx(E / (2 * (1 + nu)), rel=1e-14)
    lam_ps, mu_ps = lame(E, nu, plane_stress=True)
    assert lam_ps == pytest.approx(2 * lam * mu / (lam + 2 * mu), rel=1e-14, abs=1e-15)
    assert lam_ps == pytest.approx(E * nu / (1 - nu ** 2), rel=1e-13, abs=1e-15)
    assert mu_ps == pytest.approx(mu, rel=1e-14)
    # the plane-stress D11 = E / (1 − ν²)
    assert lam_ps + 2 * mu_ps == pytest.approx(E / (1 - nu ** 2), rel=1e-13)


def test_lame_known_values_and_arrays():
    lam, mu = lame(np.array([1.0, 2.0]), np.array([0.25, 0.25]))
    np.testing.assert_allclose(lam, [0.4, 0.8], rtol=1e-14)
    np.testing.assert_allclose(mu, [0.4, 0.8], rtol=1e-14)
    lam_ps, _ = lame(np.array([1.0, 2.0]), np.array([0.25, 0.25]), plane_stress=True)
    np.testing.assert_allclose(lam_ps, [4 / 15, 8 / 15], rtol=1e-14)


def test_plane_stress_lame_equals_3d_law_with_free_zz(rng):
    """3D SVK with ε_zz chosen so that S_zz = 0 gives the plane-stress in-plane stress."""
    E_, nu_ = np.array([2.0, 7.0]), np.array([0.3, 0.45])
    lam3, mu = lame(E_, nu_)
    lam2, mu2 = lame(E_, nu_, plane_stress=True)
    e = random_symmetric(rng, (2, 3, 2, 2))
    zero = np.zeros_like(e)
    ezz = -lam3 * np.trace(e, axis1=2, axis2=3)[:, 0] / (lam3 + 2 * mu)
    e = e[:, :1]                                   # one point per element: zz is per element
    S3 = kelvin_voigt_stress(e, zero[:, :1], lam3, mu, np.zeros(2), ezz, np.zeros(2))
    S2 = kelvin_voigt_stress(e, zero[:, :1], lam2, mu2, np.zeros(2))
    np.testing.assert_allclose(S3, S2, rtol=1e-12, atol=1e-14)
