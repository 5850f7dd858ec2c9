"""Physics terms (springs, rigid jaw, buoyancy, rigid plane — with a foundation modulus —
and circle, self-contact) against closed forms,
finite differences, force balance and an interpenetration measure independent of the
contact search (fourdp.fe.contact.interpenetration, itself checked in
tests/fe/test_contact.py)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg  # noqa: F401  (sp.linalg)

import fourdp
from fourdp.fe.contact import interpenetration
from fourdp.modelfile import build_model, load_model, read_model_data
from shapes import self_penetrating_curl

PLUGINS = fourdp.plugin_manager()
Springs = PLUGINS.terms.get("springs")
Plane = PLUGINS.terms.get("rigid_plane")
Circle = PLUGINS.terms.get("rigid_circle")
SelfContact = PLUGINS.terms.get("self_contact")
Jaw = PLUGINS.terms.get("rigid_jaw")
Buoyancy = PLUGINS.terms.get("buoyancy")
STUDIES = Path(__file__).resolve().parents[1] / "studies"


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
    lambda mesh: Circle([2.0, -1.0], 1.5, 40.0),
    lambda mesh: Jaw(mesh.node_set("left"), 3.0, 7.0),
    lambda mesh: Jaw(mesh.node_set("bottom"), 0.5, 20.0, grip=2.0, weights="tributary"),
    lambda mesh: Plane([0.0, 0.3], [0.2, 1.0], None, foundation=30.0),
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


def test_cylinder_tangent_in_3d_matches_finite_differences():
    """A cylinder about an oblique axis cutting a hex8 box: tangent = central differences
    of the residual, and the residual = the gradient of the penalty energy."""
    mesh = fourdp.strip_mesh(4.0, [("a", 1.0)], nodes=(5, 3, 3), element="hex8", width=1.0)
    model = fourdp.Model(mesh)
    model.set_subregion("a", fourdp.Material("a", E=1.0, nu=0.3))
    term = Circle([2.0, -0.8, 0.5], 1.2, 30.0, axis=[0.3, 0.0, 1.0])
    model.add_term(term)
    rng = np.random.default_rng(4)
    u = rng.normal(scale=0.1, size=mesh.n_dofs)
    assert np.count_nonzero(term.gaps(u) < 0) >= 2
    R, i, j, v = term.evaluate(u, 0.0)
    K = sp.coo_matrix((v, (i, j)), shape=(u.size,) * 2).toarray()
    d = rng.normal(size=u.size)
    h = 1e-7
    fd = (term.evaluate(u + h * d, 0.0)[0] - term.evaluate(u - h * d, 0.0)[0]) / (2 * h)
    assert np.allclose(K @ d, fd, rtol=1e-6, atol=1e-9)
    dE = (term.energy(u + h * d, 0.0) - term.energy(u - h * d, 0.0)) / (2 * h)
    assert R @ d == pytest.approx(dE, rel=1e-6)


def test_self_contact_tangent_matches_finite_differences():
    """The self-contact term's tangent equals the central difference of its residual on
    an analytically curled strip that penetrates itself (pairs unchanged by the step)."""
    term, u = self_penetrating_curl()
    R, i, j, v = term.evaluate(u, 0.0)
    assert np.count_nonzero(term.pairs(u)[0] >= 0) >= 5
    K = sp.coo_matrix((v, (i, j)), shape=(u.size,) * 2).toarray()
    d = np.random.default_rng(1).normal(size=u.size)
    h = 1e-6
    fd = (term.evaluate(u + h * d, 0.0)[0] - term.evaluate(u - h * d, 0.0)[0]) / (2 * h)
    assert np.allclose(K @ d, fd, rtol=1e-6, atol=1e-9 * np.abs(fd).max())
    assert term.energy(u, 0.0) == pytest.approx(
        0.5 * 5.0 * np.sum(term.pairs(u)[1] ** 2), rel=1e-14)


def test_newton_on_self_contact_converges_quadratically():
    """Nodes tied by springs (s = 5 N/mm) to a self-penetrating curl, pushed apart by
    self-contact (k = 5 N/mm): Newton on Π = ½s|u − u₀|² + ½kΣg² reaches |r| < 1e-11 N
    and, once the contact set is fixed, each residual is below 10·(previous)² (or at
    round-off) — the signature of an exact tangent (a wrong one converges linearly)."""
    term, u0 = self_penetrating_curl()
    u = u0.copy()
    norms = []
    for _ in range(20):
        Rc, i, j, v = term.evaluate(u, 0.0)
        res = 5.0 * (u - u0) + Rc
        norms.append(np.abs(res).max())
        if norms[-1] < 1e-11:
            break
        K = 5.0 * sp.identity(u.size, format="csr") + sp.csr_matrix((v, (i, j)), shape=(u.size,) * 2)
        u -= sp.linalg.spsolve(K.tocsc(), res)
    assert norms[0] > 0.1 and norms[-1] < 1e-11 and len(norms) <= 10
    tail = [n for n in norms if n < 1e-2]
    assert len(tail) >= 2
    assert all(b < 10 * a * a or b < 1e-11 for a, b in zip(tail, tail[1:]))


@pytest.mark.parametrize("obstacle", ["plane", "circle"])
def test_cantilever_tip_stops_at_the_obstacle_closed_form(obstacle):
    """A cantilever (40 × 2 mm, plane stress) with a tip load P that would deflect it by
    δ = P L³/3EI + P L/κGA (Timoshenko) rests on an obstacle g₀ = δ/2 below its tip: the
    tip stops at the obstacle (to the penetration F/k) and the obstacle carries
    F = (P − k_b g₀)/(1 + k_b/k), k_b the beam's tip stiffness — half the load."""
    L, h, E, nu, k = 40.0, 2.0, 100.0, 0.3, 10.0
    mesh = fourdp.strip_mesh(L, [("a", h)], nodes=(41, 5))
    model = fourdp.Model(mesh, plane="stress")
    model.set_subregion("a", fourdp.Material("a", E=E, nu=nu, viscosity=1.0))
    model.fix("left")
    I, G = h ** 3 / 12.0, E / (2 * (1 + nu))
    k_b = 1.0 / (L ** 3 / (3 * E * I) + L / (5.0 / 6.0 * G * h))
    P = k_b * 0.4                                         # free tip deflection 0.4 mm (1% of L)
    tip = mesh.node_set("right")
    model.add_nodal_force(tip, [0.0, -P / tip.size])
    g0 = 0.2
    term = Plane([0.0, -g0], [0.0, 1.0], k) if obstacle == "plane" else \
        Circle([L, -g0 - 5.0], 5.0, k)
    model.add_term(term)
    r = model.simulate([0.0, 1.0])
    u = r.displacements[-1].ravel()
    c = term.contact(u)
    F = (P - k_b * g0) / (1 + k_b / k)
    assert list(c["nodes"]) == list(mesh.node_set("right_bottom"))
    assert c["force"][1] == pytest.approx(F, rel=0.005)          # measured: −0.19%
    corner = r.displacements[-1][mesh.node_set("right_bottom")[0]]
    # (on the circle the corner also slides 0.01 mm along x, where the top is 1e-5 lower)
    assert corner[1] == pytest.approx(-g0 - c["force"][1] / k, abs=1e-9 if obstacle == "plane"
                                      else 1e-4)
    # global equilibrium: the clamp takes what the obstacle does not (reactions are the
    # forces the part puts on its supports: load plus contact force)
    assert r.reactions.reshape(-1, 2).sum(axis=0)[1] == pytest.approx(c["force"][1] - P,
                                                                      rel=1e-4)


