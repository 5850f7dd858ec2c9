"""The linear-solver strategies of the implicit integrator against scipy's spsolve.

Reference: ``scipy.sparse.linalg.spsolve`` (SuperLU with its default COLAMD ordering and
partial pivoting) on the same matrix. Matrices: a real tangent of a small bilayer (SPD
after the isostatic support), the same tangent shifted past its lowest eigenvalues
(symmetric indefinite, as a geometric stiffness under compression makes it), and the
tangent bordered by tie rows [[K, A], [Aᵀ, 0]] (symmetric indefinite, zero diagonal
block) — the three kinds of system a Newton iteration hands over.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sl
import scipy.sparse as sp
import scipy.sparse.linalg as spla

import fourdp
from fourdp.errors import UserError
from fourdp.fe import linsolve
from fourdp.fe.assembly import Pattern
from fourdp.modelfile import build_model

STRATEGIES = [name for name in linsolve.LINEAR_SOLVERS]
needs = {name: pytest.mark.skipif(not linsolve.available(name),
                                  reason=f"{name} is not installed here")
         for name in STRATEGIES}
PARAMS = [pytest.param(n, marks=needs[n]) for n in STRATEGIES]


def _bilayer_tangent():
    """K of a 2D gel-on-TPU strip (9 × 5 quad9) at a bent state, free dofs only."""
    mesh = fourdp.strip_mesh(10.0, [("tpu", 1.0), ("gel", 1.0)], nodes=(9, 5))
    model = fourdp.Model(mesh)
    model.set_subregion("tpu", fourdp.Material("tpu", E=12.0, nu=0.3))
    model.set_subregion("gel", fourdp.Material("gel", E=0.3, nu=0.45))
    X = mesh.X
    u = np.column_stack([-0.02 * X[:, 0] * X[:, 1], 0.01 * X[:, 0] ** 2])
    F, E = model.kinematics(u)
    st = model.material_state(0.0)
    S = model.stress(st, E, np.zeros_like(E), np.zeros(mesh.n_elements))
    Ke = model.tangent_blocks(F, S, st.lam, st.mu)
    held = np.array([0, 1, 2 * (mesh.n_nodes - 1) + 1])      # an isostatic support
    free = np.setdiff1d(np.arange(mesh.n_dofs), held)
    gmap = np.full(mesh.n_dofs, -1)
    gmap[free] = np.arange(free.size)
    return Pattern(gmap[model.edofs], free.size).fill(Ke), gmap[model.edofs]


@pytest.fixture(scope="module")
def systems():
    K, edofs = _bilayer_tangent()
    n = K.shape[0]
    w = sl.eigvalsh(K.toarray())
    assert w[0] > 0                                   # SPD
    # shift between the 3rd and 4th eigenvalues: three negative ones, still regular
    shift = 0.5 * (w[2] + w[3])
    Kind = (K - shift * sp.identity(n)).tocsc()
    assert np.sum(sl.eigvalsh(Kind.toarray()) < 0) == 3
    rng = np.random.default_rng(7)
    pairs = rng.choice(n, size=(6, 2), replace=False)
    A = sp.csr_matrix((np.r_[np.ones(6), -np.ones(6)],
                       (pairs.T.ravel(), np.r_[np.arange(6), np.arange(6)])), shape=(n, 6))
    B = sp.bmat([[K, A], [A.T, None]], format="csc")
    return dict(spd=(K, edofs), indefinite=(Kind, edofs), bordered=(B, None))


def _check(solver, J, rng, symmetric=True, tol=1e-10):
    b = rng.standard_normal(J.shape[0])
    x = solver.solve(J, b, symmetric=symmetric)
    ref = spla.spsolve(J.tocsc(), b)
    err = np.abs(x - ref).max() / np.abs(ref).max()
    assert err < tol, f"{solver.name}: {err:.1e} from spsolve"
    assert np.linalg.norm(J @ x - b) < tol * np.linalg.norm(b)
    return err


@pytest.mark.parametrize("name", PARAMS)
@pytest.mark.parametrize("kind", ["spd", "indefinite"])
def test_strategy_matches_spsolve(systems, name, kind):
    """Each strategy on a symmetric system, SPD and indefinite, in its own numbering."""
    J, edofs = systems[kind]
    solver = linsolve.make(name, J.shape[0], 2)
    assert solver.name == name
    order = solver.numbering(edofs, J.shape[0])
    if order is not None:                          # renumbered: rows k → order[k]
        assert np.array_equal(np.sort(order), np.arange(J.shape[0]))
        P = sp.csr_matrix((np.ones(order.size), (order, np.arange(order.size))))
        J = (P @ J @ P.T).tocsc()
    rng = np.random.default_rng(1)
    for _ in range(2):                             # a second factorisation reuses the setup
        _check(solver, J, rng)
    assert solver.stats["factorizations"] == 2
    assert solver.stats["time_factor_s"] > 0


@pytest.mark.parametrize("name", PARAMS)
def test_bordered_system_matches_spsolve(systems, name):
    """The saddle-point system of tied dofs: strategies without pivoting hand it to one
    with pivoting (diagonal pivots would meet the zero block)."""
    J, _ = systems["bordered"]
    solver = linsolve.make(name, J.shape[0], 2, bordered=True)
    assert solver.name == ("lu" if name in ("superlu", "superlu_rcm") else name)
    _check(solver, J, np.random.default_rng(2))


@pytest.mark.parametrize("name", PARAMS)
def test_unsymmetric_values(systems, name):
    """A term with an unsymmetric tangent (symmetric=False): still solved exactly."""
    K, _ = systems["spd"]
    n = K.shape[0]
    rng = np.random.default_rng(3)
    T = sp.random(n, n, density=0.02, random_state=4, format="csc") * 0.1 * abs(K).max()
    J = (K + T + sp.identity(n) * abs(K).max()).tocsc()
    assert abs(J - J.T).max() > 1e-3 * abs(J).max()
    _check(linsolve.make(name, n, 2), J, rng, symmetric=False)


@pytest.mark.parametrize("name", PARAMS)
def test_singular_matrix_raises(name):
    """A singular matrix is a SingularMatrix error (the integrator then cuts the step),
    never a silent garbage solution."""
    n = 12
    J = sp.lil_matrix(sp.identity(n))
    J[0, 1] = J[1, 0] = 1.0                      # rows 0 and 1 equal: rank n − 1
    J = J.tocsc()
    assert np.linalg.matrix_rank(J.toarray()) == n - 1
    solver = linsolve.make(name, n, 2)
    with pytest.raises(linsolve.SingularMatrix):
        solver.solve(J, np.arange(n, dtype=float))    # b0 ≠ b1: no solution


def test_rcm_numbering_narrows_the_band():
    """The RCM numbering of a strip's dofs gives a band far narrower than a random one."""
    mesh = fourdp.strip_mesh(30.0, [("a", 2.0)], nodes=(31, 5))
    rng = np.random.default_rng(0)
    perm = rng.permutation(mesh.n_dofs)
    edofs = perm[(mesh.conn[:, :, None] * 2 + np.arange(2)).reshape(mesh.n_elements, -1)]
    order = linsolve.SuperLURCM().numbering(edofs, mesh.n_dofs)
    new = order[edofs]

    def bandwidth(ed):
        return int(max(np.ptp(row) for row in ed))

    assert bandwidth(new) < 0.25 * bandwidth(edofs)
    # a quad9 spans 3 node columns of 5 nodes × 2 dofs: 30 is the least possible
    assert bandwidth(new) <= 2.5 * 30


