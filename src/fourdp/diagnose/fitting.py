"""Fitting a candidate to a recording with the FE in the loop.

:func:`fit` minimises Σ((x_rec − x_sim(θ)) / σ)² over the parameters θ inside their
bounds: bounded trust-region least squares (``scipy.optimize.least_squares``, TRF) on
parameters mapped to [0, 1] (log-uniformly when a range spans decades), the Jacobian by
forward differences of whole simulations (steps of 2% of the range, well above the
solver's own tolerance), started from the best of a short scan of the range (two or
more parameters: the diagonal and a few quasi-random interior points) or from warm
starts (a previous fit), with a budget of simulations. A fresh fit that ends on a bound
is restarted once from the interior and the better of the two kept; a parameter that
stays on its bound is flagged (``Fit.at_bound``). The parameters' standard
errors come from the Jacobian at the optimum, cov = (JᵀJ)⁻¹ · max(1, χ²/(n − k)).
"""

from __future__ import annotations

import copy
import functools
import math
import time as _time
from dataclasses import dataclass, field, replace

import numpy as np

from .candidates import Candidate, ModelContext, Parameter, candidate_apply, candidate_parameters
from .residuals import Observations, Simulated, Simulator, rms

#: forward-difference step in the normalised parameter (fraction of the range)
DIFF_STEP = 0.02
#: stop when a step moves the parameters by less than this fraction of their range …
XTOL = 2e-3
#: … or lowers χ² by less than this fraction (immaterial to any ranking)
FTOL = 1e-3
#: extra simulations per parameter beyond the first, for a fresh fit of two or more
#: parameters: the quasi-random global phase and a restart from the interior
RESTART_BUDGET = 6



@dataclass
class Fit:
    """A candidate fitted to (part of) a recording."""

    name: str
    title: str
    values: dict[str, float]
    errors: dict[str, float]               # 1σ, in the parameters' units (inf: unconstrained)
    units: dict[str, str]
    chi2: float                            # Σ (r/σ)² over the fitted observations
    n: int                                 # observations fitted
    k: int                                 # parameters fitted
    rms: float                             # mm
    simulations: int
    wall_time: float
    message: str
    at_bound: list[str] = field(default_factory=list)
    simulated: Simulated | None = None     # the best model seen through the markers
    z: np.ndarray | None = None
    candidate: Candidate | None = None
    data: dict | None = None               # the best model's tables
    heldout: dict | None = None            # filled by the ranking
    note: str = ""
    residual: np.ndarray | None = None     # (n,) mm, recorded − simulated
    jac_mm: np.ndarray | None = None       # (n, k) ∂residual/∂z in mm
    params: list[Parameter] = field(default_factory=list)

    def rescore(self, sigma: float) -> None:
        """χ² and the parameters' errors for another noise level σ (mm); the fitted
        values do not depend on σ."""
        self.chi2 = float(np.sum((self.residual / sigma) ** 2))
        if self.params:
            jac = None if self.jac_mm is None else self.jac_mm / sigma
            self.errors = _errors(self.params, self.z, jac, self.chi2, self.n)

    @property
    def aic(self) -> float:
        return self.chi2 + 2 * self.k

    @property
    def bic(self) -> float:
        return self.chi2 + self.k * math.log(max(self.n, 1))

    def row(self) -> dict:
        return {"candidate": self.name, "title": self.title,
                "parameters": {k: {"value": v, "error": self.errors.get(k, float("nan")),
                                   "unit": self.units.get(k, "")} for k, v in self.values.items()},
                "chi2": self.chi2, "n": self.n, "k": self.k, "aic": self.aic, "bic": self.bic,
                "rms_mm": self.rms, "simulations": self.simulations,
                "wall_time_s": self.wall_time, "at_bound": self.at_bound,
                "heldout": self.heldout, "message": self.message, "note": self.note}


class _Budget(Exception):
    pass


