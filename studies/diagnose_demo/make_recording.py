"""Write studies/diagnose_demo/recording.csv: the demo model's bilayer with a concealed
effect, as a point tracker would report it.

The "true" sample differs from model.toml in one way — its clamp is compliant (a spring
bed of 2 N/mm in total instead of rigid fixing) — and is simulated on a finer mesh
(61 × 17 nodes) than the model (31 × 9), so the recording also carries the nominal
mesh's own discretisation error, as a real sample would. Twelve dots on the top and
bottom faces from 20% of the length to the tip, 13 frames over 20 s, Gaussian tracking
noise σ = 0.04 mm (seed 6). Run: .venv/bin/python studies/diagnose_demo/make_recording.py
"""

from pathlib import Path

import numpy as np

import fourdp
from fourdp.diagnose import ModelContext, strip_markers, synthesize
from fourdp.diagnose.diagnosis import active_materials
from fourdp.modelfile import build_model, read_model_data

HERE = Path(__file__).resolve().parent
TRUE_STIFFNESS = 2.0          # N/mm, the whole clamp
NOISE = 0.04                  # mm
FRAMES = np.array([0.0, 0.5, 1.0, 1.5, 2.0, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0, 14.0, 20.0])

def make(out_dir: Path = HERE) -> Path:
    """Simulate the concealed "true" sample and write ``recording.csv`` to ``out_dir``."""
    plugins = fourdp.plugin_manager()
    source = HERE / "model.toml"
    data = read_model_data(source)
    data["mesh"]["nodes"] = [61, 17]          # the "true" sample: a finer mesh …
    spec = build_model(data, source, plugins)
    ctx = ModelContext(data, source, spec, plugins, active_materials(spec, 20.0), 0.0, 20.0)
    true = plugins.candidates.get("clamp_compliance")().apply(   # … and a compliant clamp
        data, {"stiffness": TRUE_STIFFNESS}, ctx)
    markers = strip_markers(34.87, 4.0, 12, start=0.2)
    rec = synthesize(true, source, plugins, markers, FRAMES, noise=NOISE, seed=6,
                     metadata={"sample": "synthetic demo: the effect is concealed, see "
                                         "make_recording.py"})
    return rec.write_csv(Path(out_dir) / "recording.csv")


if __name__ == "__main__":
    print(make())
