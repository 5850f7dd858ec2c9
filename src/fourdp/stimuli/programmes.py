"""Temperature programmes T(t) for thermally driven materials (SMP, thermo-responsive gels).

One class shared by every plugin that needs a temperature history: a table of
(time s, temperature K) points, linear in between and held outside, built from rows,
from a list of ramps and holds, or as one linear ramp.
"""

from __future__ import annotations

import numpy as np

from ..errors import UserError


class TemperatureProgramme:
    """T(t), piecewise linear through (time s, temperature K) points, held outside."""

    def __init__(self, times, temperatures):
        self.times = np.asarray(times, float)
        self.temperatures = np.asarray(temperatures, float)
        if self.times.ndim != 1 or self.times.shape != self.temperatures.shape or \
                len(self.times) < 2:
            raise UserError("a temperature programme needs at least two (time, T) points")
        if np.any(np.diff(self.times) <= 0):
            k = int(np.flatnonzero(np.diff(self.times) <= 0)[0])
            raise UserError(f"programme times must be strictly increasing: point {k + 2} "
                            f"(t = {self.times[k + 1]:g} s) does not come after "
                            f"t = {self.times[k]:g} s")
        if np.any(self.temperatures <= 0):
            raise UserError("programme temperatures are in K and must be > 0")

    @classmethod
    def from_rows(cls, table, key: str = "programme") -> "TemperatureProgramme":
        """``key = [[t, T], ...]`` from a model-file table, errors naming the field."""
        rows = table.raw(key)
        if not (isinstance(rows, list) and len(rows) >= 2 and all(
                isinstance(r, list) and len(r) == 2 and all(
                    isinstance(v, (int, float)) and not isinstance(v, bool) for v in r)
                for r in rows)):
            raise table.error(key, "must be at least two [time s, temperature K] pairs")
        data = np.array(rows, float)
        try:
            return cls(data[:, 0], data[:, 1])
        except UserError as exc:
            raise table.error(key, exc.message) from None

    @classmethod
    def from_table(cls, table, instead: str) -> "TemperatureProgramme":
        """A material table's programme: ``programme = [[t, T], ...]`` or, ``instead``,
        ``"ramps"`` (``T_start`` and ``ramps = [...]``, see :meth:`from_ramps`) or
        ``"ramp"`` (``T_start``, ``T_end`` in K and an optional ``ramp`` in s) — exactly
        one of the two, errors naming the field."""
        keys, usage = {"ramps": (("ramps",), "T_start with ramps = [...]"),
                       "ramp": (("T_start", "T_end"),
                                "T_start and T_end (K) with an optional ramp (s)")}[instead]
        has_rows = "programme" in table
        if has_rows == any(k in table for k in keys):
            raise table.error(None, f"needs either programme = [[t, T], ...] or {usage}")
        if has_rows:
            return cls.from_rows(table)
        T_start = table.number("T_start", positive=True)
        if instead == "ramp":
            return cls.ramp(T_start, table.number("T_end", positive=True),
                            table.number("ramp", 1.0, positive=True))
        ramps = table.raw("ramps")
        if not isinstance(ramps, list) or not ramps or not all(isinstance(r, dict)
                                                               for r in ramps):
            raise table.error("ramps", "must be a list of { to, rate }, { to, duration } or "
                              "{ hold } tables")
        try:
            return cls.from_ramps(T_start, ramps)
        except UserError as exc:
            raise table.error("ramps", exc.message) from None

    def T(self, t: float) -> float:
        return float(np.interp(t, self.times, self.temperatures))

    def T_max(self, t: float) -> float:
        """Highest temperature reached in [times[0], t] (the kinks and the end point)."""
        inside = self.temperatures[self.times <= t]
        return float(max(inside.max(initial=self.temperatures[0]), self.T(t)))

    @classmethod
    def from_ramps(cls, T_start: float, ramps: list[dict]) -> "TemperatureProgramme":
        """``ramps``: ``{ to = K, rate = K/s }``, ``{ to = K, duration = s }`` or
        ``{ hold = s }``, one after the other from t = 0 at ``T_start``."""
        times, temps = [0.0], [float(T_start)]
        for k, r in enumerate(ramps):
            if set(r) == {"hold"}:
                dt, T = float(r["hold"]), temps[-1]
            elif "to" in r and len(r) == 2 and ("rate" in r or "duration" in r):
                T = float(r["to"])
                if "rate" in r:
                    if float(r["rate"]) <= 0:
                        raise UserError(f"ramp {k + 1}: rate must be > 0 K/s, got {r['rate']}")
                    dt = abs(T - temps[-1]) / float(r["rate"])
                else:
                    dt = float(r["duration"])
            else:
                raise UserError(f"ramp {k + 1} must be {{ to, rate }}, {{ to, duration }} or "
                                f"{{ hold }}, got {r!r}")
            if dt <= 0:
                raise UserError(f"ramp {k + 1} takes no time ({dt:g} s): give a positive "
                                "hold or duration, or a ramp to another temperature")
            times.append(times[-1] + dt)
            temps.append(T)
        return cls(times, temps)

    @classmethod
    def ramp(cls, T_start: float, T_end: float, duration: float) -> "TemperatureProgramme":
        if duration <= 0:
            raise UserError(f"ramp must be > 0 s, got {duration:g}")
        return cls([0.0, duration], [T_start, T_end])

    def rate(self, t: float) -> float:
        """dT/dt (K/s): the slope of the segment containing t, 0 outside."""
        if t < self.times[0] or t >= self.times[-1]:
            return 0.0
        k = int(np.clip(np.searchsorted(self.times, t, side="right") - 1, 0,
                        len(self.times) - 2))
        return float((self.temperatures[k + 1] - self.temperatures[k])
                     / (self.times[k + 1] - self.times[k]))