def _fig2b(length, contact):
    data = read_model_data(STUDIES / ("fig2b_contact.toml" if contact else "fig2b_forward.toml"))
    data["geometry"]["length"] = length
    spec = build_model(data, STUDIES / "fig2b_contact.toml", PLUGINS)
    return spec, spec.model.simulate(spec.times, spec.options)


@pytest.mark.parametrize("length,without", [(73.81, 0.3), (80.0, 2.0)])
def test_ring_no_longer_passes_through_itself(length, without):
    """Fig. 2(b): the calibrated 73.81 mm ring (top corners cross) and an 80 mm strip
    (curls past a full ring) interpenetrate by more than ``without`` mm without contact;
    with studies/fig2b_contact.toml's self-contact the penetration is below 0.005 mm and
    the contact forces are self-equilibrated."""
    free_spec, free = _fig2b(length, contact=False)
    assert interpenetration(free_spec.model.mesh, free.positions[-1], 6.0) > without
    spec, res = _fig2b(length, contact=True)
    assert interpenetration(spec.model.mesh, res.positions[-1], 6.0) < 0.005
    c = spec.model.terms[0].contact(res.displacements[-1].ravel())
    assert c["nodes"].size > 0 and c["force"] > 0
    assert np.abs(c["forces"].sum(axis=0)).max() < 1e-12 * c["force"]