def _key(z) -> tuple:
    return tuple(np.round(np.clip(np.asarray(z, float), 0.0, 1.0), 12))


class Objective:
    """z (normalised parameters) → normalised residuals (r/σ), one simulation each,
    remembered so that repeated points cost nothing; keeps the best point seen."""

    def __init__(self, candidate: Candidate, params: list[Parameter], ctx: ModelContext,
                 simulator: Simulator, obs: Observations, sigma: float, budget: int):
        self.candidate, self.params, self.ctx = candidate, params, ctx
        self.simulator, self.obs, self.sigma = simulator, obs, sigma
        self.budget = budget
        self.cache: dict[tuple, tuple[np.ndarray, Simulated | None, dict]] = {}
        self.best: tuple[float, np.ndarray] | None = None
        self.runs = 0
        self._remote: set[tuple] = set()     # keys a worker simulated (its model is there)

    def values(self, z) -> dict[str, float]:
        return {p.name: p.from_unit(zi) for p, zi in zip(self.params, z)}

    def tables(self, z) -> dict:
        return candidate_apply(self.candidate, copy.deepcopy(self.ctx.data), self.values(z),
                               self.ctx)

    def __call__(self, z) -> np.ndarray:
        z = np.clip(np.asarray(z, float), 0.0, 1.0)
        key = _key(z)
        if key not in self.cache:
            if self.runs >= self.budget:
                raise _Budget()
            self.runs += 1
            self._store(z, self._evaluate(z))
        return self.cache[key][0]

    def _evaluate(self, z) -> tuple[np.ndarray, Simulated | None, dict]:
        data = self.tables(z)
        sim = self.simulator.run(data)
        if sim is None:           # the solver failed: worse than anything it could reach
            return np.full(self.obs.n, 1e3), None, data
        return self.obs.residual(sim.markers) / self.sigma, sim, data

    def _store(self, z, entry) -> None:
        self.cache[_key(z)] = entry
        chi2 = float(entry[0] @ entry[0])
        if self.best is None or chi2 < self.best[0]:
            self.best = (chi2, z.copy())

    def prefetch(self, zs) -> None:
        """Simulate the points of ``zs`` not yet known all at once, over the simulator's
        workers (a finite-difference jacobian's columns are independent), stored in the
        order one-by-one calls would take them: the same cache, budget and best point. A
        child's model stays there (:meth:`entry` rebuilds it when asked for)."""
        todo, seen = [], set()
        for z in zs:
            z = np.clip(np.asarray(z, float), 0.0, 1.0)
            if _key(z) not in self.cache and _key(z) not in seen:
                seen.add(_key(z))
                todo.append(z)
        todo = todo[:max(self.budget - self.runs, 0)]
        if len(todo) < 2 or getattr(self.simulator, "workers", 1) <= 1:
            return                          # (a simulator of one process, or a stand-in)

        def one(z, in_child: bool):
            res, sim, data = self._evaluate(z)
            if in_child and sim is not None:
                sim = replace(sim, model=None)
            return res, sim, data

        for z, entry in zip(todo, self.simulator.spread(one, todo)):
            self.runs += 1
            self._store(z, entry)
            self._remote.add(_key(z))

    def jacobian_map(self, fun, points) -> list:
        """The ``workers`` map of scipy's least squares: the finite-difference points
        prefetched at once, then ``fun`` (scipy's wrapper of this objective, on w = 1 + z)
        at each, from the cache."""
        points = list(points)
        self.prefetch([np.asarray(w, float) - 1.0 for w in points])
        return [fun(w) for w in points]

    def entry(self, z) -> tuple[np.ndarray, Simulated | None, dict]:
        """The cached (residual, simulation, tables) at z, the simulation's model rebuilt
        if a worker ran it."""
        key = _key(z)
        res, sim, data = self.cache[key]
        if key in self._remote:
            self._remote.discard(key)
            if sim is not None:
                sim = replace(sim, model=self.simulator.build(data).model)
                self.cache[key] = (res, sim, data)
        return res, sim, data


