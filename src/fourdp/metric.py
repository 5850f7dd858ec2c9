"""The base class of shape metrics (implemented by plugins, see ``fourdp_register_metrics``)."""

from __future__ import annotations

from typing import ClassVar

import numpy as np


class Metric:
    """A number measured on a deformed shape: chord length, bending angle, displacement.

    ``evaluate`` receives current nodal positions (nt, nn, dim) — a whole history, so that
    angles can be followed continuously past ±180° — and the model (for node sets and the
    reference geometry), and returns one value per frame.
    """

    name: ClassVar[str] = ""
    unit: ClassVar[str] = ""
    description: ClassVar[str] = ""

    @classmethod
    def from_table(cls, table) -> "Metric":
        """Build from the metric's options table (``[design.metric]``); none by default."""
        if table is not None:
            table.finish()
        return cls()

    def evaluate(self, positions: np.ndarray, model) -> np.ndarray:
        raise NotImplementedError

    def evaluate_signed(self, positions: np.ndarray, model) -> np.ndarray:
        """The metric with its natural sign, where it has one (root finding uses it).

        A chord length is ≥ 0, but the chord of a strip curling past a closed ring points
        backwards: a signed chord crosses zero there instead of touching it.
        """
        return self.evaluate(positions, model)

    def final(self, positions: np.ndarray, model) -> float:
        """The metric of the last frame (what an inverse design compares with its target)."""
        return float(self.evaluate(np.asarray(positions)[None] if np.ndim(positions) == 2
                                   else positions, model)[-1])
