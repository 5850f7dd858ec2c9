"""Constraint rows Aᵀu = b(t): fix, prescribe, tie, and their histories.

The reference for A is the definition: column r of A has coefficient c at dof d for every
term c·u[d] of row r, so Aᵀu evaluates every row's left-hand side.
"""

from __future__ import annotations

import numpy as np
import pytest

import fourdp
from fourdp.errors import UserError
from fourdp.fe.constraints import Constraints, History, axis_index
from fourdp.fe.mesh import strip_mesh


def dof(node, axis, dim=2):
    return node * dim + axis


# --- History -----------------------------------------------------------------------------

def test_constant_history():
    h = History.constant(2.5)
    for t in (-1.0, 0.0, 3.0, 1e6):
        assert h(t) == 2.5
        assert h.rate(t) == 0.0


def test_ramp_history():
    h = History.ramp(3.0, 2.0)                   # 0 → 3 over 2 s, then held
    assert h(0.0) == 0.0
    assert h(0.5) == pytest.approx(0.75)
    assert h(1.0) == pytest.approx(1.5)
    assert h(2.0) == pytest.approx(3.0)
    assert h(10.0) == pytest.approx(3.0)
    assert h(-1.0) == 0.0
    assert h.rate(0.0) == pytest.approx(1.5)
    assert h.rate(1.0) == pytest.approx(1.5)
    assert h.rate(1.999) == pytest.approx(1.5)
    assert h.rate(2.5) == 0.0
    assert h.rate(-0.5) == 0.0


def test_table_history_is_piecewise_linear():
    h = History(np.array([0.0, 1.0, 3.0]), np.array([0.0, 2.0, 1.0]))
    assert h(0.5) == pytest.approx(1.0)
    assert h(1.0) == pytest.approx(2.0)
    assert h(2.0) == pytest.approx(1.5)
    assert h(3.0) == pytest.approx(1.0)
    assert h(5.0) == pytest.approx(1.0)                    # held after the last knot
    assert h(-1.0) == pytest.approx(0.0)                   # and before the first
    assert h.rate(0.5) == pytest.approx(2.0)
    assert h.rate(1.0) == pytest.approx(-0.5)              # right-continuous at a knot
    assert h.rate(2.0) == pytest.approx(-0.5)
    assert h.rate(4.0) == 0.0
    assert h.rate(-0.1) == 0.0
    # the rate integrates back to the value: trapezoid-free check on each segment
    ts = np.linspace(0.0, 3.0, 301)
    rates = np.array([h.rate(t) for t in ts[:-1]])
    np.testing.assert_allclose(np.cumsum(rates * np.diff(ts)),
                               [h(t) for t in ts[1:]], atol=1e-12)


def test_table_history_rate_is_a_derivative():
    h = History(np.array([0.0, 0.5, 2.0, 2.2]), np.array([1.0, -1.0, 0.0, 4.0]))
    for t in (0.1, 0.7, 1.9, 2.1):
        eps = 1e-7
        assert h.rate(t) == pytest.approx((h(t + eps) - h(t - eps)) / (2 * eps), rel=1e-6)


# --- rows of A ---------------------------------------------------------------------------

def test_fix_rows():
    c = Constraints(2)
    c.fix(np.array([3, 5]), [0, 1])
    A = c.matrix(20).toarray()
    assert A.shape == (20, 4)
    assert c.n_rows == 4
    expected = np.zeros((20, 4))
    for r, d in enumerate([dof(3, 0), dof(3, 1), dof(5, 0), dof(5, 1)]):
        expected[d, r] = 1.0
    np.testing.assert_array_equal(A, expected)
    np.testing.assert_array_equal(c.rhs(1.0), 0.0)
    np.testing.assert_array_equal(c.rhs_rate(1.0), 0.0)
    np.testing.assert_array_equal(c.constrained_dofs(), [6, 7, 10, 11])


def test_fix_single_axis_3d():
    c = Constraints(3)
    c.fix(np.array([2]), [2])
    A = c.matrix(12).toarray()
    assert A.shape == (12, 1) and A[dof(2, 2, 3), 0] == 1.0 and A.sum() == 1.0


