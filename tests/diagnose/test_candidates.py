"""The candidate-physics plugins: registered through the hook, each reduces to the
nominal model at its nominal value and changes it otherwise; the core additions they
use (stimulus delay, two-stage swelling) against their closed forms."""

from __future__ import annotations

import copy

import numpy as np
import pytest

import fourdp
from fourdp.diagnose import Candidate, ModelContext, Simulator, strip_markers, synthesize
from fourdp.diagnose.diagnosis import active_materials
from fourdp.modelfile import build_model, read_model_data

from .cases import MODEL

NAMES = ["clamp_compliance", "diffusion_limited_swelling", "gravity", "onset_delay",
         "rigid_plane", "second_time_constant", "stiffness_scale", "swelling_anisotropy",
         "swelling_gradient", "swelling_scale", "viscous_retardation"]
TIMES = np.array([0.0, 2.0, 5.0, 20.0])


@pytest.fixture(scope="module")
def setup():
    plugins = fourdp.plugin_manager()
    data = read_model_data(MODEL)
    spec = build_model(data, MODEL, plugins)
    markers = strip_markers(30.0, 4.0, 8, start=0.3)
    rec = synthesize(data, MODEL, plugins, markers, TIMES)
    ctx = ModelContext(data, MODEL, spec, plugins, active_materials(spec, 20.0), 0.0, 20.0, rec)
    return plugins, ctx, Simulator(rec, MODEL, plugins), rec


def test_the_library_is_registered_through_the_hook(setup):
    plugins = setup[0]
    assert set(NAMES) <= set(plugins.candidates.names())      # other plugin files add more
    assert "entry point" in plugins.candidates.sources["gravity"]
    for name in NAMES:
        cls = plugins.candidates.get(name)
        assert issubclass(cls, Candidate) and cls.title and cls.explanation and cls.measurement


@pytest.mark.parametrize("name", NAMES)
def test_each_candidate_is_nominal_at_its_nominal_value_and_acts_otherwise(setup, name):
    """At the nominal value (or the end of the range where the nominal model is the
    limit: the stiffest clamp, the farthest floor, the fastest diffusion; for gravity a
    fluid as dense as the part, made of one density here) the markers move as in the
    nominal model; at the start value they do not."""
    plugins, ctx, sim, rec = setup
    cand = plugins.candidates.get(name)()
    assert cand.applies(ctx) is None
    if name == "gravity":                  # one density: ρ_f = ρ cancels the weight
        data = copy.deepcopy(ctx.data)
        data["materials"]["tpu"]["density"] = data["materials"]["gel"]["density"]
        ctx = ModelContext(data, MODEL, build_model(data, MODEL, plugins), plugins,
                           ctx.active, 0.0, 20.0, rec)
    params = cand.parameters(ctx)
    assert 1 <= len(params) <= 3
    for p in params:
        assert p.lower <= p.start <= p.upper
    nominal = rec.positions[0]
    limit = {"rigid_plane": {"offset": "upper"},                 # far below: no contact
             "clamp_compliance": {"stiffness": "upper", "rotational": "upper", "grip": "upper"},
             "diffusion_limited_swelling": {"diffusivity": "upper"}}.get(name, {})
    at_nominal = {p.name: p.upper if limit.get(p.name) == "upper" else
                  (p.nominal if p.nominal is not None else p.start) for p in params}
    if name == "gravity":
        assert params[0].nominal == 1.1e-9
    same = sim.run(cand.apply(copy.deepcopy(ctx.data), at_nominal, ctx)).markers
    # exact, except: the stiffest clamp is still springs; gravity adds a pre-roll (another
    # step sequence, within the solver's tolerance); the gradient refines 11 × 5 to
    # 11 × 7, the diffusion to 11 × 9 (three sublayers) and its D is finite
    tol = {"clamp_compliance": 0.02, "gravity": 1e-3, "swelling_gradient": 0.02,
           "diffusion_limited_swelling": 0.02}.get(name, 1e-6)
    assert np.max(np.abs(same - nominal)) < tol
    start = {p.name: p.start for p in params}
    if name == "rigid_plane":
        start["offset"] = 1.0                                  # the strip bends down onto it
    if name == "clamp_compliance":
        # the start is a stiff grip on a compliant jaw, which needs a load to show (this
        # model has none): a soft grip acts on its own
        start["grip"] = start["stiffness"]
    moved = sim.run(cand.apply(copy.deepcopy(ctx.data), start, ctx)).markers
    assert np.max(np.abs(moved - nominal)) > 0.01


