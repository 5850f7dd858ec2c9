"""Built-in physics terms (``[[terms]]`` in a model file): springs, a compliant rigid
jaw, a buoyancy body force, contact with rigid obstacles (plane, circle / cylinder),
frictionless or with Coulomb friction, and self-contact (2D and 3D).

    [[terms]]
    kind = "springs"            # a compliant clamp: nodes tied to their place by springs
    nodes = "left"
    stiffness = [50.0, 50.0]    # N/mm per node and axis (0 leaves an axis free)

    [[terms]]
    kind = "rigid_jaw"          # the nodes move together as one jaw on a compliant mount
    nodes = "left"
    stiffness = 20.0            # N/mm: the jaw's translational stiffness (total)
    rotational = 500.0          # N·mm/rad: its rotational stiffness about the nodes' centroid
    penalty = 1e4               # N/mm per node, optional: how stiffly the nodes keep to
                                # the jaw's rigid motion (default 1000 × E_max × width)
    # grip = 20.0               # N/mm, instead of penalty: a compliant grip, springs of
                                # grip × the node's share of the face on each node
    # weights = "tributary"     # the nodes' shares: "equal" (default) or "tributary"
                                # (2D, nodes on a line: their tributary lengths)

    [[terms]]
    kind = "buoyancy"           # a part immersed in a fluid: the displaced fluid's weight
    fluid_density = 1.0e-9      # tonne/mm³ (water)
    g = [0.0, -9810.0]          # mm/s², the gravity the fluid feels (the buoyancy is −ρ_f g)

    [[terms]]
    kind = "rigid_plane"        # a rigid floor/wall, penalty contact
    point = [0.0, -5.0]         # mm, a point of the plane
    normal = [0.0, 1.0]         # pointing into the allowed side
    stiffness = 100.0           # N/mm per node in contact
    # friction = 0.3            # Coulomb μ, optional (default 0: frictionless); a node
                                # sticks until its tangential force reaches μ × normal
    # tangential_stiffness = 100.0  # N/mm per node: the stick spring (default stiffness)
    # motion = [[0.0, 0.0, 0.0], [10.0, 0.0, 2.0]]  # optional: [t s, d_x, d_y (, d_z) mm]
                                # rows, the obstacle moved rigidly by d(t) (lifted, pushed)
    # foundation = 50.0         # N/mm³, instead of stiffness (2D): an elastic floor, its
                                # pressure k_f × depth integrated along the boundary
                                # edges that face it

    [[terms]]
    kind = "rigid_circle"       # a rigid disc (2D) / cylinder (3D); friction as above
    center = [20.0, -8.0]       # mm
    radius = 6.0                # mm
    axis = [0.0, 0.0, 1.0]      # 3D only: the cylinder's axis (default z)
    stiffness = 10.0            # N/mm per node in contact

    [[terms]]
    kind = "self_contact"       # the part's boundary against itself (and other bodies)
    stiffness = 10.0            # N/mm per node in contact
    exclude = 6.0               # mm, optional: as-printed neighbours that never touch
    depth = 2.0                 # mm, optional: deepest penetration still seen as contact

The jaw and the buoyancy are linear in u (a constant tangent). Every contact term is a
penalty: the penetration left is force / stiffness, so pick the stiffness from the force
expected and the penetration allowed; with friction, the tangential slip while sticking
is force / tangential_stiffness the same way.
"""

from __future__ import annotations

import numpy as np

import fourdp
from fourdp.errors import NoEquilibrium, SolverError, UserError
from fourdp.fe.contact import (bodies, boundary_edges, boundary_node_segments,
                               boundary_segments, cylinder_gap, friction_return,
                               node_friction, node_obstacle, node_segment_pairs,
                               node_segment_penalty, plane_gap, facet_friction,
                               facet_stick_return, wall_thickness)
from fourdp.fe.contact3d import boundary_surface, node_triangle_pairs, node_triangle_penalty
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

    def couplings(self):
        return self.nodes[:, None]          # each node's own dofs