def test_prescribe_rows_and_rhs():
    c = Constraints(2)
    c.fix(np.array([0]), [0, 1])
    c.prescribe(np.array([4, 6]), [1], History.ramp(2.0, 4.0), label="pull")
    A = c.matrix(16)
    u = np.arange(16.0)
    # Aᵀu: the rows' left-hand sides in order
    np.testing.assert_array_equal(A.T @ u, [u[0], u[1], u[dof(4, 1)], u[dof(6, 1)]])
    np.testing.assert_allclose(c.rhs(1.0), [0, 0, 0.5, 0.5])
    np.testing.assert_allclose(c.rhs_rate(1.0), [0, 0, 0.5, 0.5])
    np.testing.assert_allclose(c.rhs(9.0), [0, 0, 2.0, 2.0])
    np.testing.assert_allclose(c.rhs_rate(9.0), 0.0)


def test_tie_rows():
    c = Constraints(2)
    c.tie(np.array([1, 2]), np.array([7, 8]), [0, 1], label="seam")
    A = c.matrix(18)
    assert A.shape == (18, 4)
    u = np.random.default_rng(0).standard_normal(18)
    U = u.reshape(-1, 2)
    np.testing.assert_allclose(A.T @ u, [U[1, 0] - U[7, 0], U[1, 1] - U[7, 1],
                                         U[2, 0] - U[8, 0], U[2, 1] - U[8, 1]])
    np.testing.assert_array_equal(c.rhs(0.0), 0.0)
    assert np.all(np.asarray(A.sum(axis=0)).ravel() == 0.0)   # +1 and −1 in every column


def test_tie_needs_matching_non_empty_sets():
    c = Constraints(2)
    with pytest.raises(UserError, match="equal, non-zero size"):
        c.tie(np.array([1, 2]), np.array([3]), [0])
    with pytest.raises(UserError, match="equal, non-zero size"):
        c.tie(np.array([], int), np.array([], int), [0])


def test_subset_and_empty_constraints():
    c = Constraints(2)
    assert c.matrix(6).shape == (6, 0)
    assert c.rhs(0.0).size == 0 and c.constrained_dofs().size == 0
    c.fix(np.array([0]), [0])
    c.tie(np.array([1]), np.array([2]), [1])
    assert c.subset(ties=True).n_rows == 1 and c.subset(ties=True).groups[0].kind == "tie"
    assert c.subset(ties=False).n_rows == 1 and c.subset(ties=False).groups[0].kind == "fix"


# --- overlaps and errors -----------------------------------------------------------------

def test_corner_fixed_by_two_fixes_is_held_once():
    mesh = strip_mesh(4.0, [("a", 1.0)], nodes=(5, 3), element="quad4")
    c = Constraints(2)
    c.fix(mesh.node_set("left"), [0, 1])
    c.fix(mesh.node_set("bottom"), [0, 1])
    dofs = np.concatenate([g.dofs.ravel() for g in c.groups])
    assert dofs.size == np.unique(dofs).size                  # no duplicate rows
    held = np.union1d(mesh.node_set("left"), mesh.node_set("bottom"))
    assert c.n_rows == 2 * held.size
    A = c.matrix(mesh.n_dofs)
    # full column rank: every row distinct
    assert np.linalg.matrix_rank(A.toarray()) == c.n_rows


def test_fix_entirely_inside_an_earlier_fix_adds_nothing():
    c = Constraints(2)
    c.fix(np.array([0, 1, 2]), [0, 1])
    c.fix(np.array([1]), [0])
    assert c.n_rows == 6 and len(c.groups) == 1


def test_corner_fixed_by_two_labelled_fixes_is_held_once():
    c = Constraints(2)
    c.fix(np.array([0, 1]), [0, 1], label="left")
    c.fix(np.array([0, 2]), [0, 1], label="bottom")
    assert c.n_rows == 6