def test_strip_stops_on_its_fixed_block():
    """Table 1's bilayer (h = 1 mm) made 80 mm long curls round into its own fixed block
    (> 2 mm deep) without contact; with self-contact it rests on it (< 0.005 mm)."""
    data = read_model_data(STUDIES / "table1_model.toml")
    data["geometry"]["length"] = 80.0
    data["geometry"]["layers"][1]["thickness"] = 1.0
    depths = []
    for terms in ([], [{"kind": "self_contact", "stiffness": 10.0}]):
        data["terms"] = terms
        spec = build_model(data, STUDIES / "table1_model.toml", PLUGINS)
        res = spec.model.simulate(spec.times, spec.options)
        depths.append(interpenetration(spec.model.mesh, res.positions[-1], 6.0))
    assert depths[0] > 2.0 and depths[1] < 0.005


def test_two_fingers_on_a_cylinder_force_balance():
    """studies/gripper_cylinder.toml (coarser mesh): the cylinder carries minus the sum of
    the contact forces on the fingers; each finger's clamp reaction equals the contact
    force on it (the swelling is self-equilibrated); the mirror-image fingers press with
    mirror-image forces, so the net force on the cylinder lies along the fingers; no
    finger node is inside the cylinder by more than 0.05 mm (stiffness 2 N/mm)."""
    data = read_model_data(STUDIES / "gripper_cylinder.toml")
    data["mesh"]["nodes"] = [21, 11]
    spec = build_model(data, STUDIES / "gripper_cylinder.toml", PLUGINS)
    res = spec.model.simulate(spec.times, spec.options)
    u = res.displacements[-1].ravel()
    cyl = next(t for t in spec.model.terms if t.kind == "rigid_circle")
    c = cyl.contact(u)
    assert len(c["regions"]) == 2 and c["nodes"].size >= 2
    per_body = c["body_forces"]
    assert np.allclose(per_body.sum(axis=0), c["force"], rtol=1e-12)
    reactions = res.reactions.reshape(-1, 2)
    mesh = spec.model.mesh
    for b in (0, 1):
        clamp = reactions[mesh.node_set(f"body_{b}")].sum(axis=0)
        assert np.allclose(clamp, per_body[b], rtol=1e-3, atol=1e-3 * np.abs(per_body).max())
    assert per_body[0] == pytest.approx(per_body[1] * [1.0, -1.0], rel=1e-6)
    assert abs(c["force"][1]) < 1e-9 * abs(c["force"][0])
    inside = cyl.radius - np.linalg.norm(res.positions[-1] - cyl.center, axis=1)
    assert inside.max() < 0.05
    for region in c["regions"]:
        assert 0.0 < region["arc"] < np.pi * cyl.radius