def test_auto_follows_the_table(monkeypatch):
    """``auto`` takes the first row of AUTO that the size reaches and that is installed."""
    monkeypatch.setattr(linsolve, "available", lambda name: True)
    for dim, rows in linsolve.AUTO.items():
        for minimum, name in rows:
            assert linsolve.choose(minimum, dim) == name
        assert linsolve.choose(0, dim) == rows[-1][1]
    assert linsolve.choose(555, 2) == "superlu_rcm"          # the paper's 31 × 9 strip
    assert linsolve.choose(7_983, 2) == "superlu"            # 121 × 33
    assert linsolve.choose(124_095, 2) == "pardiso"          # 481 × 129
    assert linsolve.choose(100_000, 3) == "pardiso"
    assert linsolve.choose(555, 2, bordered=True) == "lu"
    monkeypatch.setattr(linsolve, "available", lambda name: name != "pardiso")
    assert linsolve.choose(124_095, 2) == "superlu"          # without MKL
    assert linsolve.choose(100_000, 3) == "superlu"
    assert linsolve.choose(124_095, 2, bordered=True) == "lu"
    assert linsolve.make("auto", 555, 2).name == "superlu_rcm"


def test_unknown_name_lists_the_choices():
    with pytest.raises(UserError) as info:
        linsolve.make("cholmod", 10, 2)
    for name in linsolve.NAMES:
        assert name in str(info.value)


