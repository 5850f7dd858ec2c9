"""Write studies/diagnose_gripper/recording.csv: the paper's six gripper fingers as a
recording of final states only (SPEC §4, issue 6 item 6).

The paper measured one number per finger — the displacement of the lower-right corner
after 20 V for 90 s: 14.592, 15.104, 14.180, 15.184, 15.738, 14.414 mm (designed: 16) —
not the corner's x and y. A recording needs positions, so each finger is written as the
corner (X, Y) = (33.3, 0) mm moved by its measured magnitude along the direction in
which model.toml moves it (an assumption stated in the file; the direction of a
bending finger's corner barely depends on how far it bends). Six trials of one frame at
t = 90 s, one marker. Run: .venv/bin/python studies/diagnose_gripper/make_recording.py
"""

from pathlib import Path

import numpy as np

import fourdp
from fourdp.diagnose import Recording
from fourdp.diagnose.markers import map_markers
from fourdp.modelfile import build_model, read_model_data

HERE = Path(__file__).resolve().parent
MEASURED = [14.592, 15.104, 14.180, 15.184, 15.738, 14.414]     # mm, paper (SPEC §4)
T_END = 90.0                                                     # s


def make(out_dir: Path = HERE) -> Path:
    """Write ``recording.csv`` (six trials × one frame × the lower-right corner)."""
    source = HERE / "model.toml"
    spec = build_model(read_model_data(source), source, fourdp.plugin_manager())
    model = spec.model
    corner = np.array([[float(model.mesh.X[:, 0].max()), 0.0]])
    result = model.simulate(np.array([0.0, T_END]), spec.options)
    moved = map_markers(model.mesh, corner).positions(result.positions[-1])[0] - corner[0]
    direction = moved / np.linalg.norm(moved)
    positions = np.array([[corner[0] + d * direction] for d in MEASURED])[:, :, None, :]
    rec = Recording(np.array([T_END]), ["lower_right"], corner, positions,
                    [f"finger{i + 1}" for i in range(len(MEASURED))],
                    {"source": "paper, gripper test: six fingers of l = 33.3 mm, corner "
                               "displacement magnitudes " + ", ".join(f"{d:g}" for d in MEASURED)
                               + " mm",
                     "assumed": f"direction of the corner's motion from model.toml "
                                f"({direction[0]:.4f}, {direction[1]:.4f}); only the "
                                f"magnitudes were measured"})
    return rec.write_csv(Path(out_dir) / "recording.csv")


if __name__ == "__main__":
    print(make())
