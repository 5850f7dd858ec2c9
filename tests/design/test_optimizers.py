"""The optimisers of the inverse-design loop, driven through a DesignProblem whose
``simulate`` is an analytic function (no finite elements).

References: ``bounded_scalar`` is MATLAB's fminbnd (Brent's golden section + parabolic
interpolation; TolX 1e-4, MaxFunEvals 500), which scipy implements as
``scipy.optimize.fminbound`` — same points, same answer; ``bracket_root`` is Brent's root
finding (``scipy.optimize.brentq``) on D_pred − D_target; ``nelder_mead`` is scipy's bounded
simplex. The analytic functions have known minimisers / roots.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import optimize

import fourdp
from fourdp.design import DesignProblem, Variable

FALLBACK = "fell back to bounded_scalar"


def optimizer(name, **options):
    return fourdp.plugin_manager().optimizers.get(name)(**options)


def problem(f, bounds, target, signed=None, initial=None):
    """A DesignProblem over len(bounds) variables with metric f(*x) (signed: signed(*x));
    ``calls`` lists every x the simulator really ran."""
    calls = []

    def simulate(x):
        calls.append(tuple(x))
        m = f(*x)
        return m, (signed(*x) if signed is not None else m), np.zeros((4, 2)), {"steps": 1}

    initial = initial or [None] * len(bounds)
    variables = [Variable(f"p.x{i}", lo, hi, x0)
                 for i, ((lo, hi), x0) in enumerate(zip(bounds, initial))]
    return DesignProblem(variables, target, simulate), calls


def assert_each_point_simulated_once(p, calls):
    """One simulation per distinct design point; the history holds exactly those."""
    assert len(calls) == len(set(calls)) == p.simulations == len(p.history)
    assert [tuple(e.x) for e in p.history] == calls
    assert [e.iteration for e in p.history] == list(range(p.simulations))


def cubic(x):
    return x ** 3 + x                 # strictly increasing


X_STAR = 1.2345


# --- the problem: caching and bookkeeping -----------------------------------------------

def test_repeated_points_are_simulated_once():
    """A point asked for twice (or within 1e-12) is one simulation; J = (D − D_target)²."""
    p, calls = problem(cubic, [(0.0, 3.0)], target=2.0)
    seen = []
    p.on_evaluation = seen.append
    a = p.evaluate([1.0])
    b = p.evaluate(np.array([1.0 + 1e-14]))
    assert a is b and len(calls) == 1 and p.simulations == 1 and seen == [a]
    assert a.metric == 2.0 and a.objective == 0.0
    assert p.objective([2.0]) == pytest.approx((10.0 - 2.0) ** 2)
    assert p.simulations == 2 and len(seen) == 2
    assert p.best() is a


def test_start_point_is_initial_or_mid_bounds():
    p, _ = problem(cubic, [(0.0, 3.0), (1.0, 2.0)], 0.0, initial=[0.5, None])
    assert p.x0 == pytest.approx([0.5, 1.5])
    assert p.bounds == pytest.approx(np.array([[0.0, 3.0], [1.0, 2.0]]))


# --- bounded_scalar (fminbnd) -----------------------------------------------------------

def test_bounded_scalar_defaults_are_fminbnd():
    """MATLAB fminbnd defaults: TolX = 1e-4, MaxFunEvals = 500."""
    opt = optimizer("bounded_scalar")
    assert (opt.xtol, opt.max_evaluations) == (1e-4, 500)
    assert type(opt).max_variables == 1


def test_bounded_scalar_matches_fminbound():
    """Minimising (f(x) − f(x*))² on [0, 3]: the same answer and the same number of
    function evaluations as scipy.optimize.fminbound(xtol=1e-4); within the tolerance
    of Brent's stopping rule (|x − x*| ≤ 2(√ε|x| + xtol/3) < 1e-4) of x*."""
    target = cubic(X_STAR)
    p, calls = problem(cubic, [(0.0, 3.0)], target)
    out = optimizer("bounded_scalar").run(p)
    xopt, _, ierr, nfev = optimize.fminbound(lambda x: (cubic(x) - target) ** 2, 0.0, 3.0,
                                             xtol=1e-4, full_output=True)
    assert out.converged and ierr == 0
    assert out.x[0] == pytest.approx(xopt, abs=1e-12)
    assert p.simulations == nfev
    assert abs(out.x[0] - X_STAR) < 1e-4
    assert_each_point_simulated_once(p, calls)


def test_bounded_scalar_tighter_xtol_is_more_accurate():
    target = cubic(X_STAR)
    p, _ = problem(cubic, [(0.0, 3.0)], target)
    out = optimizer("bounded_scalar", xtol=1e-9).run(p)
    assert abs(out.x[0] - X_STAR) < 1e-8


def test_bounded_scalar_out_of_reach_ends_at_the_bound():
    """A target above max f on [0, 3]: the minimiser of (f − t)² is the upper bound (to
    within xtol; fminbnd never evaluates the bounds themselves)."""
    p, _ = problem(cubic, [(0.0, 3.0)], target=100.0)
    out = optimizer("bounded_scalar").run(p)
    assert 3.0 - 1e-4 < out.x[0] <= 3.0


# --- bracket_root -----------------------------------------------------------------------

