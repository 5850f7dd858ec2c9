"""Linear solvers for the Newton iterations of the implicit integrator.

Every Newton iteration solves J δ = −r, where J is the tangent K (symmetric) or, when ties
are kept as Lagrange multipliers, the bordered saddle-point matrix [[K, A], [Aᵀ, 0]]
(symmetric indefinite). The strategies below do that one job; the integrator picks one by
name (``SolverOptions.linear_solver``) and never touches a factorisation itself: it asks
for one (:meth:`LinearSolver.factorize`) and solves with it as long as it likes.

=================  =======================================================================
name               what it does
=================  =======================================================================
``superlu_rcm``    SuperLU without reordering (``permc_spec="NATURAL"``) on unknowns
                   numbered once by reverse Cuthill–McKee, symmetric mode (diagonal
                   pivots): a band factorisation with no ordering cost per iteration —
                   as fast as any for small 2D strips (the paper's 31 × 9), poor beyond
                   a few thousand unknowns (fill grows as n·bandwidth)
``superlu``        SuperLU with minimum degree on Aᵀ + A (``MMD_AT_PLUS_A``), symmetric
                   mode: far less fill than a band at large sizes
``lu``             SuperLU with COLAMD and partial pivoting: the general fallback (the
                   bordered systems with multipliers, unsymmetric terms)
``band``           LDLᵀ without pivoting (diagonal pivots, as ``superlu_rcm``) in envelope
                   (skyline) storage, numba kernels, on the narrowest of a few numberings
                   (RCM, and node coordinates sorted along each axis when the integrator
                   gives them): for small symmetric systems, where SuperLU's set-up per
                   call costs more than the arithmetic. The implicit integrator's band
                   engine assembles residual and tangent straight into its envelope
``pardiso``        Intel MKL PARDISO (optional: ``pip install fourdp[pardiso]``): LDLᵀ
                   with Bunch–Kaufman pivoting (symmetric indefinite, so also the bordered
                   systems), nested-dissection (METIS) ordering, BLAS-3 and threads. The
                   analysis runs once per sparsity pattern; each iteration refactorises
                   numerically. The only one that handles 3D at 10⁵ unknowns
``auto``           the first row of :data:`AUTO` that fits (size, dimension, installed)
=================  =======================================================================

The choice is measured, not guessed: ``bench/scaling.py`` times each strategy on tangents
taken from real runs (2D quad9 strips 31 × 9 → 481 × 129, 3D hex27 boxes to 10⁵
unknowns) and prints the table that :data:`AUTO` encodes. Krylov methods were measured
too and lost everywhere on these thin, stiffness-contrasted bilayers, so none is
offered: CG with pyamg smoothed aggregation and rigid-body modes needs 40–160
iterations (10× to 40× slower than the best direct solve), GMRES with ILU does not
converge beyond 2000 unknowns, and the last factorisation as a GMRES preconditioner for
the next Newton iterations (12–20 iterations after a time step) cost more than it saved
(10⁵-unknown 3D run: 266 against 233 CPU s).

At 10⁵ unknowns in 3D one PARDISO factorisation is ~107 GFlop (7.6·10⁷ entries in L,
~4 CPU s) while a solve with it is 0.2 s, so large systems keep a factorisation over Newton
iterations and steps (:data:`REUSE`; modified Newton, the integrator decides when it is
too old). PARDISO options were measured on that matrix and left at their defaults:
Cholesky (mtype 2) and the two-level parallel factorisation (iparm[23] = 1) were no
faster than Bunch–Kaufman, and a single-precision factorisation meets a zero pivot.

A strategy is a class with a ``name``; :data:`LINEAR_SOLVERS` is the registry (a bench or
a test may add one). The unknowns are numbered by the strategy's :meth:`numbering` before
the sparsity pattern is built, so a band ordering costs nothing per iteration.
"""

from __future__ import annotations

import ctypes
import functools
import time
from typing import ClassVar

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.sparse.csgraph import reverse_cuthill_mckee

from ..errors import UserError
from .kernels import envelope_from_csc, envelope_ldlt, envelope_solve


