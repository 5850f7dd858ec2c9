"""Sensitivities of the simulated shape, and of metrics, with respect to design variables.

**The direct (forward) method through the implicit integration.** Every accepted step
n+1 of the variable-step BDF2 integrator solves the residual equation

    R(u_{n+1}; u_n, u_{n−1}, p) = f_int(u_{n+1}, ε̇^VE) − f_ext = 0,
    ε̇^VE ≈ a0 ε^VE_{n+1} + a1 ε^VE_n + a2 ε^VE_{n−1},   ε^VE_k = E(u_k) − ε⁴ᴰ(t_k; p),

so the derivative s = du/dp of the discrete solution obeys, step by step,

    K_{n+1} s_{n+1} = −(∂R/∂p + ∂R/∂u_n s_n + ∂R/∂u_{n−1} s_{n−1}),

with K_{n+1} = ∂R/∂u_{n+1} the consistent tangent the Newton iterations already use. The
right-hand side is one directional derivative per parameter, taken by central
differences of the global residual along (p, s_n, s_{n−1}) — the residual of a model
rebuilt at p ± h: any design variable a model file can name (length through the mesh
mapping, thicknesses, moduli, swelling strains, per-segment fractions) works without
hand-written derivatives. Cost per step: one factorisation of K at the converged state
(the Newton loop's last one is one update stale; using it would cost the 1e-5 accuracy
asked of the result), then one solve and two residual evaluations per parameter. The step
sequence is held fixed (the adaptive step choice is not differentiated): the result is
the exact derivative of the discrete solution on that schedule, which
:func:`finite_difference_check` reproduces by replaying the schedule.

*Why direct, not adjoint:* the direct method costs a solve per parameter per step and
gives the sensitivity of the whole displacement history, so every metric, constraint
and output time comes for free; the adjoint costs a solve per metric per step but runs
backwards and needs the stored states. Design problems here have ≤ ~20 variables
(the 8-segment material distribution of ``studies/material_distribution.toml``: 8) and
2–3 metrics, where a back-substitution with a factor in hand (~0.1 ms at 31 × 9) is
negligible beside the factorisation both methods need: ``bench/sensitivities.py``
measures the overhead per parameter.

Metrics enter through their gradient with respect to the final nodal positions
(:meth:`fourdp.Metric.gradient`, a finite-difference fallback where a metric has no
closed form) plus their explicit dependence on the model (e.g. a displacement measured
from the as-printed positions), differenced at fixed positions.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from ..errors import UserError
from ..fe.integrators import Step, bdf_coefficients, interpolate_outputs
from ..plugins.checks import metric_call, metric_value
from ..fe.results import Result

#: relative step of the central differences of the residual (and of the mesh mapping):
#: truncation error ~ h², round-off ~ 1e-16 / h, both far below 1e-8 relative here
REL_STEP = 1e-5


@dataclass
class Sensitivities:
    """A forward run with the derivatives of its displacements and reference positions."""

    result: Result
    x: np.ndarray
    dU: np.ndarray           # (n_out, ndof, n_par): du/dp at every output time
    dX: np.ndarray           # (nn, dim, n_par): d(as-printed positions)/dp
    schedule: np.ndarray     # the accepted step end times (replay them to check by FD)
    h: np.ndarray            # the difference steps of the variables
    models_pm: list          # [(model(x + h_k e_k), model(x − h_k e_k))]

    def d_positions(self, frame: int = -1) -> np.ndarray:
        """d(current positions)/dp at an output frame: (nn, dim, n_par)."""
        nn, dim, npar = self.dX.shape
        return self.dX + self.dU[frame].reshape(nn, dim, npar)


def step_residual(model, u1, un, um, times3, coeffs, states=None) -> np.ndarray:
    """The implicit step's residual R(u_{n+1}; u_n, u_{n−1}) of ``model`` (quasi-static),
    the same equation :class:`fourdp.fe.integrators._Implicit` solves; ``states`` are the
    material states at the three times, if known."""
    t1, tn, tm = times3
    a0, a1, a2 = coeffs
    dim = model.mesh.dim
    s1, sn, sm = states or [model.material_state(t) for t in times3]
    F1, E1 = model.kinematics(u1.reshape(-1, dim))
    En = model.kinematics(un.reshape(-1, dim))[1]
    Em = model.kinematics(um.reshape(-1, dim))[1]
    eve_rate = (a0 * (E1 - s1.e4[:, None]) + a1 * (En - sn.e4[:, None])
                + a2 * (Em - sm.e4[:, None]))
    zz_rate = a0 * s1.zz + a1 * sn.zz + a2 * sm.zz
    S = model.stress(s1, E1, eve_rate, zz_rate)
    R = model.internal_force(F1, S) - model.external_force(t1)
    if model.terms:
        R += model.term_residual(u1, t1)[0]
    return R


def _prescribed(model, auto_support: bool):
    cons = model.rigid_body_supports() if auto_support else model.constraints
    return cons.subset(ties=False)


class _DirectPass:
    """The step observer that carries s = du/dp along the forward run."""

    def __init__(self, models_pm, h, times):
        self.models_pm = models_pm            # [(model(p + h_k e_k), model(p − h_k e_k))]
        self.h = h
        self.times = times
        self.span = max(float(times[-1] - times[0]), 1e-12)
        self.s_hist = None
        self.dU = None
        self.schedule = []
        self.prescribed = None
        self._states = {}

    def _state(self, model, t):
        """Material states are the slow part of a residual: each is made once per model
        and time (a step needs them at t_{n+1}, t_n, t_{n−1})."""
        key = (id(model), t)
        if key not in self._states:
            self._states[key] = model.material_state(t)
        return self._states[key]

    def _setup(self, solver):
        if solver.inertia:
            raise UserError("sensitivities need a quasi-static run: set [solver] inertia = false")
        ndof, npar = solver.ndof, len(self.h)
        self.s_hist = [np.zeros((ndof, npar)), np.zeros((ndof, npar))]
        self.dU = np.zeros((len(self.times), ndof, npar))
        self.prescribed = []
        for pair in self.models_pm:
            row = []
            for m in pair:
                pres = _prescribed(m, solver.auto_support)
                dofs = np.concatenate([g.dofs.ravel() for g in pres.groups]) \
                    if pres.groups else np.zeros(0, np.int64)
                if not np.array_equal(dofs, solver.p_dofs):
                    raise UserError("a design variable changes which nodes are constrained; "
                                    "sensitivities need the same constraint layout at p ± h")
                row.append(pres)
            self.prescribed.append(row)

    def __call__(self, step: Step) -> None:
        solver = step.solver
        if self.s_hist is None:
            self._setup(solver)
        coeffs = bdf_coefficients(step.order, step.dt, step.dt_prev)
        times3 = (step.t, step.t_hist[0], step.t_hist[1])
        un, um = step.u_hist[0], step.u_hist[1]
        sn, sm = self.s_hist
        nf = solver.free.size
        s_new = np.zeros_like(sn)
        rhs = np.zeros((nf + solver.ncon, len(self.h)))
        for k, (h, pair, pres) in enumerate(zip(self.h, self.models_pm, self.prescribed)):
            r = []
            for sign, m, pr in zip((1.0, -1.0), pair, pres):
                u1 = step.u.copy()
                if solver.p_dofs.size:
                    u1[solver.p_dofs] = pr.rhs(step.t)
                r.append(step_residual(m, u1, un + sign * h * sn[:, k], um + sign * h * sm[:, k],
                                       times3, coeffs, [self._state(m, t) for t in times3]))
            g = (r[0] - r[1]) / (2.0 * h)
            rhs[solver.order, k] = -g[solver.free]
            if solver.p_dofs.size:
                s_new[solver.p_dofs, k] = (pres[0].rhs(step.t) - pres[1].rhs(step.t)) / (2.0 * h)
        K, symmetric = solver.tangent
        inverse = solver.linear.factor(K, symmetric)
        for k in range(len(self.h)):
            s_new[solver.free, k] = inverse(rhs[:, k])[:nf][solver.order]
        if len(step.outputs):
            self.dU[step.outputs.start:step.outputs.stop] = interpolate_outputs(
                self.times, step.outputs, step.t_hist[0], step.t, step.t_hist, s_new,
                self.s_hist, step.n_accepted, self.span)
        self.s_hist = [s_new, sn]
        self.schedule.append(step.t)
        self._states = {key: st for key, st in self._states.items() if key[1] >= times3[1]}


def perturbation_steps(x: np.ndarray, typical: np.ndarray | None = None,
                       rel: float = REL_STEP) -> np.ndarray:
    """Central-difference steps: relative to |x|, or to a typical size where x is ~0."""
    typical = np.ones_like(x) if typical is None else np.asarray(typical, float)
    return rel * np.maximum(np.abs(x), typical)


def simulate_with_sensitivities(model_at: Callable[[np.ndarray], object], x, times, options,
                                typical=None, progress=None, model=None) -> Sensitivities:
    """One forward run of ``model_at(x)`` with du/dx by the direct method (see above).

    ``model_at`` builds the model at a design point (a mesh with the same node and
    element numbering for every x); ``typical`` sets the difference step of variables
    that may be 0 (default 1 in their unit).
    """
    x = np.atleast_1d(np.asarray(x, float))
    if options.integrator != "implicit":
        raise UserError("sensitivities need integrator = \"implicit\"")
    h = perturbation_steps(x, typical)
    model = model_at(x) if model is None else model
    if any(term.has_history for term in model.terms):
        raise UserError("direct sensitivities assume a residual without history; a term "
                        "with friction has one: use a derivative-free optimiser")
    pairs = []
    for k in range(x.size):
        e = np.zeros_like(x)
        e[k] = h[k]
        pairs.append((model_at(x + e), model_at(x - e)))
    for mp, mm in pairs:
        if mp.mesh.X.shape != model.mesh.X.shape or \
                not np.array_equal(mp.mesh.conn, model.mesh.conn):
            raise UserError("a design variable changes the mesh's node or element count; "
                            "sensitivities need the same numbering at every design point")
    times = np.asarray(times, float)
    direct = _DirectPass(pairs, h, times)
    result = model.simulate(times, options, progress, observer=direct)
    dX = np.stack([(mp.mesh.X - mm.mesh.X) / (2 * hk) for (mp, mm), hk in zip(pairs, h)],
                  axis=-1)
    if direct.dU is None:                       # a single output time: nothing moved
        direct.dU = np.zeros((len(times), model.mesh.n_dofs, x.size))
    return Sensitivities(result, x, direct.dU, dX, np.asarray(direct.schedule), h, pairs)


def metric_sensitivity(metric, sens: Sensitivities) -> np.ndarray:
    """d(metric of the final frame)/dp: the metric's position gradient along
    d(positions)/dp, plus its explicit dependence on the model at fixed positions."""
    P = sens.result.positions
    model = sens.result.model
    grad = metric_call(metric, "gradient", P, model)      # (nn, dim)
    total = np.einsum("nd,ndk->k", grad, sens.d_positions(-1))
    for k, (mp, mm) in enumerate(sens.models_pm):
        total[k] += (metric_value(metric, P, mp) - metric_value(metric, P, mm)) / (2 * sens.h[k])
    return total


def residual_sensitivity(metric, sens: Sensitivities) -> np.ndarray | None:
    """d(residuals)/dp (m, n_par) of a metric that is the norm of residuals (``residuals``
    and ``residuals_gradient``, e.g. shape_distance); None if it has none."""
    P = sens.result.positions
    model = sens.result.model
    r = metric_call(metric, "residuals", P, model)
    if r is None:
        return None
    dr = metric_call(metric, "residuals_gradient", P, model, rows=r.size)
    total = np.einsum("mnd,ndk->mk", dr, sens.d_positions(-1))
    for k, (mp, mm) in enumerate(sens.models_pm):
        total[:, k] += (metric_call(metric, "residuals", P, mp)
                        - metric_call(metric, "residuals", P, mm)) / (2 * sens.h[k])
    return total


def finite_difference_check(model_at, x, times, options, metrics: Sequence, k: int,
                            rel: float = 1e-4, schedule=None) -> np.ndarray:
    """Central differences of whole simulations for variable k (the independent reference
    the direct method is tested against); ``schedule`` replays a step sequence."""
    x = np.atleast_1d(np.asarray(x, float))
    hk = rel * max(abs(x[k]), 1.0)
    vals = []
    for sign in (1.0, -1.0):
        xs = x.copy()
        xs[k] += sign * hk
        m = model_at(xs)
        r = m.simulate(times, options, schedule=schedule)
        vals.append([metric_value(metric, r.positions, m, r.times) for metric in metrics])
    return (np.array(vals[0]) - np.array(vals[1])) / (2 * hk)