class RigidJaw(Term):
    """A clamp as one rigid jaw on a compliant mount: the listed nodes follow a rigid
    motion of small rotation, u_i = t + θ × r_i (r_i = X_i − X_c from the clamped face's
    centroid; θ a scalar about z in 2D, a vector in 3D), resisted by a translational
    spring k_t (N/mm, total) and a rotational spring k_θ (N·mm/rad, the same about every
    axis):

        E(u) = ½ k_t |t|² + ½ k_θ |θ|² + ½ Σ_i k_i |u_i − (t + θ × r_i)|²

    with (t, θ) the weighted least-squares rigid motion of the nodes' displacements
    (weights w_i: each node's share of the face — equal, or with ``weights =
    "tributary"`` in 2D, nodes on a line, its tributary length), i.e. the w-orthogonal
    projection P onto the rigid modes, X_c the w-centroid, so E = ½ uᵀ K u with the
    constant tangent
    K = Lᵀ diag(k_t, k_θ) L + (I − P)ᵀ diag(k_i) (I − P), L the projection's
    coefficients. The resultant force and moment (about X_c) the nodes put on the jaw
    are exactly k_t t and k_θ θ. k_i keeps the nodes on the rigid motion: by default
    ``penalty`` = 1000 × E_max × width per node (2D; 3D: × the mean element size), well
    above an element's own stiffness; ``grip`` = G (N/mm) instead gives k_i = G w_i, a
    compliant grip (a Winkler pad) in which the face can slide and deform. With G = k_t
    and k_θ = k_t Σ w_i |r_i|² (2D) it is exactly a bed of springs k_t w_i on every node
    and axis (``springs``). The jaw feels only the net force and moment the part puts on
    it, so with no load on the part (swelling alone) it does not move: only the grip's
    compliance shows then.
    """

    kind = "rigid_jaw"

    @classmethod
    def from_table(cls, table, select_nodes):
        nodes = select_nodes(table, "nodes")
        k_t = table.number("stiffness", nonnegative=True)
        k_r = table.number("rotational", nonnegative=True)
        k_p = table.number("penalty", None, positive=True)
        grip = table.number("grip", None, positive=True)
        if k_p is not None and grip is not None:
            raise table.error("grip", "give penalty (per node) or grip (total), not both")
        weights = table.string("weights", "equal", choices=("equal", "tributary"))
        table.finish()
        return cls(nodes, k_t, k_r, k_p, grip, weights)

    def __init__(self, nodes, stiffness, rotational, penalty=None, grip=None,
                 weights="equal"):
        if stiffness < 0 or rotational < 0:
            raise UserError(f"stiffness and rotational must be >= 0, got {stiffness:g}, "
                            f"{rotational:g}")
        if penalty is not None and penalty <= 0:
            raise UserError(f"penalty must be > 0, got {penalty:g}")
        if grip is not None and grip <= 0:
            raise UserError(f"grip must be > 0, got {grip:g}")
        if penalty is not None and grip is not None:
            raise UserError("give penalty (per node) or grip (total), not both")
        if weights not in ("equal", "tributary"):
            raise UserError(f"weights must be 'equal' or 'tributary', got {weights!r}")
        self.weighting = weights
        self.nodes = np.unique(np.asarray(nodes, dtype=np.int64))
        if self.nodes.size == 0:
            raise UserError("rigid_jaw: nodes selects no node")
        self.stiffness = float(stiffness)
        self.rotational = float(rotational)
        self.penalty = None if penalty is None else float(penalty)
        self.grip = None if grip is None else float(grip)
        # a support when it holds every rigid-body mode of the part
        self.supports = self.stiffness > 0 and self.rotational > 0

    @staticmethod
    def face_weights(X: np.ndarray, weights: str = "equal") -> np.ndarray:
        """Each node's share of the clamped face (summing to 1): equal, or "tributary":
        in 2D, nodes on a line get their tributary length (half the distance to each
        neighbour along it); other sets (an area of nodes, a 3D face) equal shares."""
        n = len(X)
        w = np.full(n, 1.0 / n)
        if weights == "equal" or n < 2 or X.shape[1] != 2:
            return w
        r = X - X.mean(axis=0)
        _, sv, vt = np.linalg.svd(r, full_matrices=False)
        if sv[0] <= 0 or sv[1] > 1e-9 * sv[0]:
            return w
        s = r @ vt[0]
        order = np.argsort(s)
        gaps = np.diff(s[order])
        length = np.zeros(n)
        length[order[:-1]] += 0.5 * gaps
        length[order[1:]] += 0.5 * gaps
        return length / length.sum() if length.sum() > 0 else w

    @staticmethod
    def rigid_modes(r: np.ndarray) -> np.ndarray:
        """(n·dim, m) rigid modes of points r (n, dim) from their centroid: the dim
        translations, then the rotations (z in 2D; x, y, z in 3D), node-major rows."""
        n, dim = r.shape
        cols = []
        for a in range(dim):
            c = np.zeros((n, dim))
            c[:, a] = 1.0
            cols.append(c.ravel())
        if dim == 2:
            cols.append(np.column_stack([-r[:, 1], r[:, 0]]).ravel())
        else:
            for a in range(3):
                e = np.zeros(3)
                e[a] = 1.0
                cols.append(np.cross(e, r).ravel())
        return np.column_stack(cols)

    def setup(self, model):
        super().setup(model)
        dim = self.dim
        X = self.X[self.nodes]
        self.weights = self.face_weights(X, self.weighting)
        self.center = self.weights @ X
        r = X - self.center
        Q = self.rigid_modes(r)
        Wd = np.repeat(self.weights, dim)                       # per dof
        G = Q.T @ (Wd[:, None] * Q)
        self.L = np.linalg.pinv(G, rcond=1e-10) @ (Q.T * Wd[None, :])   # u_loc → (t, θ)
        P = Q @ self.L
        if self.grip is not None:
            self.k_p = self.grip * self.weights                 # N/mm per node
        elif self.penalty is None:
            E = max((m.E for m in model.materials), default=1.0)
            if dim == 2:
                size = model.width
            else:
                size = float(np.prod(np.ptp(model.mesh.X, axis=0)) / model.mesh.n_elements) ** (1 / 3)
            self.k_p = 1e3 * E * size
        else:
            self.k_p = self.penalty
        springs = np.array([self.stiffness] * dim + [self.rotational] * (Q.shape[1] - dim))
        kd = np.broadcast_to(np.repeat(np.broadcast_to(self.k_p, self.nodes.shape), dim),
                             (P.shape[0],))
        D = np.eye(P.shape[0]) - P
        K = self.L.T @ (springs[:, None] * self.L) + D.T @ (kd[:, None] * D)
        self.K = 0.5 * (K + K.T)
        self.dofs = (self.nodes[:, None] * dim + np.arange(dim)[None]).ravel()
        nd = self.dofs.size
        self._rows = np.repeat(self.dofs, nd)
        self._cols = np.tile(self.dofs, nd)
        self._vals = self.K.ravel()

    def motion(self, u):
        """(t (dim,), θ (scalar in 2D, (3,) in 3D)): the jaw's least-squares rigid motion."""
        c = self.L @ u[self.dofs]
        return c[:self.dim], (c[2] if self.dim == 2 else c[3:])

    def evaluate(self, u, t):
        R = np.zeros_like(u)
        R[self.dofs] = self.K @ u[self.dofs]
        return R, self._rows, self._cols, self._vals

    def energy(self, u, t):
        v = u[self.dofs]
        return 0.5 * float(v @ self.K @ v)

    def summary(self, u, t):
        tr, th = self.motion(u)
        return {"translation_mm": np.asarray(tr).tolist(),
                "rotation_rad": np.asarray(th).tolist() if np.ndim(th) else float(th),
                "force_N": (self.stiffness * np.asarray(tr)).tolist()}

    def couplings(self):
        return [self.nodes]                 # the jaw ties its nodes together


