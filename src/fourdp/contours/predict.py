"""Predicting states with fitted values and comparing each with its contour.

Each state is simulated (a length pass, then the run reported) and compared: θ_tip,
mean curvature and its spread, chord, and the registered contour distance. The distance
may allow a mirror image (the study's ``reflection``), since which face is the active
layer in a photo is unknown; it then measures shape only and θ carries the sign. Where
the strip's ends touch (contact, not modelled) the result is flagged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import SolverError
from . import geometry
from .measured import StateData
from .simulator import Simulator
from .studyfile import StudySpec


@dataclass
class StateResult:
    split: str
    sd: StateData
    simulated: dict               # descriptors of the simulated traced line (θ rescaled)
    theta_pred: float
    distance_rms: float
    distance_max: float
    reflected: bool
    ends_meet_measured: bool
    ends_meet_simulated: bool
    comparison: geometry.ContourComparison
    line: np.ndarray
    reference_theta: float | None = None


def ends_meet(P: np.ndarray, thickness: float) -> bool:
    """Does an end come within two thicknesses of another part of the strip (the traced
    line runs along one face, so touching faces are a thickness apart, plus tracing
    error)? Contact is not modelled: this flags where it would act."""
    s = geometry.arclength(P)
    L = s[-1]
    for end, sd in ((P[0], s), (P[-1], L - s)):
        far = sd > max(3 * thickness, 0.1 * L)
        if np.any(far) and np.min(np.linalg.norm(P[far] - end, axis=1)) < 2.0 * thickness:
            return True
    return False


def evaluate_states(spec: StudySpec, values: dict, states: list[StateData], split: str,
                    plugins=None, sim: Simulator | None = None) -> list[StateResult]:
    """Simulate each state at the values (a length pass, then the run reported) and
    compare it with its contour."""
    sim = sim or Simulator(spec, plugins)
    out = []
    for sd in states:
        try:
            first = sim.run(sd, values, 1.0)
            run = sim.run(sd, values, first.traced_length / first.reference_length)
        except SolverError as exc:
            raise SolverError(f"state {sd.key}: {exc}", time=exc.time) from None
        cmp = geometry.contour_residuals(run.line, sd.points, reflection=spec.reflection)
        hp, ha = sim.thicknesses(sd.state.ratio, values)
        desc = geometry.descriptors(run.line)
        desc["theta_deg"] = run.theta
        desc["mean_curvature"] = math.radians(run.theta) / sd.length
        out.append(StateResult(split, sd, desc, run.theta, cmp.rms, cmp.max,
                               cmp.registration.reflected,
                               ends_meet(sd.points, hp + ha),
                               ends_meet(run.theta_line, hp + ha), cmp, run.line))
    return out
