"""Reading traced contours: ImageJ/Fiji Kappa exports and plain ``x,y`` CSV files.

A contour is an ordered polyline through a part in one photo, with no marker identity
(SPEC §5). Image coordinates run with y pointing *down*; every contour here is returned in
a y-up frame (y → −y), so that a counter-clockwise turn is positive as in the model frame.
A user-given ``scale`` (mm per image unit) converts lengths; Kappa's unit label ("um") is
only a label when the image was not calibrated, so it is never trusted.

Kappa's signed curvature (``Point Curvature`` × ``Point Curvature Sign``) integrates,
along the file's point order, to the counter-clockwise turning angle of the y-up curve:
the same convention as :func:`fourdp.contours.geometry.turning_angle`, which the tests
check on every file of the PNIPAM/PDMS dataset.

Plain CSV::

    # units: mm           (optional metadata lines start with '#')
    x,y                   (header; more columns are allowed and ignored)
    0.0,0.0
    ...

Plain files are taken as already y-up unless ``y_down=True`` (pixel coordinates).
"""

from __future__ import annotations

import csv
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import UserError

KAPPA_X = "x-coordinate"
KAPPA_Y = "y-coordinate"


@dataclass
class Contour:
    """An ordered traced curve in a y-up frame, in mm (image units × ``scale``).

    ``curvature`` is the file's own signed point curvature (1/mm) when it has one (Kappa),
    else None. ``meta`` carries what the reader learnt: source format, curve name, scale,
    and — for dataset states — thickness ratio and temperature.
    """

    points: np.ndarray
    source: str = ""
    name: str = ""
    curvature: np.ndarray | None = None
    meta: dict = field(default_factory=dict)

    @property
    def arclength(self) -> np.ndarray:
        d = np.linalg.norm(np.diff(self.points, axis=0), axis=1)
        return np.concatenate([[0.0], np.cumsum(d)])

    @property
    def length(self) -> float:
        return float(self.arclength[-1])

    def file_turning_angle(self) -> float | None:
        """∫κ ds (degrees) of the file's own signed curvature (trapezoidal), if it has one."""
        if self.curvature is None:
            return None
        s = self.arclength
        return float(np.degrees(np.sum(0.5 * (self.curvature[1:] + self.curvature[:-1])
                                       * np.diff(s))))


def _rows(path: Path) -> list[tuple[int, list[str]]]:
    """(line number, cells) of the non-empty, non-comment rows (BOM tolerated)."""
    try:
        with open(path, newline="", encoding="utf-8-sig") as fh:
            out = []
            for i, row in enumerate(csv.reader(fh), start=1):
                if not row or all(not c.strip() for c in row):
                    continue
                if row[0].lstrip().startswith("#"):
                    continue
                out.append((i, row))
            return out
    except FileNotFoundError:
        raise UserError("contour file not found", file=str(path)) from None
    except UnicodeDecodeError as exc:
        raise UserError(f"not a UTF-8 text file ({exc.reason})", file=str(path)) from None


def _check_scale(scale: float, path: Path) -> float:
    scale = float(scale)
    if not np.isfinite(scale) or scale <= 0:
        raise UserError(f"scale (mm per image unit) must be > 0, got {scale:g}",
                        file=str(path), field="scale")
    return scale


def _numbers(rows, cols: list[int], path: Path, names: list[str]) -> np.ndarray:
    out = np.empty((len(rows), len(cols)))
    for k, (line, row) in enumerate(rows):
        for j, c in enumerate(cols):
            try:
                out[k, j] = float(row[c])
            except (ValueError, IndexError):
                value = row[c] if c < len(row) else ""
                raise UserError(f"column {names[j]!r} must be a number, got {value!r}",
                                file=str(path), line=line, field=names[j]) from None
    if not np.all(np.isfinite(out)):
        k = int(np.flatnonzero(~np.all(np.isfinite(out), axis=1))[0])
        raise UserError("coordinates must be finite", file=str(path), line=rows[k][0])
    return out


def _finish(points: np.ndarray, path: Path, rows) -> tuple[np.ndarray, np.ndarray]:
    if len(points) < 3:
        raise UserError(f"a contour needs at least 3 points, got {len(points)}",
                        file=str(path))
    # drop exact repeats of a point (a tracer may emit them); they carry no direction
    keep = np.concatenate([[True], np.any(np.diff(points, axis=0) != 0.0, axis=1)])
    points = points[keep]
    if len(points) < 3:
        raise UserError("a contour needs at least 3 distinct points", file=str(path))
    return points, keep


