"""Built-in physics terms (``[[terms]]`` in a model file): springs, frictionless contact
with rigid obstacles (plane, circle / cylinder) and 2D self-contact.

    [[terms]]
    kind = "springs"            # a compliant clamp: nodes tied to their place by springs
    nodes = "left"
    stiffness = [50.0, 50.0]    # N/mm per node and axis (0 leaves an axis free)

    [[terms]]
    kind = "rigid_plane"        # a frictionless rigid floor/wall, penalty contact
    point = [0.0, -5.0]         # mm, a point of the plane
    normal = [0.0, 1.0]         # pointing into the allowed side
    stiffness = 100.0           # N/mm per node in contact

    [[terms]]
    kind = "rigid_circle"       # a frictionless rigid disc (2D) / cylinder (3D)
    center = [20.0, -8.0]       # mm
    radius = 6.0                # mm
    axis = [0.0, 0.0, 1.0]      # 3D only: the cylinder's axis (default z)
    stiffness = 10.0            # N/mm per node in contact

    [[terms]]
    kind = "self_contact"       # 2D: the part's boundary against itself (and other bodies)
    stiffness = 10.0            # N/mm per node in contact
    exclude = 6.0               # mm, optional: as-printed neighbours that never touch
    depth = 2.0                 # mm, optional: deepest penetration still seen as contact

Every contact term is a penalty: the penetration left is force / stiffness, so pick the
stiffness from the force expected and the penetration allowed.
"""

from __future__ import annotations

import numpy as np

import fourdp
from fourdp.errors import UserError
from fourdp.fe.contact import (bodies, boundary_node_segments, boundary_segments, cylinder_gap,
                               node_obstacle, node_segment_pairs, node_segment_penalty,
                               plane_gap)
from fourdp.fe.terms import Term


class NodalSprings(Term):
    """Linear springs (N/mm per axis) tying nodes to their as-printed place: a compliant
    clamp or support. R = k (u − 0) on the listed dofs; K = k."""

    kind = "springs"
    supports = True

    def __init__(self, nodes, stiffness):
        self.nodes = np.asarray(nodes, dtype=np.int64)
        self.stiffness = np.asarray(stiffness, float)

    @classmethod
    def from_table(cls, table, select_nodes):
        nodes = select_nodes(table, "nodes")
        k = table.vector("stiffness", check=lambda v: v >= 0, what=">= 0")
        table.finish()
        return cls(nodes, k)

    def setup(self, model):
        super().setup(model)
        k = np.broadcast_to(self.stiffness, (self.dim,))
        axes = np.flatnonzero(k > 0)
        self.dofs = (self.nodes[:, None] * self.dim + axes[None]).ravel()
        self.k = np.tile(k[axes], self.nodes.size)

    def evaluate(self, u, t):
        R = np.zeros_like(u)
        R[self.dofs] = self.k * u[self.dofs]
        return R, self.dofs, self.dofs, self.k

    def energy(self, u, t):
        return 0.5 * float(np.sum(self.k * u[self.dofs] ** 2))


class _Obstacle(Term):
    """A frictionless rigid obstacle, penalty contact on the listed nodes (default all).

    Subclasses give the signed distance of points from the obstacle (``_gap``: gaps,
    unit normals into the free side, gap Hessians); each node with gap g ≤ 0 feels the
    force k·|g| along the normal (the gradient of ½ k g²). The penetration left is of the
    order of force / k.
    """

    def __init__(self, stiffness, nodes=None):
        if stiffness <= 0:
            raise UserError(f"stiffness must be > 0, got {stiffness:g}")
        self.stiffness = float(stiffness)
        self.nodes = None if nodes is None else np.asarray(nodes, np.int64)

    def setup(self, model):
        super().setup(model)
        self.nodes = np.arange(model.mesh.n_nodes) if self.nodes is None else self.nodes
        self.body = bodies(model.mesh)

    def _gap(self, x):
        raise NotImplementedError

    def gaps(self, u):
        """Signed distance (mm) of every listed node from the obstacle (< 0: inside)."""
        return self._gap(self.X[self.nodes] + u.reshape(-1, self.dim)[self.nodes])[0]

    def evaluate(self, u, t):
        x = self.X[self.nodes] + u.reshape(-1, self.dim)[self.nodes]
        return node_obstacle(self.nodes, *self._gap(x), self.stiffness, u.size)

    def energy(self, u, t):
        g = np.minimum(self.gaps(u), 0.0)
        return 0.5 * self.stiffness * float(np.sum(g * g))

    def contact(self, u, t=0.0) -> dict:
        """What the obstacle feels at displacement u: ``force`` (N, the sum of the contact
        forces on the part, so the obstacle carries −force), the same per body
        (``body_forces`` (nbodies, dim)), the ``nodes`` in contact, their ``gaps`` (mm)
        and ``positions``."""
        f = -self.evaluate(u, t)[0].reshape(-1, self.dim)
        g = self.gaps(u)
        touching = self.nodes[g < 0]
        per_body = np.zeros((self.body.max() + 1, self.dim))
        np.add.at(per_body, self.body, f)
        return dict(force=f.sum(axis=0), body_forces=per_body, nodes=touching, gaps=g[g < 0],
                    positions=self.X[touching] + u.reshape(-1, self.dim)[touching])

    def summary(self, u, t):
        """The contact force (N) on the part and on the obstacle, nodes in contact and
        the deepest penetration (mm) — for the run summary."""
        c = self.contact(u, t)
        return {"force_on_part_N": c["force"].tolist(),
                "force_on_obstacle_N": (-c["force"]).tolist(),
                "nodes_in_contact": int(c["nodes"].size),
                "max_penetration_mm": float(-c["gaps"].min()) if c["gaps"].size else 0.0}


