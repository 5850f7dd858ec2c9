"""Shape metrics (SPEC §3) tested against shapes known in closed form.

Nothing is simulated here: a deformation is IMPOSED analytically on the reference nodes
of a strip mesh and each metric is compared with its closed-form value (to ~1e-9).

The imposed shape is a circular arc (``bend``): a reference point (X, Y) of the bent
part s = X − x0 > 0 goes to

    φ = κ s,   r = R − (Y − y_ref),   x = (x0 + r sin φ,  y_ref + R − r cos φ),  R = 1/κ

so the material line Y = y_ref keeps its length, the strip's rows become concentric arcs
(centre (x0, y_ref + R)) of radius r, all sweeping θ = κ (L − x0), and the part x ≤ x0
stays as printed (continuous at s = 0). A row of radius r has chord 2 r sin(θ/2) (signed:
negative once θ > 2π, past a closed ring) and the chord from its first to its last point
makes the angle θ/2 with +x.

Metrics come from the plugin registry, exactly as a design file would get them.
"""

from __future__ import annotations

import numpy as np
import pytest

import fourdp
from fourdp.config import Table
from fourdp.errors import UserError

L, T1, T2 = 60.0, 0.5, 1.5        # mm: strip length, TPU and gel thickness
H = T1 + T2
NODES = (31, 9)                   # Δx = 2 mm, odd counts: a mid node exists on every row
DX = L / (NODES[0] - 1)
A = 12.0                          # mm: the fixed part is the bottom nodes with x ≤ A
TOL = 1e-9


@pytest.fixture(scope="module")
def metrics():
    return fourdp.plugin_manager().metrics


def make(name, **options):
    return fourdp.plugin_manager().metrics.get(name)(**options)


def strip_model(fixed: bool = False) -> fourdp.Model:
    mesh = fourdp.strip_mesh(L, [("tpu", T1), ("gel", T2)], nodes=NODES)
    model = fourdp.Model(mesh)
    model.set_subregion("tpu", fourdp.Material("tpu", E=1.0, nu=0.3))
    model.set_subregion("gel", fourdp.Material("gel", E=1.0, nu=0.3))
    if fixed:
        X = mesh.X
        model.fix(np.flatnonzero((X[:, 1] < 1e-12) & (X[:, 0] <= A + 1e-12)), [0, 1])
    return model


@pytest.fixture(scope="module")
def free():
    return strip_model()


@pytest.fixture(scope="module")
def fixed():
    return strip_model(fixed=True)


def bend(X: np.ndarray, kappa: float, x0: float = 0.0, y_ref: float = 0.0) -> np.ndarray:
    """Reference points → the arc described in the module docstring (κ = 0: as printed)."""
    x = np.array(X, float)
    if kappa == 0.0:
        return x
    R = 1.0 / kappa
    m = X[:, 0] > x0
    phi = kappa * (X[m, 0] - x0)
    r = R - (X[m, 1] - y_ref)
    x[m, 0] = x0 + r * np.sin(phi)
    x[m, 1] = y_ref + R - r * np.cos(phi)
    return x


def rigid(x: np.ndarray, alpha: float, shift=(0.0, 0.0)) -> np.ndarray:
    """Rotate by alpha about the origin, then translate."""
    c, s = np.cos(alpha), np.sin(alpha)
    return x @ np.array([[c, s], [-s, c]]) + np.asarray(shift)


def history(model, kappas, **kw) -> np.ndarray:
    return np.stack([bend(model.mesh.X, k, **kw) for k in kappas])


def kappa_for(theta: float, length: float) -> float:
    return theta / length


# --- chord length l_d -------------------------------------------------------------------

@pytest.mark.parametrize("y_ref", [0.0, H / 2, H])
@pytest.mark.parametrize("theta", [0.3, 1.0, np.pi, 1.5 * np.pi, 1.9 * np.pi, 2 * np.pi,
                                   2.3 * np.pi])
