"""Hydro-driven hydrogel: free swelling strain measured in a calibration experiment.

Two ways to give the strain history u_i(t) along the local axes (engineering strain):

* ``swelling = "exponential"``: first-order kinetics u_i(t) = u∞_i (1 − e^(−t/τ)) — the
  paper's code uses 0.5 (1 − e^(−0.5 t)), i.e. u∞ = 0.5, τ = 2 s. An optional second,
  slower (or faster) mode ``tau2`` with weight ``weight2`` = w (0 ≤ w ≤ 1, default 0:
  off) makes it u∞_i [(1 − w)(1 − e^(−t/τ)) + w (1 − e^(−t/τ₂))] — the same final strain,
  reached in two stages (e.g. a fast surface and a slow bulk uptake);
* ``swelling = "table"``: measurements (``time,u`` for isotropic swelling or
  ``time,u_x,u_y,u_z``), linearly interpolated and held at its last value — a CSV
  ``file = "..."`` (relative to the model file), or inline rows ``table = [[t, u], ...]``
  / ``[[t, u_x, u_y, u_z], ...]`` (s, strain; times strictly increasing).

``u_inf`` may be one number (the same on all local axes) or three.

    [materials.gel]
    model = "hydrogel"
    E = 0.3            # MPa
    nu = 0.45
    viscosity = 0.03   # MPa·s
    density = 1.1e-9   # tonne/mm³
    swelling = "exponential"
    u_inf = 0.307
    tau = 2.0          # s
    # tau2 = 10.0      # s, optional second time constant
    # weight2 = 0.3    # its share of u∞
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

import fourdp
from fourdp.errors import UserError


class Hydrogel(fourdp.Material):
    kind = "hydrogel"

    def __init__(self, name, *, u_inf=(0.5, 0.5, 0.5), tau=2.0, table=None, tau2=None,
                 weight2=0.0, **common):
        super().__init__(name, **common)
        self.u_inf = np.broadcast_to(np.asarray(u_inf, float), (3,)).copy()
        self.tau = float(tau)
        self.table = table          # (times, strains (nt, 3)) or None
        self.tau2 = None if tau2 is None else float(tau2)
        self.weight2 = float(weight2) if tau2 is not None else 0.0

    def _modes(self):
        """(weight, τ) of the exponential modes."""
        if self.weight2:
            return ((1.0 - self.weight2, self.tau), (self.weight2, self.tau2))
        return ((1.0, self.tau),)

    def stimulus_strain(self, t: float) -> np.ndarray:
        if self.table is not None:
            times, strains = self.table
            return np.array([np.interp(t, times, strains[:, i]) for i in range(3)])
        t = max(t, 0.0)
        return self.u_inf * sum(w * (1.0 - np.exp(-t / tau)) for w, tau in self._modes())

    def stimulus_strain_rate(self, t: float) -> np.ndarray:
        if self.table is not None:
            times, strains = self.table
            k = int(np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 2))
            if t >= times[-1] or t < times[0]:
                return np.zeros(3)
            return (strains[k + 1] - strains[k]) / (times[k + 1] - times[k])
        t = max(t, 0.0)
        return self.u_inf * sum(w / tau * np.exp(-t / tau) for w, tau in self._modes())

    @classmethod
    def from_table(cls, name, table, base_dir):
        common = cls.common_fields(table)
        kind = table.string("swelling", "exponential", choices=("exponential", "table"))
        if kind == "exponential":
            u_inf = table.vector("u_inf", check=lambda v: v > -1.0, what="> -1")
            if len(u_inf) not in (1, 3):
                raise table.error("u_inf", "must be one number or three (x, y, z)")
            tau2 = table.number("tau2", None, positive=True)
            weight2 = table.number("weight2", 0.0, nonnegative=True)
            if weight2 > 1.0:
                raise table.error("weight2", f"must be between 0 and 1, got {weight2:g}")
            if weight2 > 0.0 and tau2 is None:
                raise table.error("weight2", "needs tau2 = ... (s), the second time constant")
            obj = cls(name, u_inf=u_inf if len(u_inf) == 3 else u_inf * 3,
                      tau=table.number("tau", positive=True), tau2=tau2, weight2=weight2,
                      **common)
        else:
            if ("file" in table) == ("table" in table):
                raise table.error("swelling", 'a strain table needs either file = "..." '
                                  "(CSV) or table = [[t, u], ...] (inline), not both")
            if "table" in table:
                strains = inline_strain_table(table)
            else:
                strains = read_strain_table(Path(base_dir) / table.string("file"), table)
            obj = cls(name, table=strains, **common)
        table.finish()
        return obj

    def describe(self) -> dict:
        d = super().describe()
        if self.table is None:
            d.update(swelling="exponential", u_inf=self.u_inf.tolist(), tau_s=self.tau)
            if self.weight2:
                d.update(tau2_s=self.tau2, weight2=self.weight2)
        else:
            d.update(swelling="table", samples=len(self.table[0]))
        return d


def inline_strain_table(table) -> tuple[np.ndarray, np.ndarray]:
    """``table = [[t, u], ...]`` or ``[[t, u_x, u_y, u_z], ...]``: at least two rows of
    numbers, one width, times strictly increasing."""
    rows = table.raw("table")
    if not (isinstance(rows, list) and len(rows) >= 2 and all(
            isinstance(r, list) and len(r) in (2, 4) and all(
                isinstance(v, (int, float)) and not isinstance(v, bool) for v in r)
            for r in rows)):
        raise table.error("table", "must be at least two rows [t, u] or [t, u_x, u_y, u_z] "
                          "of numbers")
    if len({len(r) for r in rows}) != 1:
        raise table.error("table", "every row needs the same number of values")
    data = np.array(rows, float)
    if not np.all(np.isfinite(data)):
        raise table.error("table", "values must be finite")
    if np.any(np.diff(data[:, 0]) <= 0):
        k = int(np.flatnonzero(np.diff(data[:, 0]) <= 0)[0]) + 1
        raise table.error("table", f"times (first column) must be strictly increasing "
                          f"(row {k + 1})")
    if np.any(data[:, 1:] <= -1.0):
        raise table.error("table", "strains must be > -1")
    strains = np.repeat(data[:, 1:2], 3, axis=1) if data.shape[1] == 2 else data[:, 1:]
    return data[:, 0], strains


def read_strain_table(path: Path, table) -> tuple[np.ndarray, np.ndarray]:
    """Read ``time,u`` or ``time,u_x,u_y,u_z`` (header required, ``#`` comments skipped)."""
    where = str(path)
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            rows = [r for r in csv.reader(fh) if r and not r[0].lstrip().startswith("#")]
    except FileNotFoundError:
        raise table.error("file", f"strain table {where} not found") from None
    if len(rows) < 3:
        raise UserError("needs a header and at least two rows", file=where)
    header = [h.strip() for h in rows[0]]
    if header not in (["time", "u"], ["time", "u_x", "u_y", "u_z"]):
        raise UserError(f"header must be 'time,u' or 'time,u_x,u_y,u_z', got {','.join(header)}",
                        file=where)
    try:
        data = np.array([[float(v) for v in r] for r in rows[1:]])
    except ValueError as exc:
        raise UserError(f"not a number: {exc}", file=where) from None
    if data.shape[1] != len(header):
        raise UserError("every row needs one value per column", file=where)
    times = data[:, 0]
    if np.any(np.diff(times) <= 0):
        k = int(np.flatnonzero(np.diff(times) <= 0)[0]) + 3
        raise UserError("column 'time' must be strictly increasing", file=where, line=k,
                        field="time")
    strains = np.repeat(data[:, 1:2], 3, axis=1) if data.shape[1] == 2 else data[:, 1:]
    return times, strains


@fourdp.hookimpl
def fourdp_register_materials():
    return [Hydrogel]
