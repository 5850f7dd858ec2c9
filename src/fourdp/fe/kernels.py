"""The numba kernels: the only place with ``@njit``.

Each kernel is small and pure: arrays and scalars in, a preallocated array filled. They
are written once for every element family and dimension; the element enters only through
the shape-function gradients ``dNdX`` (nel, nq, nen, dim) and the weights ``wdet``
(nel, nq). Total Lagrangian throughout: F = I + ∂u/∂X, E = ½(FᵀF − I), nodal forces
f = ∫ F S ∇N dV with S the second Piola–Kirchhoff stress.

:mod:`tests.fe.test_kernels` checks every kernel against a slow NumPy reference.

Kernels that write per element (``deformation``, ``green_strain_rate``,
``tangent_blocks``) loop over elements with ``prange``: each element's arithmetic is the
serial one, so the results do not depend on the thread count; a thin wrapper of the same
name gives them all threads only at large sizes (:data:`PARALLEL_WORK`). The scattering kernels
(``internal_force``, ``scatter_add``) stay serial: parallel scattering would race or
change the order of the sums.
"""

from __future__ import annotations

import numba
import numpy as np
from numba import njit, prange

#: element work (elements × quadrature points × nodes per element) from which the
#: per-element kernels use all threads. Below it they run on one: a parallel region costs
#: a few ms when the cores are shared (measured: the 31 × 9 strip ran 6× slower on two
#: busy cores), more than the whole kernel at that size.
PARALLEL_WORK = 200_000


def _threads(dNdX) -> int:
    nel, nq, nen, _ = dNdX.shape
    return numba.config.NUMBA_NUM_THREADS if nel * nq * nen >= PARALLEL_WORK else 1


def _run(kernel, dNdX, *args) -> None:
    """Call a ``prange`` kernel with the thread count its size deserves."""
    n = _threads(dNdX)
    if numba.config.DISABLE_JIT or n == numba.get_num_threads():
        kernel(*args)
        return
    old = numba.get_num_threads()
    numba.set_num_threads(n)
    try:
        kernel(*args)
    finally:
        numba.set_num_threads(old)


def deformation(u, conn, dNdX, F, E):
    """Fill F and the Green strain E (nel, nq, dim, dim) from nodal displacements u (nn, dim)."""
    _run(_deformation, dNdX, u, conn, dNdX, F, E)


def green_strain_rate(v, conn, dNdX, F, Edot):
    """Ė = sym(Fᵀ Ḟ) with Ḟ = ∂v/∂X: the exact rate the explicit integrator needs."""
    _run(_green_strain_rate, dNdX, v, conn, dNdX, F, Edot)


def tangent_blocks(F, S, dNdX, wdet, lam, mu, Ke):
    """Element tangents Ke (nel, nen·dim, nen·dim) of the St. Venant–Kirchhoff law with
    effective Lamé constants lam, mu (nel,); see :func:`_tangent_blocks`."""
    _run(_tangent_blocks, dNdX, F, S, dNdX, wdet, lam, mu, Ke)


@njit(cache=True, parallel=True)
def _deformation(u, conn, dNdX, F, E):
    """Fill F and the Green strain E (nel, nq, dim, dim) from nodal displacements u (nn, dim)."""
    nel, nq, nen, dim = dNdX.shape
    for e in prange(nel):
        for q in range(nq):
            for i in range(dim):
                for J in range(dim):
                    F[e, q, i, J] = 1.0 if i == J else 0.0
            for a in range(nen):
                n = conn[e, a]
                for i in range(dim):
                    ui = u[n, i]
                    for J in range(dim):
                        F[e, q, i, J] += ui * dNdX[e, q, a, J]
            for I in range(dim):
                for J in range(dim):
                    s = 0.0
                    for k in range(dim):
                        s += F[e, q, k, I] * F[e, q, k, J]
                    E[e, q, I, J] = 0.5 * (s - (1.0 if I == J else 0.0))


