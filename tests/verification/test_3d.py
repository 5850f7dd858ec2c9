"""Verification of the 3D hexahedra (hex8 trilinear, hex27 triquadratic, 3×3×3 Gauss).

Each test names its reference:

* patch test on distorted 3D meshes — exactness of affine fields (Irons & Razzaque 1972);
* free swelling of a 3D block — the Green eigenstrain u + u²/2 is the strain of the
  stretch 1 + u, so the free body takes it without stress;
* bilayer curvature at small strain — Timoshenko (1925) with the modulus of the limit the
  3D geometry realises: a strip with u_z = 0 on every node is plane strain, E/(1 − ν²);
  a narrow strip (width h/8, free faces) is plane stress, E; a free strip of width h lies
  between the two;
* mesh convergence — hex27 at the paper's in-plane 31 × 9 grid within 2% of a refined mesh
  (no locking), hex8 far off (locks);
* the consistent tangent against central finite differences, elastic and with the BDF
  viscous factor;
* every metric on a 3D strip — the 3D strip held at u_z = 0 (plane strain by construction,
  the same in-plane nodes) must give the 2D plane-strain result of the verified 2D code;
* the parallel kernels — bitwise the serial arithmetic.
"""

from __future__ import annotations

import numpy as np
import pytest

import fourdp
from fourdp import History
from fourdp.fe import kernels
from fourdp.fe.assembly import Pattern
from fourdp_plugins.hydrogel import Hydrogel
from fourdp_plugins.metrics import (BendingAngle, BendingAngleArc, ChordFixed, ChordLength,
                                    Displacement, MaxDisplacement, ShapeDistance, fixed_anchor)

from ._helpers import (E_GEL, E_TPU, NU_GEL, NU_TPU, RampStrain, fit_curvature,
                       plane_strain_modulus, rigid_fit, rotation, static_final,
                       timoshenko_curvature)

H_TPU, H_GEL = 1.0, 3.0
LAYERS = [("tpu", H_TPU), ("gel", H_GEL)]


# --- a. patch test -----------------------------------------------------------------------

def distorted_box(element, seed=2):
    """A 6 × 4 × 3 mm block whose interior element-corner nodes move by up to 0.3
    element sizes; mid-edge, mid-face and centre nodes of hex27 go back to the averages
    of their corners, so every element is a general (non-parallelepiped) trilinear brick."""
    nodes = {"hex8": (5, 5, 5), "hex27": (7, 7, 7)}[element]
    mesh = fourdp.strip_mesh(6.0, [("block", 4.0)], nodes=nodes, element=element, width=3.0)
    nx, ny, nz = nodes
    X = mesh.X.copy().reshape(nz, ny, nx, 3)          # node = i + nx j + nx ny k
    p = mesh.family.order
    h = np.array([6.0 / (nx - 1), 4.0 / (ny - 1), 3.0 / (nz - 1)]) * p
    rng = np.random.default_rng(seed)
    for k in range(p, nz - 1, p):
        for j in range(p, ny - 1, p):
            for i in range(p, nx - 1, p):
                X[k, j, i] += rng.uniform(-0.3, 0.3, 3) * h
    if p == 2:
        for k in range(nz):
            for j in range(ny):
                for i in range(nx):
                    odd = [a for a, c in enumerate((i, j, k)) if c % 2]
                    if not odd:
                        continue
                    corners = []
                    for signs in np.ndindex(*(2,) * len(odd)):
                        c = [i, j, k]
                        for a, s in zip(odd, signs):
                            c[a] += 1 if s else -1
                        corners.append(X[c[2], c[1], c[0]])
                    X[k, j, i] = np.mean(corners, axis=0)
    moved = mesh.with_coordinates(X.reshape(-1, 3))
    assert np.abs(moved.X - mesh.X).max() > 0.1 * h.min()
    return moved


H_AFFINE = np.array([[0.12, -0.20, 0.05], [0.15, -0.08, 0.10], [-0.06, 0.09, 0.07]])


