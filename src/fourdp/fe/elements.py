"""Element families: reference nodes, shape functions and quadrature rules.

Everything here is plain NumPy evaluated once per mesh; the numba kernels in
:mod:`fourdp.fe.kernels` only ever see the resulting arrays (shape-function gradients at
quadrature points), so that one kernel serves every element family and dimension.

Families
--------
``quad9`` (default in 2D)
    Biquadratic Lagrange quadrilateral, 3 × 3 Gauss points. Chosen over an enhanced-strain
    Q4 because it does not lock in bending on the 31 × 9 node grid the paper uses (a
    31 × 9 grid is 15 × 4 quad9 elements), its consistent tangent is exact with no static
    condensation, and its tensor-product construction carries over unchanged to 3D
    (``hex27``) and back to the bilinear ``quad4``/``hex8``.
``quad4``
    Bilinear quadrilateral, 2 × 2 Gauss points. Locks in bending; kept to show why the
    default is quadratic.
``tri3``
    The paper's own element: constant-strain triangles, each grid cell split in two along
    the same diagonal, one Gauss point.
``hex8`` / ``hex27``
    Tensor-product bricks for 3D, the same code path as ``quad4`` / ``quad9``.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from ..errors import UserError


@dataclass(frozen=True)
class ElementFamily:
    """Reference data for one element family.

    ``order`` is the number of grid intervals one element spans along each axis of a
    structured grid (1 for linear, 2 for quadratic); ``simplex`` families split each cell.
    """

    name: str
    dim: int
    order: int
    simplex: bool
    ref_nodes: np.ndarray         # (nen, dim) reference coordinates
    quad_points: np.ndarray       # (nq, dim)
    quad_weights: np.ndarray      # (nq,)

    @property
    def nodes_per_element(self) -> int:
        return self.ref_nodes.shape[0]

    def shape(self, xi: np.ndarray) -> np.ndarray:
        """Shape functions N (npts, nen) at reference points xi (npts, dim)."""
        return _shape(self, np.atleast_2d(xi))[0]

    def shape_gradients(self, xi: np.ndarray) -> np.ndarray:
        """Reference gradients dN/dxi (npts, nen, dim)."""
        return _shape(self, np.atleast_2d(xi))[1]


def _lagrange_1d(order: int, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """1D Lagrange polynomials on equally spaced nodes in [-1, 1]: values and derivatives."""
    nodes = np.linspace(-1.0, 1.0, order + 1)
    n = len(nodes)
    val = np.ones((len(x), n))
    der = np.zeros((len(x), n))
    for a in range(n):
        others = [b for b in range(n) if b != a]
        denom = np.prod([nodes[a] - nodes[b] for b in others])
        for b in others:
            val[:, a] *= (x - nodes[b])
        val[:, a] /= denom
        for c in others:
            term = np.ones(len(x))
            for b in others:
                if b != c:
                    term *= (x - nodes[b])
            der[:, a] += term / denom
    return val, der


def _shape(fam: ElementFamily, xi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    if fam.simplex:
        # linear simplex in barycentric form: N = (1 - sum xi, xi_1, ..., xi_d)
        npts = xi.shape[0]
        N = np.column_stack([1.0 - xi.sum(axis=1), xi])
        dN = np.zeros((npts, fam.dim + 1, fam.dim))
        dN[:, 0, :] = -1.0
        for i in range(fam.dim):
            dN[:, i + 1, i] = 1.0
        return N, dN
    vals, ders = zip(*(_lagrange_1d(fam.order, xi[:, k]) for k in range(fam.dim)))
    npts = xi.shape[0]
    nen = fam.nodes_per_element
    N = np.ones((npts, nen))
    dN = np.ones((npts, nen, fam.dim))
    for a, idx in enumerate(_tensor_indices(fam.order, fam.dim)):
        for k in range(fam.dim):
            N[:, a] *= vals[k][:, idx[k]]
            for j in range(fam.dim):
                dN[:, a, j] *= ders[k][:, idx[k]] if j == k else vals[k][:, idx[k]]
    return N, dN


def _tensor_indices(order: int, dim: int) -> list[tuple[int, ...]]:
    """Local node (a, b[, c]) → index a + (p+1) b + (p+1)² c, first axis fastest."""
    return [tuple(reversed(t)) for t in itertools.product(range(order + 1), repeat=dim)]


def _gauss(n: int, dim: int) -> tuple[np.ndarray, np.ndarray]:
    x, w = np.polynomial.legendre.leggauss(n)
    pts = np.array([tuple(reversed(t)) for t in itertools.product(x, repeat=dim)])
    wts = np.array([np.prod(t) for t in itertools.product(w, repeat=dim)])
    return pts, wts


def _tensor_family(name: str, dim: int, order: int) -> ElementFamily:
    ref = np.array([[-1.0 + 2.0 * i / order for i in idx]
                    for idx in _tensor_indices(order, dim)])
    pts, wts = _gauss(order + 1, dim)
    return ElementFamily(name, dim, order, False, ref, pts, wts)


def _simplex_family(name: str, dim: int) -> ElementFamily:
    ref = np.vstack([np.zeros(dim), np.eye(dim)])
    pts = np.full((1, dim), 1.0 / (dim + 1))
    wts = np.array([1.0 / (2.0 if dim == 2 else 6.0)])
    return ElementFamily(name, dim, 1, True, ref, pts, wts)


FAMILIES: dict[str, ElementFamily] = {
    "quad4": _tensor_family("quad4", 2, 1),
    "quad9": _tensor_family("quad9", 2, 2),
    "tri3": _simplex_family("tri3", 2),
    "hex8": _tensor_family("hex8", 3, 1),
    "hex27": _tensor_family("hex27", 3, 2),
}


def element_family(name: str) -> ElementFamily:
    """Look up a family by name; unknown names list the choices."""
    try:
        return FAMILIES[name]
    except KeyError:
        raise UserError(f"unknown element {name!r}; allowed: {', '.join(FAMILIES)}") from None


@dataclass(frozen=True)
class Geometry:
    """What the kernels need of a mesh: gradients and weights at quadrature points.

    ``dNdX`` (nel, nq, nen, dim) are shape-function gradients in the reference
    (as-printed) configuration, ``wdet`` (nel, nq) the quadrature weights times the
    Jacobian determinant times the out-of-plane width in 2D, so that every integral is a
    volume in mm³ and every nodal force is in N.
    """

    dNdX: np.ndarray
    wdet: np.ndarray
    N: np.ndarray                 # (nq, nen) shape functions at quadrature points


def reference_geometry(family: ElementFamily, X: np.ndarray, conn: np.ndarray,
                       width: float = 1.0) -> Geometry:
    """Map reference gradients to physical ones for every element (vectorised)."""
    N = family.shape(family.quad_points)
    dNdxi = family.shape_gradients(family.quad_points)          # (nq, nen, dim)
    Xe = X[conn]                                                 # (nel, nen, dim)
    J = np.einsum("ead,qaj->eqdj", Xe, dNdxi)                    # dX/dxi
    detJ = np.linalg.det(J)
    if np.any(detJ <= 0):
        bad = int(np.argwhere(detJ <= 0)[0, 0])
        raise UserError(f"element {bad} is inverted or degenerate (Jacobian <= 0)")
    Jinv = np.linalg.inv(J)
    dNdX = np.einsum("qaj,eqjd->eqad", dNdxi, Jinv)
    wdet = detJ * family.quad_weights[None, :]
    if family.dim == 2:
        wdet = wdet * width
    return Geometry(np.ascontiguousarray(dNdX), np.ascontiguousarray(wdet), N)
