"""Element families: shape functions, quadrature and the reference-to-physical map.

References are closed forms: ∫_{-1}^{1} x^p dx = 2/(p+1) for even p (0 for odd), the
triangle's ∫ξ = 1/6, and the affine map X = A ξ + c, whose gradients are ∇_ξN · A⁻¹.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from fourdp.errors import UserError
from fourdp.fe.elements import FAMILIES, element_family, reference_geometry

NAMES = sorted(FAMILIES)
TENSOR = [n for n in NAMES if not FAMILIES[n].simplex]
NEN = {"quad4": 4, "quad9": 9, "tri3": 3, "hex8": 8, "hex27": 27}
REF_VOLUME = {"quad4": 4.0, "quad9": 4.0, "tri3": 0.5, "hex8": 8.0, "hex27": 8.0}


def random_reference_points(fam, rng, n=7):
    if fam.simplex:
        bary = rng.dirichlet(np.ones(fam.dim + 1), n)
        return bary[:, 1:]
    return rng.uniform(-1.0, 1.0, (n, fam.dim))


@pytest.fixture
def rng():
    return np.random.default_rng(7)


def test_family_table():
    assert set(FAMILIES) == set(NEN)
    for name, fam in FAMILIES.items():
        assert fam.name == name
        assert fam.nodes_per_element == NEN[name]
        assert fam.ref_nodes.shape == (NEN[name], fam.dim)
        assert len(fam.quad_points) == len(fam.quad_weights)
    assert FAMILIES["quad9"].order == 2 and FAMILIES["hex27"].order == 2
    assert FAMILIES["tri3"].simplex and not FAMILIES["quad4"].simplex


def test_unknown_family_lists_choices():
    with pytest.raises(UserError, match="unknown element 'quad8'") as exc:
        element_family("quad8")
    for name in NAMES:
        assert name in str(exc.value)
    assert element_family("hex27") is FAMILIES["hex27"]


# --- shape functions ---------------------------------------------------------------------

@pytest.mark.parametrize("name", NAMES)
def test_partition_of_unity_and_gradient_sum(name, rng):
    fam = FAMILIES[name]
    xi = random_reference_points(fam, rng)
    N = fam.shape(xi)
    dN = fam.shape_gradients(xi)
    assert N.shape == (len(xi), fam.nodes_per_element)
    assert dN.shape == (len(xi), fam.nodes_per_element, fam.dim)
    np.testing.assert_allclose(N.sum(axis=1), 1.0, atol=1e-13)
    np.testing.assert_allclose(dN.sum(axis=1), 0.0, atol=1e-12)


@pytest.mark.parametrize("name", NAMES)
def test_kronecker_delta_at_reference_nodes(name):
    fam = FAMILIES[name]
    N = fam.shape(fam.ref_nodes)
    np.testing.assert_allclose(N, np.eye(fam.nodes_per_element), atol=1e-13)


@pytest.mark.parametrize("name", NAMES)
def test_reference_nodes_lie_on_the_reference_element(name):
    fam = FAMILIES[name]
    ref = fam.ref_nodes
    if fam.simplex:
        np.testing.assert_array_equal(ref, np.vstack([np.zeros(fam.dim), np.eye(fam.dim)]))
    else:
        grid = np.linspace(-1, 1, fam.order + 1)
        assert np.all(np.isin(ref, grid))
        assert len({tuple(r) for r in ref}) == len(ref)       # all distinct
        assert ref[1, 0] > ref[0, 0]                          # first axis fastest


@pytest.mark.parametrize("name", NAMES)
def test_gradients_match_finite_differences(name, rng):
    fam = FAMILIES[name]
    xi = random_reference_points(fam, rng, 3)
    h = 1e-6
    dN = fam.shape_gradients(xi)
    for k in range(fam.dim):
        e = np.zeros(fam.dim)
        e[k] = h
        fd = (fam.shape(xi + e) - fam.shape(xi - e)) / (2 * h)
        np.testing.assert_allclose(dN[:, :, k], fd, atol=1e-8)


@pytest.mark.parametrize("name", NAMES)
def test_interpolation_reproduces_the_complete_polynomial_space(name, rng):
    """Σ_a N_a(ξ) p(ξ_a) = p(ξ) for every monomial with each exponent ≤ order (tensor)
    or total degree ≤ 1 (simplex)."""
    fam = FAMILIES[name]
    xi = random_reference_points(fam, rng)
    N = fam.shape(xi)
    if fam.simplex:
        exps = [e for e in itertools.product(range(2), repeat=fam.dim) if sum(e) <= 1]
    else:
        exps = list(itertools.product(range(fam.order + 1), repeat=fam.dim))
    for e in exps:
        p = lambda x: np.prod(x ** np.array(e), axis=1)  # noqa: E731
        np.testing.assert_allclose(N @ p(fam.ref_nodes), p(xi), atol=1e-12,
                                   err_msg=f"monomial exponents {e}")


# --- quadrature --------------------------------------------------------------------------

def exact_cube_integral(exps):
    return math.prod(0.0 if p % 2 else 2.0 / (p + 1) for p in exps)


@pytest.mark.parametrize("name", TENSOR)
def test_gauss_rule_exact_to_degree_2n_minus_1_per_axis(name):
    fam = FAMILIES[name]
    n = fam.order + 1                                # Gauss points per axis
    assert len(fam.quad_points) == n ** fam.dim
    top = 2 * n - 1                                  # 3 for 2 points, 5 for 3 points
    for exps in itertools.product(range(top + 1), repeat=fam.dim):
        vals = np.prod(fam.quad_points ** np.array(exps), axis=1)
        assert fam.quad_weights @ vals == pytest.approx(exact_cube_integral(exps), abs=1e-13), exps
    # ... and no further: x^(2n) is not integrated exactly (it is an n-point Gauss rule)
    exps = (2 * n,) + (0,) * (fam.dim - 1)
    vals = np.prod(fam.quad_points ** np.array(exps), axis=1)
    assert abs(fam.quad_weights @ vals - exact_cube_integral(exps)) > 1e-3


@pytest.mark.parametrize("name", TENSOR)
def test_mass_integrand_is_integrated_exactly(name):
    """N_a N_b (degree 2·order per axis) is within the rule: compare with a 6-point rule."""
    fam = FAMILIES[name]
    x, w = np.polynomial.legendre.leggauss(6)
    pts = np.array(list(itertools.product(x, repeat=fam.dim)))
    wts = np.array([np.prod(t) for t in itertools.product(w, repeat=fam.dim)])
    Nf = fam.shape(pts)
    Nq = fam.shape(fam.quad_points)
    np.testing.assert_allclose(np.einsum("q,qa,qb->ab", fam.quad_weights, Nq, Nq),
                               np.einsum("q,qa,qb->ab", wts, Nf, Nf), atol=1e-14)


def test_triangle_one_point_rule_is_exact_for_linear():
    fam = FAMILIES["tri3"]
    w, p = fam.quad_weights, fam.quad_points
    assert w.sum() == pytest.approx(0.5)                     # ∫ 1 over the unit triangle
    assert w @ p[:, 0] == pytest.approx(1 / 6)               # ∫ ξ
    assert w @ p[:, 1] == pytest.approx(1 / 6)               # ∫ η
    assert w @ (2 - 3 * p[:, 0] + 5 * p[:, 1]) == pytest.approx(2 * 0.5 - 3 / 6 + 5 / 6)
    assert abs(w @ p[:, 0] ** 2 - 1 / 12) > 1e-3            # not exact for quadratics


@pytest.mark.parametrize("name", NAMES)
def test_weights_sum_to_reference_volume(name):
    fam = FAMILIES[name]
    assert fam.quad_weights.sum() == pytest.approx(REF_VOLUME[name], rel=1e-14)


# --- reference geometry ------------------------------------------------------------------

def affine_element(fam, rng):
    A = np.eye(fam.dim) * 2.0 + 0.4 * rng.standard_normal((fam.dim, fam.dim))
    assert np.linalg.det(A) > 0
    c = rng.standard_normal(fam.dim)
    return fam.ref_nodes @ A.T + c, A


@pytest.mark.parametrize("name", NAMES)
def test_affine_element_gradients_and_volume(name, rng):
    fam = FAMILIES[name]
    X, A = affine_element(fam, rng)
    width = 2.5
    conn = np.arange(fam.nodes_per_element)[None]
    g = reference_geometry(fam, X, conn, width=width)
    nq = len(fam.quad_points)
    assert g.dNdX.shape == (1, nq, fam.nodes_per_element, fam.dim)
    assert g.wdet.shape == (1, nq)
    expected = fam.shape_gradients(fam.quad_points) @ np.linalg.inv(A)
    np.testing.assert_allclose(g.dNdX[0], expected, atol=1e-12)
    volume = abs(np.linalg.det(A)) * REF_VOLUME[name]
    if fam.dim == 2:
        volume *= width                        # 2D: an area times the out-of-plane width
    assert g.wdet.sum() == pytest.approx(volume, rel=1e-12)
    np.testing.assert_allclose(g.wdet[0], fam.quad_weights * np.linalg.det(A) *
                               (width if fam.dim == 2 else 1.0), rtol=1e-12)
    np.testing.assert_allclose(g.N, fam.shape(fam.quad_points))
    if fam.simplex:                        # constant-strain triangle: ∇N constant
        np.testing.assert_allclose(g.dNdX[0], g.dNdX[0, :1].repeat(nq, 0), atol=1e-13)


def test_triangle_gradients_are_the_textbook_constant_ones():
    """Linear triangle (0,0), (2,0), (0,1): ∇N = (−1/2, −1), (1/2, 0), (0, 1)."""
    fam = FAMILIES["tri3"]
    X = np.array([[0.0, 0.0], [2.0, 0.0], [0.0, 1.0]])
    g = reference_geometry(fam, X, np.array([[0, 1, 2]]))
    np.testing.assert_allclose(g.dNdX[0, 0], [[-0.5, -1.0], [0.5, 0.0], [0.0, 1.0]])
    assert g.wdet.sum() == pytest.approx(1.0)


@pytest.mark.parametrize("name", NAMES)
def test_gradients_of_a_linear_field_are_exact_on_distorted_elements(name, rng):
    """Isoparametric elements reproduce ∇(g·X + c) = g even when the map is not affine."""
    fam = FAMILIES[name]
    X, _ = affine_element(fam, rng)
    X = X + 0.05 * rng.standard_normal(X.shape)          # distorted, still valid
    g = reference_geometry(fam, X, np.arange(fam.nodes_per_element)[None])
    grad = rng.standard_normal(fam.dim)
    phi = X @ grad + 0.7
    np.testing.assert_allclose(np.einsum("a,qaj->qj", phi, g.dNdX[0]),
                               np.broadcast_to(grad, (len(fam.quad_points), fam.dim)),
                               atol=1e-11)


@pytest.mark.parametrize("name", NAMES)
def test_several_elements_are_mapped_independently(name, rng):
    fam = FAMILIES[name]
    X1, A1 = affine_element(fam, rng)
    X2, A2 = affine_element(fam, rng)
    X = np.vstack([X1, X2])
    nen = fam.nodes_per_element
    conn = np.array([np.arange(nen, 2 * nen), np.arange(nen)])   # second element first
    g = reference_geometry(fam, X, conn)
    dxi = fam.shape_gradients(fam.quad_points)
    np.testing.assert_allclose(g.dNdX[0], dxi @ np.linalg.inv(A2), atol=1e-12)
    np.testing.assert_allclose(g.dNdX[1], dxi @ np.linalg.inv(A1), atol=1e-12)


@pytest.mark.parametrize("name", NAMES)
def test_inverted_element_is_a_user_error(name, rng):
    fam = FAMILIES[name]
    good, _ = affine_element(fam, rng)
    bad = good.copy()
    bad[:, 0] = -bad[:, 0]                                  # mirror: det J < 0
    X = np.vstack([good, bad])
    nen = fam.nodes_per_element
    conn = np.array([np.arange(nen), np.arange(nen, 2 * nen)])
    with pytest.raises(UserError, match="element 1 is inverted"):
        reference_geometry(fam, X, conn)


@pytest.mark.parametrize("name", NAMES)
def test_degenerate_element_is_a_user_error(name):
    fam = FAMILIES[name]
    X = fam.ref_nodes.copy()
    X[:, -1] = 0.0                                           # flattened: det J = 0
    with pytest.raises(UserError, match="inverted or degenerate"):
        reference_geometry(fam, X, np.arange(fam.nodes_per_element)[None])