class RigidPlane(_Obstacle):
    """A frictionless rigid half-space {x : (x − p)·n ≥ 0}: gap g = (X + u − p)·n,
    tangent k n nᵀ."""

    kind = "rigid_plane"

    @classmethod
    def from_table(cls, table, select_nodes):
        point = table.vector("point")
        normal = table.vector("normal", length=len(point))
        if not np.any(normal):
            raise table.error("normal", "must not be the zero vector")
        k = table.number("stiffness", positive=True)
        nodes = select_nodes(table, "nodes") if "nodes" in table else None
        table.finish()
        return cls(point, normal, k, nodes)

    def __init__(self, point, normal, stiffness, nodes=None):
        super().__init__(stiffness, nodes)
        n = np.asarray(normal, float)
        self.normal = n / np.linalg.norm(n)
        self.point = np.asarray(point, float)

    def setup(self, model):
        super().setup(model)
        if self.point.size != self.dim:
            raise UserError(f"point needs {self.dim} coordinates for a {self.dim}D model")

    def _gap(self, x):
        return plane_gap(x, self.point, self.normal)


class RigidCylinder(_Obstacle):
    """A frictionless rigid disc (2D) or cylinder about a unit axis (3D, default z: across
    the width), the object a gripper closes on: gap g = ρ − r, ρ the distance from the
    axis; tangent k (n nᵀ + g (P − n nᵀ)/ρ)."""

    kind = "rigid_circle"

    @classmethod
    def from_table(cls, table, select_nodes):
        center = table.vector("center")
        radius = table.number("radius", positive=True)
        k = table.number("stiffness", positive=True)
        axis = table.vector("axis", length=3) if "axis" in table else None
        if axis is not None and not np.any(axis):
            raise table.error("axis", "must not be the zero vector")
        nodes = select_nodes(table, "nodes") if "nodes" in table else None
        table.finish()
        return cls(center, radius, k, axis, nodes)

    def __init__(self, center, radius, stiffness, axis=None, nodes=None):
        if radius <= 0:
            raise UserError(f"radius must be > 0, got {radius:g}")
        super().__init__(stiffness, nodes)
        self.center = np.asarray(center, float)
        self.radius = float(radius)
        self.axis = None if axis is None else np.asarray(axis, float) / np.linalg.norm(axis)

    def setup(self, model):
        super().setup(model)
        if self.center.size != self.dim:
            raise UserError(f"center needs {self.dim} coordinates for a {self.dim}D model")
        if self.dim == 2 and self.axis is not None:
            raise UserError("axis is for 3D models only (a 2D circle has none)")
        if self.dim == 3 and self.axis is None:
            self.axis = np.array([0.0, 0.0, 1.0])

    def _gap(self, x):
        return cylinder_gap(x, self.center, self.radius, self.axis)

    def contact(self, u, t=0.0):
        """As :meth:`_Obstacle.contact`, plus the contact region on the circle: polar
        ``angles`` (deg, about the centre in the x–y plane) of the nodes in contact, and
        per body touching it a region (``regions``: body, the angles ``from``–``to``
        (deg) and the ``arc`` (mm) its contact nodes span on the circle, its ``force``)."""
        out = super().contact(u, t)
        d = out["positions"][:, :2] - self.center[:2]
        ang = np.degrees(np.arctan2(d[:, 1], d[:, 0]))
        out["angles"] = ang
        regions = []
        for b in np.unique(self.body[out["nodes"]]):
            a = ang[self.body[out["nodes"]] == b]
            lo, span = _angular_span(a)
            regions.append(dict(body=int(b), start=lo, end=lo + span,
                                arc=float(np.radians(span) * self.radius),
                                force=out["body_forces"][b]))
        out["regions"] = regions
        return out


    def summary(self, u, t):
        """As :meth:`_Obstacle.summary`, plus each body's contact arc on the circle."""
        out = super().summary(u, t)
        regions = self.contact(u, t)["regions"]
        out["contact_arcs_mm"] = [round(r["arc"], 6) for r in regions]
        out["contact_angles_deg"] = [[round(r["start"], 3), round(r["end"], 3)] for r in regions]
        return out