@pytest.mark.parametrize("element", ["hex8", "hex27"])
def test_affine_patch_3d(element):
    """u = H X (finite: stretches, shears, a rotation) on the boundary of a distorted 3D
    mesh is reproduced at every interior node to 1e-10 relative (Irons' patch test)."""
    mesh = distorted_box(element)
    model = fourdp.Model(mesh)
    model.set_subregion("block", fourdp.Material("m", E=2.0, nu=0.3))
    boundary = np.unique(np.concatenate([mesh.node_set(s) for s in
                                         ("left", "right", "bottom", "top", "back", "front")]))
    exact = mesh.X @ H_AFFINE.T
    assert np.linalg.det(np.eye(3) + H_AFFINE) > 0
    for n in boundary:
        for axis in range(3):
            model.prescribe([n], axis, History.constant(exact[n, axis]))
    result = model.simulate([0.0, 1.0], fourdp.SolverOptions(rtol=1e-8, atol=1e-12))
    interior = np.setdiff1d(np.arange(mesh.n_nodes), boundary)
    assert interior.size >= 27
    u = result.final - mesh.X
    err = np.abs(u[interior] - exact[interior]).max() / np.abs(exact).max()
    assert err < 1e-10, f"{element}: patch error {err:.2e}"


# --- b. free swelling --------------------------------------------------------------------

@pytest.mark.parametrize("element", ["hex8", "hex27"])
def test_free_swelling_3d(element):
    """A free 3D hydrogel block swelling by u = 0.2 on all three axes ends as
    x = (1 + u) X up to a rigid motion (to 1e-9 of its size) with zero stress."""
    u_inf, tau = 0.2, 1.0
    nodes = {"hex8": (5, 3, 3), "hex27": (5, 5, 3)}[element]
    mesh = fourdp.strip_mesh(6.0, [("block", 3.0)], nodes=nodes, element=element, width=2.0)
    model = fourdp.Model(mesh)
    gel = Hydrogel("gel", E=0.3, nu=0.45, viscosity=0.05, u_inf=[u_inf] * 3, tau=tau)
    model.set_subregion("block", gel)
    t_end = 40.0 * tau
    result = model.simulate(np.linspace(0, t_end, 3), fourdp.SolverOptions(rtol=1e-6, atol=1e-10))
    assert result.stats["auto_support"]
    u_end = u_inf * (1.0 - np.exp(-t_end / tau))
    X = mesh.X
    _, _, res = rigid_fit((1.0 + u_end) * X, result.final)
    assert res < 1e-9 * 6.0, f"not a uniform stretch: {res:.2e} mm"
    _, _, res_wrong = rigid_fit(np.sqrt(1 + 2 * u_end) * X, result.final)
    assert res_wrong > 1e-2
    F, E = model.kinematics(result.final - X)
    st = model.material_state(t_end)
    S = model.stress(st, E, np.zeros_like(E), np.zeros(mesh.n_elements))
    assert np.abs(S).max() < 1e-9 * gel.E


# --- c. bilayer curvature: Timoshenko with the modulus of the 3D limit ---------------------

def _bilayer_3d(u, nodes, element="hex27", length=40.0, width=2.0, strain_z=None,
                hold_z=False):
    mesh = fourdp.strip_mesh(length, LAYERS, nodes=nodes, element=element, width=width)
    model = fourdp.Model(mesh)
    strain = [u, u, u if strain_z is None else strain_z]
    model.set_subregion("tpu", fourdp.Material("tpu", E=E_TPU, nu=NU_TPU))
    model.set_subregion("gel", RampStrain("gel", strain, 1.0, E=E_GEL, nu=NU_GEL))
    if hold_z:
        _hold_plane_strain(model)
    return model


def _hold_plane_strain(model):
    """u_z = 0 on every node, and the 2D isostatic support on the z-lines of two nodes
    (A near the centroid in x, y; B above it on the top face), so the body is free in
    its plane: exactly the 2D plane-strain problem."""
    X = model.mesh.X
    model.fix("all", [2], "plane strain: u_z = 0")
    a, b = _support_points(X[:, :2])
    line = lambda p: np.flatnonzero(np.linalg.norm(X[:, :2] - X[p, :2], axis=1) < 1e-9)  # noqa: E731
    model.fix(line(a), [0, 1], "support A")
    model.fix(line(b), [0], "support B")


def _support_points(X2):
    c = X2.mean(axis=0)
    a = int(np.argmin(np.linalg.norm(X2 - c, axis=1)))
    same_x = np.flatnonzero(np.abs(X2[:, 0] - X2[a, 0]) < 1e-9)
    b = int(same_x[np.argmax(X2[same_x, 1])])
    return a, b