class SingularMatrix(Exception):
    """The factorisation broke down (a zero pivot, or a solve that does not solve): the
    integrator treats it as a failed Newton iteration and cuts the step."""


class LinearSolver:
    """Base class: ``solve(J, rhs)`` returns δ with J δ = rhs; a subclass supplies
    :meth:`factor`.

    ``J`` arrives in CSC with a sparsity pattern that is fixed from one iteration to the
    next (unless a physics term adds entries). ``symmetric`` says whether the values are
    symmetric (no unsymmetric term); ``bordered`` (given at construction) that the trailing
    rows are constraint rows with a zero diagonal block.
    """

    name: ClassVar[str] = ""

    def __init__(self, bordered: bool = False):
        self.bordered = bordered
        self.reuse = False                   # set by make(): see REUSE
        self.stats = dict(factorizations=0, time_factor_s=0.0, time_solve_s=0.0)

    def numbering(self, edofs: np.ndarray, n: int) -> np.ndarray | None:
        """An optional renumbering of the n unknowns (old k → new row) from the element
        dofs ``edofs`` (nel, m; −1 for an eliminated dof); None keeps the given order."""
        return None

    def factor(self, J: sp.csc_matrix, symmetric: bool):
        """Factorise J; return the function b ↦ J⁻¹ b. Raises :class:`SingularMatrix`."""
        raise NotImplementedError

    def factorize(self, J: sp.csc_matrix, symmetric: bool = True):
        """:meth:`factor` with its time and count in ``stats``; the returned function (timed
        too) solves with J for any right-hand side until this solver factorises again."""
        t0 = time.perf_counter()
        inverse = self.factor(J, symmetric)
        self._timed("time_factor_s", t0)
        self.stats["factorizations"] += 1

        def solve(rhs):
            t1 = time.perf_counter()
            x = inverse(rhs)
            self._timed("time_solve_s", t1)
            return x
        return solve

    def solve(self, J: sp.csc_matrix, rhs: np.ndarray, symmetric: bool = True) -> np.ndarray:
        return self.factorize(J, symmetric)(rhs)

    def _timed(self, key: str, t0: float) -> float:
        t1 = time.perf_counter()
        self.stats[key] += t1 - t0
        return t1


class _SuperLU(LinearSolver):
    """SuperLU (scipy.sparse.linalg.splu) with fixed options."""

    options: ClassVar[dict] = {}

    def factor(self, J, symmetric):
        try:
            return spla.splu(J, **self.options).solve
        except RuntimeError as exc:          # "Factor is exactly singular"
            raise SingularMatrix(str(exc)) from None


class SuperLURCM(_SuperLU):
    name = "superlu_rcm"
    options = dict(permc_spec="NATURAL", diag_pivot_thresh=0.0,
                   options=dict(SymmetricMode=True))

    def numbering(self, edofs, n):
        """Reverse Cuthill–McKee on the dof graph of the elements, computed once."""
        m = edofs.shape[1]
        rows = np.repeat(edofs, m, axis=1).ravel()
        cols = np.tile(edofs, (1, m)).ravel()
        keep = (rows >= 0) & (cols >= 0)
        G = sp.csr_matrix((np.ones(int(keep.sum()), np.int32), (rows[keep], cols[keep])),
                          shape=(n, n))
        rcm = reverse_cuthill_mckee(G, symmetric_mode=True)
        order = np.empty_like(rcm)
        order[rcm] = np.arange(rcm.size)     # unknown k → row order[k]
        return order


class SuperLUMinimumDegree(_SuperLU):
    name = "superlu"
    options = dict(permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                   options=dict(SymmetricMode=True))


class SuperLUPivoting(_SuperLU):
    name = "lu"
    options = dict(permc_spec="COLAMD")


