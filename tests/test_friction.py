"""Coulomb friction at rigid obstacles (issue 18, item 1), against closed forms.

The law (fourdp.fe.contact.node_friction, a tangential penalty k_t with a Coulomb limit
μp and a return map at accepted steps) is checked three ways:

* a block pressed onto a plane by N and dragged along it (2D and 3D, along a slanted
  direction in 3D): the friction force follows an elastic–perfectly-plastic spring, the
  Prandtl element with stiffness n·k_t and limit μN (computed here as a force increment
  clipped at ±μp per node — another form of the same law than the code's stick points),
  every node sticks below μp and slips above, and one slip cycle D → −D → D dissipates
  4 μN (D − μp/k_t), the area of the parallelogram it draws (to round-off: the law is
  rate-independent and the steps land on the turning points);
* a cantilever pressed onto a plane at its tip and then pulled along its axis: pressed,
  its tip slides outwards (bending shortens it less than the press moves it), so the
  friction holds it back with −μN; pulled, the tip sticks while the friction force turns
  from −μN to +μN and slips again — after the pull 2μN·c. N = 3E'I d/L³ (Euler–Bernoulli
  cantilever of tip deflection d, plane strain E' = E/(1 − ν²)); c, the tip's compliance
  along the plane, is the bar's L/(E'A), plus the rotation of the propped end under the
  moment F h/2 of a force on the bottom fibre (θ = M L/(4E'I), moving the fibre θ h/2:
  ¾ L/(E'A)), plus the stick spring 1/k_t — c = 7/4 L/(E'A) + 1/k_t. 2D FE and beam
  theory differ by shear and the clamp's end effect, ~h/L, so 5% is asked;
* the tangent against central differences of the residual, sticking and slipping nodes,
  plane and cylinder, 2D and 3D.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

import fourdp
from fourdp.errors import UserError
from fourdp.fe.constraints import History
from fourdp.modelfile import load_model
from fourdp_plugins.terms import NodalSprings, RigidCylinder, RigidPlane

MU, K_N, K_T = 0.3, 1.0e3, 230.0     # k_t: no stick–slip switch falls on a step


def box(dim: int, length: float, thickness: float, nx: int, width: float):
    """A one-row quad4 strip (2D) or hex8 box one element wide (3D), of material "b"."""
    if dim == 2:
        mesh = fourdp.strip_mesh(length, [("b", thickness)], nodes=(nx, 2), element="quad4")
    else:
        mesh = fourdp.strip_mesh(length, [("b", thickness)], nodes=(nx, 2, 2), element="hex8",
                                 width=width)
    return mesh


def dragged_block(dim: int, N: float, path: list[float], direction=None):
    """A stiff block on the plane y = 0, pressed by N (N) on its top and moved as a
    whole along ``direction`` (in x–z) by the piecewise-linear ``path`` (mm at t = 0, 1,
    2, …); y is free, so the block rests on the friction term's normal penalty."""
    mesh = box(dim, 10.0, 5.0, 2, 10.0)
    model = fourdp.Model(mesh)
    model.set_subregion("b", fourdp.Material("b", E=100.0, nu=0.3))
    top = mesh.node_set("top")
    force = np.zeros(dim)
    force[1] = -N / top.size
    model.add_nodal_force(top, force)
    direction = np.array([1.0, 0.0, 0.0][:dim] if direction is None else direction)
    times = np.arange(len(path), dtype=float)
    for axis in (0, 2)[: dim - 1]:
        if direction[axis]:
            model.prescribe(np.arange(mesh.n_nodes), axis,
                            History(times, direction[axis] * np.asarray(path, float)))
        else:
            model.fix(np.arange(mesh.n_nodes), [axis])
    plane = RigidPlane([0.0] * dim, [0.0, 1.0, 0.0][:dim], K_N, friction=MU,
                       tangential_stiffness=K_T)
    model.add_term(plane)
    return model, plane, mesh.node_set("bottom").size