def fit(candidate: Candidate, ctx: ModelContext, simulator: Simulator, obs: Observations,
        sigma: float, *, starts: list[dict] | None = None, budget: int = 30,
        scan: int = 3) -> Fit:
    """Fit ``candidate``'s parameters to observations ``obs`` (noise ``sigma`` mm).

    ``starts`` are warm starts ({name: value}); without them the candidate's start and a
    scan of ``scan`` points per parameter (one parameter) or along the diagonal (more)
    are tried and the best begins the least-squares iterations.
    """
    t0 = _time.perf_counter()
    params = candidate_parameters(candidate, ctx)
    k = len(params)
    sims0 = simulator.simulations
    if not starts and k >= 2:
        budget += RESTART_BUDGET * (k - 1)      # the global phase and a restart
    f = Objective(candidate, params, ctx, simulator, obs, sigma, budget)
    message = ""
    try:
        if starts:
            z_starts = [np.array([p.to_unit(s.get(p.name, p.start)) for p in params])
                        for s in starts]
        else:
            z_starts = [np.array([p.to_unit(p.start) for p in params])]
            if scan:
                z_starts += _global_starts(k, scan)
        chi = []
        for z in z_starts:
            r = f(z)
            chi.append(float(r @ r))
        ranked = [z_starts[i] for i in np.argsort(chi, kind="stable")]
        z_best, jac, message = _descend(f, ranked[0], budget)
        stuck = _at_bound(z_best)
        if stuck and k >= 2 and f.runs < f.budget:
            # a fit that ends on a bound is restarted from the interior (the next-best
            # start, with the stuck parameters moved to mid-range); the better one stays
            z1 = (ranked[1] if len(ranked) > 1 else z_best).copy()
            z1[stuck] = 0.5
            z_r, jac_r, msg_r = _descend(f, z1, budget)
            r_old, r_new = f(z_best), f(z_r)
            if float(r_new @ r_new) < float(r_old @ r_old):
                z_best, jac, message = z_r, jac_r, msg_r + " (after a restart from the interior)"
    except _Budget:
        message = f"stopped at the budget of {budget} simulations"
        jac = None
        z_best = f.best[1]
    chi_at = float(f(z_best) @ f(z_best)) if _key(z_best) in f.cache else np.inf
    if f.best[0] < chi_at:
        z_best, jac = f.best[1], None
    resid, sim, data = f.entry(z_best)
    chi2 = float(resid @ resid)
    if jac is None:
        f.budget = f.runs + k           # the uncertainty needs one more Jacobian
        jac = _jacobian(f, z_best)
    values = f.values(z_best)
    errors = _errors(params, z_best, jac, chi2, obs.n)
    at_bound = [params[i].name for i in _at_bound(z_best)]
    r_mm = resid * sigma
    return Fit(candidate.name, candidate.title, values, errors,
               {p.name: p.unit for p in params}, chi2, obs.n, k, rms(r_mm),
               simulator.simulations - sims0, _time.perf_counter() - t0, message, at_bound,
               sim, z_best, candidate, data, note=candidate.note(ctx), residual=r_mm,
               jac_mm=None if jac is None else jac * sigma, params=params)


def _global_starts(k: int, scan: int) -> list[np.ndarray]:
    """The coarse global phase: one parameter, a scan of its range; more, the diagonal
    and a few quasi-random (Halton) points in the interior of the box, so that a valley
    away from the diagonal is not missed."""
    from scipy.stats import qmc
    if k == 1:
        return [np.full(1, g) for g in np.linspace(0.1, 0.9, scan)]
    out = [np.full(k, g) for g in np.linspace(0.1, 0.9, max(scan - 1, 1))]
    points = qmc.Halton(d=k, scramble=False).random(2 * k + 1)[1:]   # skip the origin
    return out + [0.1 + 0.8 * z for z in points]