class Envelope:
    """The lower envelope (skyline) of a symmetric n × n sparsity pattern: row i keeps
    columns first[i] … i, contiguous at ptr[i] … ptr[i + 1] − 1 of one data array (the
    diagonal last). LDLᵀ without pivoting fills nothing outside it."""

    def __init__(self, first: np.ndarray):
        self.first = np.ascontiguousarray(first, dtype=np.int64)
        n = self.first.size
        self.n = n
        self.ptr = np.zeros(n + 1, np.int64)
        np.cumsum(np.arange(n) - self.first + 1, out=self.ptr[1:])
        self.size = int(self.ptr[-1])

    @classmethod
    def of_elements(cls, edofs: np.ndarray, n: int) -> "Envelope":
        """The envelope of the pattern with an entry for every pair of one element's dofs
        (``edofs`` (nel, m) in the solver's numbering, −1 for an eliminated dof)."""
        return cls(_first_of_elements(edofs, n))

    @classmethod
    def of_matrix(cls, J: sp.spmatrix) -> "Envelope":
        """The envelope of the lower triangle of J's pattern (J taken as symmetric)."""
        C = sp.coo_matrix(J)
        n = J.shape[0]
        lo = C.row >= C.col
        first = np.arange(n)
        np.minimum.at(first, C.row[lo], C.col[lo])
        return cls(first)

    def element_index(self, edofs: np.ndarray) -> np.ndarray:
        """(nel, m, m): the data position of entry (p, q) of each element matrix where it
        lies on or below the diagonal (row edofs[p] ≥ column edofs[q] ≥ 0), else −1 — so
        each stored entry of a symmetric element matrix is added once."""
        ed = np.asarray(edofs, np.int64)
        r = ed[:, :, None]
        c = ed[:, None, :]
        ok = (c >= 0) & (r >= c)
        r_ = np.where(ok, r, 0)
        pos = self.ptr[r_] + np.where(ok, c, 0) - self.first[r_]
        return np.where(ok, pos, -1).astype(np.int64)

    def cost(self) -> float:
        """Multiply-adds of the factorisation (Σ over rows of its envelope width squared,
        halved): what a numbering is chosen by."""
        w = np.arange(self.n) - self.first
        return float(np.sum(w * (w + 1.0)) / 2.0)

    def factor(self, data: np.ndarray) -> None:
        """LDLᵀ of the matrix held in ``data`` (in place); :class:`SingularMatrix` on a
        zero or non-finite pivot."""
        bad = envelope_ldlt(self.first, self.ptr, data)
        if bad:
            raise SingularMatrix(f"envelope LDLᵀ: pivot {bad - 1} is zero or not finite")

    def solve(self, data: np.ndarray, rhs: np.ndarray) -> np.ndarray:
        x = np.array(rhs, dtype=np.float64)
        envelope_solve(self.first, self.ptr, data, x)
        return x


def _first_of_elements(edofs: np.ndarray, n: int) -> np.ndarray:
    """first[i]: the lowest dof sharing an element with dof i (itself if none is lower)."""
    ed = np.asarray(edofs, np.int64)
    big = np.iinfo(np.int64).max
    emin = np.where(ed >= 0, ed, big).min(axis=1)
    first = np.arange(n, dtype=np.int64)
    keep = ed >= 0
    rows = ed[keep]
    np.minimum.at(first, rows, np.broadcast_to(emin[:, None], ed.shape)[keep])
    return first


