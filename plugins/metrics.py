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

``tip_tangent_angle`` — θ_t, the direction of the strip at its tip: the tangent of a node
  row (default ``bottom``) at its last node, from the last element's own interpolation
  of the row, measured from +x on a fixed part and from the row's tangent at its first
  node on a free strip; on a circular arc of curvature κ and length s it is κ s, twice
  the chord angle ``bending_angle`` of the same arc.

``bending_angle_arc`` — the arc angle of a circle fitted (least squares, Kåsa) to the
  bent part of a node row (default ``bottom``, the nodes right of the anchor)::

        ___
      /  θ  \\      θ = angle the fitted arc sweeps from the anchor to the tip
    ■■●      ●

``displacement`` — |u| (or one component) of a named point, e.g. the gripper's
  lower-right corner. ``max_displacement`` — the largest over a node set.

``shape_distance`` — RMS distance (mm) from target points (a user-drawn shape, model
  frame) to the deformed polyline of a node row; 0 when the shape passes through them.

``obstacle_force`` — F (N): the contact force a rigid obstacle (``rigid_plane`` or
  ``rigid_circle``, or the ``term`` kind named) carries along a ``direction`` — by default
  against its own ``motion`` (the force resisting it) —, its peak over the run (``reduce
  = "max"``) or at its end (``"final"``). Pulling an object out of a grasp, the peak is
  the grasp's holding force. Read from the obstacle's per-step history, not from the
  frames' shape: one value for the whole run, and no gradient.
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


def fixed_anchor(model) -> np.ndarray | None:
    """The end of the fixed part: its rightmost nodes with the lowest y (one node in 2D,
    the edge along z in 3D — a point is its nodes' mean, as the named tips are), or None
    without a ``fix`` constraint."""
    X = model.mesh.X
    fixed = model.fixed_nodes()
    if fixed.size == 0:
        return None
    tol = 1e-9 * max(1.0, float(np.abs(X).max()))
    right = fixed[np.abs(X[fixed, 0] - X[fixed, 0].max()) < tol]
    return right[np.abs(X[right, 1] - X[right, 1].min()) < tol]


def _anchor(model, spec) -> np.ndarray:
    if spec is not None:
        return resolve_point(model, spec)
    a = fixed_anchor(model)
    if a is None:
        raise UserError("this metric needs a fixed part (a 'fix' constraint) or an explicit "
                        "'anchor'")
    return a


def row(model, name: str) -> np.ndarray:
    """Nodes of a node set ordered along x (in 3D: the mid-width ones)."""
    X = model.mesh.X
    nodes = model.mesh.node_set(name)
    if X.shape[1] == 3:
        z = X[nodes, 2]
        mid = z[np.argmin(np.abs(z - 0.5 * (z.min() + z.max())))]
        nodes = nodes[np.abs(z - mid) < 1e-9]
    return nodes[np.argsort(X[nodes, 0], kind="stable")]


def _last(positions) -> np.ndarray:
    """The last frame of a history (or a single frame) as a float copy."""
    P = np.asarray(positions, float)
    return (P[-1] if P.ndim == 3 else P).copy()


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v)
    return v / n if n > 0 else np.zeros_like(v)


def _spread(g: np.ndarray, nodes: np.ndarray, d: np.ndarray) -> None:
    """Add the gradient d of a node set's mean position to its nodes."""
    np.add.at(g, nodes, d / len(nodes))


def _spread_difference(g: np.ndarray, head: np.ndarray, tail: np.ndarray,
                       d: np.ndarray) -> None:
    """Add the gradient d of (head's mean − tail's mean) to their nodes."""
    _spread(g, head, d)
    _spread(g, tail, -d)


def _dangle(c: np.ndarray) -> np.ndarray:
    """d atan2(c_y, c_x) / dc."""
    return np.array([-c[1], c[0]]) / float(c @ c)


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

    def gradient(self, positions, model):
        P = _last(positions)
        g = np.zeros_like(P)
        for a, b in (("left_top", "right_top"), ("left_bottom", "right_bottom")):
            na, nb = model.mesh.node_set(a), model.mesh.node_set(b)
            _spread_difference(g, nb, na, 0.5 * _unit(P[nb].mean(axis=0) - P[na].mean(axis=0)))
        return g


