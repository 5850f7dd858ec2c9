"""The simulated counterpart of a traced contour: one line of the deformed strip.

A photo of a strip lying in a dish shows its length–thickness plane; a tracer follows one
edge or the middle of the band. :func:`strip_line` returns that line of the deformed
mesh as an ordered polyline (along the reference x), in the model's x–y plane:

* ``"bottom"`` / ``"top"`` — a face's node row;
* ``"mid"`` — mid-thickness, interpolated linearly between the two bracketing node rows;
* ``"convex"`` — whichever face is longer after deformation (the outer face of the curl,
  which is the edge a tracer follows on the outside of a ring);
* a number f in [0, 1] — the line at y = y_bottom + f · thickness.
"""

from __future__ import annotations

import numpy as np

from ..errors import UserError

LINES = ("bottom", "top", "mid", "convex")


def _rows(model) -> tuple[np.ndarray, list[np.ndarray]]:
    """Reference y of each node row and the row's nodes ordered along x (2D strips; in 3D
    the mid-width layer of nodes)."""
    X = model.mesh.X
    nodes = np.arange(len(X))
    if X.shape[1] == 3:
        z = X[:, 2]
        mid = z[np.argmin(np.abs(z - 0.5 * (z.min() + z.max())))]
        nodes = nodes[np.abs(z - mid) < 1e-9 * max(1.0, np.ptp(X))]
    tol = 1e-9 * max(1.0, float(np.ptp(X[:, 1])))
    ys = np.unique(np.round(X[nodes, 1] / tol) * tol)
    merged: list[float] = []
    for y in ys:
        if not merged or y - merged[-1] > 10 * tol:
            merged.append(float(y))
    rows = []
    for y in merged:
        r = nodes[np.abs(X[nodes, 1] - y) <= 10 * tol]
        rows.append(r[np.argsort(X[r, 0], kind="stable")])
    return np.array(merged), rows


def strip_line(positions: np.ndarray, model, which="mid") -> np.ndarray:
    """The deformed line ``which`` of a strip (see the module docstring), (n, 2) in mm.

    ``positions`` are the nodal positions of one frame, (nn, dim)."""
    P = np.asarray(positions, float)
    ys, rows = _rows(model)
    full = [r for r in rows if len(r) == len(rows[0])]
    if len(full) != len(rows):
        raise UserError("strip_line needs a full structured strip (every node row "
                        "spanning the length); a strip on a base block has none")
    if which == "bottom":
        return P[rows[0], :2].copy()
    if which == "top":
        return P[rows[-1], :2].copy()
    if which == "convex":
        lo, hi = P[rows[0], :2], P[rows[-1], :2]
        L = [np.sum(np.linalg.norm(np.diff(q, axis=0), axis=1)) for q in (lo, hi)]
        return (lo if L[0] >= L[1] else hi).copy()
    if which == "mid":
        f = 0.5
    elif isinstance(which, (int, float)) and not isinstance(which, bool) and 0 <= which <= 1:
        f = float(which)
    else:
        raise UserError(f"unknown strip line {which!r}; allowed: {', '.join(LINES)} or a "
                        "fraction of the thickness in [0, 1]")
    y = ys[0] + f * (ys[-1] - ys[0])
    k = int(np.clip(np.searchsorted(ys, y) - 1, 0, len(ys) - 2))
    w = (y - ys[k]) / (ys[k + 1] - ys[k])
    return ((1 - w) * P[rows[k], :2] + w * P[rows[k + 1], :2]).copy()
