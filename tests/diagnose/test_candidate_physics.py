"""The candidates that span the physics they name, each against a reference made along
another path: diffusion-limited swelling against the classical uptake formula and a
finite-volume solve of the diffusion equation; gravity with buoyancy against the
Timoshenko cantilever; the compliant clamp against a bed of single-node springs and
its jaw against equilibrium; two-mode kinetics against its closed form; the floor's
foundation against the pressure it carries on a face let into it."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import fourdp
from fourdp.diagnose import Combination, ModelContext, Simulator, strip_markers, synthesize
from fourdp.modelfile import build_model, read_model_data

from .cases import MODEL

PLUGINS = fourdp.plugin_manager()
Diffusion = PLUGINS.candidates.get("diffusion_limited_swelling")
TIMES = np.array([0.0, 1.0, 3.0, 8.0, 20.0])


def _ctx(data, t_end=20.0, rec=None):
    spec = build_model(data, MODEL, PLUGINS)
    return ModelContext(data, MODEL, spec, PLUGINS, ["gel"], 0.0, t_end, rec)


def classical_uptake(D, h, t, terms=2000):
    """Mean uptake of a slab of thickness h sealed on one face, its other face at 1 from
    t = 0 (Crank, The Mathematics of Diffusion, eq. 4.18 with l = 2h)."""
    n = np.arange(terms)[:, None]
    k = (2 * n + 1) ** 2 * np.pi ** 2
    return 1.0 - np.sum(8.0 / k * np.exp(-k * D * np.asarray(t)[None] / (4 * h * h)), axis=0)


def finite_volume(D, h, surface, bounds, times, cells=400):
    """c_t = D c_yy on 0 < s < h, no flux at s = 0, c(h, t) = surface(t): cell averages
    by the method of lines (stiff BDF), then the mean over each interval of ``bounds``."""
    dx = h / cells
    s = (np.arange(cells) + 0.5) * dx

    def rhs(t, c):
        left = np.concatenate([[c[0]], c[:-1]])                    # no flux: mirror
        right = np.concatenate([c[1:], [2.0 * surface(t) - c[-1]]])  # value at the face
        return D * (left - 2 * c + right) / dx ** 2
    sol = solve_ivp(rhs, (0.0, times[-1]), np.zeros(cells), t_eval=times, method="BDF",
                    rtol=1e-8, atol=1e-11)
    out = []
    for a, b in bounds:
        inside = (s > a) & (s < b)
        out.append(sol.y[inside].mean(axis=0))
    return np.array(out)


# --- diffusion-limited swelling ------------------------------------------------------------

def test_series_mean_uptake_is_the_classical_formula():
    """A step at the exposed face (kinetics τ = 1 ns): the series' mean over the whole
    layer equals 1 − Σ 8/((2n+1)²π²) exp(−(2n+1)²π²Dt/(4h²)), at early and late times."""
    D, h = 0.4, 3.0
    t = np.array([0.05, 0.5, 2.0, 8.0, 30.0])
    m = Diffusion.row_means(D, h, np.array([[0.0, h]]), t, modes=[(1.0, 1e-9)])[0]
    assert np.allclose(m, classical_uptake(D, h, t), atol=2e-5)
    # and the three rows of the layer average to it too
    rows = Diffusion.row_means(D, h, np.array([[0, 1], [1, 2], [2, 3]]), t,
                               modes=[(1.0, 1e-9)])
    assert np.allclose(rows.mean(axis=0), classical_uptake(D, h, t), atol=2e-5)
    assert np.all(np.diff(rows, axis=0) > 0)           # the exposed row swells first


def test_duhamel_series_matches_a_finite_volume_solve_for_two_mode_kinetics():
    """The exposed face following two-mode kinetics f = 0.7(1 − e^(−t/2)) + 0.3(1 −
    e^(−t/8)): the closed-form series (exponential modes) and its piecewise-linear form
    (the face sampled every 0.02 s) agree with an independent finite-volume solve of the
    diffusion equation (400 cells, BDF) in each third of the layer within 1e-3."""
    D, h = 0.8, 3.0
    modes = [(0.7, 2.0), (0.3, 8.0)]

    def f(t):
        return sum(w * (1 - math.exp(-t / tau)) for w, tau in modes)
    bounds = np.array([[0.0, 1.0], [1.0, 2.0], [2.0, 3.0]])
    times = np.array([0.0, 0.5, 1.0, 3.0, 10.0, 25.0])
    fv = finite_volume(D, h, f, bounds, times)
    series = Diffusion.row_means(D, h, bounds, times, modes=modes)
    fine = np.linspace(0.0, 25.0, 1251)
    sampled = Diffusion.row_means(D, h, bounds, fine, surface=np.array([f(t) for t in fine]))
    at = np.searchsorted(fine, times)
    assert np.abs(series - fv).max() < 1e-3
    assert np.abs(sampled[:, at] - series).max() < 1e-4
    assert fv[2, 1] > fv[0, 1] + 0.05                    # a front: top first


def test_candidate_splits_the_gel_into_rows_with_strain_tables_of_their_uptake():
    """On the tests' bilayer (gel on top, bonded below): three sublayers (the mesh refined
    11 × 5 → 11 × 9), each a strain table from 0 to the last frame; their thickness-mean
    is the classical uptake for a step-like kinetics; u∞'s direction ratios and the delay
    are kept; a large D gives back the nominal kinetics; after the gradient (a pair) the
    tables carry the gradient's u∞ too."""
    data = read_model_data(MODEL)
    data["materials"]["gel"].update(tau=1e-4, u_inf=[0.1, 0.05, 0.02], delay=0.3)
    ctx = _ctx(data)
    cand = Diffusion()
    assert cand.applies(ctx) is None
    (p,) = cand.parameters(ctx)
    assert p.name == "diffusivity" and p.nominal is None and p.log
    assert p.lower == pytest.approx(0.01 * 9.0 / 20.0) and p.upper == pytest.approx(100 * 9.0 / 1e-4)
    D = 0.2
    out = cand.apply(copy.deepcopy(data), {"diffusivity": D}, ctx)
    assert out["mesh"]["nodes"] == [11, 9]
    subs = [layer for layer in out["geometry"]["layers"] if layer["name"].startswith("gel")]
    assert [layer["thickness"] for layer in subs] == [1.0, 1.0, 1.0]
    assert "gel" not in out["materials"]
    tables = []
    for layer in subs:
        mat = out["materials"][layer["material"]]
        assert mat["swelling"] == "table" and "u_inf" not in mat and "tau" not in mat
        assert mat["delay"] == 0.3
        tab = np.array(mat["table"])
        assert tab[0, 0] == 0.0 and tab[-1, 0] == pytest.approx(20.0) and tab.shape[1] == 4
        assert np.allclose(tab[:, 2], 0.5 * tab[:, 1]) and np.allclose(tab[:, 3], 0.2 * tab[:, 1])
        tables.append(tab)
    t = tables[0][:, 0]
    mean = np.mean([tab[:, 1] for tab in tables], axis=0) / 0.1
    assert np.allclose(mean[t > 0.05], classical_uptake(D, 3.0, t[t > 0.05]), atol=2e-4)
    j = int(np.searchsorted(t, 1.0))
    assert tables[2][j, 1] > tables[1][j, 1] > tables[0][j, 1] > 0
    spec = build_model(out, MODEL, PLUGINS)                     # a valid model file
    top = next(m for m in spec.model.materials if m.name == subs[2]["material"])
    assert np.allclose(top.eigenstrain(0.2)[0], 0.0)              # before the delayed onset

    fast = cand.apply(copy.deepcopy(data), {"diffusivity": p.upper}, ctx)
    for layer in subs:
        tab = np.array(fast["materials"][layer["material"]]["table"])
        assert np.allclose(tab[:, 1], 0.1 * (1 - np.exp(-tab[:, 0] / 1e-4)), atol=2e-3)

    pair = Combination([PLUGINS.candidates.get("swelling_gradient")(), cand])
    both = pair.apply(copy.deepcopy(data), {"swelling_gradient.gradient": 0.6,
                                            "diffusion_limited_swelling.diffusivity": 1e6}, ctx)
    final = [both["materials"][layer["material"]]["table"][-1][1]
             for layer in both["geometry"]["layers"] if layer["name"].startswith("gel")]
    # the gradient split the gel into 2 rows (u∞ × 0.85, × 1.15); the diffusion kept them
    assert len(final) == 2 and np.allclose(final, [0.1 * 0.85, 0.1 * 1.15], atol=1e-4)