def prandtl(path_values: np.ndarray, k: float, limit: float) -> np.ndarray:
    """Force of a spring k in series with a Coulomb slider of limit ``limit`` under the
    displacements ``path_values`` (the force the slider passes to the ground)."""
    f, out = 0.0, []
    for a, b in zip(np.r_[0.0, path_values[:-1]], path_values):
        f = float(np.clip(f + k * (b - a), -limit, limit))
        out.append(f)
    return np.array(out)


@pytest.mark.parametrize("dim, direction", [(2, None), (3, [np.cos(0.5), 0.0, np.sin(0.5)])])
def test_a_dragged_block_sticks_then_slips_with_mu_N(dim, direction):
    N, D = 10.0, 0.05
    model, plane, nb = dragged_block(dim, N, [0.0, D, -D, D], direction)
    schedule = np.linspace(0.0, 3.0, 121)[1:]                 # lands on t = 1, 2, 3
    model.simulate(np.array([0.0, 3.0]), fourdp.SolverOptions(rtol=1e-8, atol=1e-12),
                   schedule=schedule)
    h = plane.history
    assert [e["time"] for e in h] == pytest.approx(list(schedule))
    shift = np.interp([e["time"] for e in h], [0, 1, 2, 3], [0.0, D, -D, D])
    p = N / nb
    expected = -nb * prandtl(shift, K_T, MU * p)                # on the part, along the path
    d = np.asarray(direction if direction is not None else [1.0, 0.0])
    along = np.array([e["friction_force"] @ d for e in h])
    assert along == pytest.approx(expected, abs=1e-9 * MU * N)
    across = [np.linalg.norm(e["friction_force"] - (e["friction_force"] @ d) * d) for e in h]
    assert max(across) < 1e-9 * MU * N                         # it opposes the motion
    assert [e["normal_force"] for e in h] == pytest.approx([N] * len(h), rel=1e-9)
    for e, f in zip(h, expected):                              # stick below μp, slip at it
        slipping = abs(abs(f) / nb - MU * p) < 1e-12 * MU * p
        assert e["slipping"].size == (nb if slipping else 0)
    assert h[0]["slipping"].size == 0 and h[-1]["slipping"].size == nb
    # one cycle D → −D → D (t = 1 → 3) dissipates the parallelogram's area
    loop = plane.history[-1]["dissipated"] - plane.history[39]["dissipated"]
    assert plane.history[39]["time"] == pytest.approx(1.0)
    assert loop == pytest.approx(4 * MU * N * (D - MU * p / K_T), rel=1e-9)
    # and the work the drag did over the cycle (trapezoids of force × shift) is that area
    work = -np.trapezoid(along[39:], shift[39:])
    assert work == pytest.approx(loop, rel=0.02)


def test_a_cantilever_pressed_onto_a_plane_slips_at_mu_N():
    L, h, E, nu, d = 20.0, 1.0, 1000.0, 0.3, 0.5
    mesh = fourdp.strip_mesh(L, [("s", h)], nodes=(81, 5))
    model = fourdp.Model(mesh)
    model.set_subregion("s", fourdp.Material("s", E=E, nu=nu))
    Ep = E / (1 - nu ** 2)
    N = 3 * Ep * h ** 3 / 12 * d / L ** 3                     # N: the pressed tip's force
    s_star = MU * N * (1.75 * L / (Ep * h) + 1 / K_T)         # mm of pull: −μN → 0
    left = mesh.node_set("left")
    model.prescribe(left, 1, History(np.array([0.0, 1.0]), np.array([0.0, -d])))
    model.prescribe(left, 0, History(np.array([0.0, 1.0, 2.0]),
                                     np.array([0.0, 0.0, -4 * s_star])))
    tip = mesh.node_set("right_bottom")
    plane = RigidPlane([0.0, 0.0], [0.0, 1.0], 1e3, nodes=tip, friction=MU,
                       tangential_stiffness=K_T)
    model.add_term(plane)
    schedule = np.r_[np.linspace(0.0, 1.0, 11)[1:], np.linspace(1.0, 2.0, 301)[1:]]
    model.simulate(np.array([0.0, 2.0]), fourdp.SolverOptions(rtol=1e-8, atol=1e-12),
                   schedule=schedule)
    pressed = plane.history[9]
    assert pressed["time"] == pytest.approx(1.0)
    assert pressed["normal_force"] == pytest.approx(N, rel=0.05)   # beam theory's tip force
    assert pressed["slipping"].size == 1                           # sliding outwards …
    assert pressed["friction_force"][0] == pytest.approx(-MU * pressed["normal_force"],
                                                         rel=1e-9)
    pulls = [e for e in plane.history if e["time"] > 1.0]
    first = next(k for k, e in enumerate(pulls) if e["slipping"].size)
    s_slip = 4 * s_star * (pulls[first]["time"] - 1.0)
    assert s_slip == pytest.approx(2 * s_star, rel=0.05)           # … then held, then back
    assert all(e["slipping"].size == 0 for e in pulls[:first])
    for e in pulls[first:]:                                   # sliding: exactly μ × normal
        assert np.linalg.norm(e["friction_force"]) == pytest.approx(MU * e["normal_force"],
                                                                    rel=1e-9)
        assert e["friction_force"][0] > 0                     # against the pull (−x)