def test_chord_length_of_an_arc(free, theta, y_ref):
    """l_d = ½(|2 r_t sin(θ/2)| + |2 r_b sin(θ/2)|) with r_b = R + y_ref, r_t = R − H + y_ref
    (the paper's mean of the top and bottom end-to-end distances); 0 for a closed ring."""
    R = L / theta
    P = history(free, [1 / R], y_ref=y_ref)
    rb, rt = R + y_ref, R - H + y_ref
    assert rt > 0
    expected = 0.5 * (abs(2 * rb * np.sin(theta / 2)) + abs(2 * rt * np.sin(theta / 2)))
    value = make("chord_length").evaluate(P, free)
    assert value.shape == (1,)
    assert value[0] == pytest.approx(expected, abs=TOL)


def test_chord_length_straight_and_ring(free):
    """As printed l_d = L; a closed ring (θ = 2π) has l_d = 0 (SPEC §3, Fig. 2(b))."""
    P = history(free, [0.0, 2 * np.pi / L])
    assert make("chord_length").evaluate(P, free) == pytest.approx([L, 0.0], abs=TOL)


def test_signed_chord_changes_sign_past_a_ring(free):
    """Signed chord: each end-to-end vector projected on the mid-length tangent,
    (r_t + r_b) sin(θ/2) — positive below θ = 2π, zero at the ring, negative beyond."""
    thetas = np.array([0.5, np.pi, 1.8 * np.pi, 2 * np.pi, 2.2 * np.pi, 2.9 * np.pi])
    P = history(free, thetas / L)
    R = L / thetas
    expected = (2 * R - H) * np.sin(thetas / 2)
    metric = make("chord_length")
    signed = metric.evaluate_signed(P, free)
    assert signed == pytest.approx(expected, abs=TOL)
    assert np.all(signed[:3] > 0) and np.all(signed[4:] < 0)
    assert metric.evaluate(P, free) == pytest.approx(np.abs(expected), abs=TOL)


def test_metric_final_is_the_last_frame(free):
    """``final`` compares the last frame with the target; a single (nn, dim) frame works."""
    P = history(free, [0.0, 1.0 / L])
    metric = make("chord_length")
    expected = (2 * L - H) * np.sin(0.5)
    assert metric.final(P, free) == pytest.approx(expected, abs=TOL)
    assert metric.final(P[-1], free) == pytest.approx(expected, abs=TOL)


# --- chord l_c on a fixed part ----------------------------------------------------------

@pytest.mark.parametrize("theta", [0.4, np.pi, 1.7 * np.pi])
def test_chord_fixed_of_an_arc(fixed, theta):
    """l_c from the end of the fixed part (A, 0) to right_bottom: 2R|sin(θ/2)|, θ = κ(L − A);
    to right_top: |(r_t sin θ, R − r_t cos θ)| with r_t = R − H."""
    R = (L - A) / theta
    P = history(fixed, [0.0, 1 / R], x0=A)
    value = make("chord_fixed").evaluate(P, fixed)
    assert value == pytest.approx([L - A, abs(2 * R * np.sin(theta / 2))], abs=TOL)
    rt = R - H
    top = make("chord_fixed", tip="right_top").evaluate(P, fixed)[-1]
    assert top == pytest.approx(np.hypot(rt * np.sin(theta), R - rt * np.cos(theta)), abs=TOL)


def test_chord_fixed_needs_a_fixed_part_or_an_anchor(free):
    """Without a fix constraint the anchor must be given: [A, 0] → the node at (A, 0)."""
    P = history(free, [1.0 / (L - A)], x0=A)
    with pytest.raises(UserError, match="fixed part"):
        make("chord_fixed").evaluate(P, free)
    value = make("chord_fixed", anchor=[A, 0.0]).evaluate(P, free)[0]
    assert value == pytest.approx(abs(2 * (L - A) * np.sin(0.5)), abs=TOL)


# --- bending angle θ (chord angle) ------------------------------------------------------

def top_tip_angle(kappa):
    """Angle from +x of anchor (A, 0) → right_top for the arc bent from x0 = A."""
    if kappa == 0:
        return np.degrees(np.arctan2(H, L - A))
    R = 1 / kappa
    theta, rt = kappa * (L - A), R - H
    return np.degrees(np.arctan2(R - rt * np.cos(theta), rt * np.sin(theta)))