class BandLDLT(LinearSolver):
    """LDLᵀ without pivoting in envelope storage (:class:`Envelope`, numba kernels).

    The same elimination as ``superlu_rcm`` (SuperLU with diagonal pivots, no column
    ordering of its own), so it handles what that does — SPD tangents and the symmetric
    indefinite ones of a compressed, buckling part whose leading minors do not vanish —
    and fails, as a :class:`SingularMatrix`, where that does. Its numbering is the one of
    the smallest envelope among reverse Cuthill–McKee and, when the integrator passes the
    unknowns' coordinates, a sort of them along each axis (a strip numbered across its
    thickness, column by column: half the envelope RCM gives the 31 × 9 quad9 strip).
    Bordered systems (ties: a zero diagonal block) and unsymmetric values (a physics
    term) go to SuperLU with partial pivoting.
    """

    name = "band"
    uses_points = True

    def __init__(self, bordered=False):
        super().__init__(bordered)
        self._env = None
        self._key = None
        self._general = SuperLUPivoting(bordered)

    def numbering(self, edofs, n, points=None):
        """The candidate numbering with the smallest factorisation cost."""
        candidates = [SuperLURCM().numbering(edofs, n)]
        if points is not None and len(points) == n:
            pts = np.asarray(points, float)
            idx = np.arange(n)
            for axis in range(pts.shape[1]):
                keys = [idx] + [pts[:, a] for a in range(pts.shape[1]) if a != axis][::-1] \
                    + [pts[:, axis]]
                sort = np.lexsort(keys)
                order = np.empty(n, np.int64)
                order[sort] = np.arange(n)
                candidates.append(order)
        ed = np.asarray(edofs, np.int64)
        costs = []
        for order in candidates:
            mapped = np.where(ed >= 0, order[np.maximum(ed, 0)], -1)
            costs.append(Envelope.of_elements(mapped, n).cost())
        return candidates[int(np.argmin(costs))]

    def factor(self, J, symmetric):
        if self.bordered or not symmetric:     # a zero block or unsymmetric values: pivot
            return self._general.factor(J, symmetric)
        J = sp.csc_matrix(J)
        key = (J.shape[0], J.indptr.tobytes(), J.indices.tobytes())
        if key != self._key:
            self._env, self._key = Envelope.of_matrix(J), key
        env = self._env
        data = np.empty(env.size)
        envelope_from_csc(J.indptr.astype(np.int64), J.indices.astype(np.int64), J.data,
                          env.first, env.ptr, data)
        env.factor(data)
        return functools.partial(env.solve, data)


class Pardiso(LinearSolver):
    """MKL PARDISO through ctypes; the library comes with the ``pypardiso`` package.

    Real symmetric indefinite (mtype −2) on the upper triangle, or real unsymmetric
    (mtype 11) when a term makes the values unsymmetric. Default iparm (METIS nested
    dissection, 1e-8 pivot perturbation with iterative refinement). Because a perturbed
    pivot lets a singular matrix through, every solve is checked: a relative residual
    above :attr:`RESIDUAL` after one more refinement step raises :class:`SingularMatrix`.
    """

    name = "pardiso"
    #: relative residual above which a solve is refined once, then rejected (direct solves
    #: of these tangents reach 1e-12 – 4e-9; a singular matrix gives O(1))
    RESIDUAL = 1e-6

    def __init__(self, bordered=False):
        super().__init__(bordered)
        self._lib = _mkl_pardiso()
        if self._lib is None:
            raise UserError("linear_solver 'pardiso' needs MKL: pip install 'fourdp[pardiso]' "
                            "(or choose superlu, superlu_rcm, lu, auto)")
        self._handles: dict[int, _PardisoHandle] = {}
        self.stats.update(time_analysis_s=0.0, analyses=0)

    def factor(self, J, symmetric):
        mtype = -2 if symmetric else 11
        J = sp.csc_matrix(J)
        if not J.has_sorted_indices:
            J = J.sorted_indices()
        h = self._handles.get(mtype)
        if h is None:
            h = self._handles[mtype] = _PardisoHandle(self._lib, mtype)
        t0 = time.perf_counter()
        if h.set_pattern(J):
            self.stats["analyses"] += 1
        self._timed("time_analysis_s", t0)
        h.factor(J)
        generation = h.generation

        def inverse(rhs):
            if h.generation != generation:
                raise RuntimeError("PARDISO: this factorisation was replaced by a newer one")
            x = h.solve(rhs)
            r = rhs - J @ x
            scale = np.linalg.norm(rhs)
            if np.linalg.norm(r) > self.RESIDUAL * scale:
                x = x + h.solve(r)
                if not np.linalg.norm(rhs - J @ x) <= self.RESIDUAL * scale:
                    raise SingularMatrix("PARDISO: the solve does not solve (singular matrix)")
            return x
        return inverse

    def __del__(self):
        for h in getattr(self, "_handles", {}).values():
            h.release()


@functools.lru_cache(maxsize=1)
def _mkl_pardiso():
    """The ``pardiso`` entry of MKL's runtime library, or None when MKL is not installed."""
    try:
        import pypardiso
        lib = pypardiso.PyPardisoSolver().libmkl
    except (ImportError, OSError, AttributeError):
        return None
    f = lib.pardiso
    i32 = ctypes.POINTER(ctypes.c_int32)
    f.argtypes = [ctypes.POINTER(ctypes.c_int64), i32, i32, i32, i32, i32, ctypes.c_void_p,
                  i32, i32, i32, i32, i32, i32, ctypes.c_void_p, ctypes.c_void_p, i32]
    f.restype = None
    return f


