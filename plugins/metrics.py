"""Shape metrics (SPEC §3), computed from the full displacement field.

``chord_length`` — l_d of a free strip::

    left_top ●~~~~~~~~~~~~~~~~~~~~● right_top        l_d = ½(|x_RT − x_LT| + |x_RB − x_LB|)
    left_bottom ●~~~~~~~~~~~~~~~~~● right_bottom     (a closed ring: l_d = 0)

``bending_angle`` — θ of a strip on a fixed part::

                       ● tip (rightmost point of the top layer: right_top)
                     /
                   /  θ
    ■■■■■■■■■■■■■■●——————  horizontal
    fixed part     └ rightmost point of the fixed part (lowest if several)

θ is measured from the +x axis, unwrapped over the frames so that it is continuous past
90° and 180°, and reported as a magnitude (the side the strip bends to does not matter).
A free strip has no fixed part: then the angle is measured from the left-bottom corner
relative to the current direction of the first bottom element edge, so that it does not
depend on where the free body drifted.
"""

from __future__ import annotations

import numpy as np

import fourdp


def _pairs(model, a: str, b: str) -> tuple[np.ndarray, np.ndarray]:
    """Nodes of two corner sets paired by their remaining coordinates (z in 3D)."""
    mesh = model.mesh
    na, nb = mesh.node_set(a), mesh.node_set(b)
    if mesh.dim == 3:
        na = na[np.argsort(mesh.X[na, 2])]
        nb = nb[np.argsort(mesh.X[nb, 2])]
    return na, nb


class ChordLength(fourdp.Metric):
    name = "chord_length"
    unit = "mm"
    description = "l_d: mean distance between corresponding end points of a free strip"

    def evaluate(self, positions, model):
        d = []
        for a, b in (("left_top", "right_top"), ("left_bottom", "right_bottom")):
            na, nb = _pairs(model, a, b)
            d.append(np.linalg.norm(positions[:, nb] - positions[:, na], axis=-1))
        return np.mean(np.concatenate(d, axis=-1), axis=-1)


def fixed_anchor(model) -> int | None:
    """Rightmost node held by a ``fix`` constraint (lowest y among ties), or None."""
    X = model.mesh.X
    fixed = model.fixed_nodes()
    if fixed.size == 0:
        return None
    xmax = X[fixed, 0].max()
    cand = fixed[np.abs(X[fixed, 0] - xmax) < 1e-9 * max(1.0, xmax)]
    return int(cand[np.argmin(X[cand, 1])])


class BendingAngle(fourdp.Metric):
    name = "bending_angle"
    unit = "deg"
    description = "θ: angle from the horizontal of the line fixed part → tip (chord angle)"

    def evaluate(self, positions, model):
        tip = int(model.mesh.node_set("right_top")[0])
        anchor = fixed_anchor(model)
        if anchor is None:
            bottom = model.mesh.node_set("left_bottom")[0]
            row = model.mesh.node_set("bottom")
            nxt = row[np.argsort(model.mesh.X[row, 0])][1]
            e = positions[:, nxt, :2] - positions[:, bottom, :2]
            base = np.arctan2(e[:, 1], e[:, 0])
            anchor = int(bottom)
        else:
            base = 0.0
        c = positions[:, tip, :2] - positions[:, anchor, :2]
        ang = np.unwrap(np.arctan2(c[:, 1], c[:, 0]) - base)
        ref = model.mesh.X[tip, :2] - model.mesh.X[anchor, :2]
        ang0 = np.arctan2(ref[1], ref[0])
        # continuous from the as-printed angle, so a first frame near ±180° cannot flip it
        ang = ang - 2 * np.pi * np.round((ang[0] - ang0) / (2 * np.pi))
        return np.abs(np.degrees(ang))


@fourdp.hookimpl
def fourdp_register_metrics():
    return [ChordLength, BendingAngle]