@pytest.mark.parametrize("term,field,message", [
    ({"kind": "rigid_circle", "center": [0.0, -5.0], "radius": -1.0, "stiffness": 1.0},
     "radius", "must be > 0"),
    ({"kind": "rigid_circle", "center": [0.0, -5.0], "radius": 1.0, "stiffness": 0.0},
     "stiffness", "must be > 0"),
    ({"kind": "rigid_circle", "center": [0.0, -5.0, 1.0], "radius": 1.0, "stiffness": 1.0},
     "terms", "center needs 2 coordinates"),
    ({"kind": "rigid_circle", "center": [0.0, -5.0], "radius": 1.0, "stiffness": 1.0,
      "load": [[0.0, 1.0]]}, "load", r"at least two rows \[t s, F_x N, F_y N"),
    ({"kind": "rigid_circle", "center": [0.0, -5.0], "radius": 1.0, "stiffness": 1.0,
      "load": [[0.0, 0.0, 0.0, 1.0], [1.0, 0.0, 0.0, 1.0]]}, "terms", r"load needs rows \[t, F_x N, F_y N\]"),
    ({"kind": "rigid_plane", "point": [0.0, -1.0], "normal": [0.0, 1.0], "foundation": 1.0,
      "load": [[0.0, 0.0, 0.0], [1.0, 0.0, 1.0]]}, "load", "is for stiffness"),
    ({"kind": "self_contact", "stiffness": -2.0}, "stiffness", "must be > 0"),
    ({"kind": "self_contact", "stiffness": 2.0, "nodes": "fingertip"}, "nodes", "fingertip"),
    ({"kind": "self_contact", "stiffness": 2.0, "radius": 1.0}, "radius", "unknown field"),
])
def test_contact_terms_reject_bad_input_in_one_line(tmp_path, term, field, message):
    """Bad contact input is a UserError naming the file and the field."""
    data = {
        "geometry": {"length": 4.0, "layers": [{"name": "a", "thickness": 1.0, "material": "m"}]},
        "mesh": {"nodes": [5, 3]},
        "materials": {"m": {"model": "elastomer", "E": 10.0, "nu": 0.3}},
        "terms": [term],
        "time": {"end": 1.0},
    }
    with pytest.raises(fourdp.UserError, match=message) as err:
        build_model(data, tmp_path / "m.toml", PLUGINS)
    text = str(err.value)
    assert "m.toml" in text and field in text and "\n" not in text


def test_simulate_summary_reports_the_contact_force(tmp_path):
    """`studyctl simulate --json` on a bilayer curling onto a floor lists the plane's
    contact force; it equals the force recomputed from the written result's final
    positions (equal and opposite on part and obstacle)."""
    import json

    from click.testing import CliRunner

    from fourdp.cli import studyctl
    text = (Path(__file__).parent / "data" / "small.toml").read_text(encoding="utf-8")
    path = tmp_path / "floor.toml"
    path.write_text(text + '\n[[terms]]\nkind = "rigid_plane"\npoint = [0.0, -0.3]\n'
                    'normal = [0.0, 1.0]\nstiffness = 5.0\n', encoding="utf-8")
    out = tmp_path / "floor.h5"
    result = CliRunner().invoke(studyctl, ["simulate", str(path), "--json", "--output", str(out)])
    assert result.exit_code == 0, result.output
    (floor,) = json.loads(result.stdout)["terms"]
    assert floor["kind"] == "rigid_plane" and floor["nodes_in_contact"] >= 1
    assert floor["force_on_obstacle_N"] == [-f for f in floor["force_on_part_N"]]
    spec = load_model(path)
    x = fourdp.open_result(out)["position"].values[-1]
    term = spec.model.terms[0]
    c = term.contact((x - spec.model.mesh.X).ravel())
    assert floor["force_on_part_N"] == pytest.approx(c["force"].tolist(), rel=1e-9)
    assert c["force"][1] > 0


