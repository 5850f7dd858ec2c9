"""The base class of shape metrics (implemented by plugins, see ``fourdp_register_metrics``)."""

from __future__ import annotations

from typing import ClassVar

import numpy as np

#: central-difference step of the fallback gradient, relative to the part's size
FD_STEP = 1e-6


class Metric:
    """A number measured on a deformed shape: chord length, bending angle, displacement.

    ``evaluate`` receives current nodal positions (nt, nn, dim) — a whole history, so that
    angles can be followed continuously past ±180° — and the model (for node sets and the
    reference geometry), and returns one value per frame.
    """

    name: ClassVar[str] = ""
    unit: ClassVar[str] = ""
    description: ClassVar[str] = ""
    #: what the plugin is, in the one-line errors of :mod:`fourdp.plugins.checks`
    plugin_role: ClassVar[str] = "metric"

    #: the keys of the metric's options table (``[design.metric]``), passed to the
    #: constructor as keyword arguments; any other key is refused, one left out keeps the
    #: constructor's default
    options: ClassVar[tuple[str, ...]] = ()

    @classmethod
    def from_table(cls, table) -> "Metric":
        """Build from the metric's options table: its :attr:`options` (override for
        options that need more than passing on)."""
        values = {}
        if table is not None:
            values = {name: table.raw(name) for name in cls.options if name in table}
            table.finish()
        return cls(**values)

    def evaluate(self, positions: np.ndarray, model) -> np.ndarray:
        raise NotImplementedError

    def evaluate_signed(self, positions: np.ndarray, model) -> np.ndarray:
        """The metric with its natural sign, where it has one (root finding uses it).

        A chord length is ≥ 0, but the chord of a strip curling past a closed ring points
        backwards: a signed chord crosses zero there instead of touching it.
        """
        return self.evaluate(positions, model)

    def gradient(self, positions: np.ndarray, model) -> np.ndarray:
        """d(metric of the last frame)/d(last frame's nodal positions), (nn, dim).

        Sensitivities and gradient optimisers need it. This fallback takes central
        differences node by node (2·nn·dim evaluations); a metric with a closed form
        overrides it.
        """
        P = np.array(positions, float)
        P = P[None] if P.ndim == 2 else P
        h = FD_STEP * max(float(np.ptp(model.mesh.X, axis=0).max()), 1.0)
        grad = np.zeros(P.shape[1:])
        for idx in np.ndindex(*grad.shape):
            vals = []
            for sign in (1.0, -1.0):
                Q = P.copy()
                Q[(-1,) + idx] += sign * h
                vals.append(self.evaluate(Q, model)[-1])
            grad[idx] = (vals[0] - vals[1]) / (2 * h)
        return grad

    def residuals(self, positions: np.ndarray, model) -> np.ndarray | None:
        """Optional: a vector r of the last frame whose norm is the metric (the signed
        distances of a shape's points), so a least-squares optimiser can fit its parts
        one by one; with :meth:`residuals_gradient` (m, nn, dim). None: no such split."""
        return None

    def residuals_gradient(self, positions: np.ndarray, model) -> np.ndarray:
        raise NotImplementedError(f"{self.name} has no residuals")

    def final(self, positions: np.ndarray, model) -> float:
        """The metric of the last frame (what an inverse design compares with its target)."""
        return float(self.evaluate(np.asarray(positions)[None] if np.ndim(positions) == 2
                                   else positions, model)[-1])