class _PardisoHandle:
    """One PARDISO instance (internal memory ``pt``) for one matrix type and pattern."""

    def __init__(self, fn, mtype: int):
        self.fn, self.mtype = fn, mtype
        self.pt = np.zeros(64, np.int64)
        self.iparm = np.zeros(64, np.int32)       # iparm[0] = 0: PARDISO's defaults
        self.perm = np.zeros(1, np.int32)
        self.n = 0
        self._key = None
        self._data = np.zeros(1)
        self.generation = 0                       # counts factorisations: a stale one fails

    def _call(self, phase: int, b=None, x=None) -> None:
        err = ctypes.c_int32(0)
        one = ctypes.c_int32(1)
        i32 = lambda v: ctypes.byref(ctypes.c_int32(v))  # noqa: E731
        dummy = np.zeros(1)
        b = dummy if b is None else b
        x = dummy if x is None else x
        self.fn(self.pt.ctypes.data_as(ctypes.POINTER(ctypes.c_int64)), ctypes.byref(one),
                ctypes.byref(one), i32(self.mtype), i32(phase), i32(self.n),
                self._data.ctypes.data, self.ia.ctypes.data_as(ctypes.POINTER(ctypes.c_int32)),
                self.ja.ctypes.data_as(ctypes.POINTER(ctypes.c_int32)),
                self.perm.ctypes.data_as(ctypes.POINTER(ctypes.c_int32)), ctypes.byref(one),
                self.iparm.ctypes.data_as(ctypes.POINTER(ctypes.c_int32)), i32(0),
                b.ctypes.data, x.ctypes.data, ctypes.byref(err))
        if err.value == -4:
            raise SingularMatrix("PARDISO: zero pivot")
        if err.value != 0:
            raise RuntimeError(f"PARDISO phase {phase} failed with error {err.value}")

    def set_pattern(self, J: sp.csc_matrix) -> bool:
        """Prepare the CSR arrays PARDISO reads (1-based; upper triangle when symmetric) and
        run the symbolic analysis if the pattern is new. Returns True when it ran."""
        if self._key is not None and np.array_equal(J.indptr, self._key[0]) and \
                np.array_equal(J.indices, self._key[1]):
            return False                     # the same pattern: keep the analysis
        self.release()
        n = J.shape[0]
        # a symmetric matrix's CSC arrays are its CSR arrays (row i = column i); of an
        # unsymmetric one they are the CSR arrays of Jᵀ, so read them transposed
        col = np.repeat(np.arange(n), np.diff(J.indptr))
        row = J.indices.astype(np.int64)
        src = np.arange(J.nnz)
        if self.mtype == -2:
            row, col = col, row                      # CSR of J (= J ᵀ) …
            keep = col >= row                         # … upper triangle
            row, col, src = row[keep], col[keep], src[keep]
        # PARDISO wants every diagonal entry stored, even a zero (the multipliers' block)
        has = np.zeros(n, bool)
        has[row[row == col]] = True
        d = np.flatnonzero(~has)
        row, col = np.concatenate([row, d]), np.concatenate([col, d])
        src = np.concatenate([src, np.full(d.size, J.nnz)])   # → a stored 0.0
        order = np.lexsort((col, row))
        self._src = src[order]
        self.ia = np.concatenate([[0], np.cumsum(np.bincount(row, minlength=n))]
                                 ).astype(np.int32) + 1
        self.ja = col[order].astype(np.int32) + 1
        self.n = n
        self._data = np.zeros(self.ja.size)      # refilled in place: no fresh pages per factor
        self._added = np.flatnonzero(self._src == J.nnz)
        self._key = (J.indptr.copy(), J.indices.copy())
        self._call(11)
        return True

    def factor(self, J: sp.csc_matrix) -> None:
        np.take(J.data, self._src, out=self._data, mode="clip")
        self._data[self._added] = 0.0                  # the stored zero diagonals
        self._call(22)
        self.generation += 1

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        b = np.ascontiguousarray(rhs, dtype=np.float64)
        x = np.zeros_like(b)
        self._call(33, b, x)
        return x

    def release(self) -> None:
        if self._key is not None:
            try:
                self._call(-1)
            except RuntimeError:
                pass
            self._key = None


