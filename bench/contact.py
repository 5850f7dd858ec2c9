"""Contact benchmark: prints the figures of the README's contact section, never passes or
fails on time.

1. Self-contact of the Fig. 2(b) strip (studies/fig2b_contact.toml) at the calibrated
   73.81 mm and at 80 mm (curls past a full ring), and Table 1's h = 1 mm bilayer made
   80 mm long on its fixed block: interpenetration without and with contact, contact
   force, steps, Newton iterations, wall time.
2. Two gripper fingers on a cylinder (studies/gripper_cylinder.toml): force per finger,
   on the object, contact arcs, penetration, clamp reactions against contact forces.
3. The self-contact search and penalty: time per evaluation at 31 × 9 and 121 × 25.
5. 3D self-contact: the 80 mm Fig. 2(b) strip in hex27 (u_z = 0; tests/test_self_contact_3d.py)
   at 21 × 5 × 3 (median of 3) and 31 × 9 × 3 (once) — wall time, steps, Newton
   iterations, the deepest penetration of a z layer — and its 2D plane-strain twin.
6. Free body: the 5 g object let go in the grasp (studies/gripper_hold_model.toml,
   41 × 21) — wall time, steps, where it hangs.
7. Friction on self-contact: a block dragged 0.5 mm over another of the same mesh
   (tests/test_friction.py::stacked_blocks), quad4 and hex8 — wall time (median of 3),
   steps, jumps accepted, the friction force against μN.
4. Friction: the gripper grasp (studies/gripper_grasp_model.toml, 21 × 11 and 41 × 21 per
   finger) with μ = 0.5 against μ = 0 — wall time (median of 3), steps, Newton
   iterations and the holding force (the obstacle's peak force against the pull).

Run: ``.venv/bin/python bench/contact.py``.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

import fourdp
from fourdp.fe.contact import interpenetration
from fourdp.modelfile import build_model, load_model, read_model_data

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(ROOT / "tests"))               # the tests' model builders
from _common import median_time  # noqa: E402

STUDIES = ROOT / "studies"
PLUGINS = fourdp.plugin_manager()


def _run(source: Path, length: float, contact: bool, gel: float | None = None):
    data = read_model_data(source)
    data["geometry"]["length"] = length
    if gel is not None:
        data["geometry"]["layers"][1]["thickness"] = gel
    terms = [t for t in data.get("terms", []) if t["kind"] != "self_contact"]
    data["terms"] = terms + ([{"kind": "self_contact", "stiffness": 10.0}] if contact else [])
    spec = build_model(data, source, PLUGINS)
    result = spec.model.simulate(spec.times, spec.options)
    return spec, result


def self_contact_cases() -> None:
    print("self-contact: interpenetration (mm) without / with contact")
    for label, source, length, gel in (
            ("Fig. 2(b) ring, 73.81 mm", STUDIES / "fig2b_contact.toml", 73.81, None),
            ("Fig. 2(b) strip, 80 mm", STUDIES / "fig2b_contact.toml", 80.0, None),
            ("Table 1 h = 1 mm, 80 mm, on its block", STUDIES / "table1_model.toml", 80.0, 1.0)):
        rows = []
        for contact in (False, True):
            spec, res = _run(source, length, contact, gel)
            depth = interpenetration(spec.model.mesh, res.positions[-1], 6.0)
            s = res.stats
            rows.append((depth, s["steps"], s["newton_iterations"], s["rejected_newton"],
                         s["wall_time_s"], spec, res))
        spec, res = rows[1][5], rows[1][6]
        c = spec.model.terms[-1].contact(res.displacements[-1].ravel())
        print(f"  {label}: {rows[0][0]:.3g} / {rows[1][0]:.3g}; contact force "
              f"{c['force']:.3g} N ({c['nodes'].size} nodes); steps {rows[0][1]} / "
              f"{rows[1][1]}, Newton {rows[0][2]} / {rows[1][2]} (rejected {rows[1][3]}), "
              f"wall {rows[0][4]:.2f} / {rows[1][4]:.2f} s")


def gripper() -> None:
    spec = load_model(STUDIES / "gripper_cylinder.toml", PLUGINS)
    res = spec.model.simulate(spec.times, spec.options)
    u = res.displacements[-1].ravel()
    cyl = next(t for t in spec.model.terms if t.kind == "rigid_circle")
    c = cyl.contact(u)
    reactions = res.reactions.reshape(-1, 2)
    print("two fingers on a cylinder (plane stress, 5 mm wide):")
    for region in c["regions"]:
        b = region["body"]
        clamp = reactions[spec.model.mesh.node_set(f"body_{b}")].sum(axis=0)
        f = region["force"]
        print(f"  finger {b}: force ({f[0]:.4g}, {f[1]:.4g}) N, |F| = {np.linalg.norm(f):.4g} N; "
              f"arc {region['arc']:.3g} mm at {region['start']:.1f}°–{region['end']:.1f}°; "
              f"clamp reaction − contact force {np.abs(clamp - f).max():.2g} N")
    print(f"  on the object: ({-c['force'][0]:.4g}, {-c['force'][1]:.2g}) N; deepest "
          f"penetration {-c['gaps'].min():.3g} mm; steps {res.stats['steps']}, Newton "
          f"{res.stats['newton_iterations']}, wall {res.stats['wall_time_s']:.2f} s")


def kernel_time() -> None:
    print("self-contact search + penalty, per evaluation:")
    for nodes in ([31, 9], [121, 25]):
        data = read_model_data(STUDIES / "fig2b_contact.toml")
        data["geometry"]["length"] = 80.0
        data["mesh"]["nodes"] = nodes
        spec = build_model(data, STUDIES / "fig2b_contact.toml", PLUGINS)
        term = spec.model.terms[-1]
        X = spec.model.mesh.X
        R0 = 80.0 / (2 * np.pi * 1.1)                  # an analytic over-curl, penetrating
        theta = X[:, 0] / R0
        r = R0 + X[:, 1] - 3.6 * X[:, 0] / 80.0
        u = (np.column_stack([-r * np.sin(theta), -r * np.cos(theta)]) - X).ravel()
        term.evaluate(u, 0.0)
        t, _, _ = median_time(lambda: [term.evaluate(u, 0.0) for _ in range(100)], repeats=5)
        pairs = int((term.pairs(u)[0] >= 0).sum())
        print(f"  {nodes[0]} × {nodes[1]}: {term.nodes.size} boundary nodes, {pairs} pairs, "
              f"{t * 10:.3f} ms")


def grasp() -> None:
    print("gripper grasp, pulled out along the fingers (medians of 3):")
    source = STUDIES / "gripper_grasp_model.toml"
    metric = PLUGINS.metrics.get("obstacle_force")()
    for nodes in ([21, 11], [41, 21]):
        for mu in (0.5, 0.0):
            data = read_model_data(source)
            data["mesh"]["nodes"] = nodes
            data["terms"][0]["friction"] = mu
            spec = build_model(data, source, PLUGINS)
            t, _, r = median_time(lambda: spec.model.simulate(spec.times, spec.options),
                                  repeats=3)
            force = metric.final(r.positions, spec.model)
            print(f"  {nodes[0]} × {nodes[1]}, μ = {mu:.1f}: {t:6.2f} s, "
                  f"{int(r.stats['steps'])} steps, {int(r.stats['newton_iterations'])} Newton, "
                  f"holding force {force:.4f} N")


def self_contact_3d() -> None:
    from test_self_contact_3d import fig2b_80mm, slices
    print("3D self-contact, the 80 mm strip (hex27, u_z = 0) against 2D plane strain:")
    for nodes, repeats in (((21, 5), 3), ((31, 9), 1)):
        t2, _, (mesh2, x2, _, r2) = median_time(lambda: fig2b_80mm(2, True, nodes), repeats)
        t3, _, (mesh3, x3, _, r3) = median_time(lambda: fig2b_80mm(3, True, nodes), repeats)
        depth = max(interpenetration(mesh2, y, 6.0) for y in slices(mesh3, x3, mesh2))
        print(f"  {nodes[0]} × {nodes[1]} (× 3): 3D {t3:6.2f} s, {int(r3.stats['steps'])} steps, "
              f"{int(r3.stats['newton_iterations'])} Newton, deepest {depth:.1e} mm; "
              f"2D {t2:5.2f} s, {int(r2.stats['steps'])} steps")


def free_body() -> None:
    spec = load_model(STUDIES / "gripper_hold_model.toml", PLUGINS)
    t, _, r = median_time(lambda: spec.model.simulate(spec.times, spec.options), repeats=1)
    last = spec.model.terms[0].history[-1]
    print(f"free 5 g object in the grasp (41 × 21): {t:.1f} s, {int(r.stats['steps'])} steps, "
          f"hangs {last['offset'][0]:.3f} mm down, carried {last['force'][0]:.5f} N")


def self_contact_friction() -> None:
    from test_friction import MU, stacked_blocks
    print("friction on self-contact, a block dragged 0.5 mm over another (medians of 3):")
    for dim in (2, 3):
        def run():
            model, _, term, _ = stacked_blocks(0.01, 0.5, dim)
            return model.simulate(np.linspace(0.0, 1.0, 11)), term
        t, _, (r, term) = median_time(run, repeats=3)
        last = term.history[-1]
        print(f"  {dim}D: {t:5.2f} s, {int(r.stats['steps'])} steps, {int(r.stats['jumps'])} "
              f"jumps, friction {last['friction_force']:.5f} N = "
              f"{last['friction_force'] / (MU * last['normal_force']):.9f} μN")


if __name__ == "__main__":
    self_contact_cases()
    gripper()
    kernel_time()
    grasp()
    self_contact_3d()
    free_body()
    self_contact_friction()