def test_bending_angle_with_fixed_part_closed_form(fixed):
    """θ = angle from the horizontal of the line anchor (rightmost fixed node) → right_top
    (SPEC §3): atan2(R − r_t cos θ_arc, r_t sin θ_arc), crossing 90° when θ_arc > π."""
    kappas = np.linspace(0.0, 1.8 * np.pi / (L - A), 19)
    value = make("bending_angle").evaluate(history(fixed, kappas, x0=A), fixed)
    expected = [top_tip_angle(k) for k in kappas]
    assert value == pytest.approx(expected, abs=TOL)
    assert value.max() > 120 and value[0] < 5    # the sequence really passes 90°


def test_bending_angle_continuous_past_90_180_and_360(fixed):
    """Anchor [A, H] (top of the fixed part's end), tip right_bottom: the tip runs round
    the circle of radius R (centre C = (A, R)) while the anchor stays inside it, so the
    chord angle keeps turning with the tip's polar angle ψ = φ − 90° (about C) and never
    differs from it by 90° or more (p·(p − a) ≥ R² − R|a| > 0). That picks the branch in
    closed form: θ = ψ + wrap(atan2(v) − ψ). Over frames of increasing curvature the metric
    must follow it through 90°, 180°, 270° and 360° (SPEC §3: continuous past 90°)."""
    thetas = np.linspace(0.0, 2.6 * np.pi, 40)
    P = history(fixed, thetas / (L - A), x0=A)
    value = make("bending_angle", anchor=[A, H], tip="right_bottom").evaluate(P, fixed)
    expected = [abs(np.degrees(np.arctan2(-H, L - A)))]
    for theta in thetas[1:]:
        R = (L - A) / theta
        v = np.array([R * np.sin(theta), R * (1 - np.cos(theta)) - H])
        psi = theta - np.pi / 2
        ang = psi + (np.arctan2(v[1], v[0]) - psi + np.pi) % (2 * np.pi) - np.pi
        expected.append(abs(np.degrees(ang)))
    assert value == pytest.approx(expected, abs=TOL)
    assert value[-1] > 360.0 and np.all(np.diff(value[5:]) > 0)


def test_bending_angle_chord_through_the_anchor(fixed):
    """Tip right_bottom, anchor the bottom fixed node: the chord of an arc sweeping θ_arc
    makes the inscribed angle θ_arc/2 with +x — 0° … 171° up to θ_arc = 1.9π. Past a full
    ring (θ_arc > 2π) the tip has passed through the anchor and the chord
    2R sin(θ_arc/2)(cos θ_arc/2, sin θ_arc/2) points along θ_arc/2 − 180°: the chord angle
    is geometrically 9° at θ_arc = 2.1π, not 189° (no continuity through a zero chord)."""
    thetas = np.concatenate([np.linspace(0.0, 1.9 * np.pi, 20), [2.1 * np.pi]])
    P = history(fixed, thetas / (L - A), x0=A)
    value = make("bending_angle", tip="right_bottom").evaluate(P, fixed)
    expected = np.degrees(thetas / 2)
    expected[-1] -= 180.0
    assert value == pytest.approx(expected, abs=TOL)


def test_bending_angle_is_a_magnitude(fixed):
    """Bending the other way (mirror y → −y of the whole shape) gives the same |θ|."""
    kappas = np.linspace(0.0, 1.5 * np.pi / (L - A), 8)
    P = history(fixed, kappas, x0=A)
    mirrored = P * np.array([1.0, -1.0])
    metric = make("bending_angle", tip="right_bottom")
    assert metric.evaluate(mirrored, fixed) == pytest.approx(metric.evaluate(P, fixed), abs=TOL)


def test_bending_angle_free_strip_relative_to_first_edge(free):
    """A free strip: from left_bottom (0, 0) to right_top, measured from the current
    direction of the first bottom edge (node 0 → node 1, chord direction κΔx/2 on the
    arc). Closed form atan2(R − r_t cos θ, r_t sin θ) − κΔx/2, θ = κL."""
    kappas = np.linspace(0.0, 1.6 * np.pi / L, 9)
    value = make("bending_angle").evaluate(history(free, kappas), free)
    expected = []
    for k in kappas:
        if k == 0:
            expected.append(np.degrees(np.arctan2(H, L)))
            continue
        R = 1 / k
        rt, theta = R - H, k * L
        expected.append(np.degrees(np.arctan2(R - rt * np.cos(theta), rt * np.sin(theta))
                                   - k * DX / 2))
    assert value == pytest.approx(expected, abs=TOL)


