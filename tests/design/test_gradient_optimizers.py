"""Gradient and population optimisers on design problems with analytic metrics (no finite
elements), whose minimisers are known in closed form; objectives, constraints and the
parallel evaluation of a population.

References: the metrics D = (x0 + x1², x0 − x1) meet targets (3, 1) exactly at
x = (2, 1) (substitute); with the constraint D_2 = x0 ≤ 1.5 on J = Σ(D − T)² the KKT
point is found by hand (below); the population methods must find the known minimiser
of a separable quadratic in [0, 1]⁸ (the shape of the material-distribution problem).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import optimize

import fourdp
from fourdp.design import DesignProblem, Variable
from fourdp.design.problem import Constraint, Simulated


def optimizer(name, **options):
    return fourdp.plugin_manager().optimizers.get(name)(**options)


class TwoMetrics:
    """D(x) = (x0 + x1², x0 − x1[, x0]) with its jacobian; picklable (module level)."""

    def __init__(self, with_constraint=False):
        self.with_constraint = with_constraint
        self.calls = 0

    def __call__(self, x, gradient=False):
        self.calls += 1
        D = [x[0] + x[1] ** 2, x[0] - x[1]]
        jac = [[1.0, 2 * x[1]], [1.0, -1.0]]
        if self.with_constraint:
            D.append(x[0])
            jac.append([1.0, 0.0])
        return Simulated(np.array(D), D[0], np.zeros((2, 2)), {"steps": 1},
                         np.array(jac) if gradient else None)


def two_metric_problem(constraint=None):
    variables = [Variable("p.a", 0.0, 4.0, 3.5), Variable("p.b", -1.0, 3.0, 0.0)]
    return DesignProblem(variables, 3.0, TwoMetrics(constraint is not None),
                         targets=[3.0, 1.0], scales=[1.0, 1.0],
                         constraints=[constraint] if constraint else [])


@pytest.mark.parametrize("name", ["lbfgsb", "slsqp", "least_squares"])
def test_gradient_optimisers_meet_two_targets(name):
    """Both targets met at x = (2, 1) (J = 0), with exact gradients from the problem."""
    p = two_metric_problem()
    out = optimizer(name).run(p)
    assert out.x == pytest.approx([2.0, 1.0], abs=1e-5)
    assert p.evaluate(out.x).objective < 1e-9
    assert all(ev.gradient is not None for ev in p.history)


def test_value_and_gradient_is_the_chain_rule():
    """dJ/dx = 2 Σ (D_i − T_i)/s_i² · dD_i/dx, against central differences of J."""
    p = DesignProblem([Variable("p.a", 0, 4), Variable("p.b", -1, 3)], 3.0, TwoMetrics(),
                      targets=[3.0, 1.0], scales=[0.5, 2.0])
    x = np.array([1.3, 0.4])
    J, g = p.value_and_gradient(x)
    fd = optimize.approx_fprime(x, p.objective, 1e-7)
    assert J == pytest.approx(((1.3 + 0.16 - 3) / 0.5) ** 2 + ((0.9 - 1) / 2) ** 2)
    assert g == pytest.approx(fd, rel=1e-5)


def test_slsqp_honours_a_metric_constraint():
    """With x0 ≤ 1.5 the targets cannot both be met. KKT with the constraint active:
    x0 = 1.5 and dJ/dx1 = 2(1.5 + x1² − 3)·2x1 − 2(0.5 − x1) = 0 (a cubic, root by
    brentq), with dJ/dx0 < 0 there (J would grow x0: a positive multiplier)."""
    def dj(b):
        return 2 * (1.5 + b * b - 3) * 2 * b - 2 * (0.5 - b)
    x1 = optimize.brentq(dj, 0.5, 2.0)
    assert 2 * (1.5 + x1 * x1 - 3) + 2 * (0.5 - x1) < 0
    p = two_metric_problem(Constraint("x0", 0, None, 1.5))
    out = optimizer("slsqp").run(p)
    assert out.x == pytest.approx([1.5, x1], abs=1e-5)
    assert p.reached(p.evaluate(out.x), [10.0, 10.0])          # feasible
    assert not p.reached(p.evaluate([2.0, 1.0]), [10.0, 10.0])  # the free optimum is not


class Quadratic:
    """D(x) = |x − x*| over [0, 1]⁸ (one metric, target 0): minimum at x*."""

    X_STAR = np.array([0.1, 0.9, 0.0, 0.3, 0.5, 0.6, 0.6, 1.0])

    def __call__(self, x, gradient=False):
        d = float(np.linalg.norm(np.asarray(x) - self.X_STAR))
        return d, d, np.zeros((2, 2)), {"steps": 1}


@pytest.mark.parametrize("name,options", [
    ("cmaes", {"executor": "serial", "max_evaluations": 1500, "sigma": 0.3}),
    ("differential_evolution", {"executor": "serial", "max_evaluations": 6000,
                                "population": 15, "ftol": 1e-10}),
])
def test_population_optimisers_find_the_known_minimiser(name, options):
    variables = [Variable(f"p.x{i}", 0.0, 1.0, 0.5) for i in range(8)]
    p = DesignProblem(variables, 0.0, Quadratic())
    out = optimizer(name, **options).run(p)
    assert np.abs(out.x - Quadratic.X_STAR).max() < 2e-2
    assert p.simulations <= options["max_evaluations"] + 200


@pytest.mark.parametrize("executor", ["processes", "dask"])
def test_a_generation_runs_in_workers(executor):
    """evaluate_many through an executor's parallel map (worker processes, a Dask
    LocalCluster) gives the same evaluations as in this process, each point once, in the
    order asked."""
    from fourdp.study.executors import make_executor
    points = [[0.5, 0.5], [1.0, 0.2], [0.5, 0.5], [2.0, 1.0]]
    serial = two_metric_problem()
    expected = [serial.evaluate(x).objective for x in points]
    p = two_metric_problem()
    with make_executor(executor, 2).mapper() as map_:
        evs = p.evaluate_many(points, map_)
    assert [e.objective for e in evs] == pytest.approx(expected)
    assert p.simulations == 3 and p.simulate.calls == 0       # ran in the workers
    assert [list(e.x) for e in p.history] == [[0.5, 0.5], [1.0, 0.2], [2.0, 1.0]]


class Scalar:
    """One metric D(x) with its derivative: ``f`` returns (D, dD/dx)."""

    def __init__(self, f):
        self.f = f
        self.points = []

    def __call__(self, x, gradient=False):
        self.points.append(float(x[0]))
        D, dD = self.f(float(x[0]))
        return Simulated(np.array([D]), D, np.zeros((2, 2)), {"steps": 1},
                         np.array([[dD]]) if gradient else None)


def _two_distances(x):
    """The chord of a ring that cannot close at both end points at once: the mean of two
    distances that vanish at 73.8 and 73.9 along slopes 1.1 and 0.9 — between them the
    mean rises (slope +0.1), so the minimum is the kink at 73.8, 0.045 mm above zero."""
    d1, s1 = abs(x - 73.8) * 1.1, np.sign(x - 73.8) * 1.1
    d2, s2 = abs(x - 73.9) * 0.9, np.sign(x - 73.9) * 0.9
    return 0.5 * (d1 + d2), 0.5 * (s1 + s2)


@pytest.mark.parametrize("case", ["root", "kink", "smooth"])
def test_newton_scalar_finds_roots_and_touching_minima_in_few_evaluations(case):
    """newton_scalar against closed forms: a root of D − T (D = x³ + x = 2 at x = 1: Newton,
    quadratic), the kinked minimum of two distances that cannot vanish at once (the mean
    of 1.1|x − 73.8| and 0.9|x − 73.9| over [50, 100] is smallest at the kink x = 73.8,
    0.045 above zero), and a smooth
    touching minimum (D = 0.1 + (x − 2)², T = 0: minimiser 2). Each within its tolerance
    (1e-4), in far fewer evaluations than fminbnd needs for the same (bounded_scalar)."""
    f, bounds, target, x_star = {
        "root": (lambda x: (x ** 3 + x, 3 * x ** 2 + 1), (0.0, 3.0), 2.0, 1.0),
        "kink": (_two_distances, (50.0, 100.0), 0.0, 73.8),
        "smooth": (lambda x: (0.1 + (x - 2.0) ** 2, 2 * (x - 2.0)), (0.0, 5.0), 0.0, 2.0),
    }[case]
    sim = Scalar(f)
    p = DesignProblem([Variable("p.x", *bounds)], target, sim)
    out = optimizer("newton_scalar").run(p)
    assert out.converged
    assert out.x[0] == pytest.approx(x_star, abs=2e-4)
    ref = DesignProblem([Variable("p.x", *bounds)], target, Scalar(f))
    optimizer("bounded_scalar").run(ref)
    assert p.simulations <= {"root": 6, "kink": 8, "smooth": 10}[case]
    assert p.simulations < ref.simulations