def test_model_fix_two_edges_sharing_a_corner():
    mesh = strip_mesh(4.0, [("a", 1.0)], nodes=(5, 3), element="quad4")
    model = fourdp.Model(mesh)
    model.fix("left")
    model.fix("bottom")
    held = np.union1d(mesh.node_set("left"), mesh.node_set("bottom"))
    assert model.constraints.n_rows == 2 * held.size


@pytest.mark.parametrize("label", ["", "grip"])
def test_fix_then_prescribe_same_dof_is_a_user_error(label):
    c = Constraints(2)
    c.fix(np.array([3]), [0, 1], label=label)
    with pytest.raises(UserError, match="node 3 axis y is already constrained"):
        c.prescribe(np.array([3]), [1], History.constant(1.0), label="pull")


@pytest.mark.parametrize("label", ["", "pull"])
def test_prescribe_then_fix_same_dof_is_a_user_error(label):
    c = Constraints(2)
    c.prescribe(np.array([3]), [0], History.ramp(1.0, 1.0), label=label)
    with pytest.raises(UserError, match="node 3 axis x is already constrained by") as exc:
        c.fix(np.array([2, 3]), [0, 1], label="grip")
    assert (label or "prescribe") in str(exc.value)
    assert "'grip'" in str(exc.value)


def test_two_prescribes_on_the_same_dof_are_a_user_error():
    c = Constraints(2)
    c.prescribe(np.array([1]), [0], History.constant(1.0))
    with pytest.raises(UserError, match="already constrained"):
        c.prescribe(np.array([1]), [0], History.constant(2.0))


def test_tie_does_not_count_as_holding_a_dof():
    c = Constraints(2)
    c.tie(np.array([1]), np.array([2]), [0])
    c.fix(np.array([1]), [0])                                 # allowed: tie is not a hold
    assert c.n_rows == 2


@pytest.mark.parametrize("method", ["fix", "prescribe"])
def test_empty_selection_is_a_user_error(method):
    c = Constraints(2)
    args = (np.array([], dtype=int), [0])
    with pytest.raises(UserError, match="'nothing' selects no nodes"):
        if method == "fix":
            c.fix(*args, label="nothing")
        else:
            c.prescribe(*args, History.constant(1.0), label="nothing")


def test_axis_index():
    assert axis_index("x", 2) == 0 and axis_index("y", 2) == 1 and axis_index("z", 3) == 2
    with pytest.raises(UserError, match="unknown axis 'z'; allowed: x, y$"):
        axis_index("z", 2)
    with pytest.raises(UserError, match="allowed: x, y, z"):
        axis_index("w", 3)


def test_model_fixed_nodes_and_node_set_names():
    mesh = strip_mesh(4.0, [("a", 1.0)], nodes=(5, 3), element="quad4")
    model = fourdp.Model(mesh)
    model.fix("left")
    model.prescribe("right_top", 0, History.constant(0.5))
    np.testing.assert_array_equal(model.fixed_nodes(), mesh.node_set("left"))
    np.testing.assert_allclose(model.constraints.rhs(0.0)[-1], 0.5)
    with pytest.raises(UserError, match="unknown node set"):
        model.fix("lft")


def test_a_part_left_free_to_slide_stops_with_a_one_line_reason():
    """studies/fig2b_forward.toml in 3D with every node held along z only, nothing
    against x–y motion: the rigid motion lets the local error never meet the tolerance;
    the run stops saying so (it used to end in a ZeroDivisionError once the step fell
    below round-off)."""
    from pathlib import Path

    from fourdp.modelfile import build_model, read_model_data
    source = Path(__file__).resolve().parents[2] / "studies" / "fig2b_forward.toml"
    data = read_model_data(source)
    data["mesh"]["nodes"] = [11, 3, 2]
    data["mesh"]["element"] = "hex8"
    data["model"]["width"] = 2.0
    spec = build_model(data, source, fourdp.plugin_manager())
    spec.model.fix(np.arange(spec.model.mesh.n_nodes), [2])
    with pytest.raises(fourdp.SolverError, match="rigid motion"):
        spec.model.simulate(spec.times, spec.options)