def _angular_span(angles_deg: np.ndarray) -> tuple[float, float]:
    """(start, span) in degrees of the smallest arc, counter-clockwise from start, that
    holds every angle: the complement of the widest gap between them."""
    a = np.sort(np.mod(angles_deg, 360.0))
    gaps = np.diff(np.concatenate([a, a[:1] + 360.0]))
    i = int(gaps.argmax())
    start = a[(i + 1) % a.size]
    return float((start + 180.0) % 360.0 - 180.0), float(360.0 - gaps[i])


class SelfContact(Term):
    """Frictionless self-contact of a 2D part: its boundary nodes against its own boundary
    segments (node-to-segment penalty, :mod:`fourdp.fe.contact`).

    ``exclude`` (mm): segments closer than this to a node in the as-printed shape are never
    its partners (the node's own and neighbouring segments, the opposite face of a thin
    strip), on the same body only — default 1.5 × the thickness (the thinnest body's y
    extent); ``depth`` (mm): the deepest penetration still recognised as contact (default
    half the thickness); a node deeper than that has passed through. Contact between two
    bodies of one mesh (two fingers) is self-contact too.
    """

    kind = "self_contact"

    @classmethod
    def from_table(cls, table, select_nodes):
        k = table.number("stiffness", positive=True)
        exclude = table.number("exclude", None, positive=True)
        depth = table.number("depth", None, positive=True)
        nodes = select_nodes(table, "nodes") if "nodes" in table else None
        table.finish()
        return cls(k, exclude, depth, nodes)

    def __init__(self, stiffness, exclude=None, depth=None, nodes=None):
        if stiffness <= 0:
            raise UserError(f"stiffness must be > 0, got {stiffness:g}")
        self.stiffness = float(stiffness)
        self.exclude = exclude
        self.depth = depth
        self.only = None if nodes is None else np.asarray(nodes, np.int64)

    def setup(self, model):
        super().setup(model)
        mesh = model.mesh
        self.seg = boundary_segments(mesh)
        nodes, adjacent = boundary_node_segments(self.seg, mesh.n_nodes)
        if self.only is not None:                      # restrict the nodes that probe
            keep = np.isin(nodes, self.only)
            if not keep.any():
                raise UserError("nodes selects no boundary node")
            nodes, adjacent = nodes[keep], adjacent[keep]
        self.nodes, self.adjacent = nodes, np.ascontiguousarray(adjacent)
        self.body = bodies(mesh)
        thickness = min(float(np.ptp(mesh.X[self.body == b, 1]))
                        for b in range(self.body.max() + 1))
        self.exclude_mm = float(self.exclude) if self.exclude else 1.5 * thickness
        self.depth_mm = float(self.depth) if self.depth else 0.5 * thickness

    def pairs(self, u):
        """(segment (nb,), gap (nb,)) of each probing boundary node; segment −1: none."""
        x = self.X + u.reshape(-1, 2)
        pair = np.empty(self.nodes.size, np.int64)
        gap = np.empty(self.nodes.size)
        node_segment_pairs(x, self.X, self.body, self.seg, self.nodes, self.adjacent, self.depth_mm,
                           self.exclude_mm, pair, gap)
        return pair, gap

    def evaluate(self, u, t):
        pair, gap = self.pairs(u)
        m = int(np.count_nonzero(pair >= 0))
        R = np.zeros(u.size)
        rows = np.empty(36 * m, np.int64)
        cols = np.empty(36 * m, np.int64)
        vals = np.empty(36 * m)
        node_segment_penalty(self.X + u.reshape(-1, 2), self.seg, self.nodes, pair, gap,
                             self.stiffness, R, rows, cols, vals)
        return R, rows, cols, vals

    def energy(self, u, t):
        gap = self.pairs(u)[1]
        return 0.5 * self.stiffness * float(np.sum(gap * gap))

    def contact(self, u, t=0.0) -> dict:
        """``nodes`` in contact, their ``gaps`` (mm), the contact ``forces`` on every node
        (nn, 2; N, summing to zero) and the ``force`` (N): the sum of their magnitudes
        over the probing nodes, the total normal force carried."""
        pair, gap = self.pairs(u)
        R = self.evaluate(u, t)[0].reshape(-1, 2)
        on = pair >= 0
        return dict(nodes=self.nodes[on], gaps=gap[on], forces=-R,
                    force=float(self.stiffness * np.sum(-gap[on])))

    def summary(self, u, t):
        """The total normal contact force (N), nodes in contact, deepest penetration."""
        c = self.contact(u, t)
        return {"normal_force_N": c["force"], "nodes_in_contact": int(c["nodes"].size),
                "max_penetration_mm": float(-c["gaps"].min()) if c["gaps"].size else 0.0}


@fourdp.hookimpl
def fourdp_register_terms():
    return [NodalSprings, RigidPlane, RigidCylinder, SelfContact]