def _mid_line(mesh, y=0.0, x_range=None):
    """Nodes on the reference line Y = y at mid-width, ordered by X (central third)."""
    X = mesh.X
    zmid = 0.5 * (X[:, 2].min() + X[:, 2].max())
    zs = np.unique(X[:, 2])
    z = zs[np.argmin(np.abs(zs - zmid))]
    L = X[:, 0].max()
    lo, hi = x_range if x_range is not None else (L / 3, 2 * L / 3)
    sel = np.flatnonzero((np.abs(X[:, 1] - y) < 1e-9) & (np.abs(X[:, 2] - z) < 1e-9)
                         & (X[:, 0] >= lo - 1e-9) & (X[:, 0] <= hi + 1e-9))
    return sel[np.argsort(X[sel, 0])]


def _curvature(model, result):
    nodes = _mid_line(model.mesh)
    pts = result.final[nodes][:, :2]
    kappa, _ = fit_curvature(pts)
    return kappa


U_SMALL = 1e-4
E4 = U_SMALL + 0.5 * U_SMALL ** 2


@pytest.fixture(scope="module")
def plane_strain_curvatures():
    """hex27 and hex8 strips held at u_z = 0, at the paper's in-plane grid 31 × 9 and
    hex27 refined to 61 × 17; gel free strain 1e-4 in x and y (none in z)."""
    out = {}
    for element, nodes in (("hex27", (31, 9, 3)), ("hex27", (61, 17, 3)),
                           ("hex8", (31, 9, 2))):
        model = _bilayer_3d(U_SMALL, nodes, element, strain_z=0.0, hold_z=True)
        out[(element, nodes[:2])] = _curvature(model, static_final(model))
    return out


def test_plane_strain_strip_matches_timoshenko(plane_strain_curvatures):
    """u_z = 0 everywhere makes the 3D strip a plane-strain one: Timoshenko with
    E' = E/(1 − ν²) and Δε = u (as the 2D test), within 2% on 31 × 9 hex27."""
    ref = timoshenko_curvature(E4, H_TPU, H_GEL, plane_strain_modulus(E_TPU, NU_TPU),
                               plane_strain_modulus(E_GEL, NU_GEL))
    err = plane_strain_curvatures[("hex27", (31, 9))] / ref - 1
    print(f"3D plane strain hex27 31x9: {err:+.2e} from Timoshenko")
    assert abs(err) < 0.02


def test_hex27_does_not_lock_hex8_does(plane_strain_curvatures):
    """hex27 on 31 × 9 is within 2% of the refined 61 × 17 hex27; hex8 on the same grid
    is over 10% too stiff (shear locking of the trilinear brick)."""
    fine = plane_strain_curvatures[("hex27", (61, 17))]
    e27 = plane_strain_curvatures[("hex27", (31, 9))] / fine - 1
    e8 = plane_strain_curvatures[("hex8", (31, 9))] / fine - 1
    print(f"31x9 vs 61x17 hex27: hex27 {e27:+.2e}, hex8 {e8:+.2e}")
    assert abs(e27) < 0.02
    assert e8 < -0.10


def test_narrow_strip_is_plane_stress_and_wide_lies_between():
    """Free faces, isotropic free strain 1e-4. A strip h/8 wide bends as a narrow beam,
    Timoshenko with E (within 2%); a strip as wide as it is thick is stiffer than that
    and softer than the plane-strain strip (E/(1 − ν²)): neither 2D limit holds."""
    e1, e2 = E_TPU, E_GEL
    ref_stress = timoshenko_curvature(E4, H_TPU, H_GEL, e1, e2)
    ref_strain = timoshenko_curvature(E4, H_TPU, H_GEL, plane_strain_modulus(e1, NU_TPU),
                                      plane_strain_modulus(e2, NU_GEL))
    narrow = _bilayer_3d(U_SMALL, (31, 9, 3), width=0.5)
    k_narrow = _curvature(narrow, static_final(narrow))
    err = k_narrow / ref_stress - 1
    print(f"narrow strip (W = h/8): {err:+.2e} from plane-stress Timoshenko")
    assert abs(err) < 0.02
    wide = _bilayer_3d(U_SMALL, (31, 9, 5), width=4.0)
    k_wide = _curvature(wide, static_final(wide))
    print(f"W = h: kappa / plane stress {k_wide / ref_stress:.4f}, "
          f"/ plane strain {k_wide / ref_strain:.4f}")
    lo, hi = sorted([ref_stress, ref_strain])
    assert lo * 1.001 < k_wide < hi * 0.999 or hi * 1.001 < k_wide < lo * 0.999 or \
        min(lo, hi) < k_wide < max(lo, hi)
    assert abs(ref_stress / ref_strain - 1) > 0.005     # the two limits do differ here


# --- d. consistent tangent ---------------------------------------------------------------