def read_kappa(path: str | Path, scale: float = 1.0, curve: str | None = None) -> Contour:
    """A Kappa CSV export: ``X-Coordinate``, ``Y-Coordinate`` (image units, y down) and, if
    present, ``Point Curvature`` with ``Point Curvature Sign`` and ``Curve Name``.

    A file with several curves needs ``curve`` (a ``Curve Name``)."""
    path = Path(path)
    scale = _check_scale(scale, path)
    rows = _rows(path)
    if not rows:
        raise UserError("empty file: expected a Kappa header", file=str(path))
    header = [h.strip().lower() for h in rows[0][1]]

    def col(prefix, required=True):
        for j, h in enumerate(header):
            if h.startswith(prefix):
                return j
        if required:
            raise UserError(f"no {prefix!r} column: is this a Kappa export? columns: "
                            + ", ".join(rows[0][1]), file=str(path), line=rows[0][0])
        return None

    jx, jy = col(KAPPA_X), col(KAPPA_Y)
    jk = col("point curvature (", required=False)
    if jk is None:
        jk = next((j for j, h in enumerate(header)
                   if h.startswith("point curvature") and "sign" not in h), None)
    js = col("point curvature sign", required=False)
    jn = col("curve name", required=False)
    body = rows[1:]
    names = []
    if jn is not None:
        names = list(dict.fromkeys(r[jn].strip() for _, r in body if jn < len(r)))
        if curve is None and len(names) > 1:
            raise UserError(f"the file holds {len(names)} curves ({', '.join(names)}): "
                            "choose one with curve = NAME", file=str(path), field="curve")
        if curve is not None:
            if curve not in names:
                raise UserError(f"no curve named {curve!r}; the file has: "
                                + ", ".join(names), file=str(path), field="curve")
            body = [(i, r) for i, r in body if r[jn].strip() == curve]
    cols = [jx, jy] + ([jk] if jk is not None else []) + ([js] if js is not None else [])
    labels = ["X-Coordinate", "Y-Coordinate", "Point Curvature", "Point Curvature Sign"]
    labels = labels[:2] + (["Point Curvature"] if jk is not None else []) + \
        (["Point Curvature Sign"] if js is not None else [])
    data = _numbers(body, cols, path, labels)
    points = np.column_stack([data[:, 0], -data[:, 1]]) * scale     # y down → y up
    points, keep = _finish(points, path, body)
    curvature = None
    if jk is not None:
        kappa = data[:, 2] / scale
        if js is not None:
            sign = np.sign(data[:, 3])
            kappa = kappa * np.where(sign == 0, 1.0, sign)
        curvature = kappa[keep]
    name = curve if curve is not None else (names[0] if names else path.stem)
    return Contour(points, source=str(path), name=name, curvature=curvature,
                   meta={"format": "kappa", "scale_mm_per_unit": scale, "curve": name,
                         "points_in_file": int(len(body))})


def read_xy(path: str | Path, scale: float = 1.0, y_down: bool = False) -> Contour:
    """A plain contour CSV with ``x`` and ``y`` columns (image units; y up unless
    ``y_down``); ``#`` lines are metadata (``# units: ...`` is recorded)."""
    path = Path(path)
    scale = _check_scale(scale, path)
    meta: dict = {"format": "xy", "scale_mm_per_unit": scale}
    try:
        with open(path, encoding="utf-8-sig") as fh:
            for line in fh:
                m = re.match(r"^\s*#\s*([A-Za-z_ ]+?)\s*:\s*(.*?)\s*$", line)
                if m:
                    meta[m.group(1).strip().lower()] = m.group(2)
    except FileNotFoundError:
        raise UserError("contour file not found", file=str(path)) from None
    rows = _rows(path)
    if not rows:
        raise UserError("empty file: expected a header with x,y", file=str(path))
    header = [h.strip().lower() for h in rows[0][1]]
    if "x" not in header or "y" not in header:
        raise UserError("header must have columns x and y, got " + ",".join(rows[0][1]),
                        file=str(path), line=rows[0][0])
    data = _numbers(rows[1:], [header.index("x"), header.index("y")], path, ["x", "y"])
    points = data * scale
    if y_down:
        points[:, 1] = -points[:, 1]
    points, _ = _finish(points, path, rows[1:])
    return Contour(points, source=str(path), name=path.stem, meta=meta)


def read_contour(path: str | Path, scale: float = 1.0, **kw) -> Contour:
    """Kappa export or plain ``x,y`` CSV, told apart by the header."""
    path = Path(path)
    rows = _rows(path)
    if rows and any(h.strip().lower().startswith(KAPPA_X) for h in rows[0][1]):
        return read_kappa(path, scale, curve=kw.get("curve"))
    return read_xy(path, scale, y_down=kw.get("y_down", False))


# --- datasets of states: one folder per thickness ratio, one per temperature -----------

_RATIO = re.compile(r"(\d+(?:\.\d+)?)\s*vs\s*(\d+(?:\.\d+)?)", re.IGNORECASE)
_TEMP = re.compile(r"(?:^|[_\-\s])(-?\d+(?:\.\d+)?)\s*C$", re.IGNORECASE)


@dataclass
class State:
    """One photographed equilibrium state: a contour at a thickness ratio and temperature."""

    name: str
    path: Path
    ratio: float            # active : passive thickness
    temperature_C: float
    series: str             # the folder of the ratio

    @property
    def temperature_K(self) -> float:
        return self.temperature_C + 273.15


def find_states(folder: str | Path) -> list[State]:
    """The states of one ratio folder (``..._5vs1/e_20C/e_20C.csv``), by temperature.

    The ratio comes from ``<a>vs<b>`` in the folder name, the temperature from a trailing
    ``<T>C`` of each state's folder (or file) name. Only names are read here, no data."""
    folder = Path(folder)
    if not folder.is_dir():
        raise UserError("state folder not found", file=str(folder))
    m = _RATIO.search(folder.name)
    if not m:
        raise UserError("folder name must carry the thickness ratio as '<a>vs<b>' "
                        "(e.g. E_PNIPAM_PDMS_5vs1)", file=str(folder))
    ratio = float(m.group(1)) / float(m.group(2))
    states = []
    for csv_path in sorted(folder.rglob("*.csv")):
        t = _TEMP.search(csv_path.stem) or _TEMP.search(csv_path.parent.name)
        if not t:
            continue
        states.append(State(csv_path.stem, csv_path, ratio, float(t.group(1)), folder.name))
    if not states:
        raise UserError("no '<name>_<T>C.csv' contour files under this folder",
                        file=str(folder))
    return sorted(states, key=lambda s: s.temperature_C)


def load_state(state: State, scale: float = 1.0) -> Contour:
    c = read_contour(state.path, scale)
    c.meta.update(ratio=state.ratio, temperature_C=state.temperature_C, series=state.series)
    return c
