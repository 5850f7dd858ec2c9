"""Built-in physics terms (``[[terms]]`` in a model file): springs and rigid contact.

    [[terms]]
    kind = "springs"            # a compliant clamp: nodes tied to their place by springs
    nodes = "left"
    stiffness = [50.0, 50.0]    # N/mm per node and axis (0 leaves an axis free)

    [[terms]]
    kind = "rigid_plane"        # a frictionless rigid floor/wall, penalty contact
    point = [0.0, -5.0]         # mm, a point of the plane
    normal = [0.0, 1.0]         # pointing into the allowed side
    stiffness = 100.0           # N/mm per node in contact
"""

from __future__ import annotations

import numpy as np

import fourdp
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


class RigidPlane(Term):
    """A frictionless rigid half-space {x : (x − p)·n ≥ 0} enforced by a penalty.

    Each node with negative gap g = (X + u − p)·n feels R = k g n (the gradient of
    ½ k g²), tangent k n nᵀ. The penetration left is of the order of force / k.
    """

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
        n = np.asarray(normal, float)
        self.normal = n / np.linalg.norm(n)
        self.point = np.asarray(point, float)
        self.stiffness = float(stiffness)
        self.nodes = None if nodes is None else np.asarray(nodes, np.int64)

    def setup(self, model):
        super().setup(model)
        self.nodes = np.arange(model.mesh.n_nodes) if self.nodes is None else self.nodes

    def gaps(self, u):
        x = self.X[self.nodes] + u.reshape(-1, self.dim)[self.nodes]
        return (x - self.point) @ self.normal

    def evaluate(self, u, t):
        g = self.gaps(u)
        active = g <= 0            # touching counts: its stiffness keeps contact-only supports regular
        R = np.zeros_like(u)
        nodes = self.nodes[active]
        d = self.dim
        if nodes.size == 0:
            return R, np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0)
        force = self.stiffness * g[active, None] * self.normal[None]
        R.reshape(-1, d)[nodes] += force
        dofs = nodes[:, None] * d + np.arange(d)[None]                 # (m, d)
        rows = np.repeat(dofs, d, axis=1).ravel()
        cols = np.tile(dofs, (1, d)).ravel()
        block = self.stiffness * np.outer(self.normal, self.normal).ravel()
        return R, rows, cols, np.tile(block, nodes.size)

    def energy(self, u, t):
        g = np.minimum(self.gaps(u), 0.0)
        return 0.5 * self.stiffness * float(np.sum(g * g))


@fourdp.hookimpl
def fourdp_register_terms():
    return [NodalSprings, RigidPlane]