def test_a_strain_table_gel_diffuses_as_its_exponential_would():
    """A gel whose kinetics is a strain table (the exponential sampled every 0.1 s):
    the candidate diffuses the table's own history — its sublayer tables agree with those
    of the exponential gel to the table's interpolation error."""
    data = read_model_data(MODEL)
    ctx = _ctx(data)
    t = np.arange(0.0, 20.01, 0.1)
    tabled = copy.deepcopy(data)
    gel = tabled["materials"]["gel"]
    for key in ("u_inf", "tau"):
        del gel[key]
    gel.update(swelling="table", table=[[float(x), 0.1 * (1 - math.exp(-x / 2.0))] for x in t])
    ctx_t = _ctx(tabled)
    (p,) = Diffusion().parameters(ctx_t)
    assert p.upper == pytest.approx(100 * 9.0 / 2.0, rel=0.05)      # τ read off the table
    a = Diffusion().apply(copy.deepcopy(data), {"diffusivity": 0.5}, ctx)
    b = Diffusion().apply(copy.deepcopy(tabled), {"diffusivity": 0.5}, ctx_t)
    for name in ("gel__sub1_0", "gel__sub1_1", "gel__sub1_2"):
        ta, tb = np.array(a["materials"][name]["table"]), np.array(b["materials"][name]["table"])
        at = np.interp(tb[:, 0], ta[:, 0], ta[:, 1])
        assert np.abs(at - tb[:, 1]).max() < 2e-4


