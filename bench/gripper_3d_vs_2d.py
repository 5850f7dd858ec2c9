"""The gripper finger in 3D against its 2D models (issue 7, task 2).

The finger of the paper's Figs. 4–5: five gradient-swelling EAP layers through its
10 mm thickness, 5 mm wide, clamped at the left end (studies/gripper3d_materials.toml
states every assumption: c_g = 0.071, E = 73.85 kPa measured, ν = 0.45 assumed). The
metric is the displacement of the lower-right corner (``right_bottom``: in 3D the lower
right edge, its mean, i.e. the mid-width point), at the Step 2 length 25 mm and at the
designed length 33.3 mm.

Models: 3D hex27 (studies/gripper3d_model.toml, on two meshes to show it converged), and
2D quad9 in plane stress, plane strain with the swelling also along z held back
(``stimulus_zz``, the physical reading of an isotropic gel in an infinitely wide finger)
and plane strain with the swelling on xx and yy only (the paper's 2D convention).

Why they differ (measured, last run: 25 mm → 3D 9.77 mm; plane stress 9.53, −2.4%;
plane strain with zz swelling 12.38, +27%; plane strain xx/yy only 9.60, −1.7%; the same
pattern at 33.3 mm: 16.67 / 16.37 / 21.03 / 16.46 mm): all five layers have the same E and
ν, so the in-plane modulus, E (plane stress) or E/(1 − ν²) (plane strain), scales every
layer alike and cancels out of a load-free eigenstrain problem — plane stress and plane
strain without z-swelling differ only through the Poisson coupling of the yy swelling
(0.7%). What matters is the swelling across the width. Plane stress lets every layer
take it freely (σ_zz = 0: a vanishingly thin finger); plane strain with the isotropic
swelling on zz forbids it (ε_zz = 0: an infinitely wide finger), and the held-back
z-swelling, largest in the cathode layers, pushes them apart in-plane through ν = 0.45:
+27%. The real finger, 5 mm wide for 10 mm thick, is neither: its side faces are free,
but the layers, bonded, swell differently across the width as well, so the finger also
curls across its width (anticlastically) and the layers partly hold one another back in
z — a small part of the plane-strain effect, +2.4% over plane stress. For this finger
plane stress is the better 2D idealisation (the 2D gripper model of
studies/gripper_model.toml uses it); calibrating c_g in 2D plane stress against the
measured 9.549 mm absorbs the 2.4%.

Run: ``.venv/bin/python bench/gripper_3d_vs_2d.py`` (about a minute on two free cores).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
STUDIES = ROOT / "studies"
LENGTHS = (25.0, 33.3)


def _run(file: str, values: dict):
    from fourdp.design import paths
    from fourdp.modelfile import build_model, read_model_data
    from fourdp.plugins import plugin_manager
    path = STUDIES / file
    spec = build_model(paths.with_values(read_model_data(path), values, numbers_only=False),
                       path)
    t0 = time.perf_counter()
    result = spec.model.simulate(spec.times, spec.options)
    wall = time.perf_counter() - t0
    metric = plugin_manager().metrics.get("displacement")()
    d = float(metric.final(result.positions, spec.model))
    X = spec.model.mesh.X
    corner = spec.model.mesh.node_set("right_bottom")
    u = (result.final[corner] - X[corner]).mean(axis=0)
    return dict(d=d, ux=float(u[0]), uy=float(u[1]), unknowns=result.stats["unknowns"],
                wall=wall, solver=result.stats["linear_solver"])


def models(length: float):
    nx3 = {25.0: (25, 33), 33.3: (33, 45)}[length]
    nx2 = {25.0: 49, 33.3: 65}[length]
    return [
        ("3D hex27 (coarse)", "gripper3d_model.toml",
         {"geometry.length": length, "mesh.nodes": [nx3[0], 21, 9]}),
        ("3D hex27 (fine)", "gripper3d_model.toml",
         {"geometry.length": length, "mesh.nodes": [nx3[1], 25, 11]}),
        ("2D plane stress", "gripper3d_plane_stress.toml",
         {"geometry.length": length, "mesh.nodes": [nx2, 41]}),
        ("2D plane strain, zz swelling", "gripper3d_plane_strain.toml",
         {"geometry.length": length, "mesh.nodes": [nx2, 41]}),
        ("2D plane strain, xx yy only", "gripper3d_plane_strain.toml",
         {"geometry.length": length, "mesh.nodes": [nx2, 41], "model.stimulus_zz": False}),
    ]


def main() -> None:
    print("Gripper finger, lower-right corner displacement after 90 s (c_g = 0.071)")
    print(f"  {'length':>6s}  {'model':30s} {'|d| mm':>8s} {'u_x mm':>8s} {'u_y mm':>8s} "
          f"{'vs 3D':>7s} {'unknowns':>8s} {'wall s':>7s}")
    for length in LENGTHS:
        rows = [(label, _run(file, values)) for label, file, values in models(length)]
        ref = rows[1][1]["d"]
        for label, r in rows:
            print(f"  {length:6.1f}  {label:30s} {r['d']:8.3f} {r['ux']:8.3f} {r['uy']:8.3f} "
                  f"{100 * (r['d'] / ref - 1):+6.1f}% {r['unknowns']:8d} {r['wall']:7.1f}")
        coarse, fine = rows[0][1]["d"], rows[1][1]["d"]
        print(f"  {'':6s}  3D mesh change coarse → fine: {100 * (coarse / fine - 1):+.2f}%")
    print("  Paper: 9.549 mm measured at 25 mm (Step 2 calibrates c_g on it); 16 mm designed "
          "at 33.3 mm; six printed fingers: 14.86 ± 0.57 mm.")


if __name__ == "__main__":
    main()