@pytest.mark.parametrize("element", ["hex8", "hex27"])
def test_tangent_matches_finite_differences_3d(element):
    """K d against [f(u + h d) − f(u − h d)]/2h at a finitely rotated, strained 3D state,
    elastic and with the BDF viscous factor (1 + τ a0): relative error < 1e-6."""
    nodes = {"hex8": (4, 3, 3), "hex27": (5, 5, 3)}[element]
    mesh = fourdp.strip_mesh(6.0, LAYERS, nodes=nodes, element=element, width=2.0)
    model = fourdp.Model(mesh)
    model.set_subregion("tpu", fourdp.Material("tpu", E=E_TPU, nu=NU_TPU, viscosity=0.2))
    model.set_subregion("gel", RampStrain("gel", [0.15, 0.1, 0.05], 1.0, E=E_GEL, nu=NU_GEL,
                                          viscosity=0.05))
    rng = np.random.default_rng(11)
    X = mesh.X
    R = np.eye(3)
    R[:2, :2] = rotation(0.4)
    u = X @ (R.T - np.eye(3)) + 0.03 * rng.standard_normal(X.shape)
    st = model.material_state(0.6)
    a0, h_eve = 20.0, None
    _, E1 = model.kinematics(0.5 * u)
    h_eve = -a0 * (E1 - st.e4[:, None])
    zero = np.zeros(mesh.n_elements)
    for viscous in (False, True):
        def force(v):
            F, E = model.kinematics(v)
            rate = a0 * (E - st.e4[:, None]) + h_eve if viscous else np.zeros_like(E)
            return model.internal_force(F, model.stress(st, E, rate, zero))

        F, E = model.kinematics(u)
        rate = a0 * (E - st.e4[:, None]) + h_eve if viscous else np.zeros_like(E)
        S = model.stress(st, E, rate, zero)
        scale = 1.0 + st.tau * a0 if viscous else np.ones(mesh.n_elements)
        K = Pattern(model.edofs, mesh.n_dofs).fill(
            model.tangent_blocks(F, S, st.lam * scale, st.mu * scale))
        assert abs(K - K.T).max() < 1e-12 * abs(K).max()
        for _ in range(2):
            d = rng.standard_normal(u.shape)
            h = 1e-6
            fd = (force(u + h * d) - force(u - h * d)) / (2 * h)
            err = np.abs(K @ d.ravel() - fd).max() / np.abs(fd).max()
            assert err < 1e-6, f"{element} viscous={viscous}: {err:.1e}"


# --- e. every metric in 3D ----------------------------------------------------------------

def _clamped_pair(u=0.02, length=20.0):
    """A clamped bilayer (left end fixed) in 2D plane strain and the same in 3D with
    u_z = 0 on every node: the same in-plane quad9/hex27 nodes."""
    models = []
    for dim in (2, 3):
        kw = dict(element="hex27", width=2.0) if dim == 3 else {}
        nodes = (21, 9, 3) if dim == 3 else (21, 9)
        mesh = fourdp.strip_mesh(length, LAYERS, nodes=nodes, **kw)
        model = fourdp.Model(mesh)
        model.set_subregion("tpu", fourdp.Material("tpu", E=E_TPU, nu=NU_TPU))
        model.set_subregion("gel", RampStrain("gel", [u, u, 0.0], 1.0, E=E_GEL, nu=NU_GEL))
        model.fix("left", [0, 1])
        if dim == 3:
            model.fix("all", [2])
            model.fixed_part = mesh.node_set("left")   # the clamp, not the u_z = 0 rows
        models.append(model)
    return models


def _free_pair(u=0.05, length=20.0):
    models = []
    for dim in (2, 3):
        kw = dict(element="hex27", width=2.0) if dim == 3 else {}
        nodes = (21, 9, 3) if dim == 3 else (21, 9)
        mesh = fourdp.strip_mesh(length, LAYERS, nodes=nodes, **kw)
        model = fourdp.Model(mesh)
        model.set_subregion("tpu", fourdp.Material("tpu", E=E_TPU, nu=NU_TPU))
        model.set_subregion("gel", RampStrain("gel", [u, u, 0.0], 1.0, E=E_GEL, nu=NU_GEL))
        if dim == 3:
            _hold_plane_strain(model)
        else:
            a, b = _support_points(mesh.X)
            model.fix([a], [0, 1])
            model.fix([b], [0])
        model.fixed_part = np.zeros(0, np.int64)     # supports, not a fixed part: a free strip
        models.append(model)
    return models