def _obstacle(kind: str, dim: int):
    if kind == "plane":
        return RigidPlane([0.0] * dim, ([0.3, 1.0, -0.2])[:dim], K_N, friction=MU,
                          tangential_stiffness=K_T)
    center = np.array([5.0, -20.0, 0.0][:dim])
    axis = None if dim == 2 else [0.1, 0.0, 1.0]
    return RigidCylinder(center, 20.05, K_N, axis=axis, friction=MU, tangential_stiffness=K_T)


@pytest.mark.parametrize("kind", ["plane", "cylinder"])
@pytest.mark.parametrize("dim", [2, 3])
def test_the_friction_tangent_matches_finite_differences(kind, dim):
    """Nodes pressed 0.02–0.05 mm into the obstacle, their stick points set so that some
    stick and some slip (none near the limit): K d equals the central difference of the
    residual, with the stick points held."""
    mesh = box(dim, 10.0, 1.0, 6, 2.0)
    model = fourdp.Model(mesh)
    model.set_subregion("b", fourdp.Material("b", E=1.0, nu=0.3))
    term = _obstacle(kind, dim)
    model.add_term(term)
    rng = np.random.default_rng(3)
    bottom = mesh.node_set("bottom")
    u = np.zeros((mesh.n_nodes, dim))
    g0 = term.gaps(u.ravel())[bottom]
    normal = term._gap(mesh.X[bottom])[1]
    u[bottom] -= (g0 + rng.uniform(0.02, 0.05, bottom.size))[:, None] * normal
    u = u.ravel()
    x = mesh.X + u.reshape(-1, dim)
    offset = rng.normal(size=(mesh.n_nodes, dim))
    offset -= np.einsum("nd,nd->n", offset, term._gap(x)[1])[:, None] * term._gap(x)[1]
    offset /= np.linalg.norm(offset, axis=1)[:, None]
    scale = np.where(np.arange(mesh.n_nodes) % 2 == 0, 0.2, 2.0)   # N-ish: stick / slip
    p = K_N * np.maximum(-term.gaps(u), 0.0)
    term.stick = x - offset * (scale * MU * np.maximum(p, 1.0) / K_T)[:, None]
    _, _, _, slip = term._friction(u, 0.0)
    assert 0 < slip.sum() < bottom.size
    R, i, j, v = term.evaluate(u, 0.0)
    K = sp.coo_matrix((v, (i, j)), shape=(u.size,) * 2).toarray()
    step = 1e-7
    for _ in range(3):
        dv = rng.normal(size=u.size)
        fd = (term.evaluate(u + step * dv, 0.0)[0] - term.evaluate(u - step * dv, 0.0)[0]) \
            / (2 * step)
        assert np.allclose(K @ dv, fd, rtol=1e-5, atol=1e-6 * np.abs(fd).max())
    if kind == "plane":
        assert not np.allclose(K, K.T)          # slip's tangent is unsymmetric


