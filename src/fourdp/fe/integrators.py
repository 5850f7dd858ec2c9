"""Time integration of M ü + f_int(u, u̇, t) = f_ext + A λ, Aᵀu = b(t).

Two integrators see the same model:

``implicit`` (default)
    Variable-step BDF2 (BDF1 on the first step) with Newton on the consistent tangent and
    a sparse LU of the bordered system [[K, A], [Aᵀ, 0]]; 2D systems without ties or
    with terms that declare their couplings run on the band engine instead (residual and
    tangent in one serial pass, written straight into the envelope of an LDLᵀ:
    :func:`band_engine_fits`). Quasi-static (viscosity only,
    the part follows its stimulus) or dynamic (``inertia``: the same difference formula
    applied to velocity, with the paper's lumped mass, so that both integrators solve the
    same semi-discrete equations). Large 3D systems keep a factorisation over iterations
    and steps while it still contracts (modified Newton, :data:`fourdp.fe.linsolve.REUSE`).
    Steps adapt to a local-error estimate (the distance between the converged solution and
    its polynomial predictor: of u, and with inertia of v too) and are cut back when Newton
    fails.
    Output times are interpolated with the step's quadratic, so they never limit the step.
``paper``
    The paper's eq. 10: lumped mass, Lagrange multipliers with Baumgarte stabilisation
    C = b̈ − 2α(Aᵀv − ḃ) − α²(Aᵀu − b), integrated by explicit adaptive RK23
    (Bogacki–Shampine, as MATLAB's ode23) with RelTol 1e-3 and AbsTol 1e-6. Held by
    stability to steps of the order of the wave transit time of one element, so it is the
    reference for small or time-scaled problems.
"""

from __future__ import annotations

import time as _time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..plugins import checks as plugin_checks
from ..errors import NoEquilibrium, SolverError, UserError
from .results import Result
from . import kernels, linsolve
from .assembly import Pattern


#: the band engine (linsolve ``band`` with residual and tangent assembled in one pass
#: straight into its envelope) replaces ``auto``'s sparse choice for 2D systems that fit
#: (:func:`band_engine_fits`); False keeps the sparse path everywhere
BAND_ENGINE = True

#: up to how many unknowns a 2D system runs on the band engine. Measured on the diagnosis
#: benchmark's strip refined 1×, 2×, 4×, 8× (31 × 9 → 241 × 65, 555 → 31 k unknowns; same
#: steps, iterations and shapes): the engine against the sparse path's ``auto`` (SuperLU,
#: RCM band then minimum degree) ×1.0, ×5.1, ×4.4, ×3.6 — the one pass and the condensed
#: envelope beat SuperLU's fill-reducing order wherever it was tried. Beyond, PARDISO
#: (``auto``'s choice from 30 k when installed) or minimum degree keep the sparse path
#: above 30 k, where the band engine was not measured against PARDISO.
BAND_ENGINE_MAX_2D = 30_000


#: the band engine condenses, inside each element, the free dofs of nodes no other element
#: has (a quad9's centre, its edge nodes on the boundary): on Fig. 2(b) 352 of the 555
#: unknowns stay in the envelope, whose LDLᵀ costs 106k multiply-adds instead of 273k
CONDENSE = True


def term_couplings(model) -> list[np.ndarray] | None:
    """The node groups the model's terms couple (:meth:`fourdp.fe.terms.Term.couplings`),
    or None when a term does not declare them (the model keeps the sparse path)."""
    groups = []
    for term in model.terms:
        found = plugin_checks.term_couplings(term, model.mesh.n_nodes)
        if found is None:
            return None
        groups.extend(g for g in found if g.size)
    return groups


def _group_dofs(groups: list[np.ndarray], dim: int) -> np.ndarray:
    """The coupled groups' dofs as rows padded with −1: what the numbering and the
    envelope see as extra elements."""
    size = max([g.size * dim for g in groups], default=0)
    out = np.full((len(groups), size), -1, np.int64)
    for k, g in enumerate(groups):
        out[k, :g.size * dim] = (g[:, None] * dim + np.arange(dim)).ravel()
    return out


def _with_groups(edofs: np.ndarray, group_dofs: np.ndarray) -> np.ndarray:
    """Element dofs and coupled groups' dofs in one padded array (−1: none)."""
    if not group_dofs.shape[0]:
        return edofs
    width = max(edofs.shape[1], group_dofs.shape[1])
    out = np.full((edofs.shape[0] + group_dofs.shape[0], width), -1, np.int64)
    out[:edofs.shape[0], :edofs.shape[1]] = edofs
    out[edofs.shape[0]:, :group_dofs.shape[1]] = group_dofs
    return out