def test_slow_diffusion_lags_the_nominal_bending_through_the_fe():
    """Through the FE: a slow diffusion (h²/D = 45 s against τ = 2 s) bends the strip
    less than the nominal model at every frame."""
    data = read_model_data(MODEL)
    ctx = _ctx(data)
    markers = strip_markers(30.0, 4.0, 4, start=0.5)
    nominal = synthesize(data, MODEL, PLUGINS, markers, TIMES).positions[0]
    slow = synthesize(Diffusion().apply(copy.deepcopy(data), {"diffusivity": 0.2}, ctx),
                      MODEL, PLUGINS, markers, TIMES).positions[0]
    tip_nominal = nominal[1:, -1, 1] - markers[-1, 1]
    tip_slow = slow[1:, -1, 1] - markers[-1, 1]
    assert np.all(tip_nominal < -0.5)                  # the gel on top: the tip bends down
    assert np.all(np.abs(tip_slow) < np.abs(tip_nominal))


# --- gravity with buoyancy -----------------------------------------------------------------

def _beam(density=1.2e-9):
    """A 40 × 2 mm elastic cantilever (plane strain) clamped at its left end face."""
    return {
        "model": {"name": "beam", "plane": "strain"},
        "geometry": {"length": 40.0, "layers": [{"name": "a", "thickness": 2.0,
                                                 "material": "m"}]},
        "mesh": {"nodes": [41, 5]},
        "materials": {"m": {"model": "elastomer", "E": 100.0, "nu": 0.3, "density": density}},
        "constraints": [{"kind": "fix", "nodes": "left"}],
        "time": {"end": 1.0},
    }


def test_self_weight_in_air_is_the_timoshenko_cantilever_and_nothing_in_a_fluid_as_dense():
    """ρ_f = 0: the tip sags by q L⁴/(8 E′I) + q L²/(2 κ G A) (q = ρ g A per unit width,
    E′ = E/(1 − ν²) in plane strain, κ = 5/6); ρ_f = ρ (one density: the nominal value)
    cancels the weight exactly; ρ_f = ρ/2 halves the sag. Density alone (no gravity)
    changes nothing in a quasi-static run."""
    data = _beam()
    spec = build_model(data, MODEL, PLUGINS)
    ctx = ModelContext(data, MODEL, spec, PLUGINS, [], 0.0, 1.0)
    grav = PLUGINS.candidates.get("gravity")()
    (p,) = grav.parameters(ctx)
    assert p.name == "fluid_density" and p.lower == 0.0 and p.start == 0.0
    assert p.upper == 1.2e-9 and p.nominal == 1.2e-9

    def tip(rho_f):
        spec = build_model(grav.apply(copy.deepcopy(data), {"fluid_density": rho_f}, ctx),
                           MODEL, PLUGINS)
        u = spec.model.simulate([-0.1, 1.0], spec.options).displacements[-1]
        return u[spec.model.mesh.node_set("right"), 1].mean(), np.abs(u).max()
    E, nu, L, h, rho, g = 100.0, 0.3, 40.0, 2.0, 1.2e-9, 9810.0
    q = rho * g * h
    Ep, G = E / (1 - nu ** 2), E / (2 * (1 + nu))
    closed = q * L ** 4 / (8 * Ep * h ** 3 / 12) + q * L ** 2 / (2 * 5 / 6 * G * h)
    air, _ = tip(0.0)
    assert -air == pytest.approx(closed, rel=0.01)
    assert tip(rho)[1] < 1e-9 * closed
    assert tip(rho / 2)[0] == pytest.approx(air / 2, rel=1e-3)

    heavy = copy.deepcopy(read_model_data(MODEL))
    for mat in heavy["materials"].values():
        mat["density"] = 10 * mat["density"]
    a = synthesize(read_model_data(MODEL), MODEL, PLUGINS, strip_markers(30.0, 4.0, 4), TIMES)
    b = synthesize(heavy, MODEL, PLUGINS, strip_markers(30.0, 4.0, 4), TIMES)
    assert np.array_equal(a.positions, b.positions)


