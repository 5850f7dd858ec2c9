"""Optimisers for the inverse-design loop.

``bounded_scalar``
    The paper's choice: MATLAB ``fminbnd`` — Brent's golden-section search with parabolic
    interpolation on a bounded interval — here scipy's implementation of the same
    algorithm, with fminbnd's default tolerances (TolX 1e-4, at most 500 evaluations).
``bracket_root``
    For metrics monotonic in the variable: Brent's root finding on D_pred − D_target,
    which needs far fewer simulations than minimising the square. It evaluates both
    bounds first; without a sign change it looks at the midpoint: monotonic there → the
    target is out of reach and the closer bound is the answer (3 simulations); otherwise
    (a minimum inside, like a strip's chord near a closed ring) it falls back to
    ``bounded_scalar`` and says so. With ``signed = true`` it uses the metric's
    natural sign where it has one (the chord of a strip curling past a ring turns
    negative), which turns a touching minimum into a root — but a root of a different
    quantity: for the free ring the mean signed chord vanishes between the closure of
    the bottom and of the top end points, not where their mean distance is smallest.
``nelder_mead``
    Several variables at once (the paper's stated future work), bounded simplex search.
"""

from __future__ import annotations

import numpy as np
from scipy import optimize

import fourdp
from fourdp.design import Optimizer, Outcome


class BoundedScalar(Optimizer):
    name = "bounded_scalar"
    description = "golden section + parabolic interpolation (MATLAB fminbnd)"
    max_variables = 1

    defaults = {"xtol": 1e-4, "max_evaluations": 500}

    def run(self, problem) -> Outcome:
        (lo, hi), = problem.bounds
        res = optimize.minimize_scalar(lambda x: problem.objective([x]), bounds=(lo, hi),
                                       method="bounded",
                                       options=dict(xatol=self.xtol, maxiter=self.max_evaluations))
        return Outcome(np.array([res.x]), bool(res.success), str(res.message))


class BracketRoot(Optimizer):
    name = "bracket_root"
    description = "Brent root finding on D_pred − D_target (monotonic metrics), falls back to bounded_scalar"
    max_variables = 1

    defaults = {"xtol": 1e-5, "max_evaluations": 100, "signed": False}

    def _residual(self, problem, x) -> float:
        ev = problem.evaluate([x])
        return (ev.signed if self.signed else ev.metric) - problem.target

    def run(self, problem) -> Outcome:
        (lo, hi), = problem.bounds
        r_lo, r_hi = self._residual(problem, lo), self._residual(problem, hi)
        if r_lo == 0.0 or r_hi == 0.0:
            x = lo if r_lo == 0.0 else hi
            return Outcome(np.array([x]), True, "target met at a bound")
        if np.sign(r_lo) == np.sign(r_hi):
            # out of reach if the residual is monotonic: a midpoint between the two bound
            # values says so for one more simulation, and the closer bound is the answer
            r_mid = self._residual(problem, 0.5 * (lo + hi))
            if np.sign(r_mid) == np.sign(r_lo) and min(r_lo, r_hi) <= r_mid <= max(r_lo, r_hi):
                x = lo if abs(r_lo) <= abs(r_hi) else hi
                return Outcome(np.array([x]), True,
                               "no sign change of D_pred − D_target between the bounds and "
                               "monotonic through the midpoint: the target is out of reach, "
                               "the closer bound is the closest design")
            out = BoundedScalar(max_evaluations=self.max_evaluations).run(problem)
            out.message = ("no sign change of D_pred − D_target between the bounds and not "
                           "monotonic (a minimum inside?): fell back to bounded_scalar; "
                           + out.message)
            return out
        x, info = optimize.brentq(lambda x: self._residual(problem, x), lo, hi, xtol=self.xtol,
                                  maxiter=self.max_evaluations, full_output=True,
                                  disp=False)
        monotonic = _monotonic(problem, self.signed)
        msg = "root bracketed and found" + ("" if monotonic else
                                           "; the evaluated residuals are not monotonic in x")
        return Outcome(np.array([x]), bool(info.converged), msg)


def _monotonic(problem, signed: bool) -> bool:
    pts = sorted((e.x[0], e.signed if signed else e.metric) for e in problem.history)
    d = np.diff([p[1] for p in pts])
    return bool(np.all(d >= 0) or np.all(d <= 0))


class NelderMead(Optimizer):
    name = "nelder_mead"
    description = "bounded Nelder–Mead simplex for several variables"
    max_variables = None

    defaults = {"xtol": 1e-4, "ftol": 1e-10, "max_evaluations": 400}

    def run(self, problem) -> Outcome:
        res = optimize.minimize(problem.objective, problem.x0, method="Nelder-Mead",
                                bounds=problem.bounds,
                                options=dict(xatol=self.xtol, fatol=self.ftol,
                                             maxfev=self.max_evaluations))
        return Outcome(np.asarray(res.x, float), bool(res.success), str(res.message))


@fourdp.hookimpl
def fourdp_register_optimizers():
    return [BoundedScalar, BracketRoot, NelderMead]