def _band_structure(model, free, order, gmap, condense: bool, group_dofs) -> dict:
    """The band engine's fixed structure for one model and set of free dofs: which free
    dofs stay in the envelope (``kept``, at rows ``kept_rows`` — their order in the full
    numbering), which are condensed in their element, the envelope of the kept system
    (widened to the terms' coupled groups ``group_dofs``) with each element's entry
    positions, and every dof's kept row (``term_rows``: −1 eliminated, −2 condensed)."""
    conn, dim = model.mesh.conn, model.mesh.dim
    nel, nen = conn.shape
    ed = gmap[model.edofs]                         # dof → row of the full numbering
    nf = free.size
    condensed = np.zeros(nf, bool)                 # by row of the full numbering
    if condense:
        alone = np.bincount(conn.ravel(), minlength=model.mesh.n_nodes) == 1
        coupled = np.unique(group_dofs[group_dofs >= 0] // dim)
        alone[coupled] = False                     # a term's tangent reaches them
        private = alone[np.repeat(conn, dim, axis=1)] & (ed >= 0)
        condensed[ed[private]] = True
    rank = np.cumsum(~condensed) - 1               # full row → kept row
    ed_kept = np.where((ed >= 0) & ~condensed[np.maximum(ed, 0)], rank[np.maximum(ed, 0)], -1)
    n_kept = int(np.sum(~condensed))
    gd = gmap[np.maximum(group_dofs, 0)]
    gd_kept = np.where((group_dofs >= 0) & (gd >= 0), rank[np.maximum(gd, 0)], -1)
    envelope = linsolve.Envelope.of_elements(_with_groups(ed_kept, gd_kept), n_kept)
    kept_k = np.flatnonzero(~condensed[order])     # free index k of the kept dofs
    term_rows = np.full(model.mesh.n_dofs, -1, np.int64)
    term_rows[free] = np.where(condensed[order], -2, rank[order])
    cmax = int(private.sum(axis=1).max()) if condense and private.any() else 0
    cond_local = np.full((nel, cmax), -1, np.int64)
    cond_dof = np.full((nel, cmax), -1, np.int64)
    if cmax:
        edofs = model.edofs
        for e in np.flatnonzero(private.any(axis=1)):
            loc = np.flatnonzero(private[e])
            cond_local[e, :loc.size] = loc
            cond_dof[e, :loc.size] = edofs[e, loc]
    X = model.mesh.X[conn]                         # (nel, nen, dim)
    gaps = np.linalg.norm(X[:, :, None] - X[:, None, :], axis=-1)
    gaps[:, np.arange(nen), np.arange(nen)] = np.inf
    return dict(order=order, envelope=envelope, index=envelope.element_index(ed_kept),
                h_min=float(gaps.min()),
                kept=free[kept_k], kept_k=kept_k, kept_rows=rank[order[kept_k]],
                term_rows=term_rows,
                cond=(cond_local, cond_dof, ed_kept if cmax else np.zeros((0, 0), np.int64)))


#: modified Newton on the band engine (when ``auto`` chose it): a factorisation is kept for
#: the next iterations of a step while the state stays within DU_REUSE of the smallest node
#: spacing of an element (a strain change of about that) from where it was taken and the
#: iteration contracts by THETA_REFRESH; Fig. 2(b): 125 factorisations in 168 iterations
#: instead of 156 in 156, final shape within 1e-7 mm, 1.12× faster (bench/forward.py: 54.6
#: → 48.9 ms). Off by default: its result moves with the parameters by the Newton
#: tolerance in steps (where it refreshes the tangent changes discretely), which the
#: finite-difference jacobians of a diagnosis see — measured on the independent benchmark,
#: the jaw-under-weight pair's stiffnesses came out 6–8 points further from the truth
#: (21 → 20 of 24 parameters within 10%); full Newton's converged state moves smoothly
MODIFIED_NEWTON_BAND = False
DU_REUSE = 0.02


def band_engine_fits(model, n: int, ncon: int, couplings) -> bool:
    """Whether ``auto`` runs this system on the band engine: 2D below
    :data:`BAND_ENGINE_MAX_2D` unknowns, no ties (a bordered matrix needs pivoting) and
    physics terms only that declare their ``couplings`` (:func:`term_couplings`: symmetric
    tangents whose groups the envelope is widened to hold)."""
    return BAND_ENGINE and not ncon and couplings is not None and \
        model.mesh.dim == 2 and n < BAND_ENGINE_MAX_2D


def integrate(model, times: np.ndarray, options, progress=None, observer=None,
              schedule=None) -> Result:
    """Run the model. Implicit only: ``observer(step)`` is called after every accepted step
    (see :class:`Step`; a sensitivity pass rides along this way), and ``schedule`` — the
    end times of the steps, e.g. an earlier run's — replaces the adaptive step choice."""
    if times.ndim != 1 or times.size < 1 or np.any(np.diff(times) <= 0):
        raise UserError("output times must be a non-empty, increasing list")
    model.check()
    for term in model.terms:
        term.restart()
    history = [term for term in model.terms if term.has_history]
    if options.integrator == "implicit":
        if options.newton_start not in ("cubic", "predictor"):
            raise UserError(f"unknown newton_start {options.newton_start!r}; allowed: "
                            "cubic, predictor")
        return _implicit(model, times, options, progress, observer, schedule)
    if observer is not None or schedule is not None:
        raise UserError(f"step observers and step schedules need integrator = \"implicit\", "
                        f"not {options.integrator!r}")
    if history:
        raise UserError(f"{history[0].kind or type(history[0]).__name__}: a term with a "
                        "history (friction) needs integrator = \"implicit\" (the explicit "
                        "integrator has no accepted steps to commit it at)")
    if options.integrator == "paper":
        return _paper(model, times, options, progress)
    raise UserError(f"unknown integrator {options.integrator!r}; allowed: implicit, paper")


def _result(model, times, U, stats, options, reactions=None) -> Result:
    X = model.mesh.X
    positions = X[None] + U.reshape(len(times), *X.shape)
    if not np.all(np.isfinite(positions)):
        raise SolverError("the solution contains NaN or infinite values", time=float(times[-1]))
    return Result(times=times, positions=positions, model=model, stats=stats,
                  integrator=options.integrator, reactions=reactions)


# --- implicit ---------------------------------------------------------------------------

def bdf_coefficients(order: int, dt: float, dt_prev: float) -> tuple[float, float, float]:
    """Variable-step BDF coefficients: ẏ_{n+1} ≈ a0 y_{n+1} + a1 y_n + a2 y_{n−1}."""
    if order == 1:
        return 1.0 / dt, -1.0 / dt, 0.0
    w = dt / dt_prev
    return (1 + 2 * w) / ((1 + w) * dt), -(1 + w) / dt, w * w / ((1 + w) * dt)


#: modified Newton (``linsolve`` strategies with ``reuse``): a new tangent is factorised
#: once the updates shrink by less than this factor per iteration, …
THETA_REFRESH = 0.3
#: … or once F (at any quadrature point) or the effective Lamé constants (the viscous
#: factor 1 + τα₀ follows the step) have moved this far from where it was taken. Chosen
#: on the 3D gripper (bench/scaling.py): a tangent one step old does not contract
#: (ΔF ~ 0.1; ν = 0.45 makes λ/μ = 9), one at ΔF ~ 3e-3 contracts by ~0.3 per iteration
#: but a few modes grow after ~6 iterations, so θ = 0.5 cost more iterations and
#: factorisations than 0.3.
DF_REUSE, SCALE_REUSE = 0.02, 0.05


class _Factorisation:
    """A factorised tangent kept for modified Newton, with the state it was taken at."""

    def __init__(self, solve, F, lam, mu):
        self.solve, self.F, self.lam, self.mu = solve, F, lam, mu

    def fits(self, F, lam, mu) -> bool:
        """Whether it is still close to the tangent at (F, λ, μ)."""
        return bool(np.max(np.abs(F - self.F)) <= DF_REUSE
                    and np.all(np.abs(lam - self.lam) <= SCALE_REUSE * np.abs(self.lam))
                    and np.all(np.abs(mu - self.mu) <= SCALE_REUSE * np.abs(self.mu)))


class _Implicit:
    """State and one time step of the implicit integrator.

    Fixed and prescribed dofs are eliminated (their values are set, their rows dropped),
    ties are kept as Lagrange-multiplier rows. Each Newton iteration's linear solve is a
    :mod:`fourdp.fe.linsolve` strategy (``options.linear_solver``, by default picked by size
    and dimension); ``stats`` adds the time spent assembling (residual and tangent) and in
    the linear solves.
    """

    def __init__(self, model, options):
        self.model = model
        self.opt = options
        self.dim = model.mesh.dim
        self.ndof = model.mesh.n_dofs
        cons = model.constraints
        self.auto_support = (not cons.groups) and not options.inertia and \
            not any(term.supports for term in model.terms)
        if self.auto_support:
            cons = model.rigid_body_supports()
        self.cons = cons
        self.prescribed = cons.subset(ties=False)
        self.ties = cons.subset(ties=True)
        self.p_dofs = np.concatenate([g.dofs.ravel() for g in self.prescribed.groups]) \
            if self.prescribed.groups else np.zeros(0, np.int64)
        self.free = np.setdiff1d(np.arange(self.ndof), self.p_dofs)
        gmap = np.full(self.ndof, -1, dtype=np.int64)
        gmap[self.free] = np.arange(self.free.size)
        A = self.ties.matrix(self.ndof)
        if A.shape[1] and np.any(gmap[A.tocoo().row] < 0):
            raise UserError("a tie involves a fixed or prescribed dof; tie free dofs only")
        self.A = sp.csr_matrix(A[self.free]) if A.shape[1] else None
        self.ncon = A.shape[1]
        # the linear solver (fourdp.fe.linsolve) numbers the free dofs once, before the
        # pattern is built (a band ordering then costs nothing per Newton iteration)
        n = self.free.size + self.ncon
        name = options.linear_solver
        # modified Newton on the band engine only when auto chose it: a named strategy runs
        # the full Newton iteration, whose result does not depend on the strategy
        self.modified_newton = False
        couplings = term_couplings(model) if model.terms else []
        if name == "auto" and band_engine_fits(model, n, self.ncon, couplings):
            name = "band"
            self.modified_newton = MODIFIED_NEWTON_BAND
        self.linear = linsolve.make(name, n, self.dim, bordered=bool(self.ncon))
        # the band engine: residual and tangent in one serial pass, straight into the
        # envelope of an LDLᵀ (no ties; terms with declared couplings: a symmetric matrix
        # of the elements and the terms' groups)
        self.engine = "band" if isinstance(self.linear, linsolve.BandLDLT) and \
            not self.ncon and couplings is not None else "sparse"
        group_dofs = _group_dofs((couplings or []) if self.engine == "band" else [], self.dim)
        band_key = ("band engine", self.free.tobytes(), CONDENSE, group_dofs.tobytes())
        edofs = _with_groups(model.edofs, group_dofs)
        ed_num = np.where(edofs >= 0, gmap[np.maximum(edofs, 0)], -1)
        if self.engine == "band" and band_key in model._cache:
            order = model._cache[band_key]["order"]   # a rerun of the same model
        elif self.ncon:
            order = None
        elif getattr(self.linear, "uses_points", False):
            order = self.linear.numbering(ed_num, self.free.size,
                                          points=model.mesh.X[self.free // self.dim])
        else:
            order = self.linear.numbering(ed_num, self.free.size)
        self.order = np.arange(self.free.size) if order is None else order
        gmap[self.free] = self.order                  # free dof k → row order[k]
        self.gmap = gmap                              # dof → solver row (−1: eliminated)
        self._pattern = None
        if self.engine == "band":                     # the CSC pattern only when asked for
            if band_key not in model._cache:
                model._cache[band_key] = _band_structure(model, self.free, self.order,
                                                         gmap, CONDENSE, group_dofs)
            b = model._cache[band_key]
            self.term_rows = b["term_rows"]
            self.envelope, self.env_index = b["envelope"], b["index"]
            self.kept, self.kept_k, self.kept_rows = b["kept"], b["kept_k"], b["kept_rows"]
            self.cond = b["cond"]                     # (cond_local, cond_dof, local_row)
            nel, cmax = self.cond[0].shape
            m_el = model.edofs.shape[1]
            self.cond_work = (np.zeros(self.ndof), np.zeros((nel, cmax, m_el)),
                              np.zeros((nel, cmax)), np.zeros((nel, cmax)))
            self.cond_held = (np.zeros((nel, cmax, cmax)), np.zeros((nel, cmax, m_el)))
            self.h_min = b["h_min"]
            self.env_data = np.zeros(self.envelope.size)
            self.env_x = np.zeros(self.kept.size)
            self.residual = np.zeros(self.ndof)
            nel, nq = model.geometry.wdet.shape
            self.step_arrays = (np.zeros((nel, nq, self.dim, self.dim)), np.zeros(nel),
                                np.zeros(nel), np.zeros(nel))
            # constant prescribed values (fixed dofs, the free-body support): once
            self.p_values = self.prescribed.rhs(0.0) if all(
                g.history.times.size == 1 for g in self.prescribed.groups) else None
        else:
            self._pattern = Pattern(gmap[model.edofs], self.free.size, self.A)
        self.inertia = options.inertia
        if self.inertia:
            # the paper's row-sum lumped mass (eq. 10): both integrators then integrate the
            # same semi-discrete equations; with the consistent mass the time-converged tri3
            # Fig. 2(b) tips differ by 0.3 mm (bench/forward.py)
            self.M = model.mass_matrix(lumped=True)
            Mf = sp.coo_matrix(self.M[self.free][:, self.free])
            self.mass_map = self.pattern.map_matrix(sp.coo_matrix(
                (Mf.data, (self.order[Mf.row], self.order[Mf.col])), shape=Mf.shape))
            if self.engine == "band":
                if np.any(Mf.row != Mf.col):
                    raise ValueError("the band engine needs a lumped (diagonal) mass")
                red = np.full(self.free.size, -1)     # free index → row of the kept system
                red[self.kept_k] = self.kept_rows
                r = red[Mf.row]
                self.mass_env = (self.envelope.ptr[r[r >= 0] + 1] - 1, Mf.data[r >= 0].copy())
                self.mass_cond = np.zeros(self.ndof)  # the condensed dofs' masses
                cf = self.free[Mf.row[r < 0]]
                self.mass_cond[cf] = Mf.data[r < 0]
        self.L = model.characteristic_length()
        self.keep_tangent = False      # set by a step observer that needs J (sensitivities)
        self.held = None               # a factorisation kept for the next step (linear.reuse)
        self.Ke = None                 # the element-tangent buffer, reused
        self.tangent = None
        self.failure = None            # why the last step failed, when a term said so
        self.stats = dict(steps=0, rejected_error=0, rejected_newton=0, newton_iterations=0,
                          jumps=0, factorizations=0, auto_support=self.auto_support,
                          linear_solver=self.linear.name, unknowns=self.free.size + self.ncon,
                          time_assembly_s=0.0, time_linear_solve_s=0.0)

    @property
    def pattern(self) -> Pattern:
        """The CSC pattern of the bordered tangent in the solver's numbering (the band engine
        builds it only for a sensitivity pass or a mass map)."""
        if self._pattern is None:
            self._pattern = Pattern(self.gmap[self.model.edofs], self.free.size, self.A)
        return self._pattern

    def _term_matrix(self, rows, cols, vals, shape):
        """Term tangent triplets (global dofs) in the solver's numbering; rows or columns
        of eliminated dofs drop out."""
        r, c = self.gmap[rows], self.gmap[cols]
        keep = (r >= 0) & (c >= 0)
        return sp.csc_matrix((vals[keep], (r[keep], c[keep])), shape=shape)

    def solve_step(self, t, dt, order, hist, tol):
        """Newton for the state at time t; ``hist`` holds the previous states. Returns
        (u, lam, eve, zz, v, reaction, iterations) or None when Newton fails."""
        if self.engine == "band":
            return self._solve_step_band(t, dt, order, hist, tol)
        m = self.model
        a0, a1, a2 = bdf_coefficients(order, dt, hist["dt_prev"])
        st = m.material_state(t)
        h_eve = a1 * hist["eve"][0] + a2 * hist["eve"][1]
        h_zz = a1 * hist["zz"][0] + a2 * hist["zz"][1]
        zz_rate = a0 * st.zz + h_zz
        scale = 1.0 + st.tau * a0
        lam_t, mu_t = st.lam * scale, st.mu * scale
        f_ext = m.external_force(t)
        u = hist.get("u_start", hist["u_pred"]).copy()
        u[self.p_dofs] = self.prescribed.rhs(t)
        lam = hist["lam"].copy()
        if self.inertia:
            h_u = a1 * hist["u"][0] + a2 * hist["u"][1]
            h_v = a1 * hist["v"][0] + a2 * hist["v"][1]
        free = self.free
        prev_step = np.inf
        held, self.held = self.held, None         # modified Newton: the last factorisation
        for it in range(1, self.opt.max_newton + 1):
            t_asm = _time.perf_counter()
            F, E = m.kinematics(u.reshape(-1, self.dim))
            eve = E - st.e4[:, None]
            S = m.stress(st, E, a0 * eve + h_eve, zz_rate)
            R = m.internal_force(F, S) - f_ext
            extra = None
            if self.inertia:
                v = a0 * u + h_u
                R += self.M @ (a0 * v + h_v)
                extra = (self.mass_map[0], self.mass_map[1] * a0 * a0)
            if m.terms:
                try:
                    Rt, ti, tj, tv = m.term_residual(u, t)
                except NoEquilibrium as exc:  # e.g. a free body nothing holds
                    self.failure = str(exc)
                    return None
                R += Rt
            Rf = np.empty(free.size)
            Rf[self.order] = R[free]              # into the solver's dof order
            if self.ncon:
                Rf = Rf + self.A @ lam
                rhs = -np.concatenate([Rf, self.A.T @ u[free]])
            else:
                rhs = -Rf
            if not np.all(np.isfinite(rhs)):
                return None
            fresh = held is None or not held.fits(F, lam_t, mu_t)
            if fresh:
                K, symmetric = self._tangent(F, S, lam_t, mu_t, extra,
                                             (ti, tj, tv) if m.terms else None)
            t_sol = _time.perf_counter()
            self.stats["time_assembly_s"] += t_sol - t_asm
            try:
                if fresh:
                    held = _Factorisation(self.linear.factorize(K, symmetric=symmetric),
                                          F, lam_t, mu_t)
                    self.stats["factorizations"] += 1
                delta = held.solve(rhs)
            except linsolve.SingularMatrix:   # a zero pivot: treat as a failed step
                return None
            finally:
                self.stats["time_linear_solve_s"] += _time.perf_counter() - t_sol
            du = delta[:free.size][self.order]
            step = np.max(np.abs(du)) if du.size else 0.0
            # stop when the update, or the error it leaves (θ/(1−θ)·|du| with the observed
            # contraction θ, Hairer & Wanner IV.8), is inside the tolerance
            theta = step / prev_step
            if not (np.all(np.isfinite(delta)) and step <= 0.5 * self.L):
                if fresh:                 # diverging: a wild update, cut the step
                    return None
                held = None               # an old factorisation: retry with a new tangent
                continue
            if not fresh and theta >= 1.0:
                held = None               # an old factorisation that does not contract
                continue
            u[free] += du
            lam += delta[free.size:]
            prev_step = step
            if not self.linear.reuse or theta > THETA_REFRESH:
                held = None               # full Newton, or contracting too slowly
            if step <= tol or (it > 1 and theta < 0.5 and theta / (1.0 - theta) * step <= tol):
                self.held = None if self.keep_tangent else held
                F, E = m.kinematics(u.reshape(-1, self.dim))
                eve = E - st.e4[:, None]
                v = a0 * u + h_u if self.inertia else None
                reaction = np.zeros(self.ndof)
                reaction[self.p_dofs] = -R[self.p_dofs]
                if self.keep_tangent:        # for a sensitivity pass: J at the solution
                    S = m.stress(st, E, a0 * eve + h_eve, zz_rate)
                    self.tangent = self._tangent(
                        F, S, lam_t, mu_t, extra,
                        m.term_residual(u, t)[1:] if m.terms else None)
                return u, lam, eve, st.zz.copy(), v, reaction, it
        return None

    def initial_strain(self, st):
        """ε^VE = E − ε⁴ᴰ at zero displacement (E = 0), from the band engine's pass."""
        g = self.model.geometry
        eve = np.empty(g.dNdX.shape[:2] + (self.dim, self.dim))
        z = np.zeros(0)
        kernels.element_pass(np.zeros((self.model.mesh.n_nodes, self.dim)),
                             self.model.mesh.conn, g.dNdX, g.wdet, st.e4, eve, 0.0, z, z, z,
                             z, z, z, z, np.zeros((0, self.dim)), eve, z,
                             np.zeros((0, 0, 0), np.int64), 0)
        return eve

    def _solve_step_band(self, t, dt, order, hist, tol):
        """:meth:`solve_step` on the band engine: the same Newton iteration (full Newton,
        the same stopping rule), with F, ε^VE, the stress, the internal force and the
        tangent from one serial pass (:func:`fourdp.fe.kernels.element_pass`) written
        straight into the envelope, then the residual, its check, the LDLᵀ, the solve and
        the update in one call (:func:`fourdp.fe.kernels.newton_update`)."""
        m = self.model
        a0, a1, a2 = bdf_coefficients(order, dt, hist["dt_prev"])
        st = m.material_state(t)
        h_eve, zz_rate, lam_t, mu_t = self.step_arrays
        kernels.bdf_step_arrays(a0, a1, a2, hist["eve"][0], hist["eve"][1], hist["zz"][0],
                                hist["zz"][1], st.zz, st.tau, st.lam, st.mu, h_eve, zz_rate,
                                lam_t, mu_t)
        f_ext = m.external_force(t)
        u = hist.get("u_start", hist["u_pred"]).copy()
        u[self.p_dofs] = self.prescribed.rhs(t) if self.p_values is None else self.p_values
        no_extra = extra = np.zeros(0)
        corr, Xc, yc, du_c = self.cond_work
        cond_local, cond_dof, local_row = self.cond
        b_ext, cdiag = f_ext, np.zeros(0) if not cond_local.shape[1] else \
            np.zeros(self.ndof)
        if self.inertia:
            h_u = a1 * hist["u"][0] + a2 * hist["u"][1]
            h_v = a1 * hist["v"][0] + a2 * hist["v"][1]
            mass_pos, mass_val = self.mass_env[0], self.mass_env[1] * a0 * a0
            if cond_local.shape[1]:
                cdiag = self.mass_cond * a0 * a0
        g = m.geometry
        conn = m.mesh.conn
        env, data, index = self.envelope, self.env_data, self.env_index
        f = np.empty((m.mesh.n_nodes, self.dim))
        eve = np.empty(g.dNdX.shape[:2] + (self.dim, self.dim))
        R, x = self.residual, self.env_x
        U = u.reshape(-1, self.dim)
        half_L = 0.5 * self.L
        prev_step = np.inf
        stats = self.stats
        clock = _time.perf_counter
        cond = (cond_local, cond_dof, b_ext, cdiag, corr, Xc, yc) + self.cond_held
        reuse_du = DU_REUSE * self.h_min if self.modified_newton else -1.0
        held = False                          # env holds the LDLᵀ of this step's tangent
        u_held = None
        element_pass = kernels._element_pass
        dim_tag, node_tag = (0,) * self.dim, (0,) * g.dNdX.shape[2]
        terms = m.terms
        for it in range(1, self.opt.max_newton + 1):
            t_asm = clock()
            extra = self.M @ (a0 * (a0 * u + h_u) + h_v) if self.inertia else no_extra
            if terms:
                try:
                    Rt, ti, tj, tv = m.term_residual(u, t)
                except NoEquilibrium as exc:
                    self.failure = str(exc)
                    return None
                extra = extra + Rt if extra.size else Rt
            if self.inertia or terms:
                cond = (cond_local, cond_dof, f_ext - extra) + cond[3:]
            fresh = not held
            # kernels.element_pass without its wrapper (the specialisation tags made once)
            element_pass(dim_tag, node_tag, U, conn, g.dNdX, g.wdet, st.e4, h_eve, a0,
                         st.lam, st.mu, st.tau, st.zz, zz_rate, lam_t, mu_t, f, eve, data,
                         index, 2 if fresh else 3, *cond)
            if self.inertia and fresh:
                data[mass_pos] += mass_val
            if terms and fresh:
                self._add_term_tangent(data, ti, tj, tv)
            if fresh and self.modified_newton:
                u_held = u.copy()
            t_sol = clock()
            # a kept factorisation must contract: an update no smaller than the last one is
            # not applied (status 3), and the iteration is repeated with a new tangent
            status, step = kernels.newton_update(f.reshape(-1), f_ext, extra, self.kept,
                                                 self.kept_rows, env.first, env.ptr, data, x,
                                                 u, R, half_L if fresh else min(half_L,
                                                                               prev_step),
                                                 corr, cond_dof, local_row, Xc, yc, du_c,
                                                 fresh)
            t_end = clock()
            stats["time_assembly_s"] += t_sol - t_asm
            stats["time_linear_solve_s"] += t_end - t_sol
            if status == 1 or status == 2:    # a non-finite residual, a zero pivot
                return None
            if fresh:
                stats["factorizations"] += 1
            if status:
                if fresh:                     # diverging: a wild update, cut the step
                    return None
                held = False                  # the kept tangent does not contract
                continue
            theta = step / prev_step
            prev_step = step
            # modified Newton (MODIFIED_NEWTON_BAND): keep the factorisation while the
            # state stays within DU_REUSE of the smallest node spacing of where it was
            # taken and the iteration contracts by THETA_REFRESH or better
            held = self.modified_newton and theta <= THETA_REFRESH and \
                kernels.max_abs_diff(u, u_held) <= reuse_du
            if step <= tol or (it > 1 and theta < 0.5 and theta / (1.0 - theta) * step <= tol):
                kernels.element_pass(U, conn, g.dNdX, g.wdet, st.e4, h_eve, a0, st.lam,
                                     st.mu, st.tau, st.zz, zz_rate, lam_t, mu_t, f, eve,
                                     data, index, 0)
                v = a0 * u + h_u if self.inertia else None
                reaction = np.zeros(self.ndof)
                reaction[self.p_dofs] = -R[self.p_dofs]
                if self.keep_tangent:        # for a sensitivity pass: J at the solution
                    F, E = m.kinematics(U)
                    S = m.stress(st, E, a0 * (E - st.e4[:, None]) + h_eve, zz_rate)
                    mass = (self.mass_map[0], self.mass_map[1] * a0 * a0) \
                        if self.inertia else None
                    self.tangent = self._tangent(F, S, lam_t, mu_t, mass,
                                                 m.term_residual(u, t)[1:] if terms else None)
                return u, hist["lam"].copy(), eve, st.zz.copy(), v, reaction, it
        return None

    def _add_term_tangent(self, data, rows, cols, vals):
        """Add the terms' tangent triplets (global dofs, symmetric) to the envelope's lower
        triangle; a term whose triplets leave the groups it declared is a plugin bug."""
        r, c = self.term_rows[rows], self.term_rows[cols]
        env = self.envelope
        condensed = ((r == -2) | (c == -2)) & (vals != 0)
        lower = (r >= c) & (c >= 0)
        r, c, v = r[lower], c[lower], vals[lower]
        if np.any(condensed) or np.any((c < env.first[r]) & (v != 0)):
            names = ", ".join(sorted({t.kind or type(t).__name__ for t in self.model.terms}))
            raise RuntimeError(f"a term's tangent ({names}) couples dofs outside the "
                               "groups its couplings() declared")
        np.add.at(data, env.ptr[r] + c - env.first[r], v)

    def _tangent(self, F, S, lam_t, mu_t, extra, term_triplets):
        """The bordered tangent in the solver's numbering, and whether it is symmetric."""
        self.Ke = self.model.tangent_blocks(F, S, lam_t, mu_t, out=self.Ke)
        K = self.pattern.fill(self.Ke, extra)
        symmetric = True
        if term_triplets is not None and term_triplets[2].size:
            Kt = self._term_matrix(*term_triplets, K.shape)
            symmetric = abs(Kt - Kt.T).max() <= 1e-12 * abs(Kt).max()
            K = K + Kt
        return K, symmetric


@dataclass
class Step:
    """An accepted implicit step, as a step observer sees it: the state ``u`` at ``t``
    (BDF ``order``, step ``dt`` after ``dt_prev``), the accepted history ``u_hist`` at
    ``t_hist`` (newest first, before this step), and the output rows ``outputs`` this
    step filled (interpolate with :func:`interpolate_outputs`); ``n_accepted`` counts the
    accepted steps since the start or the last jump (:func:`_error_stuck`)."""

    solver: _Implicit
    t: float
    dt: float
    dt_prev: float
    order: int
    u: np.ndarray
    lam: np.ndarray
    t_hist: list
    u_hist: list
    n_accepted: int
    outputs: range


def interpolate_outputs(times, rows, t, t_new, t_hist, y_new, y_hist, n_accepted, span):
    """Values at the output times ``times[rows]`` inside the step (t, t_new]: linear on
    the first step, else the quadratic through the step and its two predecessors."""
    out = []
    for k in rows:
        if times[k] >= t_new - 1e-12 * span:
            out.append(y_new)
        elif n_accepted == 0:
            w = (times[k] - t) / (t_new - t)
            out.append((1 - w) * y_hist[0] + w * y_new)
        else:
            out.append(_quadratic([t_new, t_hist[0], t_hist[1]], [y_new, y_hist[0], y_hist[1]],
                                  times[k]))
    return out


def _implicit(model, times, opt, progress, observer=None, schedule=None):
    wall0 = _time.perf_counter()
    solver = _Implicit(model, opt)
    solver.keep_tangent = observer is not None
    if schedule is not None:
        schedule = np.asarray(schedule, float)
        if schedule.size == 0 or abs(schedule[-1] - times[-1]) > 1e-9 * max(1.0, abs(times[-1])):
            raise UserError("a step schedule must end at the last output time")
    ndof = solver.ndof
    t0, t_end = float(times[0]), float(times[-1])
    st0 = model.material_state(t0)
    if solver.engine == "band":       # the engine's own serial pass (no threaded kernel)
        eve0 = solver.initial_strain(st0)
    else:
        F0, E0 = model.kinematics(np.zeros((model.mesh.n_nodes, solver.dim)))
        eve0 = E0 - st0.e4[:, None]
    span = max(t_end - t0, 1e-12)
    dt = opt.dt_initial or span * 3e-4
    dt_max = opt.dt_max or span / 4.0
    atol = opt.atol if opt.atol is not None else 1e-6

    # history: newest first
    us = [np.zeros(ndof), np.zeros(ndof), np.zeros(ndof)]
    ts = [t0, t0, t0]
    u3, t3 = us[2], t0                # the fourth newest accepted state (the cubic start)
    umax = [0.0, 0.0]                 # max |u| of us[0], us[1]
    vs = [np.zeros(ndof), np.zeros(ndof), np.zeros(ndof)]
    eves = [eve0, eve0.copy()]
    zzs = [st0.zz.copy(), st0.zz.copy()]
    lam = np.zeros(solver.ncon)
    reaction = np.zeros(ndof)
    U = np.zeros((len(times), ndof))
    out = 1
    n_acc = 0
    n_smooth = 0                      # accepted steps since the start or the last jump
    cuts = []                         # (dt, error) of this step's error rejections
    t = t0
    dt_prev = dt
    if len(times) == 1:
        return _result(model, times, U, dict(solver.stats, wall_time_s=0.0), opt)
    while t < t_end - 1e-12 * span:
        if solver.stats["steps"] + solver.stats["rejected_error"] + \
                solver.stats["rejected_newton"] > opt.max_steps:
            raise SolverError(f"more than {opt.max_steps} steps; stopped at t = {t:.6g} s",
                              time=t)
        dt = min(dt, dt_max, t_end - t)
        if t + dt > t_end - 1e-9 * span:
            dt = t_end - t
        if schedule is not None:        # replayed steps: no choice, no rejection
            dt = schedule[n_acc] - t
        order = 1 if n_smooth == 0 else 2
        # predictor: polynomial through the accepted history
        if n_smooth == 0:
            u_pred = us[0].copy()
        elif n_smooth == 1:
            u_pred = us[0] + (us[0] - us[1]) * dt / (ts[0] - ts[1])
        else:                           # _quadratic(ts, us, t + dt), compiled
            u_pred = kernels.lagrange((ts[0], ts[1], ts[2]), (us[0], us[1], us[2]), t + dt)
        # Full Newton starts from the cubic through the last four accepted states (the
        # error estimate keeps the quadratic predictor): Fig. 2(b) 156 Newton iterations
        # instead of 202 for the same 48 steps (bench/forward.py), the 13 × 11 × 5 hex27
        # gripper 24 instead of 29. Modified Newton (a kept factorisation) keeps the
        # predictor: it stops where its linear convergence meets the tolerance, and from
        # the cubic start that was 4e-6 mm from the full-Newton shape (1e-6 is tested)
        u_start = u_pred
        if opt.newton_start == "cubic" and n_smooth >= 3 and not solver.linear.reuse:
            u_start = kernels.lagrange((ts[0], ts[1], ts[2], t3), (us[0], us[1], us[2], u3),
                                       t + dt)      # _cubic, compiled
        hist = dict(dt_prev=dt_prev, eve=eves, zz=zzs, u=us, v=vs, u_pred=u_pred, lam=lam,
                    u_start=u_start)
        scale = atol * solver.L + opt.rtol * umax[0]
        # Newton stops well inside the step's error budget (quadratic convergence makes
        # the remaining error ~ the square of the last update)
        tol = max(1e-10 * solver.L, 1e-3 * scale)
        solver.failure = None
        sol = solver.solve_step(t + dt, dt, order, hist, tol=tol)
        if sol is None and n_acc:
            # a start extrapolated across a jump (a load applied at once) can lift a part
            # held only by contact off its support, a singular tangent: retry from the
            # last accepted state before cutting the step
            hist["u_start"] = us[0]
            sol = solver.solve_step(t + dt, dt, order, hist, tol=tol)
        if sol is None and schedule is not None:
            raise SolverError(f"Newton did not converge on the scheduled step at t = {t:.6g} s",
                              time=t)
        if sol is None:
            solver.stats["rejected_newton"] += 1
            dt *= 0.25
            if dt < 1e-10 * span:
                why = f": {solver.failure}" if solver.failure else ""
                raise SolverError(
                    f"Newton did not converge after step cuts at t = {t:.6g} s "
                    f"(reached {100 * (t - t0) / span:.1f}% of the run; step {dt:.3g} s)"
                    + why, time=t)
            continue
        u, lam_new, eve, zz, v, reaction, iters = sol
        solver.stats["newton_iterations"] += iters
        # local error: distance to the predictor, scaled to the method's error constant
        if n_smooth >= 1:
            # BDF2 with a quadratic predictor: LTE ≈ 2/11 (u − u_pred) at constant steps;
            # BDF1 with a linear one: ½. The scale is global (a displacement field has
            # components that cross zero; per-component relative error would be meaningless)
            c = 2.0 / 11.0 if order == 2 else 0.5
            u_max = kernels.max_abs(u)
            scale = atol * solver.L + opt.rtol * max(u_max, umax[0])
            err = c * kernels.max_abs_diff(u, u_pred) / scale
            if v is not None:
                # with inertia the state is (u, v): control the velocity's error too (on
                # u alone, tri3 Fig. 2(b) time-scaled drifts 0.85 mm from the converged
                # tips at the default tolerances, lightly damped errors accumulating)
                v_pred = vs[0] + (vs[0] - vs[1]) * dt / (ts[0] - ts[1]) if n_smooth == 1 \
                    else _quadratic(ts, vs, t + dt)
                scale_v = atol * solver.L / span + opt.rtol * max(np.max(np.abs(v)),
                                                                  np.max(np.abs(vs[0])))
                err = max(err, c * np.max(np.abs(v - v_pred)) / scale_v)
        else:
            err = 0.0
        stuck = err > 1.0 and _error_stuck(cuts, dt, err)
        jump = stuck and dt <= JUMP_STEP * span
        if err > 1.0 and schedule is None and not jump:
            solver.stats["rejected_error"] += 1
            cuts.append((dt, err))
            dt *= 0.1 if stuck else max(0.2, 0.9 * err ** (-1.0 / (order + 1)))
            if dt < 1e3 * np.finfo(float).eps * max(abs(t), span):   # round-off: no
                raise SolverError(                                       # step advances
                    f"the step size fell to round-off ({dt:.3g} s) at t = {t:.6g} s: the "
                    "local error never meets the tolerance — is the part held against every "
                    "rigid motion (a free part with constraints gets no automatic support)?",
                    time=t)
            continue
        # accept
        cuts = []
        if jump:
            solver.stats["jumps"] += 1
        t_new = t + dt
        first = out
        while out < len(times) and times[out] <= t_new + 1e-12 * span:
            out += 1
        if out > first:
            U[first:out] = interpolate_outputs(times, range(first, out), t, t_new, ts, u, us,
                                               n_smooth, span)
        if observer is not None:
            observer(Step(solver, t_new, dt, dt_prev, order, u, lam_new, ts, us, n_smooth,
                          range(first, out)))
        for term in model.terms:
            term.commit(u, t_new)
        u3, t3 = us[2], ts[2]
        umax = [kernels.max_abs(u) if n_smooth == 0 else u_max, umax[0]]
        us = [u, us[0], us[1]]
        ts = [t_new, ts[0], ts[1]]
        eves = [eve, eves[0]]
        zzs = [zz, zzs[0]]
        if v is not None:
            vs = [v, vs[0], vs[1]]
        lam = lam_new
        dt_prev = dt
        t = t_new
        n_acc += 1
        n_smooth = 0 if jump else n_smooth + 1
        solver.stats["steps"] += 1
        if progress is not None:
            progress(t, t_end)
        factor = 4.0 if err == 0.0 else min(4.0, max(0.2, 0.9 * err ** (-1.0 / (order + 1))))
        dt = dt * factor
    stats = dict(solver.stats, wall_time_s=_time.perf_counter() - wall0)
    return _result(model, times, U, stats, opt, reaction)


#: a step this short (× the run's span) whose error does not shrink is a jump
JUMP_STEP = 1e-4


def _error_stuck(cuts, dt, err) -> bool:
    """Whether the error stopped shrinking with the step, as where the solution jumps —
    a node in contact slides past the edge of the face it pressed on and drops, which no
    step resolves: error rejections have cut the step 8-fold or more and the error,
    which a smooth solution would shrink with the step's (order + 1)-th power (by 64 or
    more), stayed above half of what it was. The step is then cut 10-fold at a time and,
    once below ``JUMP_STEP`` of the span, accepted as it stands (the state after the
    jump; the multistep history restarts from it). Not at a long step: there a step can
    land on a wrong branch — the 80 mm strip's two ends carried through each other, out
    of the contact's reach, at 1% of the span (tests/test_self_contact_3d.py) — which a
    shorter one does not."""
    if len(cuts) < 2:
        return False
    dt0, err0 = cuts[0]
    return dt <= dt0 / 8.0 and err >= 0.5 * err0


def _cubic(ts, ys, t):
    """Lagrange cubic through (ts[k], ys[k]), k = 0..3, evaluated at t."""
    out = None
    for i in range(4):
        w = 1.0
        for j in range(4):
            if j != i:
                w *= (t - ts[j]) / (ts[i] - ts[j])
        out = w * ys[i] if out is None else out + w * ys[i]
    return out


def _quadratic(ts, ys, t):
    """Lagrange quadratic through (ts[k], ys[k]), k = 0..2, evaluated at t."""
    t0, t1, t2 = ts[0], ts[1], ts[2]
    l0 = (t - t1) * (t - t2) / ((t0 - t1) * (t0 - t2))
    l1 = (t - t0) * (t - t2) / ((t1 - t0) * (t1 - t2))
    l2 = (t - t0) * (t - t1) / ((t2 - t0) * (t2 - t1))
    return l0 * ys[0] + l1 * ys[1] + l2 * ys[2]


# --- paper: explicit RK23 with Baumgarte-stabilised multipliers -------------------------

def _paper(model, times, opt, progress):
    from scipy.integrate import RK23
    wall0 = _time.perf_counter()
    ndof = model.mesh.n_dofs
    dim = model.mesh.dim
    minv = 1.0 / model.mass_matrix(lumped=True).diagonal()
    cons = model.constraints
    A = cons.matrix(ndof)
    ncon = A.shape[1]
    alpha = opt.baumgarte_alpha
    if ncon:
        AtMinvA = spla.splu(sp.csc_matrix(A.T @ sp.diags(minv) @ A))
    t_end = float(times[-1])
    counter = {"nfev": 0}

    def rhs(t, y):
        counter["nfev"] += 1
        u, v = y[:ndof], y[ndof:]
        st = model.material_state(t)
        F, E = model.kinematics(u.reshape(-1, dim))
        Edot = model.strain_rate(F, v.reshape(-1, dim))
        S = model.stress(st, E, Edot - st.e4_rate[:, None], st.zz_rate)
        f = model.external_force(t, lumped=True) - model.internal_force(F, S)
        if model.terms:
            f -= model.term_residual(u, t)[0]
        if ncon:
            b, db = cons.rhs(t), cons.rhs_rate(t)
            C = -2.0 * alpha * (A.T @ v - db) - alpha * alpha * (A.T @ u - b)
            lam = AtMinvA.solve(C - A.T @ (minv * f))
            f = f + A @ lam
        if progress is not None:
            progress(min(t, t_end), t_end)
        return np.concatenate([v, minv * f])

    t0 = float(times[0])
    rk = RK23(rhs, t0, np.zeros(2 * ndof), t_end, rtol=opt.rtol,
              atol=opt.atol if opt.atol is not None else 1e-6,
              first_step=opt.dt_initial, max_step=opt.dt_max or np.inf)
    Y = np.zeros((len(times), 2 * ndof))
    out, steps = 1, 0
    while rk.status == "running":
        if steps >= opt.max_steps:
            raise SolverError(f"RK23 needed more than {opt.max_steps} steps; stopped at "
                              f"t = {rk.t:.6g} s (use a time-scaled problem or the implicit "
                              "integrator)", time=float(rk.t))
        message = rk.step()
        if rk.status == "failed":
            raise SolverError(f"RK23 failed at t = {rk.t:.6g} s: {message}", time=float(rk.t))
        steps += 1
        if out < len(times) and times[out] <= rk.t:
            dense = rk.dense_output()
            while out < len(times) and times[out] <= rk.t:
                Y[out] = dense(times[out])
                out += 1
    U = Y[:, :ndof]
    stats = dict(steps=steps, rhs_evaluations=counter["nfev"], newton_iterations=0,
                 wall_time_s=_time.perf_counter() - wall0)
    return _result(model, times, U, stats, opt)