#: name → strategy class. ``auto`` is resolved by :func:`choose`.
LINEAR_SOLVERS: dict[str, type[LinearSolver]] = {
    cls.name: cls for cls in (SuperLURCM, SuperLUMinimumDegree, SuperLUPivoting, BandLDLT,
                              Pardiso)}
NAMES = ("auto",) + tuple(LINEAR_SOLVERS)

#: what ``auto`` picks: per dimension, the first (minimum unknowns, strategy) row whose
#: size is reached and whose strategy is installed. From bench/scaling.py (one
#: factorisation + solve of real tangents, wall s on 2 shared cores):
#: 2D quad9 — 555 unknowns (31 × 9): RCM band 1.3 ms = minimum degree, PARDISO 10× slower
#: (thread start-up); 8 k: minimum degree 0.11 s, band 0.17; 31 k: PARDISO 0.8 s, minimum
#: degree 1.1, band 4.5; 124 k (481 × 129): PARDISO 0.54 s, minimum degree 3.0.
#: 3D hex27 — 2 k: minimum degree 0.022 s, PARDISO 0.072; 14 k: PARDISO 0.26 s, SuperLU
#: 1.5; 10⁵: PARDISO ~6 CPU s, SuperLU out of reach (21 s and 2 GB already at 48 k).
#: AMG-CG (pyamg, rigid-body modes) took 40–160 iterations and lost at every size.
AUTO: dict[int, list[tuple[int, str]]] = {
    2: [(30_000, "pardiso"), (2_000, "superlu"), (0, "superlu_rcm")],
    3: [(5_000, "pardiso"), (0, "superlu")],
}
#: bordered systems (ties as multipliers: a zero diagonal block) need pivoting
AUTO_BORDERED: list[tuple[int, str]] = [(30_000, "pardiso"), (0, "lu")]


#: from how many unknowns the implicit integrator keeps a factorisation over Newton
#: iterations and steps (modified Newton: a new tangent only when the iteration stops
#: contracting fast or the state has moved on), per dimension; none in 2D. Measured
#: (bench/scaling.py, CPU s, same shapes to 1e-8 mm): 3D gripper 0–90 s, 13.6 k unknowns
#: 15.6 → 12.6, 10⁵: 202–221 → 128–132 (29 → 16 factorisations); 2D Fig. 2(b) 0–0.5 s,
#: 31 k: 27.7 → 30.2, 124 k: 62.5 → 58.0 — no gain, a 2D solve costs too much against
#: its factorisation.
REUSE: dict[int, int] = {3: 10_000}


def available(name: str) -> bool:
    """Whether the strategy can run here (PARDISO needs MKL)."""
    return name != "pardiso" or _mkl_pardiso() is not None


def choose(n: int, dim: int, bordered: bool = False) -> str:
    """The strategy ``auto`` uses for n unknowns in ``dim`` dimensions."""
    rows = AUTO_BORDERED if bordered else AUTO[dim]
    for minimum, name in rows:
        if n >= minimum and available(name):
            return name
    return rows[-1][1]


def make(name: str, n: int, dim: int, bordered: bool = False) -> LinearSolver:
    """The named strategy (``auto``: :func:`choose`) for a system of n unknowns."""
    if name == "auto":
        name = choose(n, dim, bordered)
    try:
        cls = LINEAR_SOLVERS[name]
    except KeyError:
        raise UserError(f"unknown linear_solver {name!r}; allowed: "
                        + ", ".join(("auto",) + tuple(LINEAR_SOLVERS))) from None
    if bordered and cls in (SuperLURCM, SuperLUMinimumDegree):
        # diagonal pivots meet the zero block of the multipliers: fall back to pivoting
        cls = SuperLUPivoting
    solver = cls(bordered)
    solver.reuse = dim in REUSE and n >= REUSE[dim]
    return solver