class AnchorToTip(fourdp.Metric):
    """A metric of the line from the fixed part (``anchor``, default: the end of the fixed
    part) to a ``tip`` point (a node set or ``[x, y]``)."""

    options = ("anchor", "tip")
    #: the tip when the options table does not name one
    TIP = "right_top"

    def __init__(self, anchor=None, tip=None):
        self.anchor, self.tip = anchor, self.TIP if tip is None else tip


class AngleMetric(fourdp.Metric):
    """|θ| in degrees of a signed angle θ (rad per frame) that a subclass's ``_angle``
    gives."""

    unit = "deg"

    def evaluate(self, positions, model):
        return np.abs(np.degrees(self._angle(positions, model)))

    def _final_and_sign(self, positions, model):
        """The last frame's positions, and d|θ°|/dθ there."""
        hist = np.asarray(positions, float)
        hist = hist[None] if hist.ndim == 2 else hist
        return hist[-1], np.sign(self._angle(hist, model)[-1]) * np.degrees(1.0)


class ChordFixed(AnchorToTip):
    name = "chord_fixed"
    unit = "mm"
    description = "l_c: distance from the end of the fixed part to the free tip"
    TIP = "right_bottom"

    def evaluate(self, positions, model):
        a = _point(positions, _anchor(model, self.anchor))
        b = _point(positions, resolve_point(model, self.tip))
        return np.linalg.norm(b - a, axis=-1)

    def gradient(self, positions, model):
        P = _last(positions)
        na, nb = _anchor(model, self.anchor), resolve_point(model, self.tip)
        g = np.zeros_like(P)
        _spread_difference(g, nb, na, _unit(P[nb].mean(axis=0) - P[na].mean(axis=0)))
        return g


class BendingAngle(AngleMetric, AnchorToTip):
    name = "bending_angle"
    description = "θ: angle from the horizontal of the line fixed part → tip (chord angle)"

    def _points(self, model):
        """(tip nodes, anchor nodes, base edge nodes or None for a fixed part)."""
        tip = resolve_point(model, self.tip)
        if self.anchor is None and fixed_anchor(model) is None:
            bottom = row(model, "bottom")
            return tip, bottom[:1], bottom[:2]
        return tip, _anchor(model, self.anchor), None

    def _angle(self, positions, model):
        """The signed, unwrapped angle (rad) per frame."""
        tip, anchor, edge = self._points(model)
        base = 0.0
        if edge is not None:
            e = positions[:, edge[1], :2] - positions[:, edge[0], :2]
            base = np.arctan2(e[:, 1], e[:, 0])
        c = _point(positions, tip)[:, :2] - _point(positions, anchor)[:, :2]
        ang = np.unwrap(np.arctan2(c[:, 1], c[:, 0]) - base)
        X = model.mesh.X
        ref = X[tip, :2].mean(axis=0) - X[anchor, :2].mean(axis=0)
        ang0 = np.arctan2(ref[1], ref[0])
        # continuous from the as-printed angle, so a first frame near ±180° cannot flip it
        return ang - 2 * np.pi * np.round((ang[0] - ang0) / (2 * np.pi))

    def gradient(self, positions, model):
        P, sign = self._final_and_sign(positions, model)
        tip, anchor, edge = self._points(model)
        g = np.zeros_like(P)
        dc = _dangle(P[tip, :2].mean(axis=0) - P[anchor, :2].mean(axis=0))
        _spread_difference(g[:, :2], tip, anchor, sign * dc)
        if edge is not None:                    # the base angle is subtracted
            de = _dangle(P[edge[1], :2] - P[edge[0], :2])
            g[edge[1], :2] -= sign * de
            g[edge[0], :2] += sign * de
        return g


def end_tangent_weights(X: np.ndarray, order: int) -> tuple[np.ndarray, np.ndarray]:
    """Weights c_k with t = Σ c_k x_k the tangent dx/dX at each end of a row whose
    reference coordinates along it are X (ascending): the derivative of the Lagrange
    polynomial of the end element (``order`` + 1 nodes: the element's own interpolation of
    its edge) at its end node. Returns (first end's weights, last end's), each over the
    first / last order + 1 nodes."""
    def derivative_at(xs, at):
        c = np.zeros(len(xs))
        for k in range(len(xs)):
            others = [j for j in range(len(xs)) if j != k]
            denom = np.prod([xs[k] - xs[j] for j in others])
            c[k] = sum(np.prod([at - xs[j] for j in others if j != m]) for m in others) / denom
        return c
    n = order + 1
    return derivative_at(X[:n], X[0]), derivative_at(X[-n:], X[-1])