MODEL = """
[model]
name = "block"
[materials.b]
model = "elastomer"
E = 100.0
nu = 0.3
[geometry]
length = 10.0
layers = [ { name = "b", thickness = 5.0, material = "b" } ]
[mesh]
nodes = [2, 2]
element = "quad4"
[[terms]]
kind = "rigid_plane"
point = [0.0, 0.0]
normal = [0.0, 1.0]
stiffness = 1000.0
friction = 0.3
tangential_stiffness = 230.0
[time]
end = 1.0
"""


def test_friction_from_a_model_file_and_what_it_refuses(tmp_path):
    (tmp_path / "block.toml").write_text(MODEL, encoding="utf-8")
    (plane,) = load_model(tmp_path / "block.toml", fourdp.plugin_manager()).model.terms
    assert (plane.mu, plane.k_t, plane.has_history) == (MU, K_T, True)
    (tmp_path / "bad.toml").write_text(MODEL.replace("friction = 0.3", "friction = -0.3"),
                                       encoding="utf-8")
    with pytest.raises(UserError, match="friction"):
        load_model(tmp_path / "bad.toml", fourdp.plugin_manager())
    model, plane, _ = dragged_block(2, 10.0, [0.0, 0.1])
    with pytest.raises(UserError, match="implicit"):
        model.simulate([0.0, 1.0], fourdp.SolverOptions(integrator="paper"))
    with pytest.raises(UserError, match="friction"):
        RigidPlane([0.0, 0.0], [0.0, 1.0], foundation=10.0, friction=0.2)
    with pytest.raises(UserError, match="friction must be >= 0"):
        RigidPlane([0.0, 0.0], [0.0, 1.0], 10.0, friction=-0.1)
    result = model.simulate([0.0, 1.0])
    summary = plane.summary(result.displacements[-1].ravel(), 1.0)
    assert summary["nodes_slipping"] == 2 and summary["nodes_sticking"] == 0
    assert summary["friction_force_N"][0] == pytest.approx(-MU * 10.0, rel=1e-6)
    assert summary["dissipated_mJ"] == pytest.approx(MU * 10.0 * (0.1 - MU * 5.0 / K_T),
                                                     rel=1e-6)


def block_on(plane, N: float, hold_x=True, spring=None):
    """The stiff 2D block on ``plane`` (y = 0 as printed), pressed by N; x held on every
    node, or by springs of total stiffness ``spring`` (N/mm) on its top."""
    mesh = box(2, 10.0, 5.0, 2, 0.0)
    model = fourdp.Model(mesh)
    model.set_subregion("b", fourdp.Material("b", E=100.0, nu=0.3))
    top = mesh.node_set("top")
    model.add_nodal_force(top, [0.0, -N / top.size])
    if hold_x:
        model.fix(np.arange(mesh.n_nodes), [0])
    else:
        model.add_term(NodalSprings(top, [spring / top.size, 0.0]))
    model.add_term(plane)
    return model, mesh


def test_a_moving_plane_lifts_the_block_it_carries():
    """Frictionless, raised by 2 mm: the bottom sits 2 mm − p/k higher, the plane carries
    the weight N throughout (obstacle_force against its motion)."""
    N, lift = 10.0, 2.0
    plane = RigidPlane([0.0, 0.0], [0.0, 1.0], K_N, motion=[[0.0, 0.0, 0.0], [1.0, 0.0, lift]])
    model, mesh = block_on(plane, N)
    result = model.simulate(np.linspace(0.0, 1.0, 5))
    bottom = mesh.node_set("bottom")
    rise = result.displacements[1:, bottom, 1]                      # t = 0: as printed
    expected = np.linspace(0.0, lift, 5)[1:, None] - N / 2 / K_N
    assert rise == pytest.approx(np.broadcast_to(expected, rise.shape), abs=1e-8)
    assert [e["offset"][1] for e in plane.history][-1] == pytest.approx(lift)
    metrics = fourdp.plugin_manager().metrics
    assert metrics.get("obstacle_force")().final(result.positions, model) == \
        pytest.approx(N, rel=1e-8)
    final = dict(reduce="final")
    assert metrics.get("obstacle_travel")(**final).final(result.positions, model) == \
        pytest.approx(lift, rel=1e-12)          # against the plane's own lift: d = −offset
    assert metrics.get("obstacle_normal_force")(**final).final(result.positions, model) == \
        pytest.approx(N, rel=1e-8)


