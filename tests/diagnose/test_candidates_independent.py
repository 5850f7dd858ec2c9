"""Each new or widened candidate recovers its parameters from a truth made along another
code path: bench/independent_truth.py (a hex27 plane-strain slab, each effect from its
physics — a stiff block glued to the clamped face on springs, a Crank–Nicolson
diffusion, two-mode strain tables, buoyant weight, a Winkler floor integrated along the
polyline of the slab's boundary nodes; parameters drawn at random, not tuned to the
candidates).

The truths are the benchmark's quick ones (the 11 × 5 nominal refined 3×: 31 × 13 × 3
hex27 nodes, 13 frames over the hour's transient, the drawn noise); the candidates are
fitted with :func:`fourdp.diagnose.fitting.fit` on the same strip meshed 31 × 9 in
quad9 — fine enough that its own discretisation error stays below the noise (the 11 × 5
mesh's is several σ, larger than some effects). Tolerances: 10% of the truth; the
buoyancy of a fluid 5% as dense as the gel is stated as the net weight it leaves."""

from __future__ import annotations

import copy
import importlib.util
import sys

import numpy as np
import pytest

import fourdp
from fourdp.diagnose import ModelContext, Simulator
from fourdp.diagnose.fitting import fit
from fourdp.diagnose.diagnosis import active_materials
from fourdp.diagnose.residuals import Observations, rms
from fourdp.modelfile import build_model, read_model_data

from .cases import ROOT

FRAMES = np.linspace(0.0, 3600.0, 13)
NODES = [31, 9]


@pytest.fixture(scope="module")
def truth():
    path = ROOT / "bench" / "independent_truth.py"
    spec = importlib.util.spec_from_file_location("independent_truth", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules["independent_truth"] = module
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def plugins():
    return fourdp.plugin_manager()


@pytest.fixture(scope="module")
def fitted(truth, plugins, tmp_path_factory):
    cache = tmp_path_factory.mktemp("independent")
    done = {}

    def get(effect, seed, **options):
        if (effect, seed) not in done:
            case = truth.draw_case(effect, seed, truth.QUICK_MODEL)
            rec = truth.make_recording(case, truth.QUICK_MODEL, refine=3, frames=FRAMES,
                                       cache_dir=cache, plugins=plugins)
            source = truth.nominal_for(case, truth.QUICK_MODEL)
            data = read_model_data(source)
            data["mesh"]["nodes"] = list(NODES)
            spec = build_model(data, source, plugins)
            ctx = ModelContext(data, source, spec, plugins,
                               active_materials(spec, float(FRAMES[-1])), 0.0,
                               float(FRAMES[-1]), rec)
            sim = Simulator(rec, source, plugins)
            obs = Observations.of(rec)
            r0 = rms(obs.residual(sim.run(copy.deepcopy(data)).markers))
            cand = plugins.candidates.get(case.expected)()
            f = fit(cand, ctx, sim, obs, case.noise, **options)
            print(f"\n[{case.name}] truth {case.params}, σ {case.noise:.3f} mm: RMS {r0:.4f} → "
                  f"{f.rms:.4f} mm; {f.values} ± {f.errors}; {f.simulations} simulations")
            done[effect, seed] = (case, f, r0)
        return done[effect, seed]
    return get


def _close(value, true, tol):
    return abs(value / true - 1) < tol


@pytest.mark.parametrize("seed", [1, 2])
def test_clamp_compliance_recovers_a_rigid_jaw_on_a_soft_mount(fitted, seed):
    """A stiff block glued to the clamped face, on a rotational x-spring bed and
    translational y-springs (1.5–5 N·mm/rad, 0.02–0.08 N/mm) under the strip's weight:
    from its start (a stiff grip) the clamp recovers both stiffnesses within 10% and the
    grip stays stiff (≥ 100× the translational stiffness: the face held as it is); the
    residual reaches the noise. (The fit's global phase, a soft-grip start, can lead it
    into a valley where a soft grip stands in for the soft mount — the diagnosis's
    starts, not the physics, see the report.)"""
    case, f, r0 = fitted("jaw", seed, scan=0)
    assert r0 > 5 * case.noise
    assert _close(f.values["stiffness"], case.params["stiffness"], 0.1)
    assert _close(f.values["rotational"], case.params["rotational"], 0.1)
    assert f.values["grip"] > 100 * f.values["stiffness"]
    assert f.rms < 1.2 * case.noise


def test_diffusion_limited_swelling_recovers_the_diffusivity(fitted):
    """Water diffusing through the gel (D = h²/(rτ), Crank–Nicolson in the truth, the
    eigenfunction series here): D within 10%, residual at the noise."""
    case, f, r0 = fitted("diffusion", 1)
    assert r0 > 3 * case.noise
    assert _close(f.values["diffusivity"], case.params["diffusivity"], 0.1)
    assert f.rms < 1.2 * case.noise


def test_second_time_constant_recovers_both_time_constants_and_the_weight(fitted):
    """Two-mode kinetics with τ₁ away from the nominal τ too (0.78 τ, τ₂ = 7 τ₁,
    w = 0.42): τ₁, τ₂ and w each within 10%."""
    case, f, r0 = fitted("two_mode", 1)
    assert r0 > 10 * case.noise
    for name in ("tau1", "tau2", "weight2"):
        assert _close(f.values[name], case.params[name], 0.1), name
    assert f.rms < 1.2 * case.noise


def test_gravity_recovers_the_fluid_density(fitted):
    """Buoyant self-weight: a fluid half as dense as the gel (seed 2) within 10%; one 5%
    as dense (seed 1) leaves a net weight (ρ_gel − ρ_f) g within 2% (ρ_f itself is then
    a small difference of two weights: 10% of it is 0.5% of the weight, under the fitted
    model's own error)."""
    case, f, r0 = fitted("buoyant_gravity", 2)
    assert r0 > 3 * case.noise
    assert _close(f.values["fluid_density"], case.params["fluid_density"], 0.1)
    assert f.rms < 1.2 * case.noise
    case, f, r0 = fitted("buoyant_gravity", 1)
    rho = 1.1e-9
    assert _close(rho - f.values["fluid_density"], rho - case.params["fluid_density"], 0.02)
    assert f.rms < 1.2 * case.noise


def test_rigid_plane_recovers_a_soft_floor(fitted):
    """A floor 4.1 mm below, a foundation of 0.028 N/mm³ (in the truth the foundation's
    pressure integrated along the polyline through the slab's boundary nodes, 3× finer;
    here along the quad9 edges, cut where they cross the floor): the offset within 0.5%,
    the modulus within 10% (its standard error here is ~40%: the tip corner's wedge is
    what the floor's modulus shows in, over a few frames)."""
    case, f, r0 = fitted("compliant_floor", 1)
    assert r0 > 10 * case.noise
    assert _close(f.values["offset"], case.params["offset"], 0.005)
    assert _close(f.values["stiffness"], case.params["stiffness"], 0.10)
    assert f.rms < 1.2 * case.noise
