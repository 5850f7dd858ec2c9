"""The concealed-effect recordings of the diagnosis proofs, built from "true" models.

Each case takes the nominal model (tests/data/diagnose_bilayer.toml: a coarse clamped
bilayer, the set-up of studies/fig2c_forward.toml), switches on an effect the nominal
model lacks (through the candidate plugins themselves, at stated true values), simulates
it and samples a dozen markers with seeded Gaussian tracking noise. ``python
tests/diagnose/cases.py`` writes them to tests/data/recordings/ (the CLI test and anyone
curious read those files; the proofs rebuild them in memory, same seeds, same numbers).
"""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np

import fourdp
from fourdp.diagnose import ModelContext, strip_markers, synthesize
from fourdp.diagnose.diagnosis import active_materials
from fourdp.modelfile import build_model, read_model_data

ROOT = Path(__file__).resolve().parents[2]
MODEL = ROOT / "tests" / "data" / "diagnose_bilayer.toml"
RECORDINGS = ROOT / "tests" / "data" / "recordings"
NOISE = 0.03                                   # mm, σ of the tracker per coordinate
FRAMES = np.array([0.0, 1.0, 2.0, 3.0, 4.0, 6.0, 9.0, 14.0, 20.0])   # s

# name: (effects [(candidate, true values)], options)
CASES = {
    "compliance": ([("clamp_compliance", {"stiffness": 1.0})], {}),
    "delay": ([("onset_delay", {"delay": 0.8})], {}),
    "control": ([], {}),
    "fine_mesh": ([], {"nodes": [61, 25]}),
    "gravity_compliance": ([("gravity", {"g": 9810.0}), ("clamp_compliance", {"stiffness": 3.0})],
                           {"length": 45.0}),
    "final_shape": ([("swelling_scale", {"scale": 1.1})],
                    {"frames": np.array([20.0]), "markers": 2, "start": 0.9, "faces": "top"}),
}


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
    effects, opt = CASES[name]
    source = model_file(tmp_dir or RECORDINGS, opt.get("length"))
    data = read_model_data(source)
    spec = build_model(data, source, plugins)
    frames = opt.get("frames", FRAMES)
    ctx = ModelContext(data, source, spec, plugins, active_materials(spec, frames[-1]),
                       float(frames[0]), float(frames[-1]))
    true = copy.deepcopy(data)
    for cand, values in effects:
        true = plugins.candidates.get(cand)().apply(true, values, ctx)
    if "nodes" in opt:
        true["mesh"]["nodes"] = opt["nodes"]
    length = data["geometry"]["length"]
    thickness = sum(layer["thickness"] for layer in data["geometry"]["layers"])
    markers = strip_markers(length, thickness, opt.get("markers", 12), start=opt.get("start", 0.2),
                            faces=opt.get("faces", "top,bottom"))
    effect_text = " + ".join(f"{c} {v}" for c, v in effects) or "none"
    rec = synthesize(true, source, plugins, markers, frames, noise=NOISE, seed=seed,
                     metadata={"concealed": effect_text})
    return source, rec, {f"{c}.{k}": v for c, vals in effects for k, v in vals.items()}


if __name__ == "__main__":
    RECORDINGS.mkdir(parents=True, exist_ok=True)
    plugins = fourdp.plugin_manager()
    for case in ("compliance",):
        src, rec, truth = recording(case, plugins)
        path = rec.write_csv(RECORDINGS / f"{case}.csv")
        print(f"{path}: {rec.n_frames} frames × {rec.n_markers} markers, truth {truth}")
