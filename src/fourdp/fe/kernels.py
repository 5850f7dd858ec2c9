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
change the order of the sums. ``csc_pattern`` builds the sparsity pattern of the global
matrix and the scatter map once per model (:class:`fourdp.fe.assembly.Pattern`).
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
    (an eliminated dof). Accumulates: the caller starts ``out`` at zero or at a constant
    part (the constraint border)."""
    flat = values.ravel()
    for j in range(flat.size):
        k = index[j]
        if k >= 0:
            out[k] += flat[j]


# --- sparsity pattern: built once per model, in O(entries) without a global sort ------------

@njit(cache=True)
def _incidence(keys, n):
    """CSR lists of where each key 0 … n−1 occurs in ``keys`` (flattened; −1 skipped):
    (ptr, positions). Used as column → elements and column → extra entries."""
    flat = keys.ravel()
    ptr = np.zeros(n + 1, np.int64)
    for j in range(flat.size):
        if flat[j] >= 0:
            ptr[flat[j] + 1] += 1
    for c in range(n):
        ptr[c + 1] += ptr[c]
    pos = np.empty(ptr[n], np.int64)
    nxt = ptr[:n].copy()
    for j in range(flat.size):
        c = flat[j]
        if c >= 0:
            pos[nxt[c]] = j
            nxt[c] += 1
    return ptr, pos


@njit(cache=True)
def _column_rows(c, edofs, eptr, epos, extra_rows, xptr, xpos, stamp, out, start):
    """The distinct rows of column c (each stamped with c, so a repeat is skipped),
    written to out[start:] when ``out`` is long enough; returns how many."""
    m = edofs.shape[1]
    k = 0
    write = out.size > 0
    for j in range(eptr[c], eptr[c + 1]):
        e = epos[j] // m                        # position in edofs.ravel() → element
        for a in range(m):
            r = edofs[e, a]
            if r >= 0 and stamp[r] != c:
                stamp[r] = c
                if write:
                    out[start + k] = r
                k += 1
    for j in range(xptr[c], xptr[c + 1]):
        r = extra_rows[xpos[j]]
        if stamp[r] != c:
            stamp[r] = c
            if write:
                out[start + k] = r
            k += 1
    return k


@njit(cache=True)
def csc_pattern(edofs, n, extra_rows, extra_cols, element_index, extra_index):
    """Sorted CSC pattern (indptr, indices) of the n × n matrix with an entry for every
    pair of one element's dofs ``edofs`` (nel, m; −1 = eliminated, skipped) and for every
    extra pair (extra_rows[j], extra_cols[j]); fills the maps from those pairs to CSC
    positions: ``element_index`` (nel·m·m, the order of the flattened element matrices
    (nel, m, m); −1 for an eliminated dof) and ``extra_index``. Two passes over the
    columns — count, then fill, sort and locate — so the cost is that of the entries,
    with no global sort and no search."""
    nel, m = edofs.shape
    if element_index.size != nel * m * m or extra_index.size != extra_rows.size:
        raise ValueError("csc_pattern: index arrays of the wrong size")
    eptr, epos = _incidence(edofs, n)
    xptr, xpos = _incidence(extra_cols, n)
    stamp = np.full(n, -1, np.int64)
    none = np.empty(0, np.int64)
    indptr = np.zeros(n + 1, np.int64)
    for c in range(n):
        indptr[c + 1] = indptr[c] + _column_rows(c, edofs, eptr, epos, extra_rows, xptr, xpos,
                                                 stamp, none, 0)
    indices = np.empty(indptr[n], np.int64)
    stamp[:] = -1
    element_index[:] = -1
    loc = np.empty(n, np.int64)                   # row → position, valid inside column c
    for c in range(n):
        lo, hi = indptr[c], indptr[c + 1]
        _column_rows(c, edofs, eptr, epos, extra_rows, xptr, xpos, stamp, indices, lo)
        indices[lo:hi].sort()
        for k in range(lo, hi):
            loc[indices[k]] = k
        for j in range(eptr[c], eptr[c + 1]):
            e, q = epos[j] // m, epos[j] % m
            for p in range(m):
                r = edofs[e, p]
                if r >= 0:
                    element_index[(e * m + p) * m + q] = loc[r]
        for j in range(xptr[c], xptr[c + 1]):
            extra_index[xpos[j]] = loc[extra_rows[xpos[j]]]
    return indptr, indices


@njit(cache=True)
def _find(indptr, indices, r, c):
    """Position of entry (r, c) in a sorted CSC pattern (binary search), −1 if absent."""
    lo, hi = indptr[c], indptr[c + 1]
    while lo < hi:
        mid = (lo + hi) // 2
        if indices[mid] < r:
            lo = mid + 1
        else:
            hi = mid
    return lo if lo < indptr[c + 1] and indices[lo] == r else -1


@njit(cache=True)
def csc_positions(rows, cols, indptr, indices):
    """Positions of the entries (rows[j], cols[j]) in a sorted CSC pattern; −1 for an
    entry outside it."""
    out = np.empty(rows.size, np.int64)
    for j in range(rows.size):
        out[j] = _find(indptr, indices, rows[j], cols[j])
    return out


# --- small systems: residual and tangent in one pass, an envelope LDLᵀ -----------------------
#
# Below a few thousand unknowns the sparse LU's own overhead and a parallel region's
# start-up cost more than the arithmetic (a 555-unknown tangent: SuperLU ~1.3 ms, a thread
# launch ~0.3 ms, the factorisation's flops ~0.2 ms). These kernels serve the implicit
# integrator's band engine (:mod:`fourdp.fe.linsolve`, ``EnvelopeLDLT``): one serial pass
# over the elements gives F, ε^VE, the stress, the internal force and the tangent, written
# straight into the lower envelope (skyline) of the matrix in the solver's numbering, which
# is then factorised as LDLᵀ without pivoting — the elimination SuperLU performs with
# diagonal pivots (``superlu_rcm``), on a numbering with a narrower envelope.


_NO_CONDENSATION = (np.zeros((0, 0), np.int64), np.zeros((0, 0), np.int64), np.zeros(0),
                    np.zeros(0), np.zeros(0), np.zeros((0, 0, 0)), np.zeros((0, 0)),
                    np.zeros((0, 0, 0)), np.zeros((0, 0, 0)))


def element_pass(u, conn, dNdX, wdet, e4, h_eve, a0, lam, mu, tau, zz, zz_rate,
                 lam_t, mu_t, f, eve, env, env_index, mode, condensation=None):
    """One serial pass over the elements at displacements u (nn, dim): see
    :func:`_element_pass`, compiled for the dimension and the nodes per element (tuples of
    that length select the specialisation, so every loop bound is a constant: 1.4× faster
    on quad9 than with the bounds read from the arrays, the same bits). ``condensation``:
    the arrays (cond_local, cond_dof, b_ext, cdiag, corr, Xc, yc, Minv, KCs) of
    :func:`_element_pass`, or None."""
    _element_pass((0,) * dNdX.shape[3], (0,) * dNdX.shape[2], u, conn, dNdX, wdet, e4,
                  h_eve, a0, lam, mu, tau, zz, zz_rate, lam_t, mu_t, f, eve, env, env_index,
                  mode, *(condensation or _NO_CONDENSATION))


@njit(cache=True)
def _element_pass(dim_tag, node_tag, u, conn, dNdX, wdet, e4, h_eve, a0, lam, mu, tau, zz,
                  zz_rate, lam_t, mu_t, f, eve, env, env_index, mode, cond_local, cond_dof,
                  b_ext, cdiag, corr, Xc, yc, Minv, KCs):
    """One serial pass over the elements at displacements u (nn, dim); ``dim_tag`` and
    ``node_tag`` are tuples of length dim and nodes per element.

    ``mode`` 0: only ε^VE = E − ε⁴ᴰ into ``eve`` (nel, nq, dim, dim). 1: also the Kelvin–
    Voigt stress (as :func:`fourdp.fe.constitutive.kelvin_voigt_stress` with the rate
    a0·ε^VE + h_eve and the out-of-plane parts zz, zz_rate) and the internal force into
    ``f`` (nn, dim; zeroed first), as :func:`internal_force`. 2: also the tangent with the
    effective Lamé constants lam_t, mu_t (the formula of :func:`_tangent_blocks`) into
    ``env`` (zeroed first), each element's entry (p, q) added at ``env_index`` (nel, m, m:
    the data position of entry (p, q) of the
    element matrix, −1 for an entry that is not stored — above the diagonal in the
    solver's numbering, or of an eliminated dof). The element matrix is formed in blocks
    (i, k), i ≤ k (the others are their transposes), each as Σ_q G_q A_q G_qᵀ: about half
    the multiply-adds of the sums of :func:`_tangent_blocks`, in dot products over the
    points that vectorise (the same matrix to round-off).

    Static condensation (mode 2, when ``cond_local`` has columns): the free dofs of nodes
    that belong to this element alone — ``cond_local[e]`` their local positions,
    ``cond_dof[e]`` their dofs, −1 after the last — are eliminated inside the element: with
    K_CC their block (plus ``cdiag`` on its diagonal: an inertia term), r_C = f − ``b_ext``
    their residual, X = K_CC⁻¹ K_C· and y = K_CC⁻¹ r_C (Gaussian elimination with partial
    pivoting), the Schur complement K − K_·C X of the other entries goes into ``env`` and
    K_·C y into ``corr`` (ndof, zeroed first: the residual of the kept dofs becomes R − corr);
    X and y are kept in ``Xc`` (nel, c, m) and ``yc`` (nel, c) for the update of the
    condensed dofs, du_C = −y − X du (:func:`newton_update`), K_CC⁻¹ in ``Minv`` (nel, c, c)
    and K_C· in ``KCs`` (nel, c, m) for ``mode`` 3: the residual of mode 1 with y and corr
    of the tangent last condensed (modified Newton: a kept factorisation). A singular K_CC
    leaves ``yc[e, 0]`` NaN. ``env_index`` then holds only entries of kept dofs.
    """
    nel, nq = dNdX.shape[0], dNdX.shape[1]
    dim = len(dim_tag)
    nen = len(node_tag)
    Fq = np.empty((dim, dim))
    S = np.empty((dim, dim))
    ev = np.empty((dim, dim))
    P = np.empty((dim, dim))
    nb = dim * (dim + 1) // 2          # blocks (i, k), i ≤ k, numbered row by row
    nqd = nq * dim
    A = np.empty((dim, dim))
    T = np.empty((nb, nen, nqd))       # T[blk, a, q·dim + L] = (∇N A)_aL at point q
    Gf = np.empty((nen, nqd))          # Gf[c, q·dim + L] = ∂N_c/∂X_L at point q
    K = np.empty((nb, nen, nen))       # K[blk, a, c]: entry (a·dim + i, c·dim + k)
    m_el = nen * dim
    cmax = cond_local.shape[1]
    KC = np.empty((cmax, m_el))        # the condensed rows of the element matrix
    W = np.empty((cmax, 2 * cmax + m_el + 1))   # [K_CC | K_C· | r_C | I], eliminated
    rc = np.empty(cmax)
    if mode >= 1:
        f[:] = 0.0
    if mode == 2:
        env[:] = 0.0
    if mode >= 2 and cmax:
        corr[:] = 0.0
    for e in range(nel):
        for q in range(nq):
            g = dNdX[e, q]
            for i in range(dim):
                for J in range(dim):
                    Fq[i, J] = 1.0 if i == J else 0.0
            for a in range(nen):
                nd = conn[e, a]
                for i in range(dim):
                    ui = u[nd, i]
                    for J in range(dim):
                        Fq[i, J] += ui * g[a, J]
            for I in range(dim):
                for J in range(dim):
                    s = 0.0
                    for k in range(dim):
                        s += Fq[k, I] * Fq[k, J]
                    v = 0.5 * (s - (1.0 if I == J else 0.0)) - e4[e, I, J]
                    ev[I, J] = v
                    eve[e, q, I, J] = v
            if mode == 0:
                continue
            # S = (λ tr δ + 2μ ε) + τ (λ tr' δ + 2μ ε'),  ε' = a0 ε + h
            tr = 0.0
            trr = 0.0
            for I in range(dim):
                tr += ev[I, I]
                trr += a0 * ev[I, I] + h_eve[e, q, I, I]
            tr += zz[e]
            trr += zz_rate[e]
            le, me, te = lam[e], 2.0 * mu[e], tau[e]
            for I in range(dim):
                for J in range(dim):
                    d = 1.0 if I == J else 0.0
                    rate = a0 * ev[I, J] + h_eve[e, q, I, J]
                    S[I, J] = (le * tr * d + me * ev[I, J]) + te * (le * trr * d + me * rate)
            w = wdet[e, q]
            for i in range(dim):
                for J in range(dim):
                    s = 0.0
                    for k in range(dim):
                        s += Fq[i, k] * S[k, J]
                    P[i, J] = s * w
            for a in range(nen):
                nd = conn[e, a]
                for i in range(dim):
                    s = 0.0
                    for J in range(dim):
                        s += P[i, J] * g[a, J]
                    f[nd, i] += s
            if mode != 2:
                continue
            # block (i, k) of the tangent at this point is G A Gᵀ with G = ∇N (nen × dim)
            # and A = λw F_iᵀF_k + μw (F_kᵀF_i + (F_i·F_k) I) + δ_ik w S (F_i: row i of F):
            # λ b_a⊗b_c + μ[(FFᵀ)(g_a·g_c) + b_c⊗b_a] + (g_aᵀ S g_c) I of _tangent_blocks.
            # T = G A is kept for every point, the sum over the points is one dot product
            # per entry (below)
            la = lam_t[e] * w
            m = mu_t[e] * w
            for a in range(nen):
                for J in range(dim):
                    Gf[a, q * dim + J] = g[a, J]
            blk = 0
            for i in range(dim):
                for k in range(i, dim):
                    fik = 0.0
                    for J in range(dim):
                        fik += Fq[i, J] * Fq[k, J]
                    for J in range(dim):
                        for L in range(dim):
                            A[J, L] = la * Fq[i, J] * Fq[k, L] + m * Fq[k, J] * Fq[i, L]
                        A[J, J] += m * fik
                    if i == k:
                        for J in range(dim):
                            for L in range(dim):
                                A[J, L] += w * S[J, L]
                    for a in range(nen):
                        for L in range(dim):
                            s = 0.0
                            for J in range(dim):
                                s += g[a, J] * A[J, L]
                            T[blk, a, q * dim + L] = s
                    blk += 1
        if mode == 3 and cmax and cond_local[e, 0] >= 0:
            # the condensed residual with the kept K_CC⁻¹ and K_C·: y = K_CC⁻¹ r_C, K_·C y
            nc = 0
            while nc < cmax and cond_local[e, nc] >= 0:
                nc += 1
            for j in range(nc):
                dj = cond_dof[e, j]
                rc[j] = f[dj // dim, dj % dim] - b_ext[dj]
            for j in range(nc):
                s = 0.0
                for j2 in range(nc):
                    s += Minv[e, j, j2] * rc[j2]
                yc[e, j] = s
            for p in range(m_el):
                if env_index[e, p, p] >= 0:
                    s = 0.0
                    for j in range(nc):
                        s += KCs[e, j, p] * yc[e, j]
                    corr[conn[e, p // dim] * dim + p % dim] += s
        if mode == 2:
            # K_ik[a, c] = Σ_points T_ik[a] · G[c]; the blocks i = k are symmetric in (a, c),
            # the blocks k < i the transposes of (k, i)
            blk = 0
            for i in range(dim):
                for k in range(i, dim):
                    for a in range(nen):
                        _dot_row(T[blk, a], Gf, K[blk, a], a if i == k else 0, nqd)
                    blk += 1
            nc = 0
            while nc < cmax and cond_local[e, nc] >= 0:
                nc += 1
            if nc == 0:
                for a in range(nen):
                    for i in range(dim):
                        idx = env_index[e, a * dim + i]
                        for c in range(nen):
                            for k in range(dim):
                                p = idx[c * dim + k]
                                if p >= 0:
                                    env[p] += _block_entry(K, dim, a, i, c, k)
                continue
            # the condensed rows K_C· (kept for the Schur complement: K_·C = K_C·ᵀ), then
            # [K_CC + cdiag | K_C· | r_C] eliminated in place: X = K_CC⁻¹ K_C·, y = K_CC⁻¹ r_C
            ncol = 2 * nc + m_el + 1
            for j in range(nc):
                pj = cond_local[e, j]
                aj, ij = pj // dim, pj % dim
                for c in range(nen):
                    for k in range(dim):
                        KC[j, c * dim + k] = _block_entry(K, dim, aj, ij, c, k)
            for j in range(nc):
                dj = cond_dof[e, j]
                for j2 in range(nc):
                    W[j, j2] = KC[j, cond_local[e, j2]]
                    W[j, nc + m_el + 1 + j2] = 1.0 if j2 == j else 0.0
                W[j, j] += cdiag[dj]
                for q in range(m_el):
                    W[j, nc + q] = KC[j, q]
                    KCs[e, j, q] = KC[j, q]
                W[j, nc + m_el] = f[dj // dim, dj % dim] - b_ext[dj]
            if not _eliminate(W, nc, ncol):
                yc[e, 0] = np.nan
                continue
            for j in range(nc):
                for q in range(m_el):
                    Xc[e, j, q] = W[j, nc + q]
                yc[e, j] = W[j, nc + m_el]
                for j2 in range(nc):
                    Minv[e, j, j2] = W[j, nc + m_el + 1 + j2]
            for a in range(nen):
                for i in range(dim):
                    p = a * dim + i
                    idx = env_index[e, p]
                    if idx[p] < 0:                  # a condensed or eliminated dof
                        continue
                    s = 0.0
                    for j in range(nc):
                        s += KC[j, p] * W[j, nc + m_el]
                    corr[conn[e, a] * dim + i] += s
                    for c in range(nen):
                        for k in range(dim):
                            q = c * dim + k
                            if idx[q] >= 0:
                                v = _block_entry(K, dim, a, i, c, k)
                                for j in range(nc):
                                    v -= KC[j, p] * W[j, nc + q]
                                env[idx[q]] += v


@njit(cache=True)
def _block_entry(K, dim, a, i, c, k):
    """Entry (a·dim + i, c·dim + k) of an element matrix kept as blocks i ≤ k, the blocks
    i = k as their upper triangle in (a, c)."""
    if i < k:
        return K[i * dim - i * (i - 1) // 2 + k - i, a, c]
    if i > k:
        return K[k * dim - k * (k - 1) // 2 + i - k, c, a]
    if c >= a:
        return K[i * dim - i * (i - 1) // 2, a, c]
    return K[i * dim - i * (i - 1) // 2, c, a]


@njit(cache=True)
def _eliminate(W, n, ncol):
    """Gauss–Jordan elimination with partial pivoting of W[:n, :n] on the columns
    W[:n, n:ncol] (replaced by the solution); False for a zero pivot."""
    for k in range(n):
        piv = k
        big = abs(W[k, k])
        for r in range(k + 1, n):
            if abs(W[r, k]) > big:
                big = abs(W[r, k])
                piv = r
        if big == 0.0 or not np.isfinite(big):
            return False
        if piv != k:
            for c in range(k, ncol):
                W[k, c], W[piv, c] = W[piv, c], W[k, c]
        inv = 1.0 / W[k, k]
        for c in range(k + 1, ncol):
            W[k, c] *= inv
        W[k, k] = 1.0
        for r in range(n):
            if r != k and W[r, k] != 0.0:
                fac = W[r, k]
                for c in range(k + 1, ncol):
                    W[r, c] -= fac * W[k, c]
                W[r, k] = 0.0
    return True


@njit(cache=True, fastmath={"reassoc"})
def _dot_row(t, G, out, c0, n):
    """out[c] = Σ_j t[j] G[c, j] (j < n) for c ≥ c0, three c at a time (t read once for
    three dot products), reassociated so that they vectorise."""
    nc = G.shape[0]
    c = c0
    while c + 3 <= nc:
        g0, g1, g2 = G[c], G[c + 1], G[c + 2]
        s0 = 0.0
        s1 = 0.0
        s2 = 0.0
        for j in range(n):
            v = t[j]
            s0 += v * g0[j]
            s1 += v * g1[j]
            s2 += v * g2[j]
        out[c] = s0
        out[c + 1] = s1
        out[c + 2] = s2
        c += 3
    while c < nc:
        out[c] = _dot(t, G[c], n)
        c += 1


@njit(cache=True, fastmath={"reassoc"})
def _dot(a, b, n):
    """Σ a[j] b[j], j < n, reassociated (so that it vectorises)."""
    s = 0.0
    for j in range(n):
        s += a[j] * b[j]
    return s


@njit(cache=True, fastmath={"reassoc"})
def envelope_ldlt(first, ptr, env):
    """In-place LDLᵀ without pivoting of the symmetric matrix whose lower envelope is
    ``env``: row i holds columns first[i] … i at env[ptr[i]:ptr[i + 1]] (the diagonal
    last). Afterwards the strict lower part holds L (unit diagonal) and the diagonal D.
    Crout order: row i is finished from the finished rows above it, with dot products
    over the overlap of two rows' envelopes (reassociated, so that they vectorise).
    Returns 0, or i + 1 when pivot i is zero or not finite (the matrix is singular, or
    needs pivoting)."""
    n = first.size
    dinv = np.empty(n)
    w = np.empty(n)                 # row i's entries times D: w[j] = l_ij d_j
    for i in range(n):
        fi = first[i]
        pi = ptr[i] - fi            # env[pi + j] = A[i, j]
        for j in range(fi, i):
            fj = first[j]
            pj = ptr[j] - fj
            lo = fi if fi > fj else fj
            s = env[pi + j]
            wk = w[lo:j]
            lk = env[pj + lo:pj + j]
            for k in range(j - lo):
                s -= wk[k] * lk[k]
            w[j] = s
            env[pi + j] = s * dinv[j]
        d = env[pi + i]
        wk = w[fi:i]
        lk = env[pi + fi:pi + i]
        for k in range(i - fi):
            d -= wk[k] * lk[k]
        if d == 0.0 or not np.isfinite(d):
            return i + 1
        env[pi + i] = d
        dinv[i] = 1.0 / d
    return 0


@njit(cache=True)
def envelope_solve(first, ptr, env, x):
    """Solve (L D Lᵀ) y = x in place with the factors of :func:`envelope_ldlt`."""
    n = first.size
    for i in range(n):
        fi = first[i]
        pi = ptr[i] - fi
        s = x[i]
        for j in range(fi, i):
            s -= env[pi + j] * x[j]
        x[i] = s
    for i in range(n):
        x[i] /= env[ptr[i + 1] - 1]
    for i in range(n - 1, -1, -1):
        fi = first[i]
        pi = ptr[i] - fi
        xi = x[i]
        for j in range(fi, i):
            x[j] -= env[pi + j] * xi


@njit(cache=True)
def newton_update(f, f_ext, extra, free, rows, first, ptr, env, x, u, R, max_step,
                  corr, cond_dof, local_row, Xc, yc, du_c, refactor):
    """One Newton update of the band engine after :func:`element_pass` filled the internal
    force ``f`` (ndof,) and the tangent's envelope ``env``: the residual R = f − f_ext
    (+ ``extra``, e.g. the inertia force, when it is not empty) into ``R``; the right-hand
    side −R of the free dofs ``free`` at their solver rows ``rows`` into ``x``; the LDLᵀ of
    ``env`` and the solve; the update added to ``u`` at the free dofs.

    With static condensation (``cond_dof`` has columns: see :func:`element_pass`) ``free``
    and ``rows`` are the kept dofs, their right-hand side is −(R − corr), and the condensed
    dofs get du_C = −y − X du of their element (``local_row`` (nel, m): the row of each
    local dof, −1 if not kept; ``du_c`` (nel, c) a buffer).

    ``refactor`` False: ``env`` already holds the LDLᵀ of an earlier tangent (modified
    Newton), which solves this residual.

    Returns (status, step): status 0 — updated, ``step`` the largest update component;
    1 — the residual is not finite; 2 — a zero pivot; 3 — the update is not finite or
    larger than ``max_step`` (not applied). The arithmetic is that of the sparse path."""
    for d in range(R.size):
        R[d] = f[d] - f_ext[d]
    if extra.size:
        for d in range(R.size):
            R[d] += extra[d]
    nf = free.size
    cmax = cond_dof.shape[1]
    nel = cond_dof.shape[0]
    if cmax:
        for e in range(nel):
            if not np.isfinite(yc[e, 0]) and cond_dof[e, 0] >= 0:
                return 2, 0.0                   # a singular condensed block
            for j in range(cmax):
                if cond_dof[e, j] >= 0 and not np.isfinite(R[cond_dof[e, j]]):
                    return 1, 0.0
        for k in range(nf):
            x[rows[k]] = corr[free[k]] - R[free[k]]
    else:
        for k in range(nf):
            x[rows[k]] = -R[free[k]]
    for k in range(nf):
        if not np.isfinite(x[k]):
            return 1, 0.0
    if refactor and envelope_ldlt(first, ptr, env):
        return 2, 0.0
    envelope_solve(first, ptr, env, x)
    step = 0.0
    for k in range(nf):
        v = x[k]
        if not np.isfinite(v):
            return 3, 0.0
        if abs(v) > step:
            step = abs(v)
    m = local_row.shape[1]
    for e in range(nel if cmax else 0):
        for j in range(cmax):
            if cond_dof[e, j] < 0:
                break
            v = -yc[e, j]
            for q in range(m):
                r = local_row[e, q]
                if r >= 0:
                    v -= Xc[e, j, q] * x[r]
            if not np.isfinite(v):
                return 3, 0.0
            if abs(v) > step:
                step = abs(v)
            du_c[e, j] = v
    if step > max_step:
        return 3, step
    for k in range(nf):
        u[free[k]] += x[rows[k]]
    for e in range(nel if cmax else 0):
        for j in range(cmax):
            if cond_dof[e, j] < 0:
                break
            u[cond_dof[e, j]] += du_c[e, j]
    return 0, step


@njit(cache=True)
def envelope_from_csc(indptr, indices, data, first, ptr, env):
    """The lower envelope of a CSC matrix (entries above the diagonal are ignored: the
    matrix is taken as symmetric); entries outside the envelope raise."""
    env[:] = 0.0
    n = first.size
    for c in range(n):
        for p in range(indptr[c], indptr[c + 1]):
            r = indices[p]
            if r >= c:
                if c < first[r]:
                    raise ValueError("envelope_from_csc: entry outside the envelope")
                env[ptr[r] + c - first[r]] += data[p]


# --- the implicit integrator's per-step vector arithmetic (small arrays: numpy's per-call
# overhead is most of its cost there); each is the numpy expression it replaces, in the
# same order of operations ----------------------------------------------------------------

@njit(cache=True)
def bdf_step_arrays(a0, a1, a2, eve0, eve1, zz0, zz1, zz, tau, lam, mu, h_eve, zz_rate,
                    lam_t, mu_t):
    """h_eve = a1·eve0 + a2·eve1; zz_rate = a0·zz + (a1·zz0 + a2·zz1); with the viscous
    factor 1 + τ·a0 the effective Lamé constants lam_t, mu_t (outputs filled in place)."""
    he = h_eve.reshape(-1)
    e0 = eve0.reshape(-1)
    e1 = eve1.reshape(-1)
    for j in range(he.size):
        he[j] = a1 * e0[j] + a2 * e1[j]
    for e in range(zz.size):
        zz_rate[e] = a0 * zz[e] + (a1 * zz0[e] + a2 * zz1[e])
        scale = 1.0 + tau[e] * a0
        lam_t[e] = lam[e] * scale
        mu_t[e] = mu[e] * scale


@njit(cache=True)
def lagrange(ts, ys, t):
    """The Lagrange polynomial through (ts[k], ys[k]) at t: weights as in
    :func:`fourdp.fe.integrators._quadratic` (three points) or ``_cubic`` (four), the sum
    from the newest point on."""
    k = len(ts)
    w = np.empty(k)
    for i in range(k):
        if k == 3:                      # the quadratic's weights, as written there
            a, b = (i + 1) % 3, (i + 2) % 3
            if i == 1:
                a, b = 0, 2
            w[i] = (t - ts[a]) * (t - ts[b]) / ((ts[i] - ts[a]) * (ts[i] - ts[b]))
        else:
            v = 1.0
            for j in range(k):
                if j != i:
                    v *= (t - ts[j]) / (ts[i] - ts[j])
            w[i] = v
    n = ys[0].size
    out = np.empty(n)
    for d in range(n):
        s = w[0] * ys[0][d]
        for i in range(1, k):
            s += w[i] * ys[i][d]
        out[d] = s
    return out


@njit(cache=True)
def max_abs(x):
    """max |x| (0 for an empty array)."""
    m = 0.0
    for v in x:
        if abs(v) > m or v != v:
            m = abs(v)
    return m


@njit(cache=True)
def max_abs_diff(x, y):
    """max |x − y|."""
    m = 0.0
    for j in range(x.size):
        d = abs(x[j] - y[j])
        if d > m or d != d:
            m = d
    return m
