"""One state's bilayer model, built and run at given parameter values.

Each state's model is the study's model file with, set by path: the length (so that the
traced line of the deformed strip, :func:`~fourdp.contours.simulated.strip_line`, is as
long as the contour — see ``line``), the active layer's thickness (ratio × the passive
one), the final temperature of the programme, and the parameter values. The traced line's
stretch is not known before a simulation: a state is run once at the current values to
measure it (a "length pass"), and θ is rescaled by L_traced/L_simulated, exact for a
uniform curl.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ..design import paths
from ..modelfile import build_model
from ..plugins import plugin_manager
from . import geometry
from .measured import StateData
from .simulated import strip_line
from .studyfile import PASSIVE_THICKNESS, Parameter, StudySpec


@dataclass
class Simulated:
    theta: float                 # θ_tip of the theta line, rescaled to the traced length
    theta_raw: float
    traced_length: float         # length of the traced line as simulated
    reference_length: float      # L0 used
    line: np.ndarray             # the traced line (n, 2)
    theta_line: np.ndarray
    positions: np.ndarray
    model: object
    stats: dict


class Simulator:
    """Builds and runs one state's model at given parameter values; counts runs."""

    def __init__(self, spec: StudySpec, plugins=None):
        self.spec = spec
        self.plugins = plugins or plugin_manager()
        self.runs = 0
        self.wall = 0.0

    def thicknesses(self, ratio: float, values: dict) -> tuple[float, float]:
        h = values.get(PASSIVE_THICKNESS, self.spec.passive_thickness)
        if self.spec.thickness_mode == "same_passive":
            return h, ratio * h
        total = 2.0 * h                  # "same_total": 2 h shared as 1 : ratio
        return total / (1.0 + ratio), total * ratio / (1.0 + ratio)

    def model_data(self, sd: StateData, values: dict, L0: float) -> dict:
        spec = self.spec
        hp, ha = self.thicknesses(sd.state.ratio, values)
        setting = {p: v for p, v in values.items() if p != PASSIVE_THICKNESS}
        setting.update({spec.length_path: L0, spec.passive_path: hp, spec.active_path: ha,
                        spec.temperature_path: sd.state.temperature_K})
        data = paths.with_values(spec.model_data, setting)
        if spec.nodes is not None:
            data = paths.with_values(data, {"mesh.nodes": list(spec.nodes)},
                                     numbers_only=False)
        return data

    def run(self, sd: StateData, values: dict, stretch: float) -> Simulated:
        L0 = sd.length / stretch
        ms = build_model(self.model_data(sd, values, L0), self.spec.model_source,
                         self.plugins)
        t0 = time.perf_counter()
        try:
            result = ms.model.simulate(ms.times, ms.options)
        finally:
            self.runs += 1
            self.wall += time.perf_counter() - t0
        P = result.final
        line = strip_line(P, ms.model, self.spec.line)
        tline = strip_line(P, ms.model, self.spec.theta_line)
        raw = geometry.turning_angle(tline)
        Lt = geometry.length(line)
        return Simulated(raw * sd.length / Lt, raw, Lt, L0, line, tline, P, ms.model,
                         result.stats)


def values_of(params: list[Parameter], z) -> dict:
    return {p.path: p.external(zi) for p, zi in zip(params, z)}