def test_gravity_of_a_bilayer_weighs_each_material_by_its_net_density():
    """A fluid between the two densities (TPU 1.2, gel 1.1 g/cm³): the buoyancy term's
    load plus the gravity load give each node (ρ_i − ρ_f) g of its volume — the TPU
    sinks, the gel floats; the nominal is not reached exactly (nominal None)."""
    data = read_model_data(MODEL)
    ctx = _ctx(data)
    grav = PLUGINS.candidates.get("gravity")()
    assert grav.parameters(ctx)[0].nominal is None and "densities differ" in grav.note(ctx)
    rho_f = 1.15e-9
    spec = build_model(grav.apply(copy.deepcopy(data), {"fluid_density": rho_f}, ctx), MODEL,
                       PLUGINS)
    model = spec.model
    (buoy,) = model.terms
    net = (model.external_force(0.0) - buoy.evaluate(np.zeros(model.mesh.n_dofs), 0.0)[0])
    net = net.reshape(-1, 2)[:, 1]
    X = model.mesh.X
    inside_tpu = (X[:, 1] > 0.01) & (X[:, 1] < 0.99) & (X[:, 0] > 0.01) & (X[:, 0] < 29.99)
    inside_gel = (X[:, 1] > 1.01) & (X[:, 1] < 3.99) & (X[:, 0] > 0.01) & (X[:, 0] < 29.99)
    assert np.all(net[inside_tpu] < 0) and np.all(net[inside_gel] > 0)
    # totals: (ρ_i − ρ_f) g V_i of each layer
    assert net.sum() == pytest.approx(-9810.0 * ((1.2e-9 - rho_f) * 30.0 + (1.1e-9 - rho_f) * 90.0),
                                      rel=1e-9)


# --- the compliant clamp -------------------------------------------------------------------

def test_clamp_at_its_grips_own_rotation_is_a_bed_of_single_node_springs():
    """The clamp candidate at rotational = k_t · mean |r|² (18 mm² here), or without a
    rotational value, moves the strip exactly as five ``springs`` terms of k_t/5, one per
    clamped node (boxes of one node each) — another path through the model file."""
    data = read_model_data(MODEL)
    ctx = _ctx(data)
    clamp = PLUGINS.candidates.get("clamp_compliance")()
    k = 1.0
    markers = strip_markers(30.0, 4.0, 6)
    a = synthesize(clamp.apply(copy.deepcopy(data), {"stiffness": k, "rotational": 18.0}, ctx),
                   MODEL, PLUGINS, markers, TIMES).positions
    default = clamp.apply(copy.deepcopy(data), {"stiffness": k}, ctx)   # no rotational:
    assert default["terms"][-1]["kind"] == "springs"                 # the bed, as one
    c = synthesize(default, MODEL, PLUGINS, markers, TIMES).positions
    beds = copy.deepcopy(data)
    beds["constraints"] = []
    beds["terms"] = [{"kind": "springs", "nodes": {"box": [[x - 0.1, -0.1], [x + 0.1, 0.1]]},
                      "stiffness": [k / 5, k / 5]} for x in (0.0, 3.0, 6.0, 9.0, 12.0)]
    b = synthesize(beds, MODEL, PLUGINS, markers, TIMES).positions
    assert np.abs(a - nominal_positions(markers)).max() > 0.5
    assert np.abs(a - b).max() < 1e-6 and np.abs(c - b).max() < 1e-6


def nominal_positions(markers):
    return synthesize(read_model_data(MODEL), MODEL, PLUGINS, markers, TIMES).positions