def test_mirror_plane_through_the_part_is_a_one_line_error(tmp_path):
    """[geometry] mirror_y inside the part's y range: UserError naming the field."""
    data = {
        "geometry": {"length": 4.0, "mirror_y": 0.5,
                     "layers": [{"name": "a", "thickness": 1.0, "material": "m"}]},
        "mesh": {"nodes": [5, 3]},
        "materials": {"m": {"model": "elastomer", "E": 10.0, "nu": 0.3}},
        "time": {"end": 1.0},
    }
    with pytest.raises(fourdp.UserError, match="must not cut the part") as err:
        build_model(data, tmp_path / "m.toml", PLUGINS)
    assert "geometry.mirror_y" in str(err.value) and "m.toml" in str(err.value)
    data["geometry"]["mirror_y"] = -1.0
    mesh = build_model(data, tmp_path / "m.toml", PLUGINS).model.mesh
    assert mesh.n_nodes == 2 * 15 and mesh.X[:, 1].min() == pytest.approx(-3.0)


# --- the rigid jaw ------------------------------------------------------------------------

def _cantilever(k_t, k_r, nodes=(21, 5), **jaw):
    """A 20 × 2 mm elastic strip (plane stress) held at its left face by a rigid jaw."""
    mesh = fourdp.strip_mesh(20.0, [("a", 2.0)], nodes=nodes)
    model = fourdp.Model(mesh, plane="stress")
    model.set_subregion("a", fourdp.Material("a", E=100.0, nu=0.3))
    jaw_term = Jaw(mesh.node_set("left"), k_t, k_r, **jaw)
    model.add_term(jaw_term)
    return mesh, model, jaw_term


def test_rigid_jaw_turns_by_moment_over_stiffness_and_moves_by_force_over_stiffness():
    """A couple M at the free end of a strip held by the jaw: the jaw's face turns by
    θ = M/k_θ and does not translate; a pull F along the strip: it translates by F/k_t
    and does not turn. The face stays a rigid line (its nodes' deviation from the rigid
    motion ≪ the motion), and the jaw supports the part on its own."""
    k_t, k_r = 40.0, 300.0
    mesh, model, jaw = _cantilever(k_t, k_r)
    top, bottom = mesh.node_set("right_top"), mesh.node_set("right_bottom")
    f = 0.05                                            # N: a couple of f·h = 0.1 N·mm
    model.add_nodal_force(top, [f, 0.0])
    model.add_nodal_force(bottom, [-f, 0.0])
    r = model.simulate([0.0, 1.0])
    assert not r.stats["auto_support"]
    u = r.displacements[-1].ravel()
    t, theta = jaw.motion(u)
    M = -f * 2.0                                        # about z: r × F = −h f (clockwise)
    assert theta == pytest.approx(M / k_r, rel=1e-3)
    assert np.abs(t).max() < 1e-3 * abs(theta) * 2.0
    face = u.reshape(-1, 2)[jaw.nodes]
    rigid = t + theta * np.column_stack([-(mesh.X[jaw.nodes, 1] - jaw.center[1]),
                                         mesh.X[jaw.nodes, 0] - jaw.center[0]])
    assert np.abs(face - rigid).max() < 1e-3 * np.abs(rigid).max()

    mesh, model, jaw = _cantilever(k_t, k_r)
    right = mesh.node_set("right")
    F = 0.4
    model.add_nodal_force(right, [F / right.size, 0.0])
    r = model.simulate([0.0, 1.0])
    t, theta = jaw.motion(r.displacements[-1].ravel())
    assert t[0] == pytest.approx(F / k_t, rel=1e-6) and abs(t[1]) < 1e-9
    assert abs(theta) < 1e-9


@pytest.mark.parametrize("weights,shares", [("equal", [0.2] * 5),
                                             ("tributary", [0.125, 0.25, 0.25, 0.25, 0.125])])