def test_bending_angle_explicit_anchor_equals_fixed_part(free, fixed):
    """``anchor = [A, 0]`` on a free model picks the same node as the fixed part's anchor."""
    kappas = np.linspace(0.0, np.pi / (L - A), 5)
    P = history(free, kappas, x0=A)
    a = make("bending_angle", anchor=[A, 0.0]).evaluate(P, free)
    b = make("bending_angle").evaluate(P, fixed)
    assert a == pytest.approx(b, abs=1e-12)
    assert a == pytest.approx([top_tip_angle(k) for k in kappas], abs=TOL)


# --- tip-tangent angle θ_t -------------------------------------------------------------

def quadratic_end_error(delta: float) -> float:
    """The angle (rad) by which the end tangent of the parabola through three points of a
    circle, δ apart in arc angle, misses the circle's tangent there: with the end at
    angle 0 the derivative (x₀ − 4x₁ + 3x₂)/2h points along
    atan2(4 cos δ − cos 2δ − 3, 4 sin δ − sin 2δ) ≈ −δ³/4."""
    return np.arctan2(4 * np.cos(delta) - np.cos(2 * delta) - 3,
                      4 * np.sin(delta) - np.sin(2 * delta))


def test_tip_tangent_angle_of_an_arc_closed_form(fixed):
    """On a fixed part, the bottom row bent into an arc of curvature κ from x0 = A sweeps
    θ = κ(L − A): its tangent at the tip turns by θ from +x. The metric takes the tangent
    of the last quad9 element's quadratic interpolation of the row, which on a circle
    misses by the closed form above (δ = κΔx); past 90°, 180° and 360° continuously."""
    thetas = np.linspace(0.0, 2.5 * np.pi, 41)
    value = make("tip_tangent_angle").evaluate(history(fixed, thetas / (L - A), x0=A), fixed)
    expected = np.degrees(thetas + quadratic_end_error(thetas / (L - A) * DX))
    assert value == pytest.approx(expected, abs=TOL)
    assert value[-1] > 440.0 and np.all(np.diff(value) > 0)
    # twice the chord angle of the same arc (bending_angle to the bottom tip: θ/2) …
    chord = make("bending_angle", tip="right_bottom").evaluate(
        history(fixed, thetas[:20] / (L - A), x0=A), fixed)
    assert np.abs(value[:20] - 2 * chord).max() < 0.06          # ε: the interpolation
    # … and the continuum value θ as the mesh is refined (error ≈ δ³/4: 8× per halving)
    errors = []
    for nx in (31, 61, 121):
        mesh = fourdp.strip_mesh(L, [("tpu", T1), ("gel", T2)], nodes=(nx, 5))
        model = fourdp.Model(mesh)
        model.fix(np.flatnonzero((mesh.X[:, 1] < 1e-12) & (mesh.X[:, 0] <= A + 1e-12)))
        P = history(model, np.linspace(0.0, np.pi, 9) / (L - A), x0=A)
        errors.append(abs(make("tip_tangent_angle").evaluate(P, model)[-1] - 180.0))
    assert errors[0] < 0.04 and errors[0] / errors[1] > 7.5 and errors[1] / errors[2] > 7.5


def test_tip_tangent_angle_free_strip_and_linear_elements(free):
    """A free strip: measured from the row's tangent at its first node, so both ends'
    interpolation errors count (θ + 2ε, θ = κL). Linear elements (quad4): the tangent is
    the last segment's chord, θ − δ/2 from +x on a fixed part."""
    thetas = np.linspace(0.0, 1.8 * np.pi, 19)
    value = make("tip_tangent_angle").evaluate(history(free, thetas / L), free)
    assert value == pytest.approx(
        np.degrees(thetas + 2 * quadratic_end_error(thetas / L * DX)), abs=TOL)
    mesh = fourdp.strip_mesh(L, [("tpu", T1), ("gel", T2)], nodes=(31, 5), element="quad4")
    model = fourdp.Model(mesh)
    model.fix(np.flatnonzero((mesh.X[:, 1] < 1e-12) & (mesh.X[:, 0] <= A + 1e-12)))
    kappas = thetas / (L - A)
    value = make("tip_tangent_angle").evaluate(history(model, kappas, x0=A), model)
    assert value == pytest.approx(np.degrees(thetas - kappas * DX / 2), abs=TOL)


