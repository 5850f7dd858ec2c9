"""Shape metrics (SPEC §3), computed from the full displacement field.

Every metric is evaluated on a history of positions (nt, nn, dim) and returns one value
per frame, so angles can be followed continuously. Points are named by a node set
(its nodes' mean position) or by reference coordinates ``[x, y]`` (the nearest node).

``chord_length`` — l_d of a free strip::

    left_top ●‿‿‿‿‿‿‿‿‿‿‿‿‿‿‿‿‿‿‿‿● right_top        l_d = ½(|x_RT − x_LT| + |x_RB − x_LB|)
    left_bottom ●‿‿‿‿‿‿‿‿‿‿‿‿‿‿‿‿‿● right_bottom     a closed ring: l_d = 0

  Signed (for root finding): each end-to-end vector projected on the strip's direction
  at mid-length — 2R sin(θ/2) on an arc, negative once the strip curls past a ring.

``chord_fixed`` — l_c of a strip on a fixed part: distance from the end of the fixed
  part (``anchor``, default the rightmost fixed node) to the free tip (``tip``, default
  ``right_bottom``).

``bending_angle`` — θ, the chord angle::

                       ● tip (default right_top: the rightmost point of the top layer)
                     /
                   /  θ
    ■■■■■■■■■■■■■■●——————  horizontal
    fixed part     └ anchor: rightmost point of the fixed part (lowest if several)

  measured from +x, unwrapped over the frames (continuous past 90° and 180°), reported as
  a magnitude. A free strip has no fixed part: the angle is then measured from the
  left-bottom corner relative to the current direction of the first bottom element edge.

``bending_angle_arc`` — the arc angle of a circle fitted (least squares, Kåsa) to the
  bent part of a node row (default ``bottom``, the nodes right of the anchor)::

        ___
      /  θ  \\      θ = angle the fitted arc sweeps from the anchor to the tip
    ■■●      ●

``displacement`` — |u| (or one component) of a named point, e.g. the gripper's
  lower-right corner. ``max_displacement`` — the largest over a node set.

``shape_distance`` — RMS distance (mm) from target points (a user-drawn shape, model
  frame) to the deformed polyline of a node row; 0 when the shape passes through them.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

import fourdp
from fourdp.errors import UserError

COMPONENTS = ("x", "y", "z", "magnitude")


# --- points and rows --------------------------------------------------------------------

def resolve_point(model, spec) -> np.ndarray:
    """Node indices standing for a point: a node-set name, or the node nearest [x, y(, z)]."""
    if isinstance(spec, str):
        return model.mesh.node_set(spec)
    p = np.asarray(spec, float)
    X = model.mesh.X
    if p.shape != (X.shape[1],):
        raise UserError(f"a point needs {X.shape[1]} coordinates, got {list(p)}")
    return np.array([int(np.argmin(np.linalg.norm(X - p, axis=1)))])


def _point(positions, nodes) -> np.ndarray:
    return positions[:, nodes].mean(axis=1)


def fixed_anchor(model) -> int | None:
    """Rightmost node held by a ``fix`` constraint (lowest y among ties), or None."""
    X = model.mesh.X
    fixed = model.fixed_nodes()
    if fixed.size == 0:
        return None
    xmax = X[fixed, 0].max()
    cand = fixed[np.abs(X[fixed, 0] - xmax) < 1e-9 * max(1.0, abs(xmax))]
    return int(cand[np.argmin(X[cand, 1])])


def _anchor(model, spec) -> np.ndarray:
    if spec is not None:
        return resolve_point(model, spec)
    a = fixed_anchor(model)
    if a is None:
        raise UserError("this metric needs a fixed part (a 'fix' constraint) or an explicit "
                        "'anchor'")
    return np.array([a])


def row(model, name: str) -> np.ndarray:
    """Nodes of a node set ordered along x (in 3D: the mid-width ones)."""
    X = model.mesh.X
    nodes = model.mesh.node_set(name)
    if X.shape[1] == 3:
        z = X[nodes, 2]
        mid = z[np.argmin(np.abs(z - 0.5 * (z.min() + z.max())))]
        nodes = nodes[np.abs(z - mid) < 1e-9]
    return nodes[np.argsort(X[nodes, 0], kind="stable")]


def _options(table, names):
    """Read the optional point/row options a metric accepts, then reject unknown ones."""
    values = {}
    if table is not None:
        for n in names:
            if n in table:
                values[n] = table.raw(n)
        table.finish()
    return values


# --- metrics ----------------------------------------------------------------------------

class ChordLength(fourdp.Metric):
    name = "chord_length"
    unit = "mm"
    description = "l_d: mean distance between corresponding end points of a free strip"

    def _vectors(self, positions, model):
        out = []
        for a, b, r in (("left_top", "right_top", "top"),
                        ("left_bottom", "right_bottom", "bottom")):
            c = _point(positions, model.mesh.node_set(b)) - _point(positions, model.mesh.node_set(a))
            nodes = row(model, r)
            k = len(nodes) // 2
            t = positions[:, nodes[min(k + 1, len(nodes) - 1)]] - positions[:, nodes[max(k - 1, 0)]]
            out.append((c, t / np.linalg.norm(t, axis=-1, keepdims=True)))
        return out

    def evaluate(self, positions, model):
        return np.mean([np.linalg.norm(c, axis=-1) for c, _ in self._vectors(positions, model)],
                       axis=0)

    def evaluate_signed(self, positions, model):
        return np.mean([np.sum(c * t, axis=-1) for c, t in self._vectors(positions, model)],
                       axis=0)


class ChordFixed(fourdp.Metric):
    name = "chord_fixed"
    unit = "mm"
    description = "l_c: distance from the end of the fixed part to the free tip"

    def __init__(self, anchor=None, tip="right_bottom"):
        self.anchor, self.tip = anchor, tip

    @classmethod
    def from_table(cls, table):
        return cls(**_options(table, ("anchor", "tip")))

    def evaluate(self, positions, model):
        a = _point(positions, _anchor(model, self.anchor))
        b = _point(positions, resolve_point(model, self.tip))
        return np.linalg.norm(b - a, axis=-1)


class BendingAngle(fourdp.Metric):
    name = "bending_angle"
    unit = "deg"
    description = "θ: angle from the horizontal of the line fixed part → tip (chord angle)"

    def __init__(self, anchor=None, tip="right_top"):
        self.anchor, self.tip = anchor, tip

    @classmethod
    def from_table(cls, table):
        return cls(**_options(table, ("anchor", "tip")))

    def evaluate(self, positions, model):
        tip = resolve_point(model, self.tip)
        if self.anchor is None and fixed_anchor(model) is None:
            bottom = row(model, "bottom")
            e = positions[:, bottom[1], :2] - positions[:, bottom[0], :2]
            base = np.arctan2(e[:, 1], e[:, 0])
            anchor = bottom[:1]
        else:
            anchor = _anchor(model, self.anchor)
            base = 0.0
        c = _point(positions, tip)[:, :2] - _point(positions, anchor)[:, :2]
        ang = np.unwrap(np.arctan2(c[:, 1], c[:, 0]) - base)
        X = model.mesh.X
        ref = X[tip, :2].mean(axis=0) - X[anchor, :2].mean(axis=0)
        ang0 = np.arctan2(ref[1], ref[0])
        # continuous from the as-printed angle, so a first frame near ±180° cannot flip it
        ang = ang - 2 * np.pi * np.round((ang[0] - ang0) / (2 * np.pi))
        return np.abs(np.degrees(ang))


def fit_circle(points: np.ndarray) -> tuple[np.ndarray, float]:
    """Least-squares circle through 2D points (Kåsa): centre and radius (inf if straight)."""
    sv = np.linalg.svd(points - points.mean(axis=0), compute_uv=False)
    if sv[-1] <= 1e-9 * sv[0]:
        return points.mean(axis=0), np.inf
    x, y = points[:, 0], points[:, 1]
    A = np.column_stack([x, y, np.ones_like(x)])
    sol, *_ = np.linalg.lstsq(A, -(x * x + y * y), rcond=None)
    c = -0.5 * sol[:2]
    return c, float(np.sqrt(max(c @ c - sol[2], 0.0)))


class BendingAngleArc(fourdp.Metric):
    name = "bending_angle_arc"
    unit = "deg"
    description = "θ: angle swept by a circle fitted to the bent part of a node row"

    def __init__(self, anchor=None, row="bottom"):
        self.anchor, self.row = anchor, row

    @classmethod
    def from_table(cls, table):
        return cls(**_options(table, ("anchor", "row")))

    def evaluate(self, positions, model):
        nodes = row(model, self.row)
        X = model.mesh.X
        if self.anchor is not None or fixed_anchor(model) is not None:
            x0 = X[_anchor(model, self.anchor), 0].mean()
            nodes = nodes[X[nodes, 0] >= x0 - 1e-9]
        out = np.zeros(len(positions))
        for k, P in enumerate(positions):
            pts = P[nodes, :2]
            span = np.ptp(pts, axis=0).max()
            c, radius = fit_circle(pts)
            if not np.isfinite(radius) or radius > 1e6 * span:   # straight: no arc
                continue
            a = np.unwrap(np.arctan2(pts[:, 1] - c[1], pts[:, 0] - c[0]))
            out[k] = abs(np.degrees(a[-1] - a[0]))
        return out


class Displacement(fourdp.Metric):
    name = "displacement"
    unit = "mm"
    description = "displacement of a named point: one component or the magnitude"

    def __init__(self, point="right_bottom", component="magnitude"):
        if component not in COMPONENTS:
            raise UserError(f"unknown component {component!r}; allowed: {', '.join(COMPONENTS)}")
        self.point, self.component = point, component

    @classmethod
    def from_table(cls, table):
        return cls(**_options(table, ("point", "component")))

    def _u(self, positions, model, nodes):
        return positions[:, nodes] - model.mesh.X[nodes][None]

    def _reduce(self, u):
        if self.component == "magnitude":
            return np.linalg.norm(u, axis=-1)
        return u[..., COMPONENTS.index(self.component)]

    def evaluate(self, positions, model):
        nodes = resolve_point(model, self.point)
        return self._reduce(self._u(positions, model, nodes).mean(axis=1))


class MaxDisplacement(Displacement):
    name = "max_displacement"
    description = "largest displacement over a node set (magnitude, or a component's absolute value)"

    def __init__(self, nodes="all", component="magnitude"):
        super().__init__(point=nodes, component=component)

    @classmethod
    def from_table(cls, table):
        return cls(**_options(table, ("nodes", "component")))

    def evaluate(self, positions, model):
        nodes = model.mesh.node_set(self.point)
        return np.abs(self._reduce(self._u(positions, model, nodes))).max(axis=1)


def _segment_distance(p: np.ndarray, curve: np.ndarray) -> np.ndarray:
    """Distance from points p (m, d) to the polyline ``curve`` (n, d)."""
    a, b = curve[:-1], curve[1:]
    ab = b - a
    t = np.clip(np.einsum("mnd,nd->mn", p[:, None] - a[None], ab) / np.sum(ab * ab, axis=1), 0, 1)
    closest = a[None] + t[..., None] * ab[None]
    return np.linalg.norm(p[:, None] - closest, axis=-1).min(axis=1)


class ShapeDistance(fourdp.Metric):
    name = "shape_distance"
    unit = "mm"
    description = "RMS distance from target points to the deformed polyline of a node row"

    def __init__(self, points=None, row="bottom"):
        if points is None or len(points) == 0:
            raise UserError("shape_distance needs target 'points' (or a 'file' of x,y)")
        try:
            self.points = np.asarray(points, float)
        except (TypeError, ValueError):
            raise UserError(f"'points' must be a list of [x, y] pairs, got {points!r}") from None
        if self.points.ndim != 2 or self.points.shape[1] not in (2, 3):
            raise UserError(f"'points' must be a list of [x, y] (or [x, y, z]) pairs, "
                            f"got {points!r}")
        self.row = row

    @classmethod
    def from_table(cls, table):
        if table is None:
            raise UserError("shape_distance needs a table with 'points' or 'file'")
        points = table.raw("points", None)
        file = table.string("file", None)
        r = table.string("row", "bottom")
        table.finish()
        if file is not None:
            points = _read_points(Path(table.file).parent / file if table.file else Path(file))
        return cls(points=points, row=r)

    def evaluate(self, positions, model):
        nodes = row(model, self.row)
        d = self.points.shape[1]
        return np.array([np.sqrt(np.mean(_segment_distance(self.points, P[nodes, :d]) ** 2))
                         for P in positions])


def _read_points(path: Path) -> np.ndarray:
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            rows = [r for r in csv.reader(fh) if r and not r[0].startswith("#")]
    except FileNotFoundError:
        raise UserError("target point file not found", file=str(path)) from None
    if not rows or [h.strip() for h in rows[0]][:2] != ["x", "y"]:
        raise UserError("header must start with x,y", file=str(path))
    try:
        return np.array([[float(v) for v in r] for r in rows[1:]])
    except ValueError as exc:
        raise UserError(f"not a number: {exc}", file=str(path)) from None


@fourdp.hookimpl
def fourdp_register_metrics():
    return [ChordLength, ChordFixed, BendingAngle, BendingAngleArc, Displacement,
            MaxDisplacement, ShapeDistance]
