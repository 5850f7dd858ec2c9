"""Markers as material points of the model: the inverse isoparametric map.

A marker is identified by its reference (as-printed) coordinates X, never by its first
tracked position — a strip may already sag under its own weight before the stimulus. Each
marker is located in the element that contains X by solving X(ξ) = Σ_a N_a(ξ) X_a for the
element coordinates ξ (Newton; one step on the affine elements of a structured grid), and
its simulated position at any time is the same interpolation of the nodal positions,
x(ξ, t) = Σ_a N_a(ξ) x_a(t). A field that the element reproduces (affine for every family,
biquadratic for quad9) is therefore interpolated exactly:

>>> import numpy as np, fourdp
>>> from fourdp.diagnose import map_markers
>>> mesh = fourdp.strip_mesh(10.0, [("a", 1.0)], nodes=(5, 3))
>>> m = map_markers(mesh, np.array([[2.5, 0.5], [10.0, 1.0]]), ["dot", "tip"])
>>> m.positions(2.0 * mesh.X)          # the part stretched twice over: x = 2 X
array([[ 5.,  1.],
       [20.,  2.]])
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import UserError

#: a marker may sit this far outside the part (fraction of the local element size) and
#: still be taken as on its surface — tracked dots sit on the faces, drawn to a tolerance
SURFACE_TOLERANCE = 0.01


@dataclass
class MarkerMap:
    """Where each marker sits: element, element coordinates ξ, shape functions there."""

    element: np.ndarray        # (nm,)
    xi: np.ndarray             # (nm, dim)
    nodes: np.ndarray          # (nm, nen) node indices of the element
    N: np.ndarray              # (nm, nen) shape functions at ξ
    dN: np.ndarray             # (nm, nen, dim) reference gradients dN/dξ at ξ

    def positions(self, nodal: np.ndarray) -> np.ndarray:
        """Marker positions (…, nm, dim) from nodal positions (…, nn, dim)."""
        return np.einsum("ma,...mad->...md", self.N, nodal[..., self.nodes, :])

    def tangents(self, nodal: np.ndarray, X: np.ndarray) -> np.ndarray:
        """Unit vectors (…, nm, dim) along the deformed material x-axis at each marker:
        F e_x with F = ∂x/∂X, the local direction of the strip."""
        Xe = X[self.nodes]                                          # (nm, nen, dim)
        J = np.einsum("mad,maj->mdj", Xe, self.dN)                  # ∂X/∂ξ
        dNdX = np.einsum("maj,mjd->mad", self.dN, np.linalg.inv(J))
        F = np.einsum("...mai,mad->...mid", nodal[..., self.nodes, :], dNdX)
        t = F[..., :, 0]
        return t / np.linalg.norm(t, axis=-1, keepdims=True)


def map_markers(mesh, X: np.ndarray, names=None, source: str | None = None) -> MarkerMap:
    """Locate markers with reference coordinates ``X`` (nm, dim) in ``mesh``.

    A marker outside the part (beyond :data:`SURFACE_TOLERANCE` of an element) is a
    :class:`UserError` naming the marker, its coordinates and the part's extent.
    """
    X = np.asarray(X, float)
    fam = mesh.family
    nm, dim = X.shape
    if dim != mesh.dim:
        raise UserError(f"the recording is {dim}D but the model is {mesh.dim}D",
                        file=source)
    names = list(names) if names is not None else [f"marker {i + 1}" for i in range(nm)]
    Xe = mesh.X[mesh.conn]                                 # (nel, nen, dim)
    lo, hi = Xe.min(axis=1), Xe.max(axis=1)
    size = np.max(hi - lo, axis=1)
    element = np.empty(nm, np.int64)
    xi_all = np.empty((nm, dim))
    for m in range(nm):
        pad = SURFACE_TOLERANCE * size + 1e-12
        near = np.flatnonzero(np.all((X[m] >= lo - pad[:, None]) & (X[m] <= hi + pad[:, None]),
                                     axis=1))
        best = None
        for e in near:
            xi = _invert(fam, Xe[e], X[m])
            if xi is None:
                continue
            out = _outside(fam, xi)
            if best is None or out < best[0]:
                best = (out, e, xi)
            if out == 0.0:
                break
        if best is None or best[0] > 2 * SURFACE_TOLERANCE:
            extent = ", ".join(f"{'XYZ'[i]} in [{mesh.X[:, i].min():g}, {mesh.X[:, i].max():g}]"
                               for i in range(dim))
            raise UserError(f"marker {names[m]!r} at ({', '.join(f'{v:g}' for v in X[m])}) "
                            f"mm is outside the part ({extent} mm): X, Y are the as-printed "
                            "coordinates in the model's frame", file=source, field="X")
        element[m] = best[1]
        xi_all[m] = _clip(fam, best[2])
    N = fam.shape(xi_all)
    dN = fam.shape_gradients(xi_all)
    return MarkerMap(element, xi_all, mesh.conn[element], N, dN)


def _invert(fam, Xe: np.ndarray, x: np.ndarray, iterations: int = 20) -> np.ndarray | None:
    """ξ with Σ N_a(ξ) X_a = x (Newton from the element centre), or None."""
    dim = Xe.shape[1]
    xi = np.full(dim, 1.0 / (dim + 1)) if fam.simplex else np.zeros(dim)
    scale = np.ptp(Xe, axis=0).max()
    for _ in range(iterations):
        N = fam.shape(xi[None])[0]
        dN = fam.shape_gradients(xi[None])[0]
        r = N @ Xe - x
        if np.linalg.norm(r) <= 1e-12 * scale:
            return xi
        J = Xe.T @ dN
        try:
            step = np.linalg.solve(J, r)
        except np.linalg.LinAlgError:
            return None
        xi = xi - step
        if np.any(np.abs(xi) > 10.0):
            return None
    return xi if np.linalg.norm(fam.shape(xi[None])[0] @ Xe - x) <= 1e-8 * scale else None


def _outside(fam, xi: np.ndarray) -> float:
    """How far ξ lies outside the reference element (0 inside), in reference units
    normalised to the element size (the reference square spans 2, the simplex 1)."""
    if fam.simplex:
        bary = np.concatenate([[1.0 - xi.sum()], xi])
        return float(max(0.0, -bary.min()))
    return float(max(0.0, (np.abs(xi).max() - 1.0) / 2.0))


def _clip(fam, xi: np.ndarray) -> np.ndarray:
    """Project a point just outside (within the surface tolerance) onto the element."""
    if fam.simplex:
        xi = np.maximum(xi, 0.0)
        s = xi.sum()
        return xi / s if s > 1.0 else xi
    return np.clip(xi, -1.0, 1.0)