class TipTangentAngle(AngleMetric):
    name = "tip_tangent_angle"
    description = "θ_t: angle of the tangent at the tip of a node row (default bottom)"
    options = ("row", "reference")

    REFERENCES = ("auto", "x", "start")

    def __init__(self, row="bottom", reference="auto"):
        if reference not in self.REFERENCES:
            raise UserError(f"unknown reference {reference!r}; allowed: "
                            + ", ".join(self.REFERENCES))
        self.row, self.reference = row, reference

    def _parts(self, model):
        """(row nodes, start weights, tip weights, whether measured from the start)."""
        nodes = row(model, self.row)
        order = 1 if model.mesh.family.simplex else model.mesh.family.order
        if len(nodes) < order + 1:
            raise UserError(f"row {self.row!r} has {len(nodes)} nodes: too few for a tangent")
        c0, c1 = end_tangent_weights(model.mesh.X[nodes, 0], order)
        start = self.reference == "start" or (self.reference == "auto"
                                               and fixed_anchor(model) is None)
        return nodes, c0, c1, start

    def _angle(self, positions, model):
        """The signed, unwrapped tip-tangent angle (rad) per frame."""
        P = np.asarray(positions, float)
        P = P[None] if P.ndim == 2 else P
        nodes, c0, c1, start = self._parts(model)
        n = len(c1)
        t = np.einsum("k,fkd->fd", c1, P[:, nodes[-n:], :2])
        ang = np.arctan2(t[:, 1], t[:, 0])
        if start:
            t0 = np.einsum("k,fkd->fd", c0, P[:, nodes[:n], :2])
            ang = ang - np.arctan2(t0[:, 1], t0[:, 0])
        ang = np.unwrap(ang)
        # continuous from the as-printed angle (0 for a straight row)
        return ang - 2 * np.pi * np.round(ang[0] / (2 * np.pi))

    def gradient(self, positions, model):
        P, sign = self._final_and_sign(positions, model)
        nodes, c0, c1, start = self._parts(model)
        n = len(c1)
        g = np.zeros_like(P)
        t = c1 @ P[nodes[-n:], :2]
        g[nodes[-n:], :2] += sign * np.outer(c1, _dangle(t))
        if start:
            t0 = c0 @ P[nodes[:n], :2]
            g[nodes[:n], :2] -= sign * np.outer(c0, _dangle(t0))
        return g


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
    options = ("anchor", "row")

    def __init__(self, anchor=None, row="bottom"):
        self.anchor, self.row = anchor, row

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
    options = ("point", "component")

    def __init__(self, point="right_bottom", component="magnitude"):
        if component not in COMPONENTS:
            raise UserError(f"unknown component {component!r}; allowed: {', '.join(COMPONENTS)}")
        self.point, self.component = point, component

    def _u(self, positions, model, nodes):
        return positions[:, nodes] - model.mesh.X[nodes][None]

    def _reduce(self, u):
        if self.component == "magnitude":
            return np.linalg.norm(u, axis=-1)
        return u[..., COMPONENTS.index(self.component)]

    def evaluate(self, positions, model):
        nodes = resolve_point(model, self.point)
        return self._reduce(self._u(positions, model, nodes).mean(axis=1))

    def gradient(self, positions, model):
        P = _last(positions)
        nodes = resolve_point(model, self.point)
        u = P[nodes].mean(axis=0) - model.mesh.X[nodes].mean(axis=0)
        if self.component == "magnitude":
            d = _unit(u)
        else:
            d = np.zeros_like(u)
            d[COMPONENTS.index(self.component)] = 1.0
        g = np.zeros_like(P)
        _spread(g, nodes, d)
        return g


class MaxDisplacement(Displacement):
    gradient = fourdp.Metric.gradient   # a max over nodes: the differencing fallback

    name = "max_displacement"
    description = "largest displacement over a node set (magnitude, or a component's absolute value)"
    options = ("nodes", "component")

    def __init__(self, nodes="all", component="magnitude"):
        super().__init__(point=nodes, component=component)

    def evaluate(self, positions, model):
        nodes = model.mesh.node_set(self.point)
        return np.abs(self._reduce(self._u(positions, model, nodes))).max(axis=1)