def _run_pair(models):
    opts = fourdp.SolverOptions(rtol=1e-6, atol=1e-10)
    return [m.simulate(np.linspace(0.0, 1.0, 3), opts) for m in models]


def _check_metric(metric, models, results, tol, nonzero):
    v2 = metric.evaluate(results[0].positions, models[0])
    v3 = metric.evaluate(results[1].positions, models[1])
    assert v3.shape == v2.shape == (3,)
    assert abs(v2[-1]) > nonzero, f"{metric.name}: trivial reference {v2[-1]}"
    np.testing.assert_allclose(v3, v2, rtol=tol, atol=tol * abs(v2).max(),
                               err_msg=metric.name)
    return v3[-1]


def test_metrics_3d_equal_2d_clamped():
    """chord_fixed, bending_angle, bending_angle_arc, displacement, max_displacement and
    shape_distance on a clamped 3D strip (u_z = 0) equal the 2D plane-strain values to
    1e-6 relative; the 3D solution is independent of z, checked first."""
    models = _clamped_pair()
    results = _run_pair(models)
    P2, P3 = results[0].final, results[1].final
    X3 = models[1].mesh.X
    for z in np.unique(X3[:, 2]):                 # every z-layer is the 2D solution
        layer = np.flatnonzero(np.abs(X3[:, 2] - z) < 1e-12)
        match = np.lexsort((X3[layer, 1], X3[layer, 0]))
        X2 = models[0].mesh.X
        ref = np.lexsort((X2[:, 1], X2[:, 0]))
        assert np.abs(P3[layer][match, :2] - P2[ref]).max() < 1e-7
        assert np.abs(P3[layer, 2] - z).max() < 1e-12
    vals = {}
    for metric, nonzero in ((BendingAngle(), 5.0),
                            (BendingAngleArc(), 5.0), (Displacement(), 0.5),
                            (Displacement(component="y"), 0.5), (MaxDisplacement(), 0.5)):
        vals[metric.name] = _check_metric(metric, models, results, 1e-6, nonzero)
    # shape distance: target = the 2D bottom row moved 0.1 mm up, so the distance is ~0.1
    bottom = models[0].mesh.node_set("bottom")
    target = P2[bottom] + [0.0, 0.1]
    d2 = ShapeDistance(points=target).final(results[0].positions, models[0])
    d3 = ShapeDistance(points=target).final(results[1].positions, models[1])
    assert 0.05 < d2 < 0.1 + 1e-9
    assert abs(d3 - d2) < 1e-7
    print("3D metrics (clamped): " + ", ".join(f"{k} {v:.4f}" for k, v in vals.items()))


def test_chord_fixed_3d_equals_2d_clamped():
    """chord_fixed on the clamped 3D strip (u_z = 0) equals the 2D plane-strain l_c: the
    default anchor is the mean of the fixed part's end edge along z, as the tip is the
    mean of the right_bottom edge, so l_c has no z-component."""
    models = _clamped_pair()
    results = _run_pair(models)
    _check_metric(ChordFixed(), models, results, 1e-6, 1.0)
    anchor = fixed_anchor(models[1])
    X = models[1].mesh.X
    assert anchor.size == np.unique(X[:, 2]).size       # one node per z-layer: an edge


