"""The proof (issue 6): recordings with a concealed effect, diagnosed blind.

Each recording comes from a "true" model with an effect the nominal model lacks
(tests/diagnose/cases.py: the nominal clamped bilayer plus the effect, 12 markers,
σ = 0.03 mm seeded noise). The reference for every assertion is the effect put in and
its true parameter values; the noise level is the one added. Run with ``-s`` to see the
numbers (rankings, recovered parameters, residuals, timings).
"""

from __future__ import annotations

import pytest

import fourdp
from fourdp.diagnose import diagnose
from fourdp.diagnose.ranking import EVIDENCE
from fourdp.diagnose.residuals import ALPHA

from . import cases

NOISE = cases.NOISE


@pytest.fixture(scope="module")
def plugins():
    return fourdp.plugin_manager()


@pytest.fixture(scope="module")
def run(plugins, tmp_path_factory):
    done = {}

    def get(name, **options):
        if name not in done:
            source, rec, truth = cases.recording(name, plugins, tmp_path_factory.mktemp(name))
            # these truths are made on the nominal mesh itself (the machinery's proofs;
            # the independent-truth tests prove the real-part default): correcting them
            # towards a converged mesh would add the error it removes from a real part
            options.setdefault("mesh_correction", cases.CASES[name].nodes is not None)
            d = diagnose(source, rec, plugins, **options)
            _print(name, d, truth)
            done[name] = (d, truth)
        return done[name]
    return get


def _print(name, d, truth):
    print(f"\n[{name}] truth {truth}; {d.verdict.kind}, distinguishable {d.verdict.distinguishable}; "
          f"RMS {d.rms_before:.4f} → {d.rms_after:.4f} mm, noise {d.noise.sigma:.4f} mm; "
          f"{d.simulations} simulations, {d.wall_time:.1f} s")
    for r in d.ranking[:5]:
        vals = ", ".join(f"{k} = {v:.4g} ± {r.fit.errors[k]:.2g}" for k, v in r.fit.values.items())
        h = r.fit.heldout or {}
        print(f"   {r.name:38s} ΔBIC {r.delta_bic:9.1f}  RMS {r.fit.rms:.4f}  held-out "
              f"{h.get('rms_mm', float('nan')):.4f}  {vals}")
    if d.mesh:
        print(f"   mesh check on {d.mesh['nodes']}: {d.mesh['values']} "
              f"(converged: {d.mesh['converged']})")


def test_compliant_clamp_is_located_named_fitted_and_explains(run):
    """(1) A clamp of 1 N/mm concealed in a clamped bilayer: the mismatch is located at
    the free end and grows away from the constraint, normal to the strip, far beyond the
    noise, and absent before the stimulus; clamp compliance ranks first by BIC, passes
    the held-out check, recovers K within 5% (and 3σ), and brings the RMS to the noise."""
    d, truth = run("compliance")
    loc = d.location
    regions = {g.name: g for g in loc.regions}
    assert regions["tip"].ratio > 2 * regions["near the constraint"].ratio
    assert regions["tip"].p < 1e-30 and regions["tip"].ratio > 10
    assert loc.trend.startswith("grows with distance from the constraint")
    dirs = {g.name: g for g in loc.directions}
    assert dirs["normal to the strip"].chi2 > 3 * dirs["along the strip"].chi2
    windows = {g.name.split(" (")[0]: g for g in loc.windows}
    assert not windows["before the stimulus"].significant
    assert windows["steady state"].significant and windows["transient"].significant

    top = d.ranking[0]
    assert top.name == "clamp_compliance" and d.best is top
    assert top.fit.heldout["passes"] and top.explains
    assert top.delta_bic > EVIDENCE and top.fit.bic < d.ranking[1].fit.bic - EVIDENCE
    # K: the bed's stiffness, the clamp's grip (without a load on the part the jaw's
    # translational and rotational stiffness do not show)
    k, dk = top.fit.values["grip"], top.fit.errors["grip"]
    assert abs(k - truth["clamp_compliance.grip"]) < 0.05 and abs(k - 1.0) < 3 * dk + 1e-3
    assert d.rms_before > 10 * NOISE
    assert d.rms_after < 1.5 * d.noise.sigma and abs(d.noise.sigma / NOISE - 1) < 0.2
    assert d.verdict.kind == "physics" and d.verdict.distinguishable


