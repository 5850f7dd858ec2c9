"""Extra terms of the equations of motion: springs, contact penalties — physics plugins.

A term adds R_term(u, t) to the residual (f_int − f_ext + R_term = 0) and its tangent
∂R_term/∂u. It is what a plugin author writes to add a piece of physics the element
does not have (a compliant clamp, a rigid obstacle), and what the diagnosis library adds
to a model to test whether that physics explains a recording. Terms work on the whole
dof vector (node-major: node n, axis i → n·dim + i) and return the tangent as COO
triplets, so the integrators can add them to any matrix layout.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np


class Term:
    """Base class: ``setup`` once per model, then ``evaluate`` at every Newton iterate."""

    kind: ClassVar[str] = ""
    #: what the plugin is, in the one-line errors of :mod:`fourdp.plugins.checks`
    plugin_role: ClassVar[str] = "term"
    #: True when the term holds the part in place (a support), so a free part needs no
    #: automatic isostatic support
    supports: ClassVar[bool] = False

    def setup(self, model) -> None:
        self.dim = model.mesh.dim
        self.X = model.mesh.X

    def evaluate(self, u: np.ndarray, t: float):
        """(R (ndof,), rows, cols, values): the residual and its tangent as triplets."""
        raise NotImplementedError

    def energy(self, u: np.ndarray, t: float) -> float:
        return 0.0

    #: True when the residual depends on the path, not only on (u, t) — friction's stick
    #: points: methods that assume a path-independent residual (the explicit ``paper``
    #: integrator, direct sensitivities) refuse the model
    has_history: ClassVar[bool] = False

    def restart(self) -> None:
        """A run starts from the as-printed state: forget an earlier run's history (the
        implicit integrator calls it on every term)."""

    def commit(self, u: np.ndarray, t: float) -> None:
        """The step to time t converged at displacements u: update a history, record what
        the step did (Newton iterates inside a step never come here, so a rejected step
        costs nothing). The implicit integrator calls it on every term."""

    def couplings(self):
        """The groups of nodes whose dofs this term's tangent may couple, fixed for the
        run once set up: a sequence of node arrays (a 2D array row by row), each group's
        nodes with each other (one node: its own dofs); [] for a term without a tangent.
        Declaring them promises a symmetric tangent (an energy's Hessian): a small 2D
        model then runs on the band engine, its envelope widened to hold the groups.
        None (the default): any nodes, changing as it runs, or unsymmetric — the model
        keeps the sparse path, which takes any triplets."""
        return None

    def summary(self, u: np.ndarray, t: float) -> dict | None:
        """Figures a run's summary reports for this term (JSON-ready: numbers, lists,
        strings; units in the keys), e.g. a contact force; None reports nothing."""
        return None

    def node_gaps(self, u: np.ndarray, t: float = 0.0) -> tuple[np.ndarray, np.ndarray] | None:
        """A contact term's (nodes, signed gaps in mm: < 0 in contact) at displacements
        u (ndof,) and time t (s), for ``studyctl export``; None for a term without gaps."""
        return None

    @classmethod
    def from_table(cls, table, select_nodes) -> "Term":
        """Build from a ``[[terms]]`` table; ``select_nodes(table, key)`` resolves a node
        selection (set name, box or fraction) exactly as constraints do."""
        raise NotImplementedError