def test_chord_length_3d_equals_2d_free():
    """chord_length (and its signed form) and the free-strip bending_angle on a free 3D
    strip (u_z = 0, isostatic support) equal the 2D plane-strain values."""
    models = _free_pair()
    results = _run_pair(models)
    chord = ChordLength()
    L3 = _check_metric(chord, models, results, 1e-6, 1.0)
    s2 = chord.evaluate_signed(results[0].positions, models[0])
    s3 = chord.evaluate_signed(results[1].positions, models[1])
    np.testing.assert_allclose(s3, s2, rtol=1e-6)
    bottom = models[0].mesh.node_set("bottom")
    bottom = bottom[np.argsort(models[0].mesh.X[bottom, 0])]
    P = results[0].final[bottom]
    t = (P[-1] - P[0]) / np.linalg.norm(P[-1] - P[0])
    d = P[len(P) // 2] - P[0]
    sag = abs(t[0] * d[1] - t[1] * d[0])
    assert sag > 0.2                              # it did bend: the middle is off the chord
    _check_metric(BendingAngle(), models, results, 1e-6, 1.0)


def test_metrics_3d_free_faces_displacement_at_mid_width():
    """On a free-faced 3D strip the named corner sets are edges along z: the displacement
    metric of ``right_bottom`` is that of the mean over the edge — between its nodes'
    values, within 1% of the mid-width node's (the free faces bend anticlastically, so
    the edge is not straight), with no z-component (z-symmetry)."""
    mesh = fourdp.strip_mesh(12.0, LAYERS, nodes=(13, 5, 5), element="hex27", width=3.0)
    model = fourdp.Model(mesh)
    model.set_subregion("tpu", fourdp.Material("tpu", E=E_TPU, nu=NU_TPU))
    model.set_subregion("gel", RampStrain("gel", [0.02] * 3, 1.0, E=E_GEL, nu=NU_GEL))
    model.fix("left")
    result = static_final(model)
    d = Displacement().final(result.positions, model)
    edge = mesh.node_set("right_bottom")
    assert edge.size == 5
    mid = edge[np.argsort(mesh.X[edge, 2])][2]
    u_mid = result.final[mid] - mesh.X[mid]
    u_edge = result.final[edge] - mesh.X[edge]
    assert d > 0.1
    assert abs(d - np.linalg.norm(u_mid)) < 1e-2 * d
    assert abs(d - np.linalg.norm(u_edge.mean(axis=0))) < 1e-12 * d
    assert np.linalg.norm(u_edge, axis=1).min() <= d <= np.linalg.norm(u_edge, axis=1).max()
    assert abs(Displacement(component="z").final(result.positions, model)) < 1e-9 * d
    angle = BendingAngle().final(result.positions, model)
    assert angle > 1.0


# --- f. the parallel kernels --------------------------------------------------------------

def test_parallel_kernels_are_bitwise_serial(monkeypatch):
    """The per-element kernels with all threads (PARALLEL_WORK = 0) and with one give the
    same bits on a 3D hex27 mesh."""
    mesh = fourdp.strip_mesh(8.0, LAYERS, nodes=(9, 5, 5), element="hex27", width=2.0)
    model = fourdp.Model(mesh)
    model.set_subregion("tpu", fourdp.Material("tpu", E=E_TPU, nu=NU_TPU))
    model.set_subregion("gel", fourdp.Material("gel", E=E_GEL, nu=NU_GEL))
    u = 0.05 * np.random.default_rng(0).standard_normal(mesh.X.shape)
    st = model.material_state(0.0)
    out = []
    for work in (0, 10**12):
        monkeypatch.setattr(kernels, "PARALLEL_WORK", work)
        F, E = model.kinematics(u)
        S = model.stress(st, E, np.zeros_like(E), np.zeros(mesh.n_elements))
        Ke = model.tangent_blocks(F, S, st.lam, st.mu)
        Ed = model.strain_rate(F, u)
        out.append((F, E, Ke, Ed))
    for a, b in zip(*out):
        assert np.array_equal(a, b)


# --- g. the gripper finger: 3D between its 2D limits ----------------------------------------

def test_gripper3d_study_lies_between_plane_stress_and_plane_strain():
    """studies/gripper3d_*.toml, reduced meshes: the 3D finger (5 mm wide, 10 thick) bends
    its lower-right corner further than the plane-stress model (free z-swelling) and far
    less than the plane-strain one with the isotropic swelling held back along z; closer
    to plane stress (bench/gripper_3d_vs_2d.py: 9.77 mm against 9.53 and 12.38 at 25 mm).
    Reference: the two 2D limits bracket the 3D state."""
    from pathlib import Path

    from fourdp.design import paths
    from fourdp.modelfile import build_model, read_model_data
    studies = Path(__file__).resolve().parents[2] / "studies"
    values = {"gripper3d_model.toml": [13, 11, 5], "gripper3d_plane_stress.toml": [13, 11],
              "gripper3d_plane_strain.toml": [13, 11]}
    d = {}
    for name, nodes in values.items():
        path = studies / name
        spec = build_model(paths.with_values(read_model_data(path), {"mesh.nodes": nodes},
                                             numbers_only=False), path)
        result = spec.model.simulate(spec.times, spec.options)
        d[name] = Displacement().final(result.positions, spec.model)
    d3, ds, de = (d["gripper3d_model.toml"], d["gripper3d_plane_stress.toml"],
                  d["gripper3d_plane_strain.toml"])
    print(f"gripper 25 mm: 3D {d3:.3f}, plane stress {ds:.3f}, plane strain (zz) {de:.3f} mm")
    assert ds < d3 < de
    assert d3 - ds < 0.5 * (de - d3)              # much closer to plane stress
    assert 8.0 < d3 < 12.0                            # near the measured 9.549 mm