def _closest(p: np.ndarray, curve: np.ndarray):
    """For points p (m, d) and the polyline ``curve`` (n, d): distances (m,), the nearest
    segment (m,), its parameter t (m,) and the nearest points (m, d)."""
    a, b = curve[:-1], curve[1:]
    ab = b - a
    t = np.clip(np.einsum("mnd,nd->mn", p[:, None] - a[None], ab) / np.sum(ab * ab, axis=1), 0, 1)
    closest = a[None] + t[..., None] * ab[None]
    dist = np.linalg.norm(p[:, None] - closest, axis=-1)
    j = dist.argmin(axis=1)
    m = np.arange(len(p))
    return dist[m, j], j, t[m, j], closest[m, j]


def _segment_distance(p: np.ndarray, curve: np.ndarray) -> np.ndarray:
    """Distance from points p (m, d) to the polyline ``curve`` (n, d)."""
    return _closest(p, curve)[0]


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

    def gradient(self, positions, model):
        """Envelope theorem: at the nearest point of a segment, d(dist²) moves its two ends
        by −2(1 − t)(p − q) and −2t(p − q)."""
        P = _last(positions)
        nodes = row(model, self.row)
        d = self.points.shape[1]
        dist, j, t, q = _closest(self.points, P[nodes, :d])
        rms = np.sqrt(np.mean(dist ** 2))
        g = np.zeros_like(P)
        if rms == 0.0:
            return g
        w = -(self.points - q) / (len(dist) * rms)          # d rms / d q
        np.add.at(g, (nodes[j][:, None], np.arange(d)[None]), (1 - t)[:, None] * w)
        np.add.at(g, (nodes[j + 1][:, None], np.arange(d)[None]), t[:, None] * w)
        return g

    def residuals(self, positions, model):
        """Signed distances d_i/√m (2D; left of the row's direction positive), whose norm
        is the metric: a least-squares optimiser fits them one by one. Smooth where a
        point's nearest place is inside a segment; beyond a row's end the sign flips on
        the end segment's line (keep target points alongside the row)."""
        P = _last(positions)
        nodes = row(model, self.row)
        if self.points.shape[1] != 2 or P.shape[1] != 2:
            return None
        curve = P[nodes]
        dist, j, t, q = _closest(self.points, curve)
        ab = curve[j + 1] - curve[j]
        side = _side(ab, self.points - q)
        return side * dist / np.sqrt(len(dist))

    def residuals_gradient(self, positions, model):
        """d(residual_i)/d(positions), (m, nn, 2): at the nearest point q = a + t(b − a)
        the signed distance moves by −(1 − t)·n and −t·n with the ends (n: the unit normal
        inside a segment, the unit vector to the point at an end)."""
        P = _last(positions)
        nodes = row(model, self.row)
        curve = P[nodes]
        dist, j, t, q = _closest(self.points, curve)
        ab = curve[j + 1] - curve[j]
        normal = np.column_stack([-ab[:, 1], ab[:, 0]]) / np.linalg.norm(ab, axis=1)[:, None]
        d = self.points - q
        side = _side(ab, d)
        at_end = (t <= 0.0) | (t >= 1.0)
        u = normal.copy()
        with np.errstate(invalid="ignore", divide="ignore"):
            ends = side[:, None] * d / dist[:, None]
        u[at_end & (dist > 0)] = ends[at_end & (dist > 0)]
        m = len(dist)
        g = np.zeros((m,) + P.shape)
        g[np.arange(m), nodes[j]] = -(1 - t)[:, None] * u / np.sqrt(m)
        g[np.arange(m), nodes[j + 1]] = -t[:, None] * u / np.sqrt(m)
        return g


def _side(ab: np.ndarray, d: np.ndarray) -> np.ndarray:
    """+1 left of the segment direction ab, −1 right; +1 on its line beyond an end (a
    residual there is the distance, not 0)."""
    side = np.sign(ab[:, 0] * d[:, 1] - ab[:, 1] * d[:, 0])
    side[side == 0] = 1.0
    return side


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


