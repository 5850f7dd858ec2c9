"""studies/diagnose_gripper: the paper's six gripper fingers as a recording of one final
frame (issue 6 item 6). References: the six measured corner displacements (SPEC §4) and
the model's own corner displacement; what one frame can decide follows from them."""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest

import fourdp
from fourdp.diagnose import diagnose, read_recording

from .cases import ROOT

HERE = ROOT / "studies" / "diagnose_gripper"
MEASURED = np.array([14.592, 15.104, 14.180, 15.184, 15.738, 14.414])   # mm, SPEC §4


def _script():
    spec = importlib.util.spec_from_file_location("make_gripper", HERE / "make_recording.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_recording_is_the_six_measured_fingers(tmp_path):
    """make_recording.py writes the committed file again; each trial's corner moved by
    exactly the measured magnitude."""
    new, old = read_recording(_script().make(tmp_path)), read_recording(HERE / "recording.csv")
    assert np.allclose(new.positions, old.positions, rtol=0, atol=1e-9)
    assert old.n_frames == 1 and old.n_trials == 6 and old.n_markers == 1
    d = np.linalg.norm(old.positions[:, 0, 0] - old.reference[0], axis=-1)
    assert np.allclose(d, MEASURED, atol=1e-9)


@pytest.fixture(scope="module")
def gripper():
    return diagnose(HERE / "model.toml", HERE / "recording.csv", fourdp.plugin_manager(),
                    candidates=["swelling_scale", "onset_delay", "gravity"], refine=False,
                    combine=False, budget=12)


def test_one_frame_finds_the_shortfall_but_cannot_name_its_cause(gripper):
    """The fingers fall short of the model: significant against the scatter of the six
    fingers (σ per coordinate = sd(d)/√2, the displacement lying along one direction). A
    scale error in c_g (≈ mean measured / simulated) and an onset delay (a ramp 90 s long
    started d late reaches (90 − d)/90 of its strain: d ≈ 90 (1 − scale)) both explain it;
    gravity along −y cannot (it bends the finger further); the verdict says the data
    cannot tell them apart, which frame would, and what one frame cannot decide."""
    d = gripper
    assert abs(d.noise.sigma / (MEASURED.std(ddof=1) / np.sqrt(2)) - 1) < 1e-6
    assert d.noise.significant
    sim = np.linalg.norm(d.nominal.simulated.markers[0, 0] - d.recording.reference[0])
    ranked = {r.name: r for r in d.ranking}
    scale = ranked["swelling_scale"].fit.values["scale"]
    assert abs(scale / (MEASURED.mean() / sim) - 1) < 0.03
    delay = ranked["onset_delay"].fit.values["delay"]
    assert abs(delay - 90.0 * (1 - scale)) < 0.1 * 90.0 * (1 - scale)
    assert ranked["swelling_scale"].explains and ranked["onset_delay"].explains
    assert not ranked["gravity"].evidence
    assert not d.verdict.distinguishable
    assert {d.best.name, *d.verdict.rivals} >= {"swelling_scale", "onset_delay"}
    assert "tracked around t =" in d.verdict.suggestion
    limits = " ".join(d.verdict.limits)
    assert "One frame" in limits and "sample-to-sample" in limits
