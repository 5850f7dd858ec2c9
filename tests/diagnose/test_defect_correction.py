"""Solution verification's defect correction (the diagnosis default), against a much
finer mesh: a model changed by a candidate's physics and simulated on the coarse nominal
mesh, corrected by that mesh's own error (converged nominal − nominal on the same mesh),
lands close to the same changed model on the fine mesh — also on a mesh that the
discretisation check never ran (a candidate that refines through the thickness), whose
correction is made when first needed; and where an effect changes the mesh the model
needs (a floor holding the tip), the explanation's own mesh check corrects what the
nominal's correction gets wrong."""

from __future__ import annotations

import copy

import numpy as np
import pytest

import fourdp
from fourdp.diagnose import ModelContext, Simulator, strip_markers, synthesize
from fourdp.diagnose.fitting import fit, nominal_fit
from fourdp.diagnose.diagnosis import active_materials
from fourdp.diagnose.ranking import discretisation_check, mesh_check, refined
from fourdp.diagnose.residuals import Observations, estimate_noise, residual_field, rms
from fourdp.modelfile import build_model, read_model_data

from .cases import MODEL, ROOT

TIMES = np.array([0.0, 1.0, 2.0, 4.0, 8.0, 20.0])


def _stiffer_gel(data, factor=1.4):
    out = copy.deepcopy(data)
    out["materials"]["gel"]["E"] = out["materials"]["gel"]["E"] * factor
    return out


@pytest.fixture(scope="module")
def setup():
    plugins = fourdp.plugin_manager()
    data = read_model_data(MODEL)
    rec = synthesize(data, MODEL, plugins, strip_markers(30.0, 4.0, 8, start=0.3), TIMES)
    return plugins, data, rec


def test_corrected_coarse_simulations_approach_the_fine_mesh(setup):
    """Reference: the nominal model on 81 × 33 nodes (8× finer each way). The changed
    model (gel E × 1.4) on 11 × 5, corrected, must be at least 5× closer to the changed
    model on 81 × 33 than uncorrected, on the nominal mesh and on 11 × 9 (a mesh only a
    candidate uses)."""
    plugins, data, rec = setup
    sim = Simulator(rec, MODEL, plugins)
    fine = refined(data, 8)
    reference = sim.run(fine).markers
    truth = sim.run(_stiffer_gel(fine)).markers
    raw = {}
    for nodes in ([11, 5], [11, 9]):
        coarse = copy.deepcopy(data)
        coarse["mesh"]["nodes"] = nodes
        raw[tuple(nodes)] = sim.run(_stiffer_gel(coarse)).markers
    sim.correct_towards(reference, data)
    for nodes, uncorrected in raw.items():
        coarse = copy.deepcopy(data)
        coarse["mesh"]["nodes"] = list(nodes)
        corrected = sim.run(_stiffer_gel(coarse)).markers
        before, after = rms(uncorrected - truth), rms(corrected - truth)
        assert before > 0.05, (nodes, before)             # the coarse mesh's error is real
        assert after < before / 5, (nodes, before, after)


def test_the_explanation_is_verified_with_its_own_mesh_correction():
    """A floor that holds the curling tip changes the mesh the model needs: the floored
    strip's own discretisation error is a fraction of the free strip's, so a fit
    corrected by the nominal model's error over-corrects and the floor's modulus comes
    out far off. Truth: the floor (offset 4 mm, k_f 0.02 N/mm³) on the strip 6× finer
    each way (121 × 49 nodes), σ = 0.01 mm, 26 frames; the nominal 21 × 9 (its own
    error ≈ 5σ). The first fit (nominal correction) is more than 50% off in k_f (here
    −88%); the explanation's own mesh check (refined 2×, 4×, refitted with its own
    correction until the values hold) brings it within 10% (+2%), the offset within 1%
    and the RMS to 1.5σ."""
    plugins = fourdp.plugin_manager()
    source = ROOT / "studies" / "diagnose_independent" / "quick.toml"
    data = read_model_data(source)
    data["time"]["frames"] = 26
    data["mesh"]["nodes"] = [21, 9]
    spec = build_model(data, source, plugins)
    times = spec.times[1:] if spec.times[0] <= 0 else spec.times
    floor = plugins.candidates.get("rigid_plane")()
    true = {"offset": 4.0, "stiffness": 0.02}
    probe = synthesize(data, source, plugins, strip_markers(30.0, 2.0, 11), times)
    ctx0 = ModelContext(data, source, spec, plugins, active_materials(spec, times[-1]),
                        0.0, float(times[-1]), probe)
    truth_data = floor.apply(refined(data, 6), true, ctx0)
    sigma = 0.01
    rec = synthesize(truth_data, source, plugins, strip_markers(30.0, 2.0, 11), times,
                     noise=sigma, seed=5)
    ctx = ModelContext(data, source, spec, plugins, ctx0.active, 0.0, float(times[-1]), rec)
    sim = Simulator(rec, source, plugins)
    obs = Observations.of(rec)
    first = sim.run(copy.deepcopy(data))
    est = estimate_noise(rec, residual_field(rec, first.markers), sigma)
    nominal = nominal_fit(sim, ctx, obs, sigma, first)
    disc = discretisation_check(ctx, sim, rec, obs, est, nominal)
    sim.correct_towards(disc.reference, data, disc.corrections())
    f = fit(floor, ctx, sim, obs, sigma)
    check = mesh_check(f, ctx, sim, obs, est)
    k_first = f.values["stiffness"] / true["stiffness"] - 1
    k_own = check["values"]["stiffness"] / true["stiffness"] - 1
    assert abs(k_first) > 0.5
    assert abs(k_own) < 0.10 and abs(k_own) < abs(k_first) / 5
    assert abs(check["values"]["offset"] / true["offset"] - 1) < 0.01
    assert check["rms_mm"] < 1.5 * sigma