def _small_model(tmp_path, solver_line):
    text = f"""
[materials.tpu]
model = "elastomer"
E = 12.0
nu = 0.3
[materials.gel]
model = "hydrogel"
E = 0.3
nu = 0.45
viscosity = 0.03
u_inf = 0.1
tau = 1.0
[geometry]
length = 20.0
layers = [{{ name = "tpu", thickness = 1.0, material = "tpu" }},
          {{ name = "gel", thickness = 1.0, material = "gel" }}]
[mesh]
nodes = [11, 5]
[time]
end = 2.0
frames = 3
[solver]
{solver_line}
"""
    path = tmp_path / "m.toml"
    path.write_text(text)
    from fourdp.modelfile import load_model
    return load_model(path)


def test_model_file_reads_the_linear_solver(tmp_path):
    spec = _small_model(tmp_path, 'linear_solver = "superlu"')
    assert spec.options.linear_solver == "superlu"
    with pytest.raises(UserError) as info:
        _small_model(tmp_path, 'linear_solver = "cg"')
    assert "linear_solver" in str(info.value) and "superlu_rcm" in str(info.value)


@pytest.mark.parametrize("name", PARAMS)
def test_integrator_result_does_not_depend_on_the_strategy(tmp_path, name):
    """The same forward run with every strategy: the same shape to 1e-9 mm, the strategy
    named in the stats, and time split into assembly and linear solve."""
    spec = _small_model(tmp_path, "")
    ref = spec.model.simulate(spec.times, fourdp.SolverOptions(linear_solver="lu"))
    res = spec.model.simulate(spec.times, fourdp.SolverOptions(linear_solver=name))
    assert res.stats["linear_solver"] == name
    assert np.abs(res.final - ref.final).max() < 1e-9
    assert res.stats["newton_iterations"] == ref.stats["newton_iterations"]
    st = res.stats
    assert 0 < st["time_linear_solve_s"] < st["wall_time_s"]
    assert 0 < st["time_assembly_s"] < st["wall_time_s"]


@pytest.mark.parametrize("name", PARAMS)
def test_factorize_once_solve_many(systems, name):
    """One factorisation serves several right-hand sides (modified Newton); a PARDISO
    factorisation replaced by a newer one refuses to solve rather than answer wrongly."""
    J, _ = systems["spd"]
    solver = linsolve.make(name, J.shape[0], 2)
    solve = solver.factorize(J)
    rng = np.random.default_rng(5)
    for _ in range(3):
        b = rng.standard_normal(J.shape[0])
        np.testing.assert_allclose(J @ solve(b), b, atol=1e-9 * np.abs(b).max())
    assert solver.stats["factorizations"] == 1
    if name == "pardiso":
        solver.factorize(J)
        with pytest.raises(RuntimeError, match="replaced"):
            solve(b)


def test_reuse_follows_the_table():
    """``make`` switches on factorisation reuse from the REUSE sizes on."""
    for dim, n in linsolve.REUSE.items():
        assert linsolve.make("superlu", n, dim).reuse
        assert not linsolve.make("superlu", n - 1, dim).reuse
    assert not linsolve.make("superlu", 10**6, 2).reuse      # never in 2D


def _gripper_3d(nodes):
    from fourdp.design import paths
    from fourdp.modelfile import build_model, read_model_data
    path = Path(__file__).resolve().parents[2] / "studies" / "gripper3d_model.toml"
    return build_model(paths.with_values(read_model_data(path), {"mesh.nodes": nodes},
                                         numbers_only=False), path)


def test_modified_newton_gives_the_full_newton_shape(monkeypatch):
    """The 3D gripper finger (0–90 s, hex27, 13 × 11 × 5 nodes) with the factorisation
    kept over Newton iterations and steps against full Newton: the same final shape to
    1e-6 mm (the Newton tolerance is ~1e-5 of the 10 mm deflection), the same steps, far
    fewer factorisations."""
    spec = _gripper_3d([13, 11, 5])
    opts = fourdp.SolverOptions(linear_solver="superlu")
    monkeypatch.setattr(linsolve, "REUSE", {})
    full = spec.model.simulate(spec.times, opts)
    monkeypatch.setattr(linsolve, "REUSE", {3: 0})
    modified = spec.model.simulate(spec.times, opts)
    assert np.abs(modified.final - full.final).max() < 1e-6
    assert modified.stats["steps"] == full.stats["steps"]
    assert full.stats["factorizations"] == full.stats["newton_iterations"]
    assert modified.stats["factorizations"] < 0.7 * full.stats["factorizations"]
    assert np.ptp(full.final - spec.model.mesh.X, axis=0).max() > 1.0     # it did bend
