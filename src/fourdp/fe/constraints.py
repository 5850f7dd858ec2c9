"""Linear constraints Aᵀu = b(t): fixed nodes, prescribed motions, ties.

The counterpart of the paper's ``applyConstraint``. Every constraint is a set of rows of
Aᵀ (one per constrained dof or dof pair) and a right-hand side history b(t) with its first
two derivatives, which the paper's Baumgarte-stabilised integrator needs
(C = b̈ − 2α(Aᵀv − ḃ) − α²(Aᵀu − b)). The implicit integrator enforces the same rows
with Lagrange multipliers, so both see one definition.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from ..errors import UserError

AXES = {"x": 0, "y": 1, "z": 2}


def axis_index(name: str, dim: int) -> int:
    if name not in AXES or AXES[name] >= dim:
        raise UserError(f"unknown axis {name!r}; allowed: {', '.join(list(AXES)[:dim])}")
    return AXES[name]


@dataclass
class History:
    """A scalar function of time with derivatives: constant, linear ramp or table."""

    times: np.ndarray
    values: np.ndarray

    @classmethod
    def constant(cls, value: float) -> "History":
        return cls(np.array([0.0]), np.array([float(value)]))

    @classmethod
    def ramp(cls, value: float, duration: float) -> "History":
        return cls(np.array([0.0, duration]), np.array([0.0, float(value)]))

    def __call__(self, t: float) -> float:
        if self.times.size == 1:
            return float(self.values[0])
        return float(np.interp(t, self.times, self.values))

    def rate(self, t: float) -> float:
        if self.times.size == 1:
            return 0.0
        k = int(np.clip(np.searchsorted(self.times, t, side="right") - 1, 0, self.times.size - 2))
        if t < self.times[0] or t > self.times[-1]:
            return 0.0
        return float((self.values[k + 1] - self.values[k]) / (self.times[k + 1] - self.times[k]))


@dataclass
class ConstraintGroup:
    """Rows ``coefficients · u[dofs] = history(t)``: dofs (nrow, k), coefficients (nrow, k)."""

    kind: str
    dofs: np.ndarray
    coefficients: np.ndarray
    history: History
    label: str = ""


@dataclass
class Constraints:
    """All constraint rows of a model, assembled into A (ndof × ncon) once."""

    dim: int
    groups: list[ConstraintGroup] = field(default_factory=list)

    def fix(self, nodes: np.ndarray, axes: list[int], label: str = "") -> None:
        """Hold the listed axes of the nodes at their reference position.

        A dof already held by an earlier ``fix`` (a corner shared by two fixed edges) is
        skipped rather than constrained twice, which would make the system singular.
        """
        self.prescribe(nodes, axes, History.constant(0.0), label, kind="fix")

    def prescribe(self, nodes: np.ndarray, axes: list[int], history: History,
                  label: str = "", kind: str = "prescribe") -> None:
        """Move the listed axes of the nodes by history(t) (a displacement, mm)."""
        nodes = np.asarray(nodes, dtype=np.int64)
        if nodes.size == 0:
            raise UserError(f"constraint {label or kind!r} selects no nodes")
        dofs = (nodes[:, None] * self.dim + np.asarray(axes)[None, :]).ravel()
        held = self._held_dofs()
        clash = np.intersect1d(dofs, list(held))
        if clash.size:
            if kind == "fix" and all(held[d][0] == "fix" for d in clash):
                dofs = np.setdiff1d(dofs, clash)
            else:
                d = int(clash[0])
                raise UserError(f"constraint {label or kind!r}: node {d // self.dim} axis "
                                f"{'xyz'[d % self.dim]} is already constrained by "
                                f"{held[d][1]!r}; remove the overlap")
            if dofs.size == 0:
                return
        dofs = dofs.reshape(-1, 1)
        self.groups.append(ConstraintGroup(kind, dofs, np.ones_like(dofs, float), history, label))

    def tie(self, nodes_a: np.ndarray, nodes_b: np.ndarray, axes: list[int],
            label: str = "") -> None:
        """u_i(a) − u_i(b) = 0 for paired nodes: the two move together along these axes."""
        nodes_a = np.asarray(nodes_a, np.int64)
        nodes_b = np.asarray(nodes_b, np.int64)
        if nodes_a.shape != nodes_b.shape or nodes_a.size == 0:
            raise UserError(f"tie {label!r} needs two node sets of equal, non-zero size")
        ax = np.asarray(axes)
        da = (nodes_a[:, None] * self.dim + ax).ravel()
        db = (nodes_b[:, None] * self.dim + ax).ravel()
        dofs = np.column_stack([da, db])
        coef = np.column_stack([np.ones(da.size), -np.ones(da.size)])
        self.groups.append(ConstraintGroup("tie", dofs, coef, History.constant(0.0), label))

    def subset(self, ties: bool) -> "Constraints":
        """The tie rows (``ties=True``) or the single-dof fix/prescribe rows."""
        return Constraints(self.dim, [g for g in self.groups if (g.kind == "tie") == ties])

    def _held_dofs(self) -> dict[int, tuple[str, str]]:
        """dof → (kind, label) of the fix/prescribe row holding it."""
        return {int(d): (g.kind, g.label or g.kind) for g in self.groups if g.kind != "tie"
                for d in g.dofs.ravel()}

    @property
    def n_rows(self) -> int:
        return sum(g.dofs.shape[0] for g in self.groups)

    def matrix(self, n_dofs: int) -> sp.csr_matrix:
        """A (n_dofs × n_rows): column r holds the coefficients of row r of Aᵀu = b."""
        if not self.groups:
            return sp.csr_matrix((n_dofs, 0))
        rows, cols, vals = [], [], []
        r0 = 0
        for g in self.groups:
            n = g.dofs.shape[0]
            rows.append(g.dofs.ravel())
            cols.append(np.repeat(np.arange(r0, r0 + n), g.dofs.shape[1]))
            vals.append(g.coefficients.ravel())
            r0 += n
        return sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                             shape=(n_dofs, r0))

    def rhs(self, t: float) -> np.ndarray:
        """b(t), one entry per row."""
        return self._per_row(lambda h: h(t))

    def rhs_rate(self, t: float) -> np.ndarray:
        """ḃ(t); piecewise-linear histories have b̈ = 0 between their knots."""
        return self._per_row(lambda h: h.rate(t))

    def _per_row(self, value) -> np.ndarray:
        if not self.groups:
            return np.zeros(0)
        return np.concatenate([np.full(g.dofs.shape[0], value(g.history)) for g in self.groups])

    def constrained_dofs(self) -> np.ndarray:
        if not self.groups:
            return np.zeros(0, np.int64)
        return np.unique(np.concatenate([g.dofs.ravel() for g in self.groups]))