def test_the_jaws_rotation_shows_under_a_load_only():
    """Without a load the rotational stiffness changes nothing (the jaw feels no net
    moment); under self-weight a jaw turning more freely lets the strip sag more, and
    the moment it carries is the weight's moment about the face's centroid."""
    data = read_model_data(MODEL)
    ctx = _ctx(data)
    clamp = PLUGINS.candidates.get("clamp_compliance")()
    grav = PLUGINS.candidates.get("gravity")()
    markers = strip_markers(30.0, 4.0, 4, start=0.5)
    runs = {}
    for load in (False, True):
        for rot in (2.0, 2000.0):
            d = clamp.apply(copy.deepcopy(data), {"stiffness": 50.0, "rotational": rot}, ctx)
            if load:
                d = grav.apply(d, {"fluid_density": 0.0}, ctx)
            runs[load, rot] = synthesize(d, MODEL, PLUGINS, markers, TIMES).positions[0]
    assert np.abs(runs[False, 2.0] - runs[False, 2000.0]).max() < 1e-4
    sag = runs[True, 2.0][0, -1, 1] - runs[True, 2000.0][0, -1, 1]     # before the stimulus
    assert sag < -0.05
    # the jaw's rotation at t = 0: the weight's moment about the clamp's centroid / k_θ
    d = grav.apply(clamp.apply(copy.deepcopy(data), {"stiffness": 50.0, "rotational": 2.0},
                               ctx), {"fluid_density": 0.0}, ctx)
    spec = build_model(d, MODEL, PLUGINS)
    model = spec.model
    u = model.simulate([-0.1, 0.0], spec.options).displacements[-1].ravel()
    jaw = next(t for t in model.terms if t.kind == "rigid_jaw")
    f = model.external_force(0.0).reshape(-1, 2)
    x = model.mesh.X + u.reshape(-1, 2)
    moment = float(np.sum((x[:, 0] - jaw.center[0]) * f[:, 1]))
    assert jaw.motion(u)[1] == pytest.approx(moment / 2.0, rel=0.02)


# --- two-mode kinetics ---------------------------------------------------------------------

def test_two_mode_kinetics_with_both_time_constants_free():
    """tau1, tau2, weight2 give the hydrogel u∞[(1 − w)(1 − e^(−t/τ₁)) + w(1 − e^(−t/τ₂))];
    tau1 = the nominal tau and weight2 = 0 is the nominal model; the range of tau1
    brackets the nominal tau by 0.2–5×."""
    data = read_model_data(MODEL)
    ctx = _ctx(data)
    cand = PLUGINS.candidates.get("second_time_constant")()
    p = {q.name: q for q in cand.parameters(ctx)}
    assert p["tau1"].nominal == 2.0 and p["tau1"].start == 2.0 and p["weight2"].nominal == 0.0
    assert (p["tau1"].lower, p["tau1"].upper) == (0.4, 10.0)
    out = cand.apply(copy.deepcopy(data), {"tau1": 1.2, "tau2": 7.0, "weight2": 0.35}, ctx)
    gel = next(m for m in build_model(out, MODEL, PLUGINS).model.materials if m.name == "gel")
    for t in (0.5, 3.0, 12.0):
        u = 0.1 * (0.65 * (1 - math.exp(-t / 1.2)) + 0.35 * (1 - math.exp(-t / 7.0)))
        assert np.allclose(gel.stimulus_strain(t), u)


# --- the floor -----------------------------------------------------------------------------

def test_floor_stiffness_is_a_foundation_modulus():
    """The floor candidate writes a foundation modulus (N/mm³): the strip (30 mm long,
    width from the model) let down 0.1 mm into the floor flat feels k_f × 0.1 mm × its
    bottom's area upward on any mesh — the floor's pressure per mm of penetration is k_f."""
    data = read_model_data(MODEL)
    for nodes in ([11, 5], [21, 9]):
        data["mesh"]["nodes"] = nodes
        ctx = _ctx(data)
        floor = PLUGINS.candidates.get("rigid_plane")()
        off, stiff = floor.parameters(ctx)
        assert stiff.name == "stiffness" and stiff.unit == "N/mm³" and stiff.log
        assert stiff.upper / stiff.lower == pytest.approx(1e6)
        out = floor.apply(copy.deepcopy(data), {"offset": 2.0, "stiffness": 0.5}, ctx)
        model = build_model(out, MODEL, PLUGINS).model
        term = next(t for t in model.terms if t.kind == "rigid_plane")
        u = np.zeros(model.mesh.n_dofs)
        u[1::2] = -2.1
        force = -term.evaluate(u, 0.0)[0].reshape(-1, 2).sum(axis=0)
        assert force[1] == pytest.approx(0.5 * 0.1 * 30.0 * model.width, rel=1e-10)
        assert term.point[1] == -2.0