def test_rigid_plane_stops_the_strip_and_gradient_keeps_the_mean_swelling(setup):
    """A floor 1 mm under the bottom face holds every marker above it (to the penalty's
    penetration); the gradient candidate splits the gel into sublayers whose u∞ average
    to the nominal u∞ and keeps the nominal mesh when the gel has two element rows."""
    plugins, ctx, sim, rec = setup
    floor = plugins.candidates.get("rigid_plane")()
    stiff = floor.parameters(ctx)[1].upper
    m = sim.run(floor.apply(copy.deepcopy(ctx.data), {"offset": 1.0, "stiffness": stiff},
                            ctx)).markers
    assert rec.positions[0, ..., 1].min() < -1.5 and m[..., 1].min() > -1.01
    grad = plugins.candidates.get("swelling_gradient")()
    data = copy.deepcopy(ctx.data)
    data["mesh"]["nodes"] = [11, 9]                           # gel: 3 element rows
    spec = build_model(data, MODEL, plugins)
    ctx9 = ModelContext(data, MODEL, spec, plugins, ["gel"], 0.0, 20.0, rec)
    out = grad.apply(copy.deepcopy(data), {"gradient": 0.4}, ctx9)
    subs = [layer for layer in out["geometry"]["layers"] if layer["name"].startswith("gel")]
    u = [out["materials"][layer["material"]]["u_inf"][0] for layer in subs]
    assert len(subs) == 3 and np.mean(u) == pytest.approx(0.1) and u[2] - u[0] == pytest.approx(
        0.1 * 0.4 * 2 / 3)
    assert out["mesh"]["nodes"] == [11, 9] and grad.note(ctx9).count("refined") == 0
    assert "refined" in grad.note(ctx)                        # 11 × 5: one gel row → refined


def test_delay_shifts_the_eigenstrain_and_two_stage_swelling_is_its_closed_form():
    """Material delay d: ε⁴ᴰ(t) = ε⁴ᴰ₀(t − d), zero before the onset; hydrogel with
    tau2, weight2: u(t) = u∞[(1 − w)(1 − e^(−t/τ)) + w(1 − e^(−t/τ₂))] and its rate."""
    gel = fourdp.plugin_manager().materials.get("hydrogel")
    plain = gel("g", E=0.3, nu=0.45, u_inf=0.2, tau=2.0)
    late = gel("g", E=0.3, nu=0.45, u_inf=0.2, tau=2.0, delay=1.5)
    assert np.allclose(late.eigenstrain(1.0)[0], 0.0)
    assert np.allclose(late.eigenstrain(4.0)[0], plain.eigenstrain(2.5)[0])
    assert np.allclose(late.eigenstrain(4.0)[1], plain.eigenstrain(2.5)[1])
    two = gel("g", E=0.3, nu=0.45, u_inf=0.2, tau=2.0, tau2=10.0, weight2=0.3)
    t = 3.0
    u = 0.2 * (0.7 * (1 - np.exp(-t / 2.0)) + 0.3 * (1 - np.exp(-t / 10.0)))
    du = 0.2 * (0.7 / 2.0 * np.exp(-t / 2.0) + 0.3 / 10.0 * np.exp(-t / 10.0))
    assert np.allclose(two.stimulus_strain(t), u) and np.allclose(two.stimulus_strain_rate(t), du)
    assert np.allclose(two.stimulus_strain(1e4), 0.2)


def test_model_files_check_the_new_fields(tmp_path):
    """delay must be ≥ 0; weight2 needs tau2 and lies in [0, 1] — one-line errors."""
    plugins = fourdp.plugin_manager()
    data = read_model_data(MODEL)
    for fields, message in (({"delay": -1.0}, "must be >= 0"),
                            ({"weight2": 0.5}, "needs tau2"),
                            ({"weight2": 1.5, "tau2": 3.0}, "between 0 and 1")):
        bad = copy.deepcopy(data)
        bad["materials"]["gel"].update(fields)
        with pytest.raises(fourdp.UserError, match=message):
            build_model(bad, MODEL, plugins)