def test_rigid_jaw_with_a_compliant_grip_is_a_bed_of_springs(weights, shares):
    """grip = k_t and k_θ = k_t Σ w |r|²: the jaw's tangent is a bed of springs k_t w_i
    on every node and axis (``springs``), exactly, w_i the nodes' shares of the face
    (quad9 end face of 5 nodes: equal, or their tributary lengths); a stiffer rotation
    only adds (k_θ − k_t Σ w |r|²) θ²/2, θ the jaw's fitted rotation."""
    mesh, model, jaw = _cantilever(6.0, 0.0, grip=6.0, weights=weights)
    assert np.allclose(jaw.weights, shares)
    r = mesh.X[jaw.nodes] - jaw.center
    arm2 = float(jaw.weights @ np.sum(r * r, axis=1))
    mesh, model, jaw = _cantilever(6.0, 6.0 * arm2, grip=6.0, weights=weights)
    assert np.allclose(jaw.K, np.diag(np.repeat(6.0 * jaw.weights, 2)), atol=1e-12)
    mesh, model, stiff = _cantilever(6.0, 1e3, grip=6.0, weights=weights)
    mode = np.column_stack([-r[:, 1], r[:, 0]]).ravel()
    theta = stiff.L[2]
    assert np.allclose(stiff.K - jaw.K, (1e3 - 6.0 * arm2) * np.outer(theta, theta), atol=1e-9)
    assert theta @ mode == pytest.approx(1.0)


def test_rigid_jaw_in_3d_turns_about_each_axis_by_moment_over_stiffness():
    """3D (hex8 box, jaw on its left face): a torque about x (twisting the strip) and one
    about y, each turns the jaw by M/k_θ about that axis only."""
    mesh = fourdp.strip_mesh(6.0, [("a", 1.0)], nodes=(7, 3, 3), element="hex8", width=1.0)
    k_r = 50.0
    for axis in (0, 1):
        model = fourdp.Model(mesh)
        model.set_subregion("a", fourdp.Material("a", E=100.0, nu=0.3))
        jaw = Jaw(mesh.node_set("left"), 20.0, k_r)
        model.add_term(jaw)
        right = mesh.node_set("right")
        rr = mesh.X[right] - mesh.X[right].mean(axis=0)
        e = np.zeros(3)
        e[axis] = 1.0
        # forces e × r / Σ|e × r|² on the right face: a pure torque of 0.01 N·mm about e
        arm = np.cross(e, rr)
        force = 0.01 * arm / np.sum(arm * arm)
        for node, fn in zip(right, force):
            model.add_nodal_force([node], fn)
        res = model.simulate([0.0, 1.0])
        t, theta = jaw.motion(res.displacements[-1].ravel())
        assert theta[axis] == pytest.approx(0.01 / k_r, rel=2e-3)
        assert np.abs(np.delete(theta, axis)).max() < 1e-3 * abs(theta[axis])


def test_a_jaw_feels_only_net_loads_so_swelling_alone_does_not_move_it():
    """The clamped bilayer of the diagnosis proofs (swelling, no load) on a soft rigid
    jaw moves as on its fixed clamp: the part puts no net force or moment on its
    support, so the jaw's compliance cannot show without a load."""
    root = Path(__file__).resolve().parent
    data = read_model_data(root / "data" / "diagnose_bilayer.toml")
    fixed = build_model(data, root / "data" / "m.toml", PLUGINS)
    clamp = data["constraints"][0]
    data["constraints"] = []
    data["terms"] = [{"kind": "rigid_jaw", "nodes": clamp["nodes"], "stiffness": 0.5,
                      "rotational": 2.0}]
    jaw = build_model(data, root / "data" / "m.toml", PLUGINS)
    times = [0.0, 5.0, 20.0]
    a = fixed.model.simulate(times, fixed.options).displacements[-1]
    b = jaw.model.simulate(times, jaw.options).displacements[-1]
    assert np.abs(a).max() > 5.0 and np.abs(a - b).max() < 2e-3
    t, theta = jaw.model.terms[0].motion(b.ravel())
    assert np.abs(t).max() < 1e-3 and abs(theta) < 1e-4


# --- buoyancy ------------------------------------------------------------------------------

