"""Draw a grasp: the fingers and the object at the end of the pull, each contact node's
force on the object (normal and friction), and the holding force along the pull.

    python docs/examples/render_grasp.py studies/gripper_grasp_model.toml out.png [L]

Runs the model (optionally with finger length L, mm), then draws (left) the deformed
fingers' elements, the cylinder where the pull left it and an arrow per contact node —
the force the node puts on the object, sticking nodes blue, slipping red — and (right)
the force the object carries against the pull over its travel, whose peak is the
holding force.
"""

from __future__ import annotations

import sys

import numpy as np

import fourdp
from fourdp.fe.contact import perimeter
from fourdp.modelfile import build_model, read_model_data
from fourdp.viz.figures import pyplot, save_figure


def render(model_file: str, png: str, length: float | None = None, nodes=None) -> dict:
    """Write the PNG; the figures drawn: the holding force (N), the arrows' sum (N), the
    nodes in contact at the end."""
    plugins = fourdp.plugin_manager()
    data = read_model_data(model_file)
    if length is not None:
        data["geometry"]["length"] = float(length)
    if nodes is not None:
        data["mesh"]["nodes"] = list(nodes)
    spec = build_model(data, model_file, plugins)
    model = spec.model
    result = model.simulate(spec.times, spec.options)
    obstacle = next(t for t in model.terms if t.kind == "rigid_circle")
    u, t_end = result.displacements[-1].ravel(), float(result.times[-1])
    on_part = -obstacle.evaluate(u, t_end)[0].reshape(-1, model.mesh.dim)
    contact = obstacle.contact(u, t_end)
    touching = np.flatnonzero(np.linalg.norm(on_part, axis=1) > 0)
    slipping = set(contact.get("slipping", np.zeros(0, int)).tolist())

    plt = pyplot()
    fig, (ax, ax_f) = plt.subplots(1, 2, figsize=(11, 4.6),
                                   gridspec_kw={"width_ratios": [1.5, 1]})
    x = result.positions[-1]
    for ring in x[model.mesh.conn[:, perimeter(model.mesh.family)]]:
        ax.fill(ring[:, 0], ring[:, 1], facecolor="0.85", edgecolor="0.6", linewidth=0.3)
    centre = obstacle.center + obstacle.offset(t_end)
    ax.add_patch(plt.Circle(centre, obstacle.radius, color="tab:orange", alpha=0.5))
    scale = 4.0 / max(np.linalg.norm(on_part[touching], axis=1).max(), 1e-12)
    for n in touching:                                  # the force on the object: −on_part
        f = -on_part[n] * scale
        ax.arrow(x[n, 0], x[n, 1], f[0], f[1], width=0.12, length_includes_head=True,
                 color="tab:red" if n in slipping else "tab:blue")
    ax.set_aspect("equal")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_title(f"t = {t_end:g} s: the forces on the object (4 mm = "
                 f"{4.0 / scale:.3g} N; red slipping, blue sticking)", fontsize=9)
    pull = obstacle.motion[-1, 1:] / np.linalg.norm(obstacle.motion[-1, 1:])
    start = max(k for k, e in enumerate(obstacle.history) if e["offset"] @ pull <= 0)
    pulled = obstacle.history[start:]                   # from the pull's start
    travel = [float(e["offset"] @ pull) for e in pulled]
    resisting = [float(e["force"] @ pull) for e in pulled]   # on the part = −(on the object)
    ax_f.plot(travel, resisting, color="k")
    k = int(np.argmax(resisting))
    ax_f.plot(travel[k], resisting[k], "o", color="tab:red")
    ax_f.annotate(f"holding force {resisting[k]:.4f} N", (travel[k], resisting[k]),
                  textcoords="offset points", xytext=(8, -14))
    ax_f.set_xlabel("object pulled along the fingers (mm)")
    ax_f.set_ylabel("force resisting the pull (N)")
    ax_f.grid(alpha=0.3)
    save_figure(fig, png)
    return {"holding_force_N": resisting[k], "arrows_sum_N": -on_part.sum(axis=0),
            "contact_force_N": -contact["force"], "nodes_in_contact": touching.size}


if __name__ == "__main__":
    length = float(sys.argv[3]) if len(sys.argv) > 3 else None
    print(render(sys.argv[1], sys.argv[2], length))