class Buoyancy(Term):
    """The weight of the fluid a fully immersed part displaces, pushing it up: a uniform
    body force b = −ρ_f g per unit volume (ρ_f the fluid density, tonne/mm³; g the
    gravity, mm/s²) over every element, integrated with the element's shape functions as
    gravity is (the consistent load of a unit density times −ρ_f g). With a ``gravity``
    load of the same g, each material then feels (ρ_i − ρ_f) g. A dead load: R = −f,
    no tangent. The fluid's drag and added mass are left out."""

    kind = "buoyancy"

    @classmethod
    def from_table(cls, table, select_nodes):
        rho = table.number("fluid_density", nonnegative=True)
        g = table.vector("g")
        table.finish()
        return cls(rho, g)

    def __init__(self, fluid_density, g):
        if fluid_density < 0:
            raise UserError(f"fluid_density must be >= 0, got {fluid_density:g}")
        self.fluid_density = float(fluid_density)
        self.g = np.asarray(g, float)

    def setup(self, model):
        super().setup(model)
        if self.g.size != self.dim:
            raise UserError(f"g needs {self.dim} components for a {self.dim}D model")
        geo = model.geometry
        # ∫ N_a dV per node (mm³): the consistent volume of each node
        vol = np.einsum("qa,eq->ea", geo.N, geo.wdet)
        nodal = np.zeros(model.mesh.n_nodes)
        np.add.at(nodal, model.mesh.conn, vol)
        self.volume = nodal
        self.force = (-self.fluid_density * nodal[:, None] * self.g[None, :]).ravel()

    def evaluate(self, u, t):
        return -self.force.copy(), np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0)

    def energy(self, u, t):
        return -float(self.force @ u)

    def summary(self, u, t):
        return {"buoyancy_N": self.force.reshape(-1, self.dim).sum(axis=0).tolist()}

    def couplings(self):
        return []                           # a dead load: no tangent


