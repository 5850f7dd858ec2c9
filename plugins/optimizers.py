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
``newton_scalar``
    One variable, with the exact derivative of the metric (direct sensitivities, one
    simulation each): Newton steps on D − T, which reach a root in a few evaluations,
    and where the metric only touches the target (the chord of Fig. 2(b)'s ring has a
    minimum of 0.08 mm, no root) the cut of r's tangents at the ends of the bracket that
    the sign of dJ/dx gives: such a minimum is the kink where two distances that cannot
    vanish at once cross, and the cut finds it in a step or two.
``nelder_mead``
    Several variables at once (the paper's stated future work), bounded simplex search.
``lbfgsb``
    Quasi-Newton with box bounds on J and its exact gradient dJ/dx: every evaluation is
    one simulation with direct sensitivities (:mod:`fourdp.design.sensitivity`).
``slsqp``
    Sequential quadratic programming: the same gradients, bounds and the metric
    constraints ``[[design.constraints]]`` (lower ≤ D_j ≤ upper) with their gradients.
``least_squares``
    J is a sum of squared residuals (D_i − T_i)/s_i (a shape target: one signed distance
    per point): a trust-region Gauss–Newton (scipy ``least_squares``, bounds) on the
    residuals with their exact jacobian — the fewest simulations when the targets can be
    met.
``cmaes``
    CMA-ES (the ``cma`` package) and ``differential_evolution`` (scipy): population
    methods for rugged, multi-modal problems (a material distribution); every generation
    is simulated at once through a study executor's parallel map (``executor`` =
    serial | processes | dask, ``workers``).

