"""Model = mesh + subregions + constraints + loads; the physics both integrators share.

The Python counterparts of the paper's functions:

=====================  ==========================================
paper (MATLAB)         fourdp
=====================  ==========================================
``meshObject``         :func:`fourdp.fe.mesh.strip_mesh`
``setSubregion``       :meth:`Model.set_subregion`
``applyConstraint``    :meth:`Model.fix`, :meth:`Model.prescribe`, :meth:`Model.tie`
``runSimulation``      :meth:`Model.simulate`
``calculateDeformation``  metric plugins (``fourdp_register_metrics``)
=====================  ==========================================
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from ..plugins import checks as plugin_checks
from ..errors import UserError
from ..stimuli.materials import Material
from .assembly import assemble_matrix, element_dofs
from .constitutive import kelvin_voigt_stress
from .constraints import Constraints, History
from .elements import reference_geometry
from .kernels import deformation, green_strain_rate, internal_force, tangent_blocks
from .mesh import Mesh


@dataclass
class SolverOptions:
    """Integrator settings. Defaults follow the paper where it says (ode23: RelTol 1e-3,
    AbsTol 1e-6; Baumgarte α = 2000)."""

    integrator: str = "implicit"      # "implicit" | "paper"
    inertia: bool = False             # implicit only: dynamic (True) or quasi-static
    rtol: float = 1e-3
    atol: float = 1e-6                # mm (paper integrator); implicit: scaled by length
    dt_initial: float | None = None
    dt_max: float | None = None
    max_newton: int = 15
    baumgarte_alpha: float = 2000.0
    max_steps: int = 100000
    linear_solver: str = "auto"       # implicit: a fourdp.fe.linsolve strategy, or by size
    newton_start: str = "cubic"       # implicit: "cubic" (through four accepted states) or
                                      # "predictor" (the step's quadratic error predictor)


@dataclass
class Loads:
    """Dead loads: a uniform body acceleration (gravity) and nodal forces (N)."""

    gravity: np.ndarray | None = None                  # (dim,) mm/s²
    nodal: list[tuple[np.ndarray, np.ndarray]] = field(default_factory=list)


class Model:
    """A discretised 4D-printed part ready to simulate.

    Build it from a mesh, give every element a material with :meth:`set_subregion`, add
    constraints and loads, then :meth:`simulate`.
    """

    def __init__(self, mesh: Mesh, *, plane: str = "strain", width: float = 1.0,
                 stimulus_zz: bool = False, name: str = "model"):
        if plane not in ("strain", "stress"):
            raise UserError(f"unknown plane {plane!r}; allowed: strain, stress")
        if width <= 0:
            raise UserError(f"width must be > 0, got {width:g}")
        self.name = name
        self.mesh = mesh
        self.plane = plane
        self.width = float(width)
        self.stimulus_zz = bool(stimulus_zz)
        self.materials: list[Material] = []
        self.element_material = np.full(mesh.n_elements, -1, dtype=np.int64)
        self.constraints = Constraints(mesh.dim)
        self.loads = Loads()
        self.fixed_part: np.ndarray | None = None     # node indices of a "fixed part"
        self.terms: list = []                         # extra physics (fourdp.fe.terms)
        self._cache: dict = {}

    # -- building -----------------------------------------------------------------------
    def set_subregion(self, elements, material: Material) -> None:
        """Assign ``material`` to elements (indices or the name of an element set)."""
        if isinstance(elements, str):
            elements = self.mesh.element_set(elements)
        elements = np.asarray(elements, dtype=np.int64)
        if material not in self.materials:
            self.materials.append(material)
        self.element_material[elements] = self.materials.index(material)
        self._cache.clear()

    def _nodes(self, nodes) -> np.ndarray:
        return self.mesh.node_set(nodes) if isinstance(nodes, str) else np.asarray(nodes)

    def fix(self, nodes, axes=None, label: str = "") -> None:
        """Hold nodes (indices or a node-set name) in place along ``axes`` (default all)."""
        axes = list(range(self.mesh.dim)) if axes is None else list(axes)
        self.constraints.fix(self._nodes(nodes), axes, label or str(nodes))
        self._cache.clear()

    def prescribe(self, nodes, axis: int, history: History, label: str = "") -> None:
        """Prescribe the displacement history of ``nodes`` along one axis (mm)."""
        self.constraints.prescribe(self._nodes(nodes), [axis], history, label or str(nodes))
        self._cache.clear()

    def tie(self, nodes_a, nodes_b, axes=None, label: str = "") -> None:
        axes = list(range(self.mesh.dim)) if axes is None else list(axes)
        self.constraints.tie(self._nodes(nodes_a), self._nodes(nodes_b), axes, label)
        self._cache.clear()

    def add_term(self, term) -> None:
        """Add a physics term (springs, contact, … see :mod:`fourdp.fe.terms`)."""
        term.setup(self)
        self.terms.append(term)
        self._cache.clear()

    def term_residual(self, u: np.ndarray, t: float):
        """Sum of the terms' residuals and their tangent triplets (rows, cols, values)."""
        R = np.zeros(self.mesh.n_dofs)
        rows, cols, vals = [], [], []
        for term in self.terms:
            r, i, j, v = plugin_checks.term_evaluate(term, u, t, self.mesh.n_dofs)
            R += r
            rows.append(i)
            cols.append(j)
            vals.append(v)
        if not rows:
            return R, np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0)
        return R, np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)

    def add_gravity(self, g) -> None:
        self.loads.gravity = np.asarray(g, float)
        self._cache.clear()

    def add_nodal_force(self, nodes, force) -> None:
        """A force (N) applied at every node of the set."""
        self.loads.nodal.append((self._nodes(nodes), np.asarray(force, float)))
        self._cache.clear()

    # -- discretisation (cached) ---------------------------------------------------------
    def check(self) -> None:
        if np.any(self.element_material < 0):
            bad = int(np.flatnonzero(self.element_material < 0)[0])
            raise UserError(f"element {bad} has no material: every element needs a subregion")

    @property
    def geometry(self):
        if "geometry" not in self._cache:
            self._cache["geometry"] = reference_geometry(self.mesh.family, self.mesh.X,
                                                         self.mesh.conn, self.width)
        return self._cache["geometry"]

    @property
    def edofs(self) -> np.ndarray:
        if "edofs" not in self._cache:
            self._cache["edofs"] = element_dofs(self.mesh.conn, self.mesh.dim)
        return self._cache["edofs"]

    def mass_matrix(self, lumped: bool = False) -> sp.csr_matrix:
        """Consistent mass ∫ρ NᵀN dV (tonne), or its row-sum lumping (the paper's)."""
        key = ("mass", lumped)
        if key not in self._cache:
            self.check()
            g = self.geometry
            rho = np.array([m.density for m in self.materials])[self.element_material]
            Me = np.einsum("qa,qb,eq->eab", g.N, g.N, g.wdet * rho[:, None])
            Me = np.kron(Me, np.eye(self.mesh.dim)[None])
            M = assemble_matrix(Me, self.edofs, self.mesh.n_dofs)
            if lumped:
                diag = np.asarray(M.sum(axis=1)).ravel()
                if np.any(diag <= 0):
                    raise UserError("row-sum lumping gives a non-positive nodal mass")
                M = sp.diags(diag).tocsr()
            self._cache[key] = M
        return self._cache[key]

    def external_force(self, t: float, lumped: bool = False) -> np.ndarray:
        """Dead loads as a nodal force vector (N)."""
        f = np.zeros(self.mesh.n_dofs)
        if self.loads.gravity is not None:
            g = np.tile(self.loads.gravity, self.mesh.n_nodes)
            f += self.mass_matrix(lumped) @ g
        for nodes, force in self.loads.nodal:
            f2 = f.reshape(-1, self.mesh.dim)
            f2[nodes] += force
        return f

    def fixed_nodes(self) -> np.ndarray:
        """Nodes held in place by a ``fix`` constraint: the model's fixed part."""
        if self.fixed_part is not None:
            return np.asarray(self.fixed_part)
        dofs = [g.dofs.ravel() for g in self.constraints.groups if g.kind == "fix"]
        if not dofs:
            return np.zeros(0, np.int64)
        return np.unique(np.concatenate(dofs) // self.mesh.dim)

    def characteristic_length(self) -> float:
        return float(np.ptp(self.mesh.X, axis=0).max())

    # -- material state at a time --------------------------------------------------------
    def material_state(self, t: float) -> "MaterialState":
        """Per-element Lamé constants, viscous time constant and eigenstrain at time t."""
        if "checked" not in self._cache:            # once per model (cleared with it)
            self.check()
            self._cache["checked"] = True
        dim = self.mesh.dim
        nm = len(self.materials)
        per = np.zeros((nm, 5))                     # λ, μ, τ, zz and its rate
        lam_m, mu_m, tau_m, zz_m, zzr_m = per.T
        e4_m = np.zeros((nm, dim, dim))             # ε⁴ᴰ and its rate per material
        e4r_m = np.zeros((nm, dim, dim))
        plane_stress = dim == 2 and self.plane == "stress"
        axes = np.arange(dim)
        for k, mat in enumerate(self.materials):
            E, nu, c, eps, rate = plugin_checks.material_at(mat, t)   # checked
            # the formulas of constitutive.lame on floats (a step calls this once per
            # material: numpy's 0-d arrays cost more than the arithmetic)
            lam = nu * E / ((1.0 + nu) * (1.0 - 2.0 * nu))
            mu = E / (2.0 * (1.0 + nu))
            if plane_stress:
                lam = 2.0 * lam * mu / (lam + 2.0 * mu)
            lam_m[k], mu_m[k] = lam, mu
            tau_m[k] = c / E
            if mat.orientation_deg == 0.0:           # R = I: R diag Rᵀ is the diagonal
                e4_m[k, axes, axes] = eps[:dim]
                e4r_m[k, axes, axes] = rate[:dim]
            else:
                R = _rotation(mat.orientation_deg, dim)
                e4_m[k] = R @ np.diag(eps[:dim]) @ R.T
                e4r_m[k] = R @ np.diag(rate[:dim]) @ R.T
            if dim == 2 and self.plane == "strain" and self.stimulus_zz:
                zz_m[k], zzr_m[k] = -eps[2], -rate[2]
        idx = self.element_material
        lam, mu, tau, zz, zzr = per[idx].T.copy()   # one gather, contiguous rows
        return MaterialState(lam, mu, tau, e4_m[idx], e4r_m[idx], zz, zzr)

    # -- kernels wrapped -----------------------------------------------------------------
    def kinematics(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """F and Green strain E at all quadrature points for displacements u (nn, dim)."""
        g = self.geometry
        shape = g.dNdX.shape[:2] + (self.mesh.dim, self.mesh.dim)
        F, E = np.empty(shape), np.empty(shape)
        deformation(np.ascontiguousarray(u), self.mesh.conn, g.dNdX, F, E)
        return F, E

    def strain_rate(self, F: np.ndarray, v: np.ndarray) -> np.ndarray:
        Edot = np.empty_like(F)
        green_strain_rate(np.ascontiguousarray(v), self.mesh.conn, self.geometry.dNdX, F, Edot)
        return Edot

    def stress(self, state: "MaterialState", E: np.ndarray, eve_rate: np.ndarray,
               zz_rate: np.ndarray) -> np.ndarray:
        eve = E - state.e4[:, None]
        return kelvin_voigt_stress(eve, eve_rate, state.lam, state.mu, state.tau,
                                   state.zz, zz_rate)

    def internal_force(self, F: np.ndarray, S: np.ndarray) -> np.ndarray:
        f = np.zeros((self.mesh.n_nodes, self.mesh.dim))
        internal_force(F, S, self.mesh.conn, self.geometry.dNdX, self.geometry.wdet, f)
        return f.ravel()

    def tangent_blocks(self, F: np.ndarray, S: np.ndarray, lam: np.ndarray,
                       mu: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Element tangents (nel, nen·dim, nen·dim); ``out``: a buffer to fill instead of a
        new array (the integrator's, reused: 200 MB of fresh pages per tangent at 10⁵
        unknowns in 3D cost more than the copy)."""
        g = self.geometry
        n = g.dNdX.shape[2] * self.mesh.dim
        Ke = np.empty((self.mesh.n_elements, n, n)) if out is None else out
        tangent_blocks(F, S, g.dNdX, g.wdet, lam, mu, Ke)
        return Ke

    def rigid_body_supports(self) -> Constraints:
        """An isostatic support that removes rigid-body modes of a free part.

        Quasi-static equilibrium of an unconstrained body is singular. A statically
        determinate support carries no reaction while the only loads are self-equilibrated
        (eigenstrains), so the shape is that of the free body, up to a rigid motion:
        node A nearest the centroid is held; node B, farthest from A along y, is held
        along x (and z), which stops rotation about z (and x) whenever B's y differs from
        A's — on a strip B sits in A's cross-section; in 3D node C, farthest along z, is
        held along x (rotation about y). No alignment of the mesh with the axes is needed.
        """
        if "supports" in self._cache:               # a rerun: the same support (a copy)
            return Constraints(self.mesh.dim, list(self._cache["supports"].groups))
        X = self.mesh.X
        dim = self.mesh.dim
        c = X.mean(axis=0)
        a = int(np.argmin(np.linalg.norm(X - c, axis=1)))
        d = X - X[a]
        span = float(np.ptp(X, axis=0).max())
        cons = Constraints(dim)
        cons.fix([a], list(range(dim)), "free-body support A")
        # farthest along y; among near-ties the one closest to A's cross-section
        b = int(np.argmax(np.abs(d[:, 1]) - 1e-6 * np.linalg.norm(np.delete(d, 1, axis=1),
                                                                    axis=1)))
        if abs(d[b, 1]) <= 1e-9 * span:
            raise UserError("cannot support a free part that is flat in y")
        cons.fix([b], [0] + ([2] if dim == 3 else []), "free-body support B")
        if dim == 3:
            cc = int(np.argmax(np.abs(d[:, 2]) - 1e-6 * np.linalg.norm(d[:, :2], axis=1)))
            cons.fix([cc], [0], "free-body support C")
        self._cache["supports"] = Constraints(dim, list(cons.groups))
        return cons

    def simulate(self, times, options: SolverOptions | None = None, progress=None, *,
                 observer=None, schedule=None):
        """Run the forward simulation (``runSimulation``) and return a :class:`Result`.

        ``times`` are the output times (s); the first is the start, the stimulus clock
        starts at 0. ``observer`` and ``schedule``: see :func:`fourdp.fe.integrators.integrate`.
        """
        from .integrators import integrate
        plugin_checks.materials_at(self, times)     # also at times no step lands on
        return integrate(self, np.asarray(times, float), options or SolverOptions(), progress,
                         observer=observer, schedule=schedule)


@dataclass
class MaterialState:
    lam: np.ndarray
    mu: np.ndarray
    tau: np.ndarray
    e4: np.ndarray
    e4_rate: np.ndarray
    zz: np.ndarray
    zz_rate: np.ndarray


def _rotation(deg: float, dim: int) -> np.ndarray:
    c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    R = np.eye(dim)
    R[0, 0], R[0, 1], R[1, 0], R[1, 1] = c, -s, s, c
    return R
