"""The concealed-effect recordings of the diagnosis proofs, built from "true" models.

Each case takes the nominal model (tests/data/diagnose_bilayer.toml: a coarse clamped
bilayer, the set-up of studies/fig2c_forward.toml), switches on an effect the nominal
model lacks (through the candidate plugins themselves, at stated true values), simulates
it and samples a dozen markers with seeded Gaussian tracking noise
(:class:`fourdp.diagnose.synthetic.ConcealedCase`, shared with bench/diagnose.py).
``python tests/diagnose/cases.py`` writes them to tests/data/recordings/ (the CLI test and
anyone curious read those files; the proofs rebuild them in memory, same seeds, same
numbers).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

import fourdp
from fourdp.diagnose.synthetic import ConcealedCase, concealed_recording

ROOT = Path(__file__).resolve().parents[2]
MODEL = ROOT / "tests" / "data" / "diagnose_bilayer.toml"
RECORDINGS = ROOT / "tests" / "data" / "recordings"
NOISE = 0.03                                   # mm, σ of the tracker per coordinate
FRAMES = (0.0, 1.0, 2.0, 3.0, 4.0, 6.0, 9.0, 14.0, 20.0)   # s

# the clamps: a bed of springs of K, exactly the spring-bed candidate these proofs were
# first made with — a grip of K, the jaw's translational stiffness K and its rotational
# stiffness K · mean |r|² about the clamped face's centroid (18 mm² on the 30 mm strip's
# 12 mm clamp, 40.5 mm² on the 45 mm strip's 18 mm one, 11 × 5 nodes). Without a load on
# the part only the grip shows.
CASES = {c.name: c for c in (
    ConcealedCase("compliance", (("clamp_compliance", {"stiffness": 1.0, "rotational": 18.0,
                                                        "grip": 1.0}),)),
    ConcealedCase("delay", (("onset_delay", {"delay": 0.8}),)),
    ConcealedCase("control"),
    ConcealedCase("fine_mesh", nodes=(61, 25)),
    ConcealedCase("gravity_compliance", (("gravity", {"fluid_density": 0.0}),
                                         ("clamp_compliance", {"stiffness": 3.0,
                                                               "rotational": 121.5,
                                                               "grip": 3.0})),
                  length=45.0),
    ConcealedCase("final_shape", (("swelling_scale", {"scale": 1.1}),), frames=(20.0,),
                  markers=2, start=0.9, faces="top"),
)}


def model_file(tmp_dir: Path | None, length: float | None) -> Path:
    """The nominal model file, with another strip length written to ``tmp_dir``."""
    if length is None:
        return MODEL
    path = Path(tmp_dir) / f"diagnose_bilayer_L{length:g}.toml"
    path.write_text(MODEL.read_text().replace("length = 30.0", f"length = {length:g}"))
    return path


def recording(name: str, plugins=None, tmp_dir: Path | None = None, seed: int = 3):
    """(model file, recording, true values) of case ``name``."""
    plugins = plugins or fourdp.plugin_manager()
    case = CASES[name]
    source = model_file(tmp_dir or RECORDINGS, case.length)
    rec = concealed_recording(case, source, plugins, noise=NOISE, seed=seed,
                              frames=np.array(FRAMES))
    return source, rec, case.truth


if __name__ == "__main__":
    RECORDINGS.mkdir(parents=True, exist_ok=True)
    plugins = fourdp.plugin_manager()
    for case in ("compliance",):
        src, rec, truth = recording(case, plugins)
        path = rec.write_csv(RECORDINGS / f"{case}.csv")
        print(f"{path}: {rec.n_frames} frames × {rec.n_markers} markers, truth {truth}")
