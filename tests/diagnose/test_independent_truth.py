"""The independent-truth generator of the diagnosis benchmark (bench/independent_truth.py,
issue 13 item 1), each piece against a reference that does not share its code:

* the hex27 plane-strain slab against the 2D quad9 nominal model on the same grid (the
  slab is exact plane strain: the same equations by another element);
* the diffusion solver against the closed-form eigenfunction series and Crank's uptake
  curve, and its fast-diffusion limit;
* the jaw: a very stiff mount gives the clamped strip; under a known tip load it turns
  by M/k_θ and shifts by V/K (rigid-body statics);
* the floor's tributary areas add up to the bottom face;
* buoyancy at the part's own density cancels its weight.

All on the coarse nominal (studies/diagnose_independent/quick.toml), mostly at refine 1–2.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

import fourdp
from fourdp.diagnose.markers import map_markers
from fourdp.modelfile import build_model, read_model_data

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "bench"))
import independent_truth as it  # noqa: E402

FRAMES = np.linspace(0.0, 3600.0, 7)


@pytest.fixture(scope="module")
def quick():
    return it.Nominal.read(it.QUICK_MODEL)


def _nominal_2d(path, nodes, frames, weight=False):
    """The nominal model itself (2D quad9, the diagnosis's code path) on ``nodes``."""
    data = read_model_data(path)
    data["mesh"]["nodes"] = list(nodes)
    spec = build_model(data, path)
    span = frames[-1] - frames[0]
    run = np.concatenate([[-1e-3 * span], frames])
    # the sparse LU with full Newton, as the 3D slab runs (the band engine's modified
    # Newton would move the solution within the Newton tolerance, ~1e-4 mm)
    result = spec.model.simulate(run, fourdp.SolverOptions(rtol=it.TRUTH_RTOL,
                                                           linear_solver="superlu"))
    nom = it.Nominal.read(path)
    markers = it.marker_places(nom.length, nom.thickness)
    return map_markers(spec.model.mesh, markers).positions(result.positions[1:])


def test_cases_are_drawn_reproducibly_within_their_ranges():
    assert len(it.CASES) == 14 and {c.effect for c in it.CASES} == set(it.EFFECTS)
    assert it.draw_case("two_mode", 2) == it.draw_case("two_mode", 2)
    for case in it.CASES:
        assert it.NOISE_RANGE[0] <= case.noise <= it.NOISE_RANGE[1]
        assert set(case.params) == set(it.PARAMETERS[case.effect])
        p = case.params
        if "tau1" in p:
            f = p["tau1"] / 900.0
            assert 0.5 <= f <= 0.8 or 1.25 <= f <= 2.0
            assert 3.0 <= p["tau2"] / p["tau1"] <= 8.0 and 0.2 <= p["weight2"] <= 0.5
        if "fluid_density" in p:
            assert 0.0 <= p["fluid_density"] <= 0.6 * 1.1e-9
    jg = next(c for c in it.CASES if c.effect == "jaw_gravity")
    assert set(jg.fitted) == {"clamp_compliance.rotational", "clamp_compliance.stiffness",
                              "gravity.fluid_density"}
    jaw = next(c for c in it.CASES if c.effect == "jaw")
    assert jaw.weight and set(jaw.fitted) == {"rotational", "stiffness"}
    assert it.nominal_for(jaw, it.QUICK_MODEL).name == "quick_with_weight.toml"
    assert it.nominal_for(jg, it.MODEL) == it.MODEL


def test_diffusion_solver_against_the_closed_form_series():
    h, tau = 1.0, 900.0
    t = np.linspace(0.0, 3600.0, 25)
    edges = np.linspace(0.0, h, 7)
    s = np.linspace(0.0, h, 6001)
    for D in (1e-3, 4e-3):
        c = it.diffusion_profile(D, h, lambda x: 1.0 - np.exp(-x / tau), t, edges)
        exact = it.exponential_surface_series(D, h, tau, t, s)
        bands = np.array([[np.trapezoid(exact[k, (s >= a) & (s <= b)], s[(s >= a) & (s <= b)])
                           / (b - a) for a, b in zip(edges[:-1], edges[1:])]
                          for k in range(t.size)])
        assert np.abs(c - bands).max() < 2e-4
        assert np.all(np.diff(c, axis=1) >= -1e-12)        # the exposed top leads
        # the series satisfies its boundary condition (it is a reference, not a fit)
        assert np.allclose(exact[:, -1], 1.0 - np.exp(-t / tau), atol=1e-12)
        # constant surface value: Crank's uptake of a sheet sealed on one face
        mean = it.diffusion_profile(D, h, lambda x: 1.0, t, np.array([0.0, h]))[:, 0]
        assert np.abs(mean[1:] - it.uptake_series(D, h, t[1:])).max() < 1e-3
    # fast diffusion: the whole layer follows the surface kinetics
    fast = it.diffusion_profile(10.0, h, lambda x: 1.0 - np.exp(-x / tau), t, edges)
    assert np.abs(fast - (1.0 - np.exp(-t / tau))[:, None]).max() < 1e-4


def test_control_slab_is_the_plane_strain_nominal_on_the_same_grid(quick):
    ctrl = it.TruthCase("control", 0, {}, 0.04)
    slab = it.simulate_truth(ctrl, quick, 2, None, FRAMES)
    nodes = (2 * (quick.nodes[0] - 1) + 1, 2 * (quick.nodes[1] - 1) + 1)
    plane = _nominal_2d(it.QUICK_MODEL, nodes, FRAMES)
    assert slab["info"]["z_drift_mm"] == 0.0
    assert np.abs(slab["positions"] - plane).max() < 1e-6          # σ ≥ 0.03 mm
    moved = np.linalg.norm(plane[-1] - plane[0], axis=-1).max()
    assert moved > 5.0                                              # the strip curls


def test_a_very_stiff_jaw_is_the_clamp(quick):
    """Under the part's weight (the load a jaw carries) a mount 10⁵× stiffer than drawn
    leaves the clamped strip: the jaw itself (E = 10⁴ E_gel) barely deforms."""
    stiff = it.TruthCase("jaw", 0, {"rotational": 1e6, "stiffness": 1e5}, 0.04, weight=True)
    held = it.TruthCase("control", 0, {}, 0.04, weight=True)
    a = it.simulate_truth(stiff, quick, 1, None, FRAMES)["positions"]
    b = it.simulate_truth(held, quick, 1, None, FRAMES)["positions"]
    sag = np.linalg.norm(b - it.simulate_truth(it.TruthCase("control", 0, {}, 0.04), quick, 1,
                                               None, FRAMES)["positions"], axis=-1).max()
    assert sag > 0.5                                                # the weight shows
    assert np.linalg.norm(a - b, axis=-1).max() < 0.005             # ≪ σ


def test_jaw_turns_by_moment_over_rotational_stiffness(quick):
    """A tip force V (−y) at x = L: about the clamp face the mount carries V and the
    moment L·V, so the rigid jaw turns by θ = −L V / k_θ and its clamp face shifts by
    −V / K (y-springs at the clamp face, x-springs at the outer face: decoupled)."""
    k_theta, K, V = 2.0, 0.05, 2e-4
    case = it.TruthCase("jaw", 0, {"rotational": k_theta, "stiffness": K}, 0.04)
    truth = it.build_truth(case, quick, 1, None, FRAMES)
    model, X = truth.model, truth.model.mesh.X
    tip = np.flatnonzero(np.abs(X[:, 0] - quick.length) < 1e-9)
    model.add_nodal_force(tip, [0.0, -V / tip.size, 0.0])
    result = model.simulate([-2.0, -1.0])              # before the stimulus starts
    U = result.positions[-1] - X
    outer = np.flatnonzero(np.abs(X[:, 0] + it.JAW_LENGTH) < 1e-9)
    slope = np.polyfit(X[outer, 1], U[outer, 0], 1)[0]  # u_x = −θ (y − y_c)
    theta = -slope
    assert theta == pytest.approx(-quick.length * V / k_theta, rel=0.01)
    face = np.flatnonzero(np.abs(X[:, 0]) < 1e-9)
    assert U[face, 1].mean() == pytest.approx(-V / K, rel=0.01)
    assert abs(theta) < 0.05


def _floor(quick, k_f, refine):
    case = it.TruthCase("compliant_floor", 0, {"offset": 5.0, "stiffness": k_f}, 0.04)
    truth = it.build_truth(case, quick, refine, None, FRAMES)
    floor = next(t for t in truth.model.terms if isinstance(t, it.WinklerFloor))
    return truth.model.mesh.X, floor


def test_floor_foundation_carries_the_pressure_over_the_floor_area(quick):
    """Pressed in flat by δ₀ the whole bottom face (L × W) pushes back with k_f δ₀ L W,
    however fine the mesh; the force is the energy's gradient."""
    k_f, d0 = 0.02, 0.1
    for refine in (1, 3):
        X, floor = _floor(quick, k_f, refine)
        assert floor.widths.sum() == pytest.approx(quick.width)
        u = np.zeros(X.size)
        u.reshape(-1, 3)[:, 1] = -5.0 - d0
        assert floor.force(u)[1] == pytest.approx(k_f * d0 * quick.length * quick.width,
                                                  rel=1e-12)
        assert floor.force(u)[0] == pytest.approx(0.0, abs=1e-15)      # frictionless
    rng = np.random.default_rng(3)
    u = 0.3 * rng.standard_normal(X.size)
    u.reshape(-1, 3)[:, 1] += -5.0 - 0.2 * X[:, 0] / quick.length
    R = floor.evaluate(u, 0.0)[0]
    for dof in rng.choice(np.flatnonzero(R), 6, replace=False):
        e = np.zeros_like(u)
        e[dof] = 1e-6
        fd = (floor.energy(u + e, 0.0) - floor.energy(u - e, 0.0)) / 2e-6
        assert R[dof] == pytest.approx(fd, rel=1e-5, abs=1e-12)


def test_floor_under_a_tilted_corner_is_the_wedge_closed_form(quick):
    """The strip's tip corner pressed δ₀ into the floor, the strip tilted by α: the bottom
    face meets the floor at α, the end face at 90° − α, and each side of the wedge takes
    ∫ k_f δ dx = k_f δ₀² cot(angle) / 2 per width."""
    k_f, d0, alpha = 0.02, 0.15, np.radians(26.0)
    X, floor = _floor(quick, k_f, 3)
    corner = np.array([quick.length, 0.0])
    c, s_ = np.cos(-alpha), np.sin(-alpha)
    rel = X[:, :2] - corner
    moved = np.column_stack([c * rel[:, 0] - s_ * rel[:, 1], s_ * rel[:, 0] + c * rel[:, 1]])
    moved += corner + np.array([0.0, -5.0 - d0])
    u = np.zeros_like(X)
    u[:, :2] = moved - X[:, :2]
    expected = 0.5 * k_f * quick.width * d0 ** 2 * (1 / np.tan(alpha) + np.tan(alpha))
    assert floor.force(u.ravel())[1] == pytest.approx(expected, rel=1e-9)


def test_buoyancy_at_the_parts_density_cancels_its_weight(tmp_path):
    """A single-density part in a fluid of its own density: no sag at all; in air its
    weight shows."""
    model = tmp_path / "single_density.toml"
    model.write_text(f'include = ["{it.QUICK_MODEL.as_posix()}"]\n'
                     '[materials.tpu]\ndensity = 1.1e-9\n', encoding="utf-8")
    nom = it.Nominal.read(model)
    none = it.simulate_truth(it.TruthCase("control", 0, {}, 0.04), nom, 1, None, FRAMES)
    floating = it.simulate_truth(it.TruthCase("buoyant_gravity", 0, {"fluid_density": 1.1e-9},
                                              0.04), nom, 1, None, FRAMES)
    air = it.simulate_truth(it.TruthCase("buoyant_gravity", 0, {"fluid_density": 0.0}, 0.04),
                            nom, 1, None, FRAMES)
    # before the stimulus the floating part sits exactly where it was printed …
    for fluid, still in ((1.1e-9, True), (0.0, False)):
        truth = it.build_truth(it.TruthCase("buoyant_gravity", 0, {"fluid_density": fluid},
                                            0.04), nom, 1, None, FRAMES)
        before = truth.model.simulate([truth.run_times[0], -1.0]).positions[-1]
        sag = np.abs(before - truth.model.mesh.X).max()
        assert sag < 1e-9 if still else sag > 0.5
    # … and it swells as the weightless one (other time steps: the run starts earlier)
    assert np.abs(floating["positions"] - none["positions"]).max() < 0.005
    assert np.linalg.norm(air["positions"] - none["positions"], axis=-1).max() > 0.5


def test_recording_round_trip_and_noise(tmp_path):
    case = it.draw_case("control", 5)
    frames = np.linspace(0.0, 3600.0, 12)
    rec = it.make_recording(case, it.QUICK_MODEL, refine=1, frames=frames, cache_dir=tmp_path)
    again = it.make_recording(case, it.QUICK_MODEL, refine=1, frames=frames,
                              cache_dir=tmp_path)                    # from the cache
    assert rec.n_markers == it.MARKERS and rec.n_frames == 12
    assert np.array_equal(rec.positions, again.positions)
    assert rec.reference[0] == pytest.approx([0.15 * 30.0, 2.0])
    assert rec.reference[-1] == pytest.approx([30.0, 2.0]) and rec.reference[1, 1] == 0.0
    clean = it.clean_truth(case, it.QUICK_MODEL, refine=1, frames=frames,
                           cache_dir=tmp_path)["positions"]
    scatter = np.std(rec.positions[0] - clean)
    assert scatter == pytest.approx(case.noise, rel=0.15)
    assert rec.metadata["effect"] == "control" and rec.metadata["expected"] == "none"