def test_delayed_onset_is_a_transient_only_mismatch(run):
    """(2) A stimulus that starts 0.8 s late: the residual is significant in the
    transient and at the noise level before the stimulus and in the steady state; the
    onset delay is named and recovered within 5%, with the RMS back at the noise."""
    d, truth = run("delay")
    windows = {g.name.split(" (")[0]: g for g in d.location.windows}
    assert windows["transient"].significant and windows["transient"].ratio > 5
    assert windows["steady state"].p >= ALPHA and windows["before the stimulus"].p >= ALPHA
    assert d.best is not None and d.best.name == "onset_delay" and d.best.explains
    delay = d.best.fit.values["delay"]
    assert abs(delay - truth["onset_delay.delay"]) < 0.05 * 0.8
    assert d.rms_after < 1.5 * d.noise.sigma
    assert d.verdict.kind == "physics"


def test_nothing_concealed_means_nothing_significant(run):
    """(3) The nominal model plus noise: no significant lack of fit, no candidate accepted
    (none lowers BIC by the evidence threshold), and the verdict says so."""
    d, _ = run("control")
    assert not d.noise.significant
    assert abs(d.noise.sigma / NOISE - 1) < 0.2
    assert d.best is None and not any(r.accepted for r in d.ranking)
    assert all(r.delta_bic < EVIDENCE for r in d.ranking) and len(d.ranking) >= 10
    assert d.verdict.kind == "nothing_significant"
    assert d.verdict.text.startswith("Nothing significant")


def test_a_finer_mesh_behind_the_data_is_reported_as_discretisation(run):
    """(4) Data from a 61 × 25 mesh, nominal model on 11 × 5: the residual is significant
    but shrinks with every refinement (21 × 9, 41 × 17) down to the noise — reported as
    discretisation error, and no missing physics is claimed."""
    d, _ = run("fine_mesh")
    c = d.discretisation
    assert d.noise.significant
    rms = [lv.rms for lv in c.levels]
    assert len(rms) == 3 and rms[0] > rms[1] > rms[2]
    assert c.levels[0].p_lack_of_fit < ALPHA and c.levels[-1].p_lack_of_fit >= ALPHA
    assert c.kind == "dominant" and d.verdict.kind == "discretisation"
    assert d.best is None and "not missing physics" in d.verdict.text


def test_two_effects_at_once_need_the_combination(run):
    """(5) Gravity (9810 mm/s², in air: fluid density 0) and a 3 N/mm clamp together on
    a 45 mm strip: neither candidate alone explains the data; their combination does,
    beats each alone by the evidence threshold and recovers the net weight and the
    clamp's stiffness within 10% (a fluid density under 10% of the lightest material's:
    every material's net weight (ρ − ρ_f) g within 10%)."""
    d, truth = run("gravity_compliance",
                   candidates=["gravity", "clamp_compliance", "stiffness_scale",
                               "swelling_scale", "onset_delay"])
    assert d.best is not None and set(d.best.name.split(" + ")) == {"gravity", "clamp_compliance"}
    singles = {r.name: r for r in d.ranking if " + " not in r.name}
    for name in ("gravity", "clamp_compliance"):
        assert not singles[name].explains
        assert d.best.fit.bic < singles[name].fit.bic - EVIDENCE
    v = d.best.fit.values
    assert truth["gravity.fluid_density"] == 0.0
    assert v["gravity.fluid_density"] < 0.1 * 1.1e-9
    # the clamp's K: the bed's stiffness, its grip (the 2 mN weight moves a 3 N/mm jaw by
    # 0.7 µm: its translational stiffness does not show)
    assert abs(v["clamp_compliance.grip"] / truth["clamp_compliance.grip"] - 1) < 0.1
    assert d.best.explains and d.rms_after < 1.5 * d.noise.sigma
    windows = {g.name.split(" (")[0]: g for g in d.location.windows}
    assert windows["before the stimulus"].significant          # the strip sags before


def test_final_shape_only_cannot_tell_swelling_from_stiffness(run):
    """(6) Final shape only (one frame, two markers near the tip, σ given), the swelling
    strain 10% higher than calibrated: a scale error in u∞ and one in E both explain the
    data (their BICs differ by less than 6 for each of eight seeds tried; with four
    markers they mostly differ by more); the verdict says the data cannot tell them
    apart and what would."""
    d, truth = run("final_shape", noise=NOISE)
    assert d.best is not None and d.best.explains
    explained = {d.best.name} | set(d.verdict.rivals)
    assert {"swelling_scale", "stiffness_scale"} <= explained
    assert not d.verdict.distinguishable
    assert "cannot tell it apart" in d.verdict.text and d.verdict.suggestion
    scale = next(r for r in d.ranking if r.name == "swelling_scale").fit.values["scale"]
    assert abs(scale / truth["swelling_scale.scale"] - 1) < 0.03