def test_tip_tangent_angle_options_and_gradient(fixed):
    """``reference = "start"`` on a fixed part measures from the row's first tangent (the
    part x ≤ A stays straight: the same value); ``row = "top"`` (radius R − H); the closed
    form gradient equals the differencing fallback."""
    theta = 0.8 * np.pi
    P = history(fixed, np.linspace(0.0, theta, 6) / (L - A), x0=A)
    base = make("tip_tangent_angle").evaluate(P, fixed)
    assert make("tip_tangent_angle", reference="start").evaluate(P, fixed) == \
        pytest.approx(base, abs=TOL)
    R = (L - A) / theta
    top = make("tip_tangent_angle", row="top").evaluate(P, fixed)[-1]
    assert top == pytest.approx(np.degrees(theta + quadratic_end_error(DX / R)), abs=TOL)
    metric = make("tip_tangent_angle")
    assert metric.gradient(P, fixed) == pytest.approx(
        fourdp.Metric.gradient(metric, P, fixed), abs=1e-6)
    with pytest.raises(UserError, match="unknown reference 'tip'; allowed: auto, x, start"):
        make("tip_tangent_angle", reference="tip")


# --- bending angle from a fitted arc ----------------------------------------------------

@pytest.mark.parametrize("theta", [0.2, 1.0, np.pi, 1.9 * np.pi, 2.5 * np.pi])
def test_bending_angle_arc_sweeps_theta(fixed, theta):
    """The circle fitted to the bottom row right of the anchor is the arc itself (radius
    R, exact Kåsa fit): the swept angle is θ = κ(L − A), past 360° for θ > 2π; the top row
    (radius R − H) sweeps the same θ."""
    P = history(fixed, [theta / (L - A)], x0=A)
    value = make("bending_angle_arc").evaluate(P, fixed)[0]
    assert value == pytest.approx(np.degrees(theta), abs=1e-8)
    top = make("bending_angle_arc", row="top").evaluate(P, fixed)[0]
    assert top == pytest.approx(np.degrees(theta), abs=1e-8)


def test_bending_angle_arc_straight_and_free(free):
    """A straight row fits no circle: 0. A free strip uses its whole bottom row: θ = κL."""
    thetas = np.array([0.0, 0.7, 2.2 * np.pi])
    value = make("bending_angle_arc").evaluate(history(free, thetas / L), free)
    assert value == pytest.approx(np.degrees(thetas), abs=1e-8)
    assert value[0] == 0.0 and value[-1] > 360.0


def test_fit_circle_closed_form():
    """Kåsa's least-squares circle through exact circle points returns that circle."""
    from fourdp_plugins.metrics import fit_circle
    phi = np.linspace(0.1, 2.0, 7)
    c, r = fit_circle(np.column_stack([3.0 + 5.0 * np.cos(phi), -2.0 + 5.0 * np.sin(phi)]))
    assert c == pytest.approx([3.0, -2.0], abs=1e-10) and r == pytest.approx(5.0, abs=1e-10)
    assert fit_circle(np.column_stack([phi, 2 * phi]))[1] == np.inf


# --- displacements ----------------------------------------------------------------------

def test_displacement_of_a_named_point(free):
    """u = x − X of right_bottom on the free arc: (R sin θ − L, R(1 − cos θ)); magnitude
    is their norm. A point given as [x, y] is the nearest node: [L/2, H] → mid-top, at φ =
    θ/2 and radius R − H."""
    theta = 1.2
    R = L / theta
    P = history(free, [0.0, 1 / R])
    ux, uy = R * np.sin(theta) - L, R * (1 - np.cos(theta))
    for comp, exp in (("x", ux), ("y", uy), ("magnitude", np.hypot(ux, uy))):
        assert make("displacement", component=comp).evaluate(P, free) == \
            pytest.approx([0.0, exp], abs=TOL)
    rt = R - H
    mid = make("displacement", point=[L / 2 + 0.3, H - 0.1], component="y").evaluate(P, free)
    assert mid[-1] == pytest.approx(R - rt * np.cos(theta / 2) - H, abs=TOL)