def test_a_conveyor_plane_drags_a_block_on_a_spring_until_it_slips():
    """The plane moves 2 mm along x under a block held by a spring K_s: the block rides
    along (stuck: the stick points move with the plane) until the spring pulls μN, then
    the plane slides under it, which stays where K_s x = μN; the plane carries μN against
    its motion."""
    N, Ks, travel = 10.0, 5.0, 2.0
    plane = RigidPlane([0.0, 0.0], [0.0, 1.0], K_N, friction=MU, tangential_stiffness=K_T,
                       motion=[[0.0, 0.0, 0.0], [1.0, travel, 0.0]])
    model, mesh = block_on(plane, N, hold_x=False, spring=Ks)
    result = model.simulate(np.linspace(0.0, 1.0, 11))
    top = mesh.node_set("top")
    x_top = result.displacements[:, top, 0].mean(axis=1)
    stuck = [e["slipping"].size == 0 for e in plane.history]
    assert stuck[0] and not stuck[-1]
    early = next(k for k, e in enumerate(plane.history) if e["time"] > 0.01)
    assert plane.history[early]["offset"][0] > 0 and stuck[early]
    assert x_top[-1] == pytest.approx(MU * N / Ks, rel=1e-6)        # K_s x = μN
    metrics = fourdp.plugin_manager().metrics
    metric = metrics.get("obstacle_force")(reduce="final")
    assert metric.final(result.positions, model) == pytest.approx(MU * N, rel=1e-6)
    # the recorded companions: at the end every bottom node slips, the plane has moved
    # its 2 mm, and it carries the weight N normal to it
    slipping = metrics.get("obstacle_slipping")(reduce="final")
    assert slipping.final(result.positions, model) == mesh.node_set("bottom").size
    assert metrics.get("obstacle_travel")(reduce="final").final(result.positions, model) == \
        pytest.approx(travel, rel=1e-12)
    assert metrics.get("obstacle_normal_force")(reduce="final").final(
        result.positions, model) == pytest.approx(N, rel=1e-6)
    with pytest.raises(UserError, match="gradient"):
        metric.gradient(result.positions, model)


def plate_on(N: float, T_end: float):
    """A free rigid plate (the half-space above y = 5) resting on the block of
    :func:`block_on` turned over — its bottom fixed, x held on every node — with its
    weight N and a sideways pull growing from 0 to ``T_end`` over 0–1 s as its load."""
    mesh = box(2, 10.0, 5.0, 2, 0.0)
    model = fourdp.Model(mesh)
    model.set_subregion("b", fourdp.Material("b", E=100.0, nu=0.3))
    model.fix("bottom", [1])
    model.fix(np.arange(mesh.n_nodes), [0])
    plate = RigidPlane([0.0, 5.0], [0.0, -1.0], K_N, nodes=mesh.node_set("top"), friction=MU,
                       tangential_stiffness=K_T, load=[[0.0, 0.0, -N], [1.0, T_end, -N]])
    model.add_term(plate)
    return model, mesh, plate