@functools.cache
def _lsq_takes_workers() -> bool:
    """Whether scipy's least squares evaluates its finite-difference jacobian through a
    ``workers`` map (scipy ≥ 1.16); older ones run the columns one by one."""
    import inspect
    from scipy.optimize import least_squares
    return "workers" in inspect.signature(least_squares).parameters


def _descend(f: Objective, z0: np.ndarray, budget: int):
    """Bounded trust-region least squares from z0; returns (z, jacobian, message).
    Raises :class:`_Budget` when the budget runs out."""
    from scipy.optimize import least_squares
    k = z0.size
    # a start on the bound would make the forward difference leave the box
    z0 = np.clip(z0, 1e-3, 1 - 1e-3)
    # iterate on w = 1 + z ∈ [1, 2]: scipy's relative step and xtol then act as
    # absolute fractions of the range, also for a parameter converging to a bound at 0
    parallel = {"workers": f.jacobian_map} if _lsq_takes_workers() else {}
    res = least_squares(lambda w: f(w - 1.0), z0 + 1.0, bounds=(np.ones(k), 2 * np.ones(k)),
                        method="trf", diff_step=DIFF_STEP / 1.5, x_scale=np.ones(k),
                        xtol=XTOL, ftol=FTOL, gtol=1e-8, max_nfev=budget, **parallel)
    return np.clip(res.x - 1.0, 0.0, 1.0), res.jac, res.message


def _at_bound(z: np.ndarray) -> list[int]:
    return [i for i, zi in enumerate(z) if zi <= 1e-3 or zi >= 1 - 1e-3]


def _jacobian(f: Objective, z: np.ndarray) -> np.ndarray | None:
    """Forward differences at z (inside the box), or None if the budget is spent."""
    r0 = f(z)
    J = np.empty((r0.size, z.size))
    steps = [DIFF_STEP if zi + DIFF_STEP <= 1.0 else -DIFF_STEP for zi in z]
    points = [z + h * np.eye(z.size)[i] for i, h in enumerate(steps)]
    f.prefetch(points)
    try:
        for i, (h, zh) in enumerate(zip(steps, points)):
            J[:, i] = (f(zh) - r0) / h
    except _Budget:
        return None
    return J


def _errors(params, z, jac, chi2, n) -> dict[str, float]:
    """1σ from cov = (JᵀJ)⁻¹ · max(1, χ²/(n − k)); a direction the data do not constrain
    (a zero eigenvalue of JᵀJ) makes the parameters in it ±inf."""
    k = len(params)
    if jac is None or n <= k:
        return {p.name: float("inf") for p in params}
    w, V = np.linalg.eigh(jac.T @ jac)
    scale = max(1.0, chi2 / (n - k))
    small = w <= 1e-10 * max(float(w.max()), 1e-300)
    out = {}
    for i, p in enumerate(params):
        if np.any(small & (V[i] ** 2 > 1e-6)):
            out[p.name] = float("inf")
        else:
            var = float(np.sum(V[i, ~small] ** 2 / w[~small])) * scale
            out[p.name] = abs(p.derivative(z[i])) * math.sqrt(var)
    return out


def nominal_fit(simulator: Simulator, ctx: ModelContext, obs: Observations,
                sigma: float, simulated: Simulated | None = None) -> Fit:
    """The nominal model as a 'fit' with no parameters (the baseline of the ranking)."""
    sim = simulated or simulator.run(copy.deepcopy(ctx.data))
    r = obs.residual(sim.markers)
    return Fit("nominal", "the model as given (nothing added)", {}, {}, {},
               float(np.sum((r / sigma) ** 2)), obs.n, 0, rms(r), 1, 0.0, "", [], sim,
               np.zeros(0), None, ctx.data, residual=r)