def test_displacement_rejects_unknown_component():
    with pytest.raises(UserError, match="unknown component 'w'.*magnitude"):
        make("displacement", component="w")


def test_max_displacement_of_a_rigid_motion(free):
    """A rigid motion u = (Q − I)X + t: |u| and |u_y| are convex in X, so their maximum
    over the rectangle is at a corner — computed here at the four corners."""
    alpha, t = 0.3, np.array([1.5, -2.0])
    X = free.mesh.X
    P = rigid(X, alpha, t)[None]
    corners = np.array([[0, 0], [L, 0], [0, H], [L, H]], float)
    u = rigid(corners, alpha, t) - corners
    assert make("max_displacement").evaluate(P, free)[0] == \
        pytest.approx(np.linalg.norm(u, axis=1).max(), abs=TOL)
    assert make("max_displacement", component="y").evaluate(P, free)[0] == \
        pytest.approx(np.abs(u[:, 1]).max(), abs=TOL)
    top = u[2:]                                    # the corners on the top row
    assert make("max_displacement", nodes="top").evaluate(P, free)[0] == \
        pytest.approx(np.linalg.norm(top, axis=1).max(), abs=TOL)
    # pure translation: every node moves by t
    P = (X + t)[None]
    assert make("max_displacement").evaluate(P, free)[0] == pytest.approx(np.linalg.norm(t))
    assert make("max_displacement", component="x").evaluate(P, free)[0] == pytest.approx(1.5)


# --- shape distance ---------------------------------------------------------------------

def test_shape_distance_zero_on_the_deformed_row(free):
    """Targets on the deformed bottom polyline (its nodes and segment midpoints): 0."""
    P = history(free, [1.3 / L])
    bottom = P[0][free.mesh.node_set("bottom")]
    bottom = bottom[np.argsort(free.mesh.X[free.mesh.node_set("bottom"), 0])]
    targets = np.vstack([bottom[::3], 0.5 * (bottom[1:] + bottom[:-1])[::4]])
    assert make("shape_distance", points=targets).evaluate(P, free)[0] == \
        pytest.approx(0.0, abs=TOL)


def test_shape_distance_known_offset(free):
    """Targets shifted by d along the normal of a straight row are d away (RMS of d1, d2 =
    √((d1² + d2²)/2)); on an arc, points at radius R + d outward of the nodes are d away
    (the chords bend away from them, so the node is the closest point)."""
    X = free.mesh.X[None]
    d = 0.7
    xs = np.linspace(3.0, L - 3.0, 9)
    above = np.column_stack([xs, np.full_like(xs, d)])
    assert make("shape_distance", points=above).evaluate(X, free)[0] == \
        pytest.approx(d, abs=TOL)
    mixed = np.array([[10.0, 0.3], [30.0, -0.4]])
    assert make("shape_distance", points=mixed).evaluate(X, free)[0] == \
        pytest.approx(np.sqrt((0.3 ** 2 + 0.4 ** 2) / 2), abs=TOL)
    # the arc (centre (0, R)): nodes at φ_j = X_j/R, targets at radius R + d on their normals
    R = L / 2.0
    P = history(free, [1 / R])
    phi = np.arange(0.0, L + 1e-9, 4 * DX) / R
    targets = np.column_stack([(R + d) * np.sin(phi), R - (R + d) * np.cos(phi)])
    assert make("shape_distance", points=targets).evaluate(P, free)[0] == \
        pytest.approx(d, abs=TOL)