@pytest.mark.parametrize("f, lo, hi, target, root", [
    (cubic, 0.0, 3.0, cubic(X_STAR), X_STAR),
    (np.exp, 0.0, 3.0, 5.0, np.log(5.0)),
    (lambda x: 30.0 - 2.0 * np.sqrt(x), 1.0, 100.0, 20.0, 25.0),   # decreasing
])
def test_bracket_root_finds_the_root_in_fewer_simulations(f, lo, hi, target, root):
    """On a monotonic f, Brent's root finding hits f(x) = target within xtol 1e-5 and needs
    fewer simulations than minimising the square (SPEC §3)."""
    p, calls = problem(f, [(lo, hi)], target)
    out = optimizer("bracket_root").run(p)
    assert out.converged and out.message == "root bracketed and found"
    assert abs(out.x[0] - root) < 1e-5
    assert [e.x[0] for e in p.history[:2]] == [lo, hi]      # both bounds first
    assert_each_point_simulated_once(p, calls)
    q, _ = problem(f, [(lo, hi)], target)
    optimizer("bounded_scalar").run(q)
    assert p.simulations < q.simulations, (p.simulations, q.simulations)


def test_bracket_root_out_of_reach_monotonic_returns_the_closer_bound():
    """exp(x) < 100 on [0, 3]: no root, and monotonic through the midpoint: the target is
    out of reach and the closest design is the upper bound, after three simulations."""
    p, calls = problem(np.exp, [(0.0, 3.0)], target=100.0)
    out = optimizer("bracket_root").run(p)
    assert "out of reach" in out.message and FALLBACK not in out.message
    assert out.x[0] == 3.0 and p.simulations == 3
    assert_each_point_simulated_once(p, calls)


def test_bracket_root_without_sign_change_and_a_minimum_falls_back():
    """(x − 1)² + 1 > 0 on [0, 3]: no sign change of f − 0 and not monotonic: it falls
    back to bounded_scalar (fminbnd) and finds the closest point x = 1."""
    f = lambda x: (x - 1.0) ** 2 + 1.0
    p, calls = problem(f, [(0.0, 3.0)], target=0.0)
    out = optimizer("bracket_root").run(p)
    assert FALLBACK in out.message and "no sign change" in out.message
    assert abs(out.x[0] - 1.0) < 1e-3
    assert_each_point_simulated_once(p, calls)


def g_signed(x):
    return np.exp(-x) - np.exp(-1.3)      # decreasing, root at 1.3


def test_bracket_root_signed_turns_a_touching_minimum_into_a_root():
    """|g| ≥ 0 touches 0 at x = 1.3 (like the ring's chord length): unsigned, both bound
    residuals are positive → fallback; ``signed = true`` brackets the root of g itself."""
    metric = lambda x: abs(g_signed(x))
    p, _ = problem(metric, [(0.0, 3.0)], 0.0, signed=g_signed)
    out = optimizer("bracket_root").run(p)
    assert FALLBACK in out.message
    assert abs(out.x[0] - 1.3) < 1e-4
    q, calls = problem(metric, [(0.0, 3.0)], 0.0, signed=g_signed)
    out = optimizer("bracket_root", signed=True).run(q)
    assert out.message == "root bracketed and found" and FALLBACK not in out.message
    assert abs(out.x[0] - 1.3) < 1e-5
    assert q.simulations < p.simulations
    assert_each_point_simulated_once(q, calls)


def test_bracket_root_target_at_a_bound():
    p, _ = problem(cubic, [(0.0, 3.0)], target=cubic(3.0))
    out = optimizer("bracket_root").run(p)
    assert out.x[0] == 3.0 and out.message == "target met at a bound" and p.simulations == 2


def test_bracket_root_warns_about_non_monotonic_residuals():
    """sin(x) = 0.5 on [0, 7.5]: a sign change, but sin is not monotonic there: the root
    found is a true root, and the message says the residuals were not monotonic."""
    p, _ = problem(np.sin, [(0.0, 7.5)], 0.5)
    out = optimizer("bracket_root").run(p)
    assert np.sin(out.x[0]) == pytest.approx(0.5, abs=1e-5)
    assert "not monotonic" in out.message


# --- nelder_mead ------------------------------------------------------------------------

def test_nelder_mead_two_variables_interior_minimum():
    """D = √((x − 1)² + 10 (y + 0.5)²), target 0: J has its minimum at (1, −0.5)."""
    f = lambda x, y: np.sqrt((x - 1.0) ** 2 + 10.0 * (y + 0.5) ** 2)
    p, calls = problem(f, [(-3.0, 3.0), (-3.0, 3.0)], 0.0, initial=[2.0, 2.0])
    out = optimizer("nelder_mead").run(p)
    assert out.converged
    assert out.x == pytest.approx([1.0, -0.5], abs=1e-3)
    assert p.history[0].x == pytest.approx([2.0, 2.0])      # starts at `initial`
    assert_each_point_simulated_once(p, calls)


def test_nelder_mead_stays_within_bounds():
    """D = x + y, target 10 on [0, 2]²: the closest design is the corner (2, 2), and no
    evaluation leaves the box."""
    p, _ = problem(lambda x, y: x + y, [(0.0, 2.0), (0.0, 2.0)], 10.0)
    out = optimizer("nelder_mead").run(p)
    assert out.x == pytest.approx([2.0, 2.0], abs=1e-3)
    xs = np.array([e.x for e in p.history])
    assert xs.min() >= 0.0 and xs.max() <= 2.0
    assert type(optimizer("nelder_mead")).max_variables is None