class ObstacleForce(fourdp.Metric):
    name = "obstacle_force"
    unit = "N"
    description = ("F: force on a rigid obstacle along a direction, peak over the run "
                   "(a pull-out's holding force) or final")
    options = ("term", "direction", "reduce")

    def __init__(self, term=None, direction=None, reduce="max"):
        if reduce not in ("max", "final"):
            raise UserError(f"reduce must be 'max' or 'final', got {reduce!r}",
                            field="reduce")
        if direction is not None and not (isinstance(direction, list) and direction and all(
                isinstance(v, (int, float)) and not isinstance(v, bool) for v in direction)
                and any(direction)):
            raise UserError("direction must be a non-zero list of numbers", field="direction")
        self.term, self.reduce = term, reduce
        self.direction = None if direction is None else np.asarray(direction, float)

    def _obstacle(self, model):
        found = [t for t in model.terms if t.kind in ("rigid_plane", "rigid_circle")]
        if self.term is not None:
            found = [t for t in found if t.kind == self.term]
        if not found:
            raise UserError(f"the model has no {self.term or 'rigid_plane or rigid_circle'} "
                            "term to measure", field="term")
        return found[0]

    def _held(self, model):
        """(obstacle, the unit direction it is held against, the force it carries along
        it at every accepted step)."""
        obstacle = self._obstacle(model)
        if not obstacle.history:
            raise UserError(f"{self.name} reads the run's history: measure it right "
                            "after an implicit simulation", field="name")
        if self.direction is not None:
            d = self.direction[: model.mesh.dim]
        elif obstacle.motion is not None:
            d = -obstacle.offset(obstacle.motion[-1, 0])
        else:
            raise UserError("give direction = [...]: the obstacle does not move, so there "
                            "is no motion to resist", field="direction")
        d = d / np.linalg.norm(d)
        return obstacle, d, np.array([-float(e["force"] @ d) for e in obstacle.history])

    def evaluate(self, positions, model):
        nt = np.asarray(positions).shape[0] if np.ndim(positions) == 3 else 1
        obstacle, d, carried = self._held(model)
        step = int(np.argmax(carried)) if self.reduce == "max" else -1
        return np.full(nt, self._at(obstacle.history[step], d, carried[step]))

    def _at(self, entry: dict, d: np.ndarray, carried: float) -> float:
        """The value at one accepted step (``entry``: the obstacle's history there)."""
        return carried

    def gradient(self, positions, model):
        raise UserError(f"{self.name} depends on the run's history, not on the final "
                        "shape: it has no gradient; use a derivative-free optimiser",
                        field="name")


class ObstacleTravel(ObstacleForce):
    """How far the obstacle had moved against the hold (mm) at the step where the held
    force peaked (``reduce = "max"``) or at the end: a grasp's give before it lets go."""

    name = "obstacle_travel"
    unit = "mm"
    description = "u: the obstacle's travel against the hold at the peak holding force or final"

    def _at(self, entry, d, carried):
        return float(-np.asarray(entry["offset"])[: d.size] @ d)


class ObstacleNormalForce(ObstacleForce):
    """The total normal contact force on the obstacle (N) at the peak holding force or at
    the end: how hard the fingers squeeze."""

    name = "obstacle_normal_force"
    unit = "N"
    description = "N: the normal contact force on the obstacle at the peak holding force or final"

    def _at(self, entry, d, carried):
        return float(entry["normal_force"]) if "normal_force" in entry else \
            float(np.linalg.norm(entry["force"]))


class ObstacleSlipping(ObstacleForce):
    """How many nodes in contact slip (friction at its limit μN) at the peak holding
    force or at the end: 0 while the grasp sticks, all of them when it lets go."""

    name = "obstacle_slipping"
    unit = "1"
    description = "n: nodes slipping on the obstacle at the peak holding force or final"

    def _at(self, entry, d, carried):
        return float(len(entry.get("slipping", ())))


@fourdp.hookimpl
def fourdp_register_metrics():
    return [ChordLength, ChordFixed, BendingAngle, TipTangentAngle, BendingAngleArc,
            Displacement, MaxDisplacement, ShapeDistance, ObstacleForce, ObstacleTravel,
            ObstacleNormalForce, ObstacleSlipping]