def test_shape_distance_points_from_a_file(tmp_path, free):
    """``file`` is read relative to the design file (x,y header), same result as points."""
    (tmp_path / "target.csv").write_text("x,y\n# comment\n10.0,0.5\n20.0,0.5\n")
    table = Table({"file": "target.csv"}, file=str(tmp_path / "design.toml"))
    metric = fourdp.plugin_manager().metrics.get("shape_distance").from_table(table)
    assert metric.points == pytest.approx(np.array([[10.0, 0.5], [20.0, 0.5]]))
    assert metric.evaluate(free.mesh.X[None], free)[0] == pytest.approx(0.5, abs=TOL)
    (tmp_path / "bad.csv").write_text("a,b\n1,2\n")
    with pytest.raises(UserError, match="header") as exc:
        type(metric).from_table(Table({"file": "bad.csv"}, file=str(tmp_path / "d.toml")))
    assert exc.value.file.endswith("bad.csv")


def test_shape_distance_needs_points():
    with pytest.raises(UserError, match="points"):
        make("shape_distance")


# --- rigid motions ----------------------------------------------------------------------

ALPHA, SHIFT = 0.9, (7.0, -3.0)      # a rotation by 51.6° and a translation (mm)

# (metric name, options, model fixture, invariant?) — justification in the test docstring
INVARIANCE = [
    ("chord_length", {}, "free", True),
    ("chord_fixed", {}, "fixed", True),
    ("bending_angle", {}, "free", True),
    ("bending_angle_arc", {}, "fixed", True),
    ("bending_angle_arc", {}, "free", True),
    ("bending_angle", {}, "fixed", False),
    ("tip_tangent_angle", {}, "free", True),
    ("tip_tangent_angle", {}, "fixed", False),
    ("displacement", {}, "free", False),
    ("max_displacement", {}, "free", False),
    ("shape_distance", {"points": [[10.0, 0.0], [30.0, 0.5], [50.0, -0.5]]}, "free", False),
]


@pytest.mark.parametrize("name, options, which, invariant", INVARIANCE,
                         ids=[f"{n}-{w}" for n, _, w, _ in INVARIANCE])
def test_rigid_motion_invariance(request, name, options, which, invariant):
    """Rotating + translating the whole deformed shape leaves intrinsic metrics unchanged:
    distances between material points (chord_length, its signed projection on the
    co-rotating tangent, chord_fixed), the arc a fitted circle sweeps (bending_angle_arc)
    and the free strip's bending angle (measured from its own first edge). Metrics tied to
    the lab frame change: the fixed-part bending angle is measured from the horizontal (it
    grows by exactly the rotation angle), displacements are relative to the as-printed
    position, and shape_distance compares with a target fixed in space."""
    model = request.getfixturevalue(which)
    x0 = A if which == "fixed" else 0.0
    kappas = np.linspace(0.0, 1.2 * np.pi / (L - x0), 7)
    P = history(model, kappas, x0=x0)
    Q = np.stack([rigid(p, ALPHA, SHIFT) for p in P])
    metric = make(name, **options)
    before, after = metric.evaluate(P, model), metric.evaluate(Q, model)
    if invariant:
        assert after == pytest.approx(before, abs=1e-8)
        if name == "chord_length":
            assert metric.evaluate_signed(Q, model) == \
                pytest.approx(metric.evaluate_signed(P, model), abs=1e-8)
    else:
        assert np.max(np.abs(after - before)) > 1e-3
        if name == "bending_angle":
            assert after == pytest.approx(before + np.degrees(ALPHA), abs=TOL)


def test_translation_only_keeps_lab_frame_angle(fixed):
    """A translation alone does not change the fixed-part bending angle (a direction)."""
    P = history(fixed, np.linspace(0, 1.5 * np.pi / (L - A), 6), x0=A)
    metric = make("bending_angle")
    assert metric.evaluate(P + np.array(SHIFT), fixed) == \
        pytest.approx(metric.evaluate(P, fixed), abs=TOL)


def test_all_metrics_registered(metrics):
    """Every metric of SPEC §3 is in the registry with its unit."""
    units = {"chord_length": "mm", "chord_fixed": "mm", "bending_angle": "deg",
             "bending_angle_arc": "deg", "displacement": "mm", "max_displacement": "mm",
             "shape_distance": "mm", "tip_tangent_angle": "deg"}
    assert {n: metrics.get(n).unit for n in units} == units