def test_buoyancy_is_the_displaced_fluids_weight_and_cancels_gravity_at_equal_density():
    """The buoyancy on a 4 × 1 mm block (width 3 mm): ρ_f g V upward in total; with a
    gravity load of the same g and ρ_f = ρ the nodal forces cancel node by node; with
    ρ_f = 0 nothing is added."""
    mesh = fourdp.strip_mesh(4.0, [("a", 1.0)], nodes=(9, 5))
    model = fourdp.Model(mesh, width=3.0)
    model.set_subregion("a", fourdp.Material("a", E=10.0, nu=0.3, density=1.3e-9))
    model.add_gravity([0.0, -9810.0])
    term = Buoyancy(1.3e-9, [0.0, -9810.0])
    model.add_term(term)
    R = term.evaluate(np.zeros(mesh.n_dofs), 0.0)[0]
    assert (-R).reshape(-1, 2).sum(axis=0) == pytest.approx([0.0, 1.3e-9 * 9810.0 * 12.0],
                                                            rel=1e-12)
    assert np.allclose(model.external_force(0.0) - R, 0.0, atol=1e-20)
    air = Buoyancy(0.0, [0.0, -9810.0])
    air.setup(model)
    assert not np.any(air.evaluate(np.zeros(mesh.n_dofs), 0.0)[0])


# --- a floor of given foundation modulus -------------------------------------------------

def test_foundation_sinks_a_flat_face_by_pressure_over_modulus():
    """A stiff block pressed on a soft floor of modulus k_f by its weight sinks by p/k_f
    (p the weight over L × width) whatever the node count — a per-node stiffness would
    sink by the node count's inverse."""
    L, h, w = 8.0, 1.0, 2.0
    for nodes in ((9, 3), (33, 5)):
        mesh = fourdp.strip_mesh(L, [("a", h)], nodes=nodes)
        bottom = mesh.node_set("bottom")
        model = fourdp.Model(mesh, plane="stress", width=w)
        model.set_subregion("a", fourdp.Material("a", E=1e4, nu=0.3, density=1e-6))
        model.fix(mesh.node_set("left_bottom"), [0])
        model.add_gravity([0.0, -9810.0])
        k_f = 0.05
        model.add_term(Plane([0.0, 0.0], [0.0, 1.0], None, foundation=k_f))
        u = model.simulate([0.0, 1.0]).displacements[-1]
        p = 1e-6 * 9810.0 * L * h * w / (L * w)
        sink = -u[bottom, 1].mean()
        assert sink == pytest.approx(p / k_f, rel=2e-3)


@pytest.mark.parametrize("nodes", [(3, 3), (5, 5), (17, 17)])
def test_foundation_meets_a_corner_over_the_wedge_it_sinks(nodes):
    """A square (2 mm, width 3 mm) turned 30° and its corner pushed δ = 0.1 mm into a
    floor of modulus k_f: the floor under each face is a wedge of depth δ over δ·cot θ,
    so the force is ½ k_f w δ² (cot 30° + cot 60°) upward, nothing sideways (the floor
    has no friction and a sideways shift changes nothing), the energy k_f w δ³ (cot 30°
    + cot 60°)/6 — on any mesh, the corner node alone carrying it or not."""
    mesh = fourdp.strip_mesh(2.0, [("a", 2.0)], nodes=nodes)
    model = fourdp.Model(mesh, plane="stress", width=3.0)
    model.set_subregion("a", fourdp.Material("a", E=1.0, nu=0.3))
    k_f, delta, theta = 0.7, 0.1, np.radians(30.0)
    floor = Plane([0.0, 0.0], [0.0, 1.0], None, foundation=k_f)
    model.add_term(floor)
    c, s_ = np.cos(theta), np.sin(theta)
    x = mesh.X @ np.array([[c, s_], [-s_, c]])           # turned 30° about the corner
    x[:, 1] -= x[:, 1].min() + delta                     # the lowest corner δ below
    u = (x - mesh.X).ravel()
    cot = 1 / np.tan(theta) + np.tan(theta)
    force = -floor.evaluate(u, 0.0)[0].reshape(-1, 2).sum(axis=0)
    assert force[1] == pytest.approx(0.5 * k_f * 3.0 * delta ** 2 * cot, rel=1e-10)
    assert abs(force[0]) < 1e-12 * force[1]
    assert floor.energy(u, 0.0) == pytest.approx(k_f * 3.0 * delta ** 3 * cot / 6, rel=1e-10)