@njit(cache=True, parallel=True)
def _green_strain_rate(v, conn, dNdX, F, Edot):
    """Ė = sym(Fᵀ Ḟ) with Ḟ = ∂v/∂X: the exact rate the explicit integrator needs."""
    nel, nq, nen, dim = dNdX.shape
    for e in prange(nel):
        Fdot = np.zeros((dim, dim))              # per element: elements run in parallel
        for q in range(nq):
            Fdot[:, :] = 0.0
            for a in range(nen):
                n = conn[e, a]
                for i in range(dim):
                    for J in range(dim):
                        Fdot[i, J] += v[n, i] * dNdX[e, q, a, J]
            for I in range(dim):
                for J in range(dim):
                    s = 0.0
                    for k in range(dim):
                        s += F[e, q, k, I] * Fdot[k, J] + Fdot[k, I] * F[e, q, k, J]
                    Edot[e, q, I, J] = 0.5 * s


@njit(cache=True)
def internal_force(F, S, conn, dNdX, wdet, f):
    """Assemble f (nn, dim) += ∫ F S ∇N dV into a zeroed array."""
    nel, nq, nen, dim = dNdX.shape
    P = np.zeros((dim, dim))
    for e in range(nel):
        for q in range(nq):
            w = wdet[e, q]
            for i in range(dim):
                for J in range(dim):
                    s = 0.0
                    for K in range(dim):
                        s += F[e, q, i, K] * S[e, q, K, J]
                    P[i, J] = s * w
            for a in range(nen):
                n = conn[e, a]
                for i in range(dim):
                    s = 0.0
                    for J in range(dim):
                        s += P[i, J] * dNdX[e, q, a, J]
                    f[n, i] += s


@njit(cache=True, parallel=True)
def _tangent_blocks(F, S, dNdX, wdet, lam, mu, Ke):
    """Element tangents Ke (nel, nen·dim, nen·dim) for an isotropic St. Venant–Kirchhoff
    law with effective Lamé constants lam, mu (nel,) (viscosity folds in as a factor).

    With g_a = ∇N_a and b_a = F g_a the material part is
    λ b_a⊗b_b + μ[(FFᵀ)(g_a·g_b) + b_b⊗b_a], the geometric part (g_aᵀ S g_b) I.
    Dof order inside an element: node-major, (a, i) → a·dim + i. The tangent is
    symmetric, so only blocks c ≥ a are summed (in a local buffer) and then mirrored.
    Elements run in parallel (``prange``), each with its own buffers, so the sums and
    their order are those of a serial loop.
    """
    nel, nq, nen, dim = dNdX.shape
    n = nen * dim
    for e in prange(nel):
        b = np.zeros((nen, dim))
        FFt = np.zeros((dim, dim))
        Sg = np.zeros((nen, dim))
        K = np.zeros((n, n))
        for q in range(nq):
            w = wdet[e, q]
            la = lam[e] * w
            m = mu[e] * w
            g = dNdX[e, q]
            Fq = F[e, q]
            Sq = S[e, q]
            for a in range(nen):
                for i in range(dim):
                    s = 0.0
                    t = 0.0
                    for J in range(dim):
                        s += Fq[i, J] * g[a, J]
                        t += Sq[i, J] * g[a, J]
                    b[a, i] = s
                    Sg[a, i] = t
            for i in range(dim):
                for k in range(dim):
                    s = 0.0
                    for J in range(dim):
                        s += Fq[i, J] * Fq[k, J]
                    FFt[i, k] = s * m
            for a in range(nen):
                for c in range(a, nen):
                    gg = 0.0
                    geo = 0.0
                    for J in range(dim):
                        gg += g[a, J] * g[c, J]
                        geo += g[a, J] * Sg[c, J]
                    geo *= w
                    for i in range(dim):
                        lbi = la * b[a, i]
                        mbi = m * b[c, i]
                        r = a * dim + i
                        for k in range(dim):
                            K[r, c * dim + k] += lbi * b[c, k] + FFt[i, k] * gg + mbi * b[a, k]
                        K[r, c * dim + i] += geo
        for a in range(nen):
            for c in range(a, nen):
                for i in range(dim):
                    for k in range(dim):
                        v = K[a * dim + i, c * dim + k]
                        Ke[e, a * dim + i, c * dim + k] = v
                        Ke[e, c * dim + k, a * dim + i] = v


@njit(cache=True)
def scatter_add(values, index, out):
    """out[index[j]] += values[j] over flattened element matrices; index −1 is skipped
    (an eliminated dof)."""
    out[:] = 0.0
    flat = values.ravel()
    for j in range(flat.size):
        k = index[j]
        if k >= 0:
            out[k] += flat[j]