The gradient and population methods work on the variables scaled to [0, 1] by their
bounds, so a length in mm and a fraction weigh alike.
"""

from __future__ import annotations

import numpy as np

import fourdp
from fourdp.design import Optimizer, Outcome
from fourdp.errors import UserError


class BoundedScalar(Optimizer):
    name = "bounded_scalar"
    description = "golden section + parabolic interpolation (MATLAB fminbnd)"
    max_variables = 1

    defaults = {"xtol": 1e-4, "max_evaluations": 500}

    def run(self, problem) -> Outcome:
        from scipy import optimize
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
        from scipy import optimize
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


#: newton_scalar stops on a cut that moves less than xtol once both bracket ends are
#: within this many xtol (their tangents then hold to the kink)
NEAR = 200


class NewtonScalar(Optimizer):
    name = "newton_scalar"
    description = "Newton on D − T with exact derivatives; tangent cuts (or a secant on dJ/dx) at a touching minimum"
    max_variables = 1

    defaults = {"xtol": 1e-4, "max_evaluations": 30}

    def run(self, problem) -> Outcome:
        (lo, hi), = problem.bounds
        a, b = lo, hi                     # the minimiser of J lies in [a, b]
        ta = tb = None                    # (r, dr/dx, dJ/dx) at a and b where evaluated
        x = float(np.clip(problem.x0[0], lo, hi))
        push = 0.0                        # the safeguard's step, growing while it repeats
        kinked = True                     # the cut's model holds (see below)
        predicted = None                  # r the last cut predicted at its point
        for _ in range(self.max_evaluations):
            ev = problem.evaluate([x], gradient=True)
            r = ev.metric - problem.target
            dr = float(np.asarray(ev.jacobian)[0, 0])
            g = float(ev.gradient[0])
            if g == 0.0 or r == 0.0:
                return Outcome(np.array([x]), True, "dJ/dx = 0: the target met or a minimum")
            if predicted is not None and abs(r - predicted[0]) > 0.5 * abs(predicted[1] - predicted[0]):
                kinked = False            # a smooth minimum: the tangents undercut it
            predicted = None
            if g < 0:
                a, ta = x, (r, dr, g)
            else:
                b, tb = x, (r, dr, g)
            if b - a <= 1.5 * self.xtol:
                break
            # Newton on the residual (Gauss–Newton on J): quadratic to a root
            touching = ta is not None and tb is not None and ta[0] * tb[0] > 0
            nxt = x - r / dr if dr != 0.0 and not touching else np.inf
            if a < nxt < b:
                if abs(nxt - x) < self.xtol:
                    break                    # Newton converged
                x = float(nxt)
                continue
            # where Newton would leave the bracket, or r has one sign at both ends (a
            # touching minimum): a metric that touches is usually the kink of two
            # distances that cannot vanish at once (the ring's two end points), which the
            # cut of r's tangents at the bracket's ends finds in one step once both are
            # near; where the cut mispredicts r (a smooth minimum), the secant on dJ/dx
            nxt = 0.5 * (a + b)
            if ta is not None and tb is not None:
                (ra, sa, ga), (rb, sb, gb) = ta, tb
                if kinked and sa != sb:
                    nxt = (rb - ra + sa * a - sb * b) / (sa - sb)
                    predicted = (ra + sa * (nxt - a), min(ra, rb))
                elif gb != ga:
                    nxt = a - ga * (b - a) / (gb - ga)
            inside = a < nxt < b
            if inside and abs(nxt - x) < self.xtol and b - a <= NEAR * self.xtol:
                break                        # both ends near: the step is final
            if not inside or abs(nxt - x) < 10 * self.xtol:
                # a step that stalls at the end just evaluated, or leaves the bracket,
                # proves nothing (a cut or secant with a far end is only as good as that
                # end): step from it towards the other end, by 1% of the bracket (at least
                # 10 xtol) and 4× more each time, so that a near end replaces the far one
                push = max(4.0 * push, 10 * self.xtol, 0.01 * (b - a))
                nxt = a + push if x == a else b - push if x == b else 0.5 * (a + b)
                predicted = None
            else:
                push = 0.0
            nxt = min(max(nxt, a + self.xtol), b - self.xtol) if b - a > 2 * self.xtol \
                else 0.5 * (a + b)
            x = float(nxt)
        else:
            return Outcome(np.array([x]), False, f"stopped after {self.max_evaluations} "
                           "evaluations")
        best = min((e for e in problem.history if e.gradient is not None),
                   key=lambda e: e.objective)
        return Outcome(np.array(best.x, float), True,
                       f"converged: the minimiser of J in [{a:.6g}, {b:.6g}]")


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
        from scipy import optimize
        res = optimize.minimize(problem.objective, problem.x0, method="Nelder-Mead",
                                bounds=problem.bounds,
                                options=dict(xatol=self.xtol, fatol=self.ftol,
                                             maxfev=self.max_evaluations))
        return Outcome(np.asarray(res.x, float), bool(res.success), str(res.message))


class _Scaled:
    """The design box mapped to [0, 1]ⁿ: z ↔ x = lower + z·(upper − lower)."""

    def __init__(self, problem):
        self.lo, hi = problem.bounds.T
        self.width = hi - self.lo
        self.z0 = (problem.x0 - self.lo) / self.width

    def x(self, z):
        return self.lo + np.clip(np.asarray(z, float), 0.0, 1.0) * self.width


class LBFGSB(Optimizer):
    name = "lbfgsb"
    description = "L-BFGS-B on J with exact gradients from direct sensitivities (bounds)"

    defaults = {"ftol": 1e-12, "gtol": 1e-9, "max_evaluations": 200}

    def run(self, problem) -> Outcome:
        from scipy import optimize
        box = _Scaled(problem)

        def fun(z):
            J, g = problem.value_and_gradient(box.x(z))
            return J, g * box.width

        res = optimize.minimize(fun, box.z0, jac=True, method="L-BFGS-B",
                                bounds=[(0.0, 1.0)] * box.z0.size,
                                options=dict(ftol=self.ftol, gtol=self.gtol,
                                             maxfun=self.max_evaluations))
        return Outcome(box.x(res.x), bool(res.success), str(res.message))


class SLSQP(Optimizer):
    name = "slsqp"
    description = "SLSQP with exact gradients: bounds and metric constraints"
    constraints = True

    defaults = {"ftol": 1e-12, "max_evaluations": 100}

    def run(self, problem) -> Outcome:
        from scipy import optimize
        box = _Scaled(problem)
        n_obj = problem.targets.size

        def ev(z):
            return problem.evaluate(box.x(z), gradient=True)

        cons = []
        for c in problem.constraints:
            i = n_obj + c.index
            for bound, sign in ((c.lower, 1.0), (c.upper, -1.0)):
                if bound is None:
                    continue
                cons.append({"type": "ineq",
                             "fun": lambda z, i=i, b=bound, s=sign: s * (ev(z).metrics[i] - b),
                             "jac": lambda z, i=i, s=sign: s * ev(z).jacobian[i] * box.width})
        res = optimize.minimize(lambda z: ev(z).objective, box.z0,
                                jac=lambda z: ev(z).gradient * box.width, method="SLSQP",
                                bounds=[(0.0, 1.0)] * box.z0.size, constraints=cons,
                                options=dict(ftol=self.ftol, maxiter=self.max_evaluations))
        return Outcome(box.x(res.x), bool(res.success), str(res.message))


class LeastSquares(Optimizer):
    name = "least_squares"
    description = "trust-region Gauss–Newton on the residuals, exact jacobians (bounds)"

    defaults = {"xtol": 1e-10, "ftol": 1e-12, "gtol": 1e-12, "max_evaluations": 100}

    def run(self, problem) -> Outcome:
        """J = Σ r_i², r_i = (D_i − T_i)/s_i — or a metric's own residuals (the signed
        distances of shape_distance's points) when its target is 0: the sensitivities give
        their jacobian, so Gauss–Newton needs no second derivatives."""
        from scipy import optimize
        box = _Scaled(problem)
        n = problem.targets.size

        def ev(z):
            return problem.evaluate(box.x(z), gradient=True)

        def residuals(z):
            e = ev(z)
            if e.residuals is not None:          # a metric's own residuals (shape points)
                return e.residuals
            return (e.metrics[:n] - problem.targets) / problem.scales

        def jacobian(z):
            e = ev(z)
            if e.residual_jacobian is not None:
                return e.residual_jacobian * box.width
            return e.jacobian[:n] / problem.scales[:, None] * box.width

        res = optimize.least_squares(residuals, box.z0, jac=jacobian,
            bounds=(0.0, 1.0), method="trf", xtol=self.xtol, ftol=self.ftol, gtol=self.gtol,
            max_nfev=self.max_evaluations)
        return Outcome(box.x(res.x), bool(res.success), str(res.message))


class _Population(Optimizer):
    """Shared by the population methods: a generation is simulated through an executor."""

    choices = {"executor": ("serial", "processes", "dask")}

    def generation(self, problem, box, Z, map_) -> np.ndarray:
        evs = problem.evaluate_many([box.x(z) for z in Z], map_)
        return np.array([e.objective for e in evs])

    def mapper(self):
        from fourdp.study.executors import make_executor
        return make_executor(self.executor, self.workers or None).mapper()


class CMAES(_Population):
    name = "cmaes"
    description = "CMA-ES (cma package), each generation simulated in parallel"

    defaults = {"sigma": 0.3, "population": 0, "max_evaluations": 400, "xtol": 1e-4,
                "ftol": 1e-10, "seed": 1, "executor": "processes", "workers": 0}

    def run(self, problem) -> Outcome:
        try:
            import cma
        except ImportError:
            raise UserError("optimizer 'cmaes' needs the cma package: pip install cma") from None
        box = _Scaled(problem)
        opts = {"bounds": [0.0, 1.0], "maxfevals": self.max_evaluations, "seed": self.seed,
                "tolx": self.xtol, "tolfun": self.ftol, "verbose": -9}
        if self.population:
            opts["popsize"] = self.population
        es = cma.CMAEvolutionStrategy(box.z0, self.sigma, opts)
        with self.mapper() as map_:
            while not es.stop():
                Z = es.ask()
                es.tell(Z, list(self.generation(problem, box, Z, map_)))
        best = problem.best()
        stop = ", ".join(f"{k} = {v:g}" if isinstance(v, float) else str(k)
                         for k, v in es.stop().items())
        return Outcome(best.x, "maxfevals" not in es.stop(), f"CMA-ES stopped: {stop}")


class DifferentialEvolution(_Population):
    name = "differential_evolution"
    description = "scipy differential evolution, each generation simulated in parallel"

    defaults = {"population": 10, "max_evaluations": 400, "ftol": 1e-6, "seed": 1,
                "executor": "processes", "workers": 0}

    def run(self, problem) -> Outcome:
        from scipy import optimize
        box = _Scaled(problem)
        n = box.z0.size
        size = self.population * n
        with self.mapper() as map_:
            res = optimize.differential_evolution(
                lambda Z: self.generation(problem, box, np.asarray(Z).T, map_),
                [(0.0, 1.0)] * n, x0=box.z0, popsize=self.population, tol=self.ftol,
                maxiter=max(1, self.max_evaluations // size - 1), seed=self.seed,
                polish=False, vectorized=True, updating="deferred")
        return Outcome(box.x(res.x), bool(res.success), str(res.message))


@fourdp.hookimpl
def fourdp_register_optimizers():
    return [BoundedScalar, BracketRoot, NewtonScalar, NelderMead, LBFGSB, SLSQP, LeastSquares,
            CMAES, DifferentialEvolution]