class _Obstacle(Term):
    """A rigid obstacle, penalty contact on the listed nodes (default all), frictionless
    or with Coulomb friction.

    Subclasses give the signed distance of points from the obstacle (``_gap``: gaps,
    unit normals into the free side, gap Hessians); each node with gap g ≤ 0 feels the
    force k·|g| along the normal (the gradient of ½ k g²). The penetration left is of the
    order of force / k. ``k`` is one number, or one per listed node (``self.k``).

    ``friction`` = μ > 0 adds Coulomb friction (:func:`fourdp.fe.contact.node_friction`):
    a node in contact sticks to where it touched down, held by a tangential spring of
    ``tangential_stiffness`` k_t (N/mm per node, default k), until the spring's force
    reaches μ × its normal force; then it slips with the force μ p. Each accepted step
    moves the stick points (``commit``) and adds the slip's dissipation.

    ``motion`` moves the obstacle rigidly by a prescribed offset d(t) (mm, piecewise
    linear through the rows (t, d_x, d_y[, d_z]), held outside): lifted, pushed, pulled
    out of a grasp. Gaps and stick points live in the obstacle's own frame, so a node
    stuck to a moving obstacle is carried along. ``history`` keeps, per accepted step,
    the obstacle's ``offset`` and the contact ``force`` on the part (N) — what a
    pull-out's holding force is read from (the ``obstacle_force`` metric) — and with
    friction the normal and the friction force, the nodes sticking and slipping and the
    energy dissipated so far (N·mm).

    ``load`` makes the obstacle a free rigid body from the load's first time on: rows
    (t, F_x, F_y[, F_z]) of the force on it (N, piecewise linear — its weight, a pull),
    held up only by the contact. Its position c is no unknown of the model's: each
    evaluation solves the object's equilibrium Σ R_i(x_i − c) + F = 0 for c (Newton on
    2–3 unknowns) and returns the part's tangent condensed onto it, K_ij = K_i δ_ij −
    K_i (Σ K)⁻¹ K_j (static condensation: exact at the solved c). The body translates
    and does not turn (a symmetric grasp's torques cancel). Where contact cannot hold
    it — nothing touches, friction at its limit — there is no equilibrium: the step
    fails and the run stops at the time the object is lost.
    """

    #: the free body's equilibrium: residual ≤ this × the forces on it, in ≤ FREE_ITERATIONS
    FREE_TOLERANCE, FREE_ITERATIONS = 1e-11, 40

    def __init__(self, stiffness, nodes=None, friction=0.0, tangential_stiffness=None,
                 motion=None, load=None):
        if stiffness <= 0:
            raise UserError(f"stiffness must be > 0, got {stiffness:g}")
        if friction < 0:
            raise UserError(f"friction must be >= 0, got {friction:g}")
        if tangential_stiffness is not None and tangential_stiffness <= 0:
            raise UserError(f"tangential_stiffness must be > 0, got {tangential_stiffness:g}")
        self.stiffness = float(stiffness)
        self.nodes = None if nodes is None else np.asarray(nodes, np.int64)
        self.mu = float(friction)
        self.k_t = float(stiffness if tangential_stiffness is None else tangential_stiffness)
        for key, rows, what in (("motion", motion, "d"), ("load", load, "F")):
            try:
                setattr(self, key, None if rows is None else _motion_rows(rows, what))
            except UserError as exc:
                raise UserError(f"{key} {exc.message}") from None

    @staticmethod
    def contact_fields(table) -> dict:
        """The friction and motion fields of an obstacle's ``[[terms]]`` table."""
        out = dict(friction=table.number("friction", 0.0, nonnegative=True),
                   tangential_stiffness=table.number("tangential_stiffness", None,
                                                     positive=True))
        for key, what in (("motion", "d"), ("load", "F")):
            if key in table:
                try:
                    out[key] = _motion_rows(table.raw(key), what)
                except UserError as exc:
                    raise table.error(key, exc.message) from None
        return out

    @property
    def has_history(self) -> bool:
        """Friction's stick points, a free body's last position (its Newton's start)."""
        return self.mu > 0 or self.load is not None

    def setup(self, model):
        super().setup(model)
        self.nodes = np.arange(model.mesh.n_nodes) if self.nodes is None else self.nodes
        self.body = bodies(model.mesh)
        self.k = self.stiffness
        for key, what, unit in (("motion", "d", "mm"), ("load", "F", "N")):
            rows = getattr(self, key)
            if rows is not None and rows.shape[1] != 1 + self.dim:
                raise UserError(f"{key} needs rows [t, "
                                f"{', '.join(f'{what}_{a} {unit}' for a in 'xyz'[:self.dim])}]"
                                f" for a {self.dim}D model")
        self.restart()

    def restart(self):
        self.stick = self.X[self.nodes].copy()       # where each node stuck (mm, own frame)
        self.dissipated = 0.0                        # N·mm
        self.history: list[dict] = []
        self.c = None                                # a free body's last accepted offset
        self.c_try = None                            # and its latest solved one

    def free(self, t: float) -> bool:
        """Whether the obstacle is a free body at time t (from its load's first time)."""
        return self.load is not None and t >= self.load[0, 0]

    def _rows_at(self, rows, t):
        return np.array([np.interp(t, rows[:, 0], rows[:, 1 + i]) for i in range(self.dim)])

    def _gap(self, x):
        raise NotImplementedError

    def offset(self, t: float, u: np.ndarray | None = None) -> np.ndarray:
        """The obstacle's displacement (mm) from where the table puts it: its ``motion``
        d(t), or — a free body, with the part's displacements u — where the contact
        holds it in equilibrium."""
        if u is not None and self.free(t):
            return self._free_solve(u, t)[0]
        if self.motion is None:
            return np.zeros(self.dim)
        return self._rows_at(self.motion, t)

    def _positions(self, u, t, c=None):
        """The listed nodes' positions in the obstacle's frame (mm)."""
        c = self.offset(t, u) if c is None else c
        return self.X[self.nodes] + u.reshape(-1, self.dim)[self.nodes] - c

    def gaps(self, u, t=0.0):
        """Signed distance (mm) of every listed node from the obstacle (< 0: inside)."""
        return self._gap(self._positions(u, t))[0]

    def node_gaps(self, u, t=0.0):
        return self.nodes, self.gaps(u, t)

    def _friction_at(self, x, g, n, H):
        """(nodes in contact, their tangential forces on the part, tangents, slipping) at
        the listed nodes' positions x in the obstacle's frame and their gaps."""
        on = g <= 0
        f_t, K, slip = node_friction(g[on], n[on], H[on], x[on] - self.stick[on], self.k,
                                     self.k_t, self.mu)
        return self.nodes[on], f_t, K, slip

    def _friction(self, u, t):
        x = self._positions(u, t)
        return self._friction_at(x, *self._gap(x))

    def evaluate(self, u, t):
        if not self.free(t):
            return self._evaluate_at(u, self.offset(t))
        c, (R, rows, cols, vals), (on, B) = self._free_solve(u, t)
        if c is None:
            raise NoEquilibrium(f"{self.kind}: nothing holds the free body at t = {t:g} s")
        # condensed: K_ij = K_i δ_ij − K_i (Σ K)⁻¹ K_j over the nodes in contact
        d = self.dim
        A = B @ np.linalg.pinv(B.sum(axis=0))
        C = -np.einsum("iab,jbc->ijac", A, B)                          # (n, n, d, d)
        dofs = on[:, None] * d + np.arange(d)
        r = np.broadcast_to(dofs[:, None, :, None], C.shape).ravel()
        q = np.broadcast_to(dofs[None, :, None, :], C.shape).ravel()
        return R, np.concatenate([rows, r]), np.concatenate([cols, q]), \
            np.concatenate([vals, C.ravel()])

    def _free_solve(self, u, t):
        """A free body's offset c in equilibrium with the contact at displacements u,
        the contact's (R, rows, cols, vals) there and its nodal blocks (the nodes in
        contact, their tangent blocks K_i (n, dim, dim)); c None when Newton
        finds no equilibrium (the body is not held). Newton starts where the last
        solve ended (the iterates of a step are close), and again from the last
        accepted step's offset: a diverging Newton iterate of the part may have sent
        the body far."""
        accepted = self.offset(self.load[0, 0]) if self.c is None else self.c
        for start in ([self.c_try] if self.c_try is not None else []) + [accepted]:
            c, out, blocks = self._free_newton(u, t, start.copy())
            if c is not None:
                self.c_try = c
                return c, out, blocks
        self.c_try = None
        return None, out, blocks

    def _free_newton(self, u, t, c):
        d = self.dim
        F = self._rows_at(self.load, t)
        for _ in range(self.FREE_ITERATIONS):
            out = self._evaluate_at(u, c)
            R, rows, cols, vals = out
            # nodal contact: every triplet lies in one node's block
            on, slot = np.unique(rows // d, return_inverse=True)
            B = np.zeros((on.size, d, d))
            np.add.at(B, (slot, rows % d, cols % d), vals)
            K_sum = B.sum(axis=0)
            imbalance = R.reshape(-1, d).sum(axis=0) + F
            scale = np.abs(R).sum() + np.abs(F).sum()
            if np.abs(imbalance).max() <= self.FREE_TOLERANCE * max(scale, 1e-300):
                return c, out, (on, B)
            if np.any(K_sum):
                c = c + np.linalg.lstsq(K_sum, imbalance, rcond=1e-12)[0]
                continue
            # touching nothing: carried along the load until the nearest node touches
            # (gaps are distances: moving by the least one overshoots none)
            g = self._gap(self._positions(u, None, c))[0]
            if not np.any(F) or g.min() <= 0 or g.min() > 1e3 * np.ptp(self.X, axis=0).max():
                break
            c = c + g.min() * F / np.linalg.norm(F)
        return None, out, (on, B)

    def _evaluate_at(self, u, c):
        """The contact's residual and tangent triplets with the obstacle at offset c."""
        x = self._positions(u, None, c)
        g, n, H = self._gap(x)
        if np.ndim(self.k) == 0:
            R, rows, cols, vals = node_obstacle(self.nodes, g, n, H, self.k, u.size)
        else:
            # one stiffness per node: the unit-stiffness penalty, scaled node by node
            on = g <= 0
            R, rows, cols, vals = node_obstacle(self.nodes[on], g[on], n[on], H[on], 1.0,
                                                u.size)
            k = self.k[on]
            R.reshape(-1, self.dim)[self.nodes[on]] *= k[:, None]
            vals = vals * np.repeat(k, self.dim * self.dim)
        if self.mu == 0:
            return R, rows, cols, vals
        nodes, f_t, K, _ = self._friction_at(x, g, n, H)
        R.reshape(-1, self.dim)[nodes] -= f_t
        dofs = nodes[:, None] * self.dim + np.arange(self.dim)[None]
        return (R, np.concatenate([rows, np.repeat(dofs, self.dim, axis=1).ravel()]),
                np.concatenate([cols, np.tile(dofs, (1, self.dim)).ravel()]),
                np.concatenate([vals, K.ravel()]))

    def commit(self, u, t):
        free = self.free(t)
        if free:                      # in equilibrium at u; at the edge of losing it,
            if self.c_try is None:    # where the step's last evaluation held it
                raise SolverError(f"{self.kind}: a converged step at t = {t:g} s without "
                                  "the free body's equilibrium", time=t)
            last = self.c_try.copy()
            self.c = self._free_solve(u, t)[0]
            self.c = last if self.c is None else self.c
        c = self.c if free else self.offset(t)
        entry = dict(time=float(t), offset=c.copy())
        if self.mu == 0:              # (the foundation floor's force is its own evaluate's)
            R = self._evaluate_at(u, c)[0] if free else self.evaluate(u, t)[0]
            entry["force"] = -R.reshape(-1, self.dim).sum(axis=0)
        else:                         # nodal contact: normal plus friction, one state
            x = self._positions(u, t, c)
            g, n, H = self._gap(x)
            nodes, f_t, _, slip = self._friction_at(x, g, n, H)
            p = self.k * np.maximum(-g, 0.0)
            self.stick, slid = friction_return(g, n, H, x, self.stick, self.k, self.k_t,
                                               self.mu)
            self.dissipated += float(np.sum(self.mu * p * slid))
            entry.update(force=(p[:, None] * n).sum(axis=0) + f_t.sum(axis=0),
                         normal_force=float(p.sum()), friction_force=f_t.sum(axis=0),
                         sticking=nodes[~slip], slipping=nodes[slip],
                         dissipated=self.dissipated)
        self.history.append(entry)

    def energy(self, u, t):
        g = np.minimum(self.gaps(u, t), 0.0)
        return 0.5 * float(np.sum(self.k * g * g))

    def couplings(self):
        # a node's gap depends on its own position; friction's slip tangent is
        # unsymmetric, so a model with friction keeps the sparse path, as does a free
        # body, whose condensed tangent couples every node it touches
        return None if self.mu > 0 or self.load is not None else self.nodes[:, None]

    def contact(self, u, t=0.0) -> dict:
        """What the obstacle feels at displacement u: ``force`` (N, the sum of the contact
        forces on the part, so the obstacle carries −force), the same per body
        (``body_forces`` (nbodies, dim)), the ``nodes`` in contact, their ``gaps`` (mm)
        and ``positions``; with friction also the ``friction_force`` (N, part of
        ``force``) and the nodes ``sticking`` and ``slipping`` at the last accepted step
        (before the first: against the as-printed stick points)."""
        f = -self.evaluate(u, t)[0].reshape(-1, self.dim)
        g = self.gaps(u, t)
        touching = self.nodes[g < 0]
        per_body = np.zeros((self.body.max() + 1, self.dim))
        np.add.at(per_body, self.body, f)
        out = dict(force=f.sum(axis=0), body_forces=per_body, nodes=touching, gaps=g[g < 0],
                   positions=self.X[touching] + u.reshape(-1, self.dim)[touching])
        if self.mu > 0:
            nodes, f_t, _, slip = self._friction(u, t)
            state = self.history[-1] if self.history else dict(sticking=nodes[~slip],
                                                                slipping=nodes[slip])
            out.update(friction_force=f_t.sum(axis=0), sticking=state["sticking"],
                       slipping=state["slipping"])
        return out

    def summary(self, u, t):
        """The contact force (N) on the part and on the obstacle, nodes in contact and
        the deepest penetration (mm) — for the run summary; with friction its force, the
        nodes sticking and slipping and the energy dissipated (N·mm = mJ)."""
        c = self.contact(u, t)
        out = {"force_on_part_N": c["force"].tolist(),
               "force_on_obstacle_N": (-c["force"]).tolist(),
               "nodes_in_contact": int(c["nodes"].size),
               "max_penetration_mm": float(-c["gaps"].min()) if c["gaps"].size else 0.0}
        if self.motion is not None or self.load is not None:
            out["offset_mm"] = (self.history[-1]["offset"] if self.history
                                else self.offset(t, u)).tolist()
        if self.mu > 0:
            out.update(friction_force_N=c["friction_force"].tolist(),
                       nodes_sticking=int(c["sticking"].size),
                       nodes_slipping=int(c["slipping"].size),
                       dissipated_mJ=self.dissipated)
        return out


def _motion_rows(rows, what: str = "d") -> np.ndarray:
    """An obstacle's ``motion`` (what = "d", mm) or ``load`` ("F", N) as an array
    (k, 1 + dim): at least two rows [t, d_x, d_y(, d_z)] of one length, times increasing
    (the error says what, its caller where)."""
    unit = "mm" if what == "d" else "N"
    if not (isinstance(rows, (list, tuple, np.ndarray)) and len(rows) >= 2 and all(
            isinstance(r, (list, tuple, np.ndarray)) and len(r) == len(rows[0]) in (3, 4)
            and all(isinstance(v, (int, float, np.number)) and not isinstance(v, bool)
                    for v in r) for r in rows)):
        raise UserError(f"must be at least two rows [t s, {what}_x {unit}, {what}_y {unit}"
                        f"(, {what}_z {unit})] of one length")
    motion = np.asarray(rows, float)
    if np.any(np.diff(motion[:, 0]) <= 0):
        raise UserError("times (first column) must increase")
    return motion


class RigidPlane(_Obstacle):
    """A rigid half-space {x : (x − p)·n ≥ 0}: gap g = (X + u − p)·n, tangent k n nᵀ;
    frictionless or with Coulomb friction (``friction``, :class:`_Obstacle`).

    ``foundation`` = k_f (N/mm³, 2D) instead of ``stiffness``: an elastic floor (a
    Winkler foundation), whose pressure k_f·δ (δ the depth below the plane) acts on the
    part's boundary where it faces the floor, integrated exactly along the deformed
    element edges (:func:`foundation_energy`). A uniform penetration of a face is met by
    the pressure's consistent load on any mesh, and a corner pressed in meets the floor
    over the wedge it sinks, so the force grows as δ² there: nodal penalties would make
    a curling strip's tip a point spring whose stiffness depends on the mesh."""

    kind = "rigid_plane"

    @classmethod
    def from_table(cls, table, select_nodes):
        point = table.vector("point")
        normal = table.vector("normal", length=len(point))
        if not np.any(normal):
            raise table.error("normal", "must not be the zero vector")
        if ("stiffness" in table) == ("foundation" in table):
            raise table.error("stiffness", "give stiffness = ... (N/mm per node) or "
                              "foundation = ... (N/mm³), one of them")
        k = table.number("stiffness", None, positive=True)
        k_f = table.number("foundation", None, positive=True)
        if k_f is not None and "nodes" in table:
            raise table.error("nodes", "is for stiffness; a foundation acts on the whole "
                              "boundary facing the floor")
        nodes = select_nodes(table, "nodes") if "nodes" in table else None
        friction = cls.contact_fields(table)
        for key in ("friction", "motion", "load"):
            if k_f is not None and key in table:
                raise table.error(key, "is for stiffness (nodal contact); a foundation "
                                  "floor is frictionless and fixed")
        table.finish()
        return cls(point, normal, k, nodes, foundation=k_f, **friction)

    def __init__(self, point, normal, stiffness=None, nodes=None, foundation=None,
                 friction=0.0, tangential_stiffness=None, motion=None, load=None):
        if (stiffness is None) == (foundation is None):
            raise UserError("rigid_plane needs stiffness (N/mm per node) or foundation "
                            "(N/mm³), one of them")
        if foundation is not None and foundation <= 0:
            raise UserError(f"foundation must be > 0, got {foundation:g}")
        if foundation is not None and (friction > 0 or motion is not None or load is not None):
            raise UserError("rigid_plane: friction, motion and load need stiffness (nodal "
                            "contact); a foundation floor is frictionless and fixed")
        super().__init__(1.0 if stiffness is None else stiffness, nodes, friction,
                         tangential_stiffness, motion, load)
        self.foundation = None if foundation is None else float(foundation)
        n = np.asarray(normal, float)
        self.normal = n / np.linalg.norm(n)
        self.point = np.asarray(point, float)

    def setup(self, model):
        if self.foundation is not None and model.mesh.dim != 2:
            raise UserError("rigid_plane: foundation is implemented in 2D only; give "
                            "stiffness (N/mm per node) in 3D")
        super().setup(model)
        if self.point.size != self.dim:
            raise UserError(f"point needs {self.dim} coordinates for a {self.dim}D model")
        if self.foundation is not None:
            self.edges = boundary_edges(model.mesh)
            self.nodes = np.unique(self.edges)
            self.width = float(model.width)

    def _gap(self, x):
        return plane_gap(x, self.point, self.normal)

    def _edges_below(self, u):
        """The boundary edges that reach below the plane, and their deformed nodes."""
        x = self.X + u.reshape(-1, self.dim)
        xe = x[self.edges]                                             # (ne, m, 2)
        depth = -(xe - self.point) @ self.normal
        # a quadratic edge may dip below between nodes: its extremum counts too
        below = depth.max(axis=1) >= 0        # touching counts: a face resting on the
                                              # floor keeps a regular tangent
        if self.edges.shape[1] == 3:
            d0, d1, d2 = depth.T
            curv = d0 - 2 * d1 + d2
            with np.errstate(divide="ignore", invalid="ignore"):
                xi = np.where(curv < 0, 0.5 * (d0 - d2) / curv, 0.0)
            peak = d1 + 0.5 * (d2 - d0) * xi + 0.5 * curv * xi ** 2
            below |= (np.abs(xi) < 1) & (peak > 0)
        on = np.flatnonzero(below)
        return on, xe[on]

    def evaluate(self, u, t):
        if self.foundation is None:
            return super().evaluate(u, t)
        R = np.zeros_like(u)
        on, xe = self._edges_below(u)
        if on.size == 0:
            z = np.zeros(0, np.int64)
            return R, z, z, np.zeros(0)
        _, g, H = foundation_energy(xe, self.point, self.normal,
                                    self.foundation * self.width)
        m = self.edges.shape[1]
        dofs = (self.edges[on][:, :, None] * self.dim + np.arange(self.dim)).reshape(on.size, -1)
        np.add.at(R, dofs.ravel(), g.ravel())
        rows = np.repeat(dofs, m * self.dim, axis=1).ravel()
        cols = np.tile(dofs, (1, m * self.dim)).ravel()
        return R, rows, cols, H.ravel()

    def couplings(self):
        return super().couplings() if self.foundation is None else self.edges

    def energy(self, u, t):
        if self.foundation is None:
            return super().energy(u, t)
        on, xe = self._edges_below(u)
        if on.size == 0:
            return 0.0
        return float(foundation_energy(xe, self.point, self.normal,
                                       self.foundation * self.width)[0].sum())


#: 3-point Gauss–Legendre on [−1, 1]: exact for the degree-5 integrand δ² (x_ξ·t) of a
#: quadratic edge between the points where δ or x_ξ·t change sign
_GAUSS3 = (np.array([-np.sqrt(0.6), 0.0, np.sqrt(0.6)]), np.array([5.0, 8.0, 5.0]) / 9.0)


def _edge_shapes(m: int, xi: np.ndarray):
    """Lagrange shape functions of an edge of m equally spaced nodes on ξ ∈ [−1, 1] and
    their ξ-derivatives at points ``xi`` (any shape): (..., m) each."""
    if m == 2:
        N = np.stack([(1 - xi) / 2, (1 + xi) / 2], axis=-1)
        dN = np.stack([np.full_like(xi, -0.5), np.full_like(xi, 0.5)], axis=-1)
    elif m == 3:
        N = np.stack([xi * (xi - 1) / 2, 1 - xi ** 2, xi * (xi + 1) / 2], axis=-1)
        dN = np.stack([xi - 0.5, -2 * xi, xi + 0.5], axis=-1)
    else:
        raise UserError("a foundation needs linear or quadratic element edges")
    return N, dN


def _roots_inside(c0, c1, c2):
    """Real roots of c0 + c1 ξ + c2 ξ² in (−1, 1), edge by edge: (ne, 2), NaN where
    there is none."""
    out = np.full((c0.size, 2), np.nan)
    lin = np.abs(c2) <= 1e-14 * (np.abs(c1) + np.abs(c0) + 1e-300)
    with np.errstate(divide="ignore", invalid="ignore"):
        out[lin, 0] = -c0[lin] / c1[lin]
        q = ~lin
        disc = c1[q] ** 2 - 4 * c2[q] * c0[q]
        s = np.sqrt(np.where(disc >= 0, disc, np.nan))
        out[q, 0] = (-c1[q] - s) / (2 * c2[q])
        out[q, 1] = (-c1[q] + s) / (2 * c2[q])
    out[~(np.abs(out) < 1)] = np.nan
    return out


def foundation_energy(xe: np.ndarray, point, normal, modulus: float):
    """Energy, gradient and Hessian of a Winkler floor on deformed boundary edges.

    E = ½ k Σ_edges ∫ δ₊² (x_ξ·t)₊ dξ, with δ = −(x(ξ) − p)·n the depth below the plane,
    t = n turned clockwise (so x_ξ·t dξ = −n_out·n ds is the edge's extent over the
    floor where its outward normal faces it), k the foundation modulus × the model's
    width. Each edge is cut where δ or x_ξ·t change sign and every piece integrated
    exactly (3-point Gauss), so E is the continuous floor's energy whatever the mesh.

    ``xe`` (ne, m, 2) the edges' deformed nodes; returns E (ne,), its gradient
    (ne, m·2) and Hessian (ne, m·2, m·2) in the nodes' coordinates (x₀, y₀, x₁, …).
    """
    n = np.asarray(normal, float)
    t = np.array([n[1], -n[0]])
    ne, m, _ = xe.shape
    depth = -(xe - point) @ n                                          # (ne, m) nodal δ
    along = xe @ t                                                     # (ne, m) x·t
    # δ(ξ) and s(ξ) = x_ξ·t as polynomials in ξ (Lagrange nodes at −1, 0, 1 or −1, 1)
    if m == 3:
        d0, d1, d2 = depth.T
        cuts_d = _roots_inside(d1, 0.5 * (d2 - d0), 0.5 * (d0 - 2 * d1 + d2))
        a0, a1, a2 = along.T
        # s = ½(a2 − a0) + (a0 − 2a1 + a2) ξ
        cuts_s = _roots_inside(0.5 * (a2 - a0), a0 - 2 * a1 + a2, np.zeros(ne))[:, :1]
        cuts = np.hstack([cuts_d, cuts_s])
    else:
        d0, d1 = depth.T
        cuts = _roots_inside(0.5 * (d0 + d1), 0.5 * (d1 - d0), np.zeros(ne))[:, :1]
    ends = np.hstack([np.full((ne, 1), -1.0), cuts, np.full((ne, 1), 1.0)])
    ends = np.sort(np.where(np.isnan(ends), 1.0, ends), axis=1)        # pieces (ne, P)
    lo, hi = ends[:, :-1], ends[:, 1:]
    gx, gw = _GAUSS3
    half = 0.5 * (hi - lo)                                             # (ne, P)
    xi = 0.5 * (hi + lo)[..., None] + half[..., None] * gx             # (ne, P, 3)
    w = (half[..., None] * gw).reshape(ne, -1)                         # (ne, Q)
    N, dN = _edge_shapes(m, xi.reshape(ne, -1))                        # (ne, Q, m)
    delta = np.einsum("eqa,ea->eq", N, depth)
    s = np.einsum("eqa,ea->eq", dN, along)
    dp, sp = np.maximum(delta, 0.0), np.maximum(s, 0.0)
    on_d, on_s = (delta >= 0).astype(float), (s > 0).astype(float)
    E = 0.5 * modulus * np.sum(w * dp ** 2 * sp, axis=1)
    # ∂δ/∂x_a = −N_a n, ∂s/∂x_a = N'_a t
    gN = -np.einsum("eq,eqa->eqa", w * dp * sp, N)                     # coefficient of n
    gT = 0.5 * np.einsum("eq,eqa->eqa", w * dp ** 2 * on_s, dN)        # coefficient of t
    grad = modulus * (gN.sum(axis=1)[..., None] * n + gT.sum(axis=1)[..., None] * t)
    NN = np.einsum("eq,eqa,eqb->eab", w * on_d * sp, N, N)
    ND = np.einsum("eq,eqa,eqb->eab", w * dp * on_s, N, dN)           # N_a N'_b
    H = modulus * (NN[:, :, None, :, None] * np.outer(n, n)[None, None, :, None, :]
                   - ND[:, :, None, :, None] * np.outer(n, t)[None, None, :, None, :]
                   - ND.transpose(0, 2, 1)[:, :, None, :, None]
                   * np.outer(t, n)[None, None, :, None, :])
    return E, grad.reshape(ne, m * 2), H.reshape(ne, m * 2, m * 2)


class RigidCylinder(_Obstacle):
    """A rigid disc (2D) or cylinder about a unit axis (3D, default z: across the width),
    the object a gripper closes on: gap g = ρ − r, ρ the distance from the axis; tangent
    k (n nᵀ + g (P − n nᵀ)/ρ); frictionless or with Coulomb friction (``friction``)."""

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
        friction = cls.contact_fields(table)
        table.finish()
        return cls(center, radius, k, axis, nodes, **friction)

    def __init__(self, center, radius, stiffness, axis=None, nodes=None, friction=0.0,
                 tangential_stiffness=None, motion=None, load=None):
        if radius <= 0:
            raise UserError(f"radius must be > 0, got {radius:g}")
        super().__init__(stiffness, nodes, friction, tangential_stiffness, motion, load)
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
        d = out["positions"][:, :2] - (self.center + self.offset(t))[:2]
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
    """Self-contact: a 2D part's boundary nodes against its own boundary segments
    (node-to-segment penalty, :mod:`fourdp.fe.contact`), a 3D hex part's against its own
    boundary triangles (node-to-face, :mod:`fourdp.fe.contact3d`).

    ``friction`` = μ > 0 (2D and 3D): a node in contact sticks to the point of the boundary it
    touched at the last accepted step, held within its facet's plane by a tangential spring
    ``tangential_stiffness`` (default the stiffness) up to μ × its normal force, then
    slips (:func:`~fourdp.fe.contact.facet_friction`); each accepted step moves the
    stick points, and ``history`` keeps the friction force, the nodes sticking and
    slipping and the energy dissipated. A contact's first step is frictionless (it has
    no stick point yet).

    ``exclude`` (mm): segments closer than this to a node in the as-printed shape are never
    its partners (the node's own and neighbouring segments, the opposite face of a thin
    strip), on the same body only — default 1.5 × the thickness (the thinnest wall as
    printed, :func:`~fourdp.fe.contact.wall_thickness`; a block's height only where no wall
    is thin); ``depth`` (mm): the deepest penetration still recognised as contact (default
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
        mu = table.number("friction", 0.0, nonnegative=True)
        k_t = table.number("tangential_stiffness", None, positive=True)
        table.finish()
        return cls(k, exclude, depth, nodes, mu, k_t)

    def __init__(self, stiffness, exclude=None, depth=None, nodes=None, friction=0.0,
                 tangential_stiffness=None):
        if stiffness <= 0:
            raise UserError(f"stiffness must be > 0, got {stiffness:g}")
        if friction < 0:
            raise UserError(f"friction must be >= 0, got {friction:g}")
        self.stiffness = float(stiffness)
        self.mu = float(friction)
        self.k_t = float(stiffness if tangential_stiffness is None else tangential_stiffness)
        self.exclude = exclude
        self.depth = depth
        self.only = None if nodes is None else np.asarray(nodes, np.int64)

    def setup(self, model):
        super().setup(model)
        mesh = model.mesh
        if mesh.dim == 3:
            self.surface = boundary_surface(mesh)
            self.tri = self.surface.tri
            nodes = np.unique(self.tri)
        else:
            self.seg = boundary_segments(mesh)
            nodes, adjacent = boundary_node_segments(self.seg, mesh.n_nodes)
        keep = np.ones(nodes.size, bool) if self.only is None else np.isin(nodes, self.only)
        if not keep.any():                             # restrict the nodes that probe
            raise UserError("nodes selects no boundary node")
        self.nodes = nodes[keep]
        if mesh.dim == 2:
            self.adjacent = np.ascontiguousarray(adjacent[keep])
        self.step = 1e-7 * float(np.ptp(mesh.X, axis=0).max())   # the FD tangents' step
        self.body = bodies(mesh)
        thickness = wall_thickness(mesh.X, self.facets, self.body) or \
            min(float(np.ptp(mesh.X[self.body == b, 1])) for b in range(self.body.max() + 1))
        self.exclude_mm = float(self.exclude) if self.exclude else 1.5 * thickness
        self.depth_mm = float(self.depth) if self.depth else 0.5 * thickness
        self.restart()

    def pairs(self, u):
        """(segment (nb,), gap (nb,)) of each probing boundary node; segment −1: none (3D:
        the triangle)."""
        if self.dim == 3:
            return self._pairs3(u)[:2]
        x = self.X + u.reshape(-1, 2)
        pair = np.empty(self.nodes.size, np.int64)
        gap = np.empty(self.nodes.size)
        node_segment_pairs(x, self.X, self.body, self.seg, self.nodes, self.adjacent, self.depth_mm,
                           self.exclude_mm, pair, gap)
        return pair, gap

    @property
    def has_history(self) -> bool:
        return self.mu > 0

    def restart(self):
        """A run starts with no node held to a triangle (3D, :func:`node_triangle_pairs`)
        and none stuck (friction)."""
        if self.dim == 3:
            self.held = np.full(self.nodes.size, -1, np.int64)
        self.stick_facet = np.full(self.nodes.size, -1, np.int64)
        self.stick_lam = np.zeros((self.nodes.size, self.dim))
        self.dissipated = 0.0                         # N·mm
        self.history: list[dict] = []

    @property
    def facets(self) -> np.ndarray:
        """The boundary's segments (2D) or triangles (3D)."""
        return self.tri if self.dim == 3 else self.seg

    def _friction(self, x, pair, gap):
        return facet_friction(x, self.facets, self.nodes, pair, gap, self.stick_facet,
                              self.stick_lam, self.stiffness, self.k_t, self.mu, x.size,
                              self.step)

    def commit(self, u, t):
        if self.mu == 0:
            return
        x = self.X + u.reshape(-1, self.dim)
        pair, gap = self.pairs(u)
        R, _, _, _, slipping, force = self._friction(x, pair, gap)
        self.stick_facet, self.stick_lam, slid = facet_stick_return(
            x, self.facets, self.nodes, pair, gap, self.stick_facet, self.stick_lam,
            self.stiffness, self.k_t, self.mu)
        self.dissipated += float(np.sum(self.mu * self.stiffness * np.abs(gap) * slid))
        on = pair >= 0
        self.history.append(dict(time=float(t), normal_force=float(self.stiffness
                                                                    * np.sum(-gap[on])),
                                 friction_force=float(force.sum()),
                                 sticking=self.nodes[on & ~slipping & (force > 0)],
                                 slipping=self.nodes[slipping], dissipated=self.dissipated))

    def _pairs3(self, u):
        out = node_triangle_pairs(self.X + u.reshape(-1, 3), self.X, self.body, self.surface,
                                  self.nodes, self.depth_mm, self.exclude_mm, self.held)
        self.held = out[0]
        return out

    def evaluate(self, u, t):
        x = self.X + u.reshape(-1, self.dim)
        if self.dim == 3:
            pair, gap, feature = self._pairs3(u)
            R, rows, cols, vals = node_triangle_penalty(x, self.tri, self.nodes, pair, gap,
                                                        feature, self.stiffness, u.size,
                                                        self.step)
        else:
            pair, gap = self.pairs(u)
            m = int(np.count_nonzero(pair >= 0))
            R = np.zeros(u.size)
            rows = np.empty(36 * m, np.int64)
            cols = np.empty(36 * m, np.int64)
            vals = np.empty(36 * m)
            node_segment_penalty(x, self.seg, self.nodes, pair, gap, self.stiffness, R,
                                 rows, cols, vals)
        if self.mu == 0:
            return R, rows, cols, vals
        Rf, fr, fc, fv, _, _ = self._friction(x, pair, gap)
        return R + Rf, np.concatenate([rows, fr]), np.concatenate([cols, fc]), \
            np.concatenate([vals, fv])

    def energy(self, u, t):
        gap = self.pairs(u)[1]
        return 0.5 * self.stiffness * float(np.sum(gap * gap))

    def contact(self, u, t=0.0) -> dict:
        """``nodes`` in contact, their ``gaps`` (mm), the contact ``forces`` on every node
        (nn, 2; N, summing to zero) and the ``force`` (N): the sum of their magnitudes
        over the probing nodes, the total normal force carried."""
        pair, gap = self.pairs(u)
        R = self.evaluate(u, t)[0].reshape(-1, self.dim)
        on = pair >= 0
        return dict(nodes=self.nodes[on], gaps=gap[on], forces=-R,
                    force=float(self.stiffness * np.sum(-gap[on])))

    def summary(self, u, t):
        """The total normal contact force (N), nodes in contact, deepest penetration."""
        c = self.contact(u, t)
        out = {"normal_force_N": c["force"], "nodes_in_contact": int(c["nodes"].size),
               "max_penetration_mm": float(-c["gaps"].min()) if c["gaps"].size else 0.0}
        if self.mu > 0 and self.history:
            last = self.history[-1]
            out.update(friction_force_N=last["friction_force"],
                       nodes_sticking=int(last["sticking"].size),
                       nodes_slipping=int(last["slipping"].size), dissipated_mJ=self.dissipated)
        return out


@fourdp.hookimpl
def fourdp_register_terms():
    return [NodalSprings, RigidJaw, Buoyancy, RigidPlane, RigidCylinder, SelfContact]