def test_a_free_plate_held_by_friction_slides_off_at_mu_n():
    """The plate is held up by the contact alone: at every step the contact forces carry
    its load (the normal ones N, the friction ones the pull T, to 1e-9), it stands
    sideways by T/(n k_t) — its n stuck top nodes' springs — and the block's support
    reacts N; past T = μN there is no equilibrium and the run stops where the pull
    reaches μN (the step cuts resolve it to 1e-6)."""
    N = 10.0
    model, mesh, plate = plate_on(N, 2 * MU * N)
    result = model.simulate(np.linspace(0.0, 0.45, 10))   # up to T = 0.9 μN
    n = mesh.node_set("top").size
    for e in plate.history:
        T = 2 * MU * N * e["time"]
        assert e["normal_force"] == pytest.approx(N, rel=1e-9)
        assert e["friction_force"][0] == pytest.approx(T, rel=1e-9, abs=1e-12)   # on the part
        assert e["offset"][0] == pytest.approx(T / (n * K_T), rel=1e-8, abs=1e-14)
        assert e["slipping"].size == 0
    assert result.reactions.reshape(-1, 2).sum(axis=0)[1] == pytest.approx(-N, rel=1e-6)
    model, mesh, plate = plate_on(N, 2 * MU * N)
    with pytest.raises(fourdp.SolverError, match="nothing holds the free body") as lost:
        model.simulate(np.linspace(0.0, 1.0, 5))
    assert 2 * MU * N * lost.value.time == pytest.approx(MU * N, rel=1e-6)   # measured 2e-10


def test_the_free_bodys_condensed_tangent_is_the_derivative_of_its_residual():
    """K_ij = K_i δ_ij − K_i (Σ K)⁻¹ K_j: the derivative of the contact residual with
    the body re-solved into equilibrium at every u (central differences, random
    directions), on a plate that presses the block's top unevenly."""
    model, mesh, plate = plate_on(10.0, 6.0)
    result = model.simulate(np.linspace(0.0, 0.3, 4))
    rng = np.random.default_rng(5)
    u = result.displacements[-1].ravel() + 1e-4 * rng.normal(size=mesh.n_dofs)
    R, i, j, v = plate.evaluate(u, 0.3)
    K = sp.coo_matrix((v, (i, j)), shape=(u.size,) * 2)
    h = 1e-7
    for _ in range(3):
        d = rng.normal(size=u.size)
        fd = (plate.evaluate(u + h * d, 0.3)[0] - plate.evaluate(u - h * d, 0.3)[0]) / (2 * h)
        assert np.allclose(K @ d, fd, rtol=1e-5, atol=1e-6 * np.abs(fd).max())


