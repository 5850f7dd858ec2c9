"""The measured side of a study: each train or test state's traced contour and what it
measures (length, θ_tip, curvature, chord — and the file's own ∫κ ds).

:func:`read_states` is the only place a study opens a contour, so that a calibration
reads its train folders and nothing else: the test contours are opened only after it has
ended (their traced length is a model input — the sample's size — and their shape is
what is compared).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import geometry
from .io import State, find_states, load_state


@dataclass
class StateData:
    """A state as the study sees it: where it came from and what its contour measures."""

    state: State
    points: np.ndarray
    measured: dict

    @property
    def key(self) -> str:
        return f"{self.state.series}/{self.state.name}"

    @property
    def length(self) -> float:
        return self.measured["length"]


def read_states(folders, scale: float) -> list[StateData]:
    """Every state under the folders, contours read (the only place a contour is opened)."""
    out = []
    for folder in folders:
        for state in find_states(folder):
            contour = load_state(state, scale)
            measured = geometry.descriptors(contour.points)
            # the file's own ∫κ ds (Kappa's signed point curvature), as the dataset's
            # data-driven model defines θ_tip; within 0.05° of the geometric one here
            measured["theta_file_deg"] = contour.file_turning_angle()
            out.append(StateData(state, contour.points, measured))
    return out

