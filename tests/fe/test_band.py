"""The band engine of the implicit integrator against the sparse path it replaces.

References: the separate kernels (``deformation``, ``kelvin_voigt_stress``,
``internal_force``, ``tangent_blocks``) assembled by :class:`fourdp.fe.assembly.Pattern`
for the one-pass kernel ``element_pass``; a dense solve (``numpy.linalg.solve``) for the
envelope LDLᵀ; the ``superlu_rcm`` sparse path (the old default at these sizes) for whole
runs: the same Newton iterations and the same shapes to round-off.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp

import fourdp
from fourdp.errors import UserError
from fourdp.fe import integrators, kernels, linsolve
from fourdp.fe.assembly import Pattern

ROOT = Path(__file__).resolve().parents[2]


def _model(element="quad9", nodes=(9, 5), length=10.0, width=None):
    kw = {} if width is None else dict(width=width)
    mesh = fourdp.strip_mesh(length, [("tpu", 1.0), ("gel", 1.0)], nodes=nodes,
                             element=element, **kw)
    model = fourdp.Model(mesh)
    model.set_subregion("tpu", fourdp.Material("tpu", E=12.0, nu=0.3))

    class Gel(fourdp.Material):
        def stimulus_strain(self, t):
            return np.full(3, 0.05 * min(t, 1.0))
    model.set_subregion("gel", Gel("gel", E=0.3, nu=0.45, viscosity=0.03))
    return model


def _numbered(model, n_held=3):
    """A gmap with the first n_held dofs eliminated and the rest shuffled."""
    nd = model.mesh.n_dofs
    rng = np.random.default_rng(0)
    gmap = np.full(nd, -1)
    free = np.arange(n_held, nd)
    gmap[free] = rng.permutation(free.size)
    return gmap, free.size


@pytest.mark.parametrize("element,nodes,width", [("quad9", (9, 5), None), ("tri3", (7, 3), None),
                                                 ("quad4", (6, 3), None),
                                                 ("hex8", (4, 3, 3), 2.0)])
def test_element_pass_matches_the_separate_kernels(element, nodes, width):
    """ε^VE, the internal force and the assembled tangent of one pass equal those of the
    separate kernels (a random state with a viscous history and out-of-plane parts)."""
    model = _model(element, nodes, width=width)
    mesh, g = model.mesh, model.geometry
    rng = np.random.default_rng(1)
    u = 0.05 * rng.standard_normal(mesh.X.shape)
    st = model.material_state(0.7)
    dim = mesh.dim
    h = 0.01 * rng.standard_normal(g.dNdX.shape[:2] + (dim, dim))
    h_eve = h + np.swapaxes(h, 2, 3)                    # a history of symmetric strains
    zz = 0.01 * rng.standard_normal(mesh.n_elements)
    zz_rate = 0.02 * rng.standard_normal(mesh.n_elements)
    a0 = 3.0
    lam_t, mu_t = 2.0 * st.lam, 1.5 * st.mu
    # reference: the separate kernels
    F, E = model.kinematics(u)
    eve_ref = E - st.e4[:, None]
    st_zz = dataclasses.replace(st, zz=zz)
    S = model.stress(st_zz, E, a0 * eve_ref + h_eve, zz_rate)
    f_ref = model.internal_force(F, S).reshape(-1, dim)
    gmap, n = _numbered(model)
    ed = gmap[model.edofs]
    K_ref = Pattern(ed, n).fill(model.tangent_blocks(F, S, lam_t, mu_t)).toarray()
    # one pass into the envelope
    env = linsolve.Envelope.of_elements(ed, n)
    index = env.element_index(ed)
    data = np.zeros(env.size)
    f = np.zeros_like(f_ref)
    eve = np.empty_like(eve_ref)
    kernels.element_pass(u, mesh.conn, g.dNdX, g.wdet, st.e4, h_eve, a0, st.lam, st.mu,
                         st.tau, zz, zz_rate, lam_t, mu_t, f, eve, data, index, 2)
    np.testing.assert_array_equal(eve, eve_ref)
    np.testing.assert_allclose(f, f_ref, rtol=0, atol=1e-13 * np.abs(f_ref).max())
    L = np.zeros((n, n))
    for i in range(n):
        L[i, env.first[i]:i + 1] = data[env.ptr[i]:env.ptr[i + 1]]
    np.testing.assert_allclose(L, np.tril(K_ref), rtol=0, atol=1e-13 * np.abs(K_ref).max())
    # mode 1: no tangent written, the same force; mode 0: strains only
    data2 = np.zeros(env.size)
    f2 = np.zeros_like(f)
    kernels.element_pass(u, mesh.conn, g.dNdX, g.wdet, st.e4, h_eve, a0, st.lam, st.mu,
                         st.tau, zz, zz_rate, lam_t, mu_t, f2, eve, data2, index, 1)
    assert not data2.any()
    np.testing.assert_array_equal(f2, f)
    f3 = np.zeros_like(f)
    eve[:] = 0.0
    kernels.element_pass(u, mesh.conn, g.dNdX, g.wdet, st.e4, h_eve, a0, st.lam, st.mu,
                         st.tau, zz, zz_rate, lam_t, mu_t, f3, eve, data2, index, 0)
    assert not f3.any()
    np.testing.assert_array_equal(eve, eve_ref)


def _envelope_of(A):
    n = A.shape[0]
    env = linsolve.Envelope.of_matrix(sp.csc_matrix(A))
    data = np.zeros(env.size)
    for i in range(n):
        data[env.ptr[i]:env.ptr[i + 1]] = A[i, env.first[i]:i + 1]
    return env, data


@pytest.mark.parametrize("shift", [0.0, 2.5])
def test_envelope_ldlt_solves_spd_and_indefinite(shift):
    """A random banded symmetric matrix with a ragged envelope, SPD and shifted to be
    indefinite: LDLᵀ without pivoting solves it as a dense solve does."""
    rng = np.random.default_rng(2)
    n = 60
    A = np.zeros((n, n))
    for i in range(n):
        lo = max(0, i - rng.integers(0, 9))
        A[i, lo:i] = rng.standard_normal(i - lo)
    A = A + A.T
    A += np.diag(np.abs(A).sum(axis=1) + 1.0) - 3.0 * shift * np.eye(n)
    w = np.linalg.eigvalsh(A)
    assert (w[0] > 0) == (shift == 0.0)
    env, data = _envelope_of(A)
    env.factor(data)
    b = rng.standard_normal(n)
    x = env.solve(data, b)
    np.testing.assert_allclose(x, np.linalg.solve(A, b), rtol=1e-10, atol=1e-12)
    assert env.cost() > 0


def test_envelope_ldlt_reports_a_zero_pivot():
    A = np.eye(6)
    A[0, 1] = A[1, 0] = 1.0                      # rows 0 and 1 equal: pivot 1 vanishes
    env, data = _envelope_of(A)
    with pytest.raises(linsolve.SingularMatrix, match="pivot 1"):
        env.factor(data)


def test_band_numbering_with_coordinates_narrows_the_envelope():
    """Fig. 2(b), 31 × 9 quad9 with its isostatic support: the column-by-column numbering
    (node coordinates sorted along the length) costs under half of RCM's factorisation,
    and the integrator chooses it; without coordinates the strategy numbers by RCM. The
    band engine factorises the kept (not condensed) unknowns in that order."""
    from fourdp.modelfile import load_model
    spec = load_model(ROOT / "studies" / "fig2b_forward.toml")
    solver = integrators._Implicit(spec.model, spec.options)
    assert solver.engine == "band"
    n = solver.free.size
    gmap = np.full(spec.model.mesh.n_dofs, -1)
    gmap[solver.free] = np.arange(n)
    ed = gmap[spec.model.edofs]
    rcm = linsolve.SuperLURCM().numbering(ed, n)

    def cost(order):
        return linsolve.Envelope.of_elements(np.where(ed >= 0, order[np.maximum(ed, 0)], -1),
                                             n).cost()
    assert cost(solver.order) < 0.5 * cost(rcm)
    # the nodes of one element only are condensed in it: 352 unknowns stay, at under half
    # the cost of the full system's envelope
    assert solver.kept.size == 352
    assert solver.envelope.cost() < 0.5 * cost(solver.order)
    assert np.array_equal(np.sort(solver.order), np.arange(n))
    assert np.array_equal(linsolve.BandLDLT().numbering(ed, n), rcm)


def _fig2b_small():
    from fourdp.design import paths
    from fourdp.modelfile import build_model, read_model_data
    path = ROOT / "studies" / "fig2b_forward.toml"
    return build_model(paths.with_values(read_model_data(path), {"mesh.nodes": [15, 5],
                                                                 "time.end": 6.0},
                                         numbers_only=False), path)


def test_auto_runs_small_systems_on_the_band_engine():
    spec = _fig2b_small()
    res = spec.model.simulate(spec.times, spec.options)
    assert res.stats["linear_solver"] == "band"
    solver = integrators._Implicit(spec.model, spec.options)
    assert solver.engine == "band"


@pytest.mark.parametrize("inertia", [False, True])
def test_band_engine_gives_the_sparse_path_result(monkeypatch, inertia):
    """The same run (same Newton start) on the band engine and on the sparse superlu_rcm
    path: the same steps and Newton iterations, the same shapes to round-off."""
    monkeypatch.setattr(integrators, "MODIFIED_NEWTON_BAND", False)     # full Newton
    spec = _fig2b_small()
    opts = dataclasses.replace(spec.options, inertia=inertia)
    if inertia:                        # time-scaled so that the dynamic run is short
        for mat in spec.model.materials:
            mat.density *= 1e6
    band = spec.model.simulate(spec.times, opts)
    sparse = spec.model.simulate(spec.times, dataclasses.replace(opts,
                                                                 linear_solver="superlu_rcm"))
    assert band.stats["linear_solver"] == "band"
    assert sparse.stats["linear_solver"] == "superlu_rcm"
    for key in ("steps", "rejected_error", "rejected_newton", "newton_iterations"):
        assert band.stats[key] == sparse.stats[key], key
    assert np.abs(band.positions - sparse.positions).max() < 1e-9
    assert np.abs(band.reactions - sparse.reactions).max() < 1e-9
    monkeypatch.setattr(integrators, "BAND_ENGINE", False)
    assert spec.model.simulate(spec.times, opts).stats["linear_solver"] == "superlu_rcm"


def test_cubic_newton_start_same_steps_fewer_iterations(monkeypatch):
    """The cubic Newton start changes where Newton begins, not what it converges to: the
    same accepted steps, the final shape within the Newton tolerance (~1e-3 of the step's
    error scale), fewer iterations."""
    monkeypatch.setattr(integrators, "MODIFIED_NEWTON_BAND", False)     # full Newton
    spec = _fig2b_small()
    new = spec.model.simulate(spec.times, spec.options)
    old = spec.model.simulate(spec.times, dataclasses.replace(spec.options,
                                                              newton_start="predictor"))
    assert new.stats["steps"] == old.stats["steps"]
    assert new.stats["newton_iterations"] < old.stats["newton_iterations"]
    scale = 1e-6 * spec.model.characteristic_length() + 1e-3 * np.abs(
        old.final - spec.model.mesh.X).max()
    assert np.abs(new.final - old.final).max() < 1e-3 * scale
    with pytest.raises(UserError, match="newton_start"):
        spec.model.simulate(spec.times, dataclasses.replace(spec.options, newton_start="x"))


@pytest.mark.parametrize("case", ["quad9", "quad9 force", "quad9 force inertia", "tri3",
                                  "hex27"])
def test_condensation_gives_the_uncondensed_result(monkeypatch, case):
    """Static condensation of the nodes of one element only (a quad9's centre, boundary
    edge nodes, corners) changes the elimination order, not the Newton iteration: the same
    steps and iterations, the same shapes to round-off as the band engine without it (and
    as the sparse path). With a nodal force on a condensed corner node and a clamped end,
    also with inertia (lumped masses on condensed and kept dofs); in 3D (hex27: centre,
    face and edge nodes) on the band strategy named explicitly."""
    monkeypatch.setattr(integrators, "MODIFIED_NEWTON_BAND", False)     # full Newton
    opts = fourdp.SolverOptions()
    times = [0.0, 0.5, 1.0]
    if case == "hex27":
        model = _model("hex27", (5, 5, 3), length=6.0, width=2.0)
        opts = fourdp.SolverOptions(linear_solver="band")
    else:
        model = _model(case.split()[0], (9, 5) if case != "tri3" else (11, 5))
    if case.startswith("quad9 force"):
        model.fix(np.flatnonzero(model.mesh.X[:, 0] < 1e-9))
        corner = int(np.argmax(model.mesh.X[:, 0] + model.mesh.X[:, 1]))
        model.add_nodal_force([corner], [0.0, -0.002])
    if case.endswith("inertia"):                # masses on condensed and kept dofs
        for mat in model.materials:
            mat.density *= 1e6
        opts = dataclasses.replace(opts, inertia=True)
    solver = integrators._Implicit(model, opts)
    assert solver.engine == "band" and solver.kept.size < solver.free.size
    cond = model.simulate(times, opts)
    monkeypatch.setattr(integrators, "CONDENSE", False)
    assert integrators._Implicit(model, opts).kept.size == solver.free.size
    full = model.simulate(times, opts)
    sparse = model.simulate(times, dataclasses.replace(opts, linear_solver="superlu"))
    for key in ("steps", "rejected_error", "rejected_newton", "newton_iterations"):
        assert cond.stats[key] == full.stats[key] == sparse.stats[key], key
    assert np.abs(cond.positions - full.positions).max() < 1e-9
    assert np.abs(cond.positions - sparse.positions).max() < 1e-9
    assert np.abs(cond.final - model.mesh.X).max() > 1e-3            # it did deform


def test_step_helpers_are_the_numpy_expressions_bit_for_bit():
    """The compiled per-step helpers give exactly the numpy expressions they replace (the
    error estimate sees the same numbers, so the steps are the same)."""
    rng = np.random.default_rng(4)
    ys = [rng.standard_normal(101) for _ in range(4)]
    ts = (1.3, 1.1, 0.7, 0.55)
    for t in (1.31, 1.9, 3.0):
        assert np.array_equal(kernels.lagrange(ts[:3], tuple(ys[:3]), t),
                              integrators._quadratic(list(ts[:3]), ys[:3], t))
        assert np.array_equal(kernels.lagrange(ts, tuple(ys), t),
                              integrators._cubic(list(ts), ys, t))
    x = ys[0]
    assert kernels.max_abs(x) == np.max(np.abs(x))
    assert kernels.max_abs_diff(x, ys[1]) == np.max(np.abs(x - ys[1]))
    assert np.isnan(kernels.max_abs(np.array([1.0, np.nan, 2.0])))
    nel, nq = 7, 4
    e0, e1 = rng.standard_normal((2, nel, nq, 2, 2))
    zz0, zz1, zz, tau, lam, mu = rng.standard_normal((6, nel))
    out = [np.empty((nel, nq, 2, 2)), np.empty(nel), np.empty(nel), np.empty(nel)]
    a0, a1, a2 = 3.1, -2.7, 0.4
    kernels.bdf_step_arrays(a0, a1, a2, e0, e1, zz0, zz1, zz, tau, lam, mu, *out)
    scale = 1.0 + tau * a0
    for got, want in zip(out, [a1 * e0 + a2 * e1, a0 * zz + (a1 * zz0 + a2 * zz1),
                               lam * scale, mu * scale]):
        assert np.array_equal(got, want)


@pytest.mark.parametrize("inertia", [False, True])
def test_modified_newton_on_the_band_engine(monkeypatch, inertia):
    """(Opt-in, integrators.MODIFIED_NEWTON_BAND.) A factorisation kept over the iterations
    of a step while the state stays close to where it was taken: the same steps, fewer
    factorisations, the final shape within the
    Newton tolerance (1e-3 of the step's error scale; measured 0.39 of it quasi-static,
    0.008 with inertia) of full Newton's. Output frames between step ends are interpolated
    on step times that move with where Newton stops: within a few tolerances (1.5)."""
    spec = _fig2b_small()
    opts = dataclasses.replace(spec.options, inertia=inertia)
    if inertia:
        for mat in spec.model.materials:
            mat.density *= 1e6
    monkeypatch.setattr(integrators, "MODIFIED_NEWTON_BAND", True)      # opt-in
    modified = spec.model.simulate(spec.times, opts)
    monkeypatch.setattr(integrators, "MODIFIED_NEWTON_BAND", False)
    full = spec.model.simulate(spec.times, opts)
    assert full.stats["factorizations"] == full.stats["newton_iterations"]
    assert modified.stats["steps"] == full.stats["steps"]
    assert modified.stats["factorizations"] < 0.9 * full.stats["factorizations"]
    tol = 1e-3 * (1e-6 * spec.model.characteristic_length()
                  + 1e-3 * np.abs(full.final - spec.model.mesh.X).max())
    assert np.abs(modified.final - full.final).max() < tol
    assert np.abs(modified.positions - full.positions).max() < 5.0 * tol


def _term_model(kind: str):
    """A clamped-free bilayer strip with one physics term of ``kind`` that matters."""
    plugins = fourdp.plugin_manager()
    model = _model("quad9", (13, 5), length=12.0)
    X = model.mesh.X
    left = np.flatnonzero(X[:, 0] < 1e-9)
    if kind == "rigid_jaw":
        model.add_term(plugins.terms.get("rigid_jaw")(left, 0.05, 0.5))
        model.add_nodal_force([int(np.argmax(X[:, 0] - X[:, 1]))], [0.0, -0.003])
        return model
    model.fix(left)
    if kind == "springs":
        right = np.flatnonzero(X[:, 0] > 12.0 - 1e-9)
        model.add_term(plugins.terms.get("springs")(right, [0.0, 0.02]))
    elif kind == "buoyancy":
        for mat in model.materials:
            mat.density = 1e-6
        model.add_gravity([0.0, -9810.0])
        model.add_term(plugins.terms.get("buoyancy")(4e-7, [0.0, -9810.0]))
    elif kind in ("plane", "foundation"):
        # the curling strip's tip meets a floor 0.3 mm below its bottom
        plane = plugins.terms.get("rigid_plane")
        point = [0.0, float(X[:, 1].min()) - 0.3]
        model.add_term(plane(point, [0.0, 1.0], 1.0) if kind == "plane" else
                       plane(point, [0.0, 1.0], None, foundation=0.5))
    return model


@pytest.mark.parametrize("kind", ["rigid_jaw", "springs", "buoyancy", "plane", "foundation"])
def test_terms_with_couplings_run_on_the_band_engine(monkeypatch, kind):
    """A model with a physics term that declares its couplings runs on the band engine —
    the envelope widened to the jaw's nodes, the term's nodes kept out of condensation —
    and gives the sparse path's result (SuperLU on the assembled triplets): the same
    steps and Newton iterations, the same shapes to round-off."""
    monkeypatch.setattr(integrators, "MODIFIED_NEWTON_BAND", False)
    model = _term_model(kind)
    opts = fourdp.SolverOptions()
    times = [0.0, 0.5, 1.0]
    solver = integrators._Implicit(model, opts)
    assert solver.engine == "band"
    band = model.simulate(times, opts)
    sparse = model.simulate(times, dataclasses.replace(opts, linear_solver="superlu"))
    assert band.stats["linear_solver"] == "band"
    for key in ("steps", "rejected_error", "rejected_newton", "newton_iterations"):
        assert band.stats[key] == sparse.stats[key], key
    assert np.abs(band.positions - sparse.positions).max() < 1e-9
    assert np.abs(band.reactions - sparse.reactions).max() < 1e-9
    # the term did something: the run without it differs
    bare = model.terms.pop()
    model._cache.clear()
    free = model.simulate(times, opts)
    model.add_term(bare)
    assert np.abs(free.final - band.final).max() > 1e-4


def test_a_term_without_couplings_keeps_the_sparse_path_and_a_wrong_one_is_caught():
    """A term that does not declare its couplings (the default: any nodes, e.g. self-
    contact) keeps the model on the sparse path; one whose tangent leaves the groups it
    declared is stopped with a message that names it, not solved wrongly."""
    model = _term_model("springs")
    springs = model.terms[0]

    class Undeclared(type(springs)):
        def couplings(self):
            return None
    model.terms[0] = Undeclared(springs.nodes, [0.0, 0.02])
    model.terms[0].setup(model)
    assert integrators._Implicit(model, fourdp.SolverOptions()).engine == "sparse"

    class Wrong(type(springs)):
        kind = "wrong_springs"

        def couplings(self):
            return []                       # yet it has a tangent on its nodes
    model.terms[0] = Wrong(springs.nodes, [0.0, 0.02])
    model.terms[0].setup(model)
    model._cache.clear()
    with pytest.raises(RuntimeError, match="wrong_springs"):
        model.simulate([0.0, 1.0], fourdp.SolverOptions())