def stacked_blocks(press: float, D: float, dim: int = 2):
    """Two 10 × 2 mm blocks in one mesh (3D: 10 mm wide, hex8), the upper one (4 × 2
    nodes, 3D 4 × 2 × 4) resting on the lower one (3 × 2, 3D 3 × 2 × 3: no node above a
    node, where node-to-facet contact is degenerate): the lower one's bottom fixed and x
    (and z) held on every node, the upper one's z held, its top pressed down by
    ``press`` mm by t = 0.05 s and, from t = 0.1 s, dragged along x by D (prescribed on
    all its nodes) by t = 1 s; self-contact with friction between."""
    from fourdp.fe.mesh import Mesh
    from fourdp_plugins.terms import SelfContact
    shape = dict(element="quad4") if dim == 2 else dict(element="hex8", width=10.0)
    a = fourdp.strip_mesh(10.0, [("b", 2.0)], nodes=(3, 2, 3)[:dim], **shape)
    b = fourdp.strip_mesh(10.0, [("b", 2.0)], nodes=(4, 2, 4)[:dim], **shape)
    mesh = Mesh(np.vstack([a.X, b.X + [0.0, 2.0 + 1e-9, 0.0][:dim]]),
                np.vstack([a.conn, b.conn + a.n_nodes]), a.family, a.grid_shape)
    mesh.element_sets["b"] = np.arange(mesh.n_elements)
    mesh.node_sets["body_0"] = np.arange(a.n_nodes)
    mesh.node_sets["body_1"] = np.arange(a.n_nodes, mesh.n_nodes)
    mesh.node_sets["bottom"] = a.node_sets["bottom"]
    model = fourdp.Model(mesh)
    model.set_subregion("b", fourdp.Material("b", E=100.0, nu=0.3))
    lower, upper = mesh.node_set("body_0"), mesh.node_set("body_1")
    model.fix("bottom", [1])
    model.fix(lower, [0, 2][:dim - 1])
    if dim == 3:
        model.fix(upper, [2])
    model.prescribe(upper, 0, History(np.array([0.0, 0.1, 1.0]), np.array([0.0, 0.0, D])))
    top = upper[mesh.X[upper, 1] > 4.0]
    model.prescribe(top, 1, History(np.array([0.0, 0.05, 1.0]), np.array([0.0, -press, -press])))
    term = SelfContact(K_N, friction=MU, tangential_stiffness=K_T)
    model.add_term(term)
    return model, mesh, term, upper


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("D, slips", [(2e-4, False), (0.5, True)])
def test_a_block_dragged_over_another_sticks_then_slips_at_mu_n(D, slips, dim):
    """Self-contact friction between two bodies of one mesh, 2D (node-to-segment) and
    3D (node-to-triangle): dragged by 2e-4 mm the upper block sticks and the friction is
    the interface's springs, n k_t D (n the node–facet pairs, both ways round); dragged
    by 0.5 mm it slips and the friction is μ × the normal force N the interface carries
    (N: the press's reaction). Dragged on, the nodes at the blocks' ends slide past the
    edges of the faces they pressed on and drop — a jump in the solution, which the
    integrator accepts and restarts from (in 3D; a 2D node off its segment drops by less
    than the error tolerance)."""
    model, mesh, term, upper = stacked_blocks(0.01, D, dim)
    result = model.simulate(np.linspace(0.0, 1.0, 11))
    if dim == 3 and slips:
        assert result.stats["jumps"] >= 1
    reactions = result.reactions.reshape(-1, dim)
    drag = reactions[upper, 0].sum()
    last = term.history[-1]
    N = last["normal_force"]
    # (the reactions come from the residual one Newton update before the converged state)
    assert N > 1.0 and abs(reactions[upper, 1].sum()) == pytest.approx(N, rel=1e-4)
    if slips:
        assert last["sticking"].size == 0 and last["slipping"].size > 0
        assert last["friction_force"] == pytest.approx(MU * N, rel=1e-9)
    else:
        n = last["sticking"].size
        assert n >= 3 and last["slipping"].size == 0
        # to 0.5%: the press tilts the faces' ends, which leaves the lower block's end
        # node stuck 3e-6 mm off (measured: −0.3% in all)
        assert last["friction_force"] == pytest.approx(n * K_T * D, rel=0.005)
    # what the drag takes: the friction, and the normal forces' share along x where the
    # pressed faces tilt (measured 0.3%)
    assert abs(drag) == pytest.approx(last["friction_force"], rel=0.01)


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("D", [2e-4, 0.5])
def test_self_contact_friction_tangent_matches_finite_differences(D, dim):
    """Sticking (D = 2e-4 mm) and slipping (0.5 mm), 2D and 3D: the self-contact term's
    tangent, normal penalty plus friction, is the derivative of its residual (central
    differences, the stick points of the last accepted step held) at a trial state
    dragged on by 1e-5 mm (the accepted state of a slip sits on the slip limit)."""
    model, mesh, term, upper = stacked_blocks(0.01, D, dim)
    result = model.simulate(np.linspace(0.0, 1.0, 3))
    u = result.displacements[-1].copy()
    u[upper, 0] += 1e-5
    u = u.ravel()
    R, i, j, v = term.evaluate(u, 1.0)
    K = sp.coo_matrix((v, (i, j)), shape=(u.size,) * 2)
    rng = np.random.default_rng(3)
    h = 1e-8
    for _ in range(3):
        d = rng.normal(size=u.size)
        fd = (term.evaluate(u + h * d, 1.0)[0] - term.evaluate(u - h * d, 1.0)[0]) / (2 * h)
        assert np.allclose(K @ d, fd, rtol=1e-5, atol=1e-6 * np.abs(fd).max())
