"""studies/diagnose_demo: its recording is what its script writes, and a reduced
diagnosis (two candidates, no mesh checks) finds the concealed compliant clamp."""

from __future__ import annotations

import importlib.util

import numpy as np

import fourdp
from fourdp.diagnose import diagnose, read_recording

from .cases import ROOT

DEMO = ROOT / "studies" / "diagnose_demo"


def test_demo_recording_is_reproduced_by_its_script(tmp_path):
    """make_recording.py (true clamp 2 N/mm, 61 × 17 nodes, seed 6) writes the committed
    recording.csv again, value for value."""
    spec = importlib.util.spec_from_file_location("make_recording", DEMO / "make_recording.py")
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    new, old = read_recording(script.make(tmp_path)), read_recording(DEMO / "recording.csv")
    assert np.allclose(new.positions, old.positions, rtol=0, atol=1e-9)
    assert new.markers == old.markers and np.array_equal(new.times, old.times)


def test_demo_finds_the_compliant_clamp():
    """Against a decoy (gravity), clamp compliance explains the demo recording: RMS from
    over a millimetre down to the 0.04 mm noise (reduced run: 31 × 9 fit only)."""
    d = diagnose(DEMO / "model.toml", DEMO / "recording.csv", fourdp.plugin_manager(),
                 candidates=["clamp_compliance", "gravity"], refine=False, combine=False,
                 budget=10)
    assert d.best is not None and d.best.name == "clamp_compliance" and d.best.explains
    assert d.rms_before > 1.0 and d.rms_after < 1.5 * 0.04
