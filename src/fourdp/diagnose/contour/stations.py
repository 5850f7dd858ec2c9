"""The contour as observations, and the model seen through it.

A traced contour says where the strip lies in one photo but not which material point is
where, so it is observed at stations equally spaced along its own arc length (they belong
to the photo, not to the model: nothing needs an identity). They form a one-frame
pseudo-recording whose "reference coordinate" is the arc length, so the marker
diagnosis's fits and ranking run on a contour unchanged. A forward run is seen as the
signed distance from the stations to the simulated traced line (a face or the mid-line,
:func:`fourdp.contours.strip_line`) after the rigid registration that fits best (mirror
image allowed: which face is active is not in a photo); the mirror choice of the nominal
run is kept, so that the distance is a smooth function of the parameters.
"""

from __future__ import annotations

import copy
import time as _time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ...contours import geometry
from ...contours.io import Contour
from ...contours.simulated import strip_line
from ...errors import SolverError, UserError
from ...modelfile import build_model
from ..recording import Recording

#: stations along the contour at which the distance is evaluated
STATIONS = 40
_MIRROR = np.diag([1.0, -1.0])


def is_contour_file(path: str | Path) -> bool:
    """True for a Kappa export or an ``x,y`` CSV (no ``time``/``marker`` columns)."""
    try:
        with open(path, encoding="utf-8-sig") as fh:
            for line in fh:
                text = line.strip()
                if not text or text.startswith("#"):
                    continue
                cells = [c.strip().lower() for c in text.split(",")]
                if any(c.startswith("x-coordinate") for c in cells):
                    return True
                return "x" in cells and "y" in cells and "time" not in cells \
                    and "marker" not in cells
    except (OSError, UnicodeDecodeError):
        return False
    return False


def contour_stations(contour: Contour, n: int = STATIONS, t: float = 0.0):
    """(pseudo-recording, arc lengths, points) of ``n`` stations equally spaced along the
    contour. The pseudo-recording has one frame at ``t``, one "marker" per station with
    the arc length as its reference x, and the distance as its only observed coordinate."""
    P = geometry.resample(contour.points, n)
    s = geometry.arclength(P)
    reference = np.column_stack([s, np.zeros(n)])
    positions = np.full((1, 1, n, 2), np.nan)
    positions[..., 0] = 0.0                     # the distance to the line: observed 0
    rec = Recording(np.array([t]), [f"s={v:.3g}" for v in s], reference, positions,
                    ["1"], {"contour": contour.source}, contour.source or "<contour>")
    return rec, s, P


@dataclass
class ContourSimulated:
    """One forward run seen through the contour: distances at the stations and the
    registered photo in the simulation's frame."""

    markers: np.ndarray           # (1, n, 2): [0, i, 0] = −distance (so residual = distance)
    distance: np.ndarray          # (n,) signed distance of each station to the line
    line: np.ndarray              # the simulated traced line (m, 2)
    mid: np.ndarray               # the simulated mid-thickness line
    registered: np.ndarray        # the whole contour in the simulation's frame
    stations: np.ndarray          # the stations in the simulation's frame
    reversed: bool                # the contour runs against the line's direction
    positions: np.ndarray         # final nodal positions
    model: object
    stats: dict


class ContourSimulator:
    """Model tables → distances from the contour's stations to the simulated line."""

    def __init__(self, contour: Contour, stations: np.ndarray, source, plugins,
                 line="convex", reflection: bool = True, length_path: str | None = None,
                 tolerance: float = 0.0):
        self.contour, self.stations = contour, stations
        self.source, self.plugins, self.line = source, plugins, line
        self.reflection = reflection
        self.length_path, self.tolerance = length_path, tolerance
        self.mirrored: bool | None = None       # fixed by the first (nominal) run
        self.simulations = self.failures = 0
        self.wall_time = 0.0

    def _simulate(self, data):
        spec = build_model(data, self.source, self.plugins)
        t0 = _time.perf_counter()
        self.simulations += 1
        try:
            result = spec.model.simulate(spec.times, spec.options)
        except SolverError:
            self.failures += 1
            return None, None, None
        finally:
            self.wall_time += _time.perf_counter() - t0
        return spec, result, strip_line(result.final, spec.model, self.line)

    def run(self, data) -> ContourSimulated | None:
        """Simulate; with ``length_path``, once more at the length that makes the traced
        line as long as the contour (a change of the physics changes the line's stretch;
        the stretch barely depends on the length, so one correction suffices)."""
        spec, result, line = self._simulate(data)
        if spec is None:
            return None
        if self.length_path:
            from ...design import paths
            L0 = paths.get_number(data, self.length_path)
            if abs(geometry.length(line) - self.contour.length) > self.tolerance:
                L1 = self.contour.length * L0 / geometry.length(line)
                spec, result, line = self._simulate(paths.with_values(data,
                                                                      {self.length_path: L1}))
                if spec is None:
                    return None
        P = result.final
        mid = strip_line(P, spec.model, "mid")
        M, S = self.contour.points, self.stations
        if self.mirrored is None:
            reg = geometry.register(M, line, reflection=self.reflection)
            self.mirrored = reg.reflected
        else:
            if self.mirrored:
                M, S = M @ _MIRROR, S @ _MIRROR
            reg = geometry.register(M, line, reflection=False)
        X, full = reg.apply(S), reg.apply(M)
        d = geometry.point_to_curve(X, line).signed
        markers = np.zeros((1, len(d), 2))
        markers[0, :, 0] = -d
        return ContourSimulated(markers, d, line, mid, full, X, bool(reg.reversed_start), P,
                                spec.model, result.stats)


def match_length(data: dict, contour: Contour, source, plugins, line, path: str,
                 passes: int = 2) -> dict:
    """The model tables with the strip length at ``path`` set so that the simulated
    traced line is as long as the contour (the line stretches as the strip deforms)."""
    from ...design import paths
    data = copy.deepcopy(data)
    target = contour.length
    L0 = paths.get_number(data, path)
    for _ in range(passes):
        spec = build_model(data, source, plugins)
        try:
            result = spec.model.simulate(spec.times, spec.options)
        except SolverError as exc:
            raise UserError(f"the nominal model does not solve ({exc})", file=str(source)) \
                from None
        stretch = geometry.length(strip_line(result.final, spec.model, line)) / L0
        L0 = target / stretch
        data = paths.with_values(data, {path: L0})
    return data
