"""Physics terms (springs, rigid-plane contact) against closed forms and force balance."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

import fourdp
from fourdp.modelfile import build_model

PLUGINS = fourdp.plugin_manager()
Springs = PLUGINS.terms.get("springs")
Plane = PLUGINS.terms.get("rigid_plane")


def _block(nodes=(5, 3), length=4.0, nu=0.3):
    mesh = fourdp.strip_mesh(length, [("a", 1.0)], nodes=nodes)
    model = fourdp.Model(mesh, plane="stress")
    model.set_subregion("a", fourdp.Material("a", E=100.0, nu=nu, viscosity=1.0))
    return mesh, model


def test_springs_on_every_node_translate_the_part_by_force_over_stiffness():
    """Equal forces f on every node, springs k on every node: u = f/k exactly (rigid
    translation, zero strain) — the closed form of a part on a uniform elastic bed."""
    mesh, model = _block()
    model.add_term(Springs(mesh.node_set("all"), [2.0, 4.0]))
    model.add_nodal_force("all", [0.01, -0.02])
    r = model.simulate([0.0, 10.0])
    u = r.displacements[-1]
    assert np.allclose(u[:, 0], 0.01 / 2.0, rtol=1e-8)
    assert np.allclose(u[:, 1], -0.02 / 4.0, rtol=1e-8)
    assert not r.stats["auto_support"]          # springs support: no isostatic support


def test_rigid_plane_carries_the_load_by_penetration_force_balance():
    """A block pressed onto a rigid floor: the penalty forces k·(penetration) add up to the
    applied load (static equilibrium), and no node sinks deeper than load / k."""
    mesh, model = _block()
    k = 1e4
    model.add_term(Plane([0.0, 0.0], [0.0, 1.0], k))
    model.fix(mesh.node_set("left_bottom"), [0])
    top = mesh.node_set("top")
    model.add_nodal_force(top, [0.0, -0.1])
    r = model.simulate([0.0, 10.0])
    gap = r.final[:, 1]
    load = 0.1 * len(top)
    assert k * np.sum(-np.minimum(gap, 0.0)) == pytest.approx(load, rel=1e-8)
    assert gap.min() > -load / k


@pytest.mark.parametrize("make", [
    lambda mesh: Springs(mesh.node_set("left"), [3.0, 0.0]),
    lambda mesh: Plane([0.0, 0.3], [0.2, 1.0], 50.0),
])
def test_term_tangent_matches_finite_differences(make):
    """The tangent triplets equal the central difference of the term residual."""
    mesh, model = _block()
    term = make(mesh)
    model.add_term(term)
    rng = np.random.default_rng(3)
    u = rng.normal(scale=0.2, size=mesh.n_dofs)
    R, i, j, v = term.evaluate(u, 0.0)
    K = sp.coo_matrix((v, (i, j)), shape=(mesh.n_dofs,) * 2).toarray()
    d = rng.normal(size=u.size)
    h = 1e-7
    fd = (term.evaluate(u + h * d, 0.0)[0] - term.evaluate(u - h * d, 0.0)[0]) / (2 * h)
    assert np.allclose(K @ d, fd, rtol=1e-6, atol=1e-9)


def test_paper_integrator_sees_the_terms():
    """Both integrators include the term force: a block on springs under a constant force
    oscillates about u = f/k (the translation mode is undamped); RK23 and the implicit
    dynamic integrator agree over the first periods, and both differ from free flight."""
    mesh, model = _block(nodes=(3, 3), length=1.0)
    model.materials[0].density = 1e-3
    model.add_term(Springs(mesh.node_set("all"), [2.0, 2.0]))
    model.add_nodal_force("all", [0.01, 0.0])
    times = np.linspace(0.0, 0.05, 11)
    paper = model.simulate(times, fourdp.SolverOptions(integrator="paper", rtol=1e-6, atol=1e-10))
    implicit = model.simulate(times, fourdp.SolverOptions(inertia=True, rtol=1e-6, atol=1e-10))
    up = paper.displacements[:, :, 0].mean(axis=1)
    ui = implicit.displacements[:, :, 0].mean(axis=1)
    assert np.max(np.abs(up - ui)) < 0.02 * 0.005
    assert up.max() < 2.5 * 0.005          # bounded by the springs (free flight: ≫ f/k)


def test_terms_from_a_model_file(tmp_path):
    """[[terms]] tables build registered terms; an unknown kind is a one-line error."""
    data = {
        "geometry": {"length": 4.0, "layers": [{"name": "a", "thickness": 1.0, "material": "m"}]},
        "mesh": {"nodes": [5, 3]},
        "materials": {"m": {"model": "elastomer", "E": 10.0, "nu": 0.3}},
        "terms": [{"kind": "springs", "nodes": "left", "stiffness": [1.0, 1.0]},
                  {"kind": "rigid_plane", "point": [0.0, -1.0], "normal": [0.0, 1.0],
                   "stiffness": 10.0}],
        "time": {"end": 1.0},
    }
    spec = build_model(data, tmp_path / "m.toml", PLUGINS)
    assert [t.kind for t in spec.model.terms] == ["springs", "rigid_plane"]
    data["terms"][0]["kind"] = "magnet"
    with pytest.raises(fourdp.UserError, match="unknown term 'magnet'.*rigid_plane"):
        build_model(data, tmp_path / "m.toml", PLUGINS)
