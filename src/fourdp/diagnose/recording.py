"""Recordings of real (or synthetic) samples: read, check, write (SPEC §5).

A recording is what a point tracker (ImageJ, Tracker) exports, plus each marker's
as-printed place. Long CSV, comma separated, UTF-8; ``#`` lines are metadata::

    # units: mm, s
    # sample: bilayer 3, camera 2
    time,marker,X,Y,x,y
    0.0,m1,5.0,2.0,5.01,1.98
    0.0,m2,10.0,2.0,,               <- an empty cell is a missing observation
    2.5,m1,5.0,2.0,5.12,1.61

``X, Y`` (3D: ``Z``) are the marker's reference (as-printed) coordinates in the model's
frame, ``x, y`` (``z``) its tracked position at ``time`` (s on the model's clock: the
stimulus starts at t = 0). An optional ``trial`` column holds repeated samples of the
same frames. The same data as netCDF-4/HDF5: variables ``time (time)``, ``marker
(marker)``, ``X, Y (marker)``, ``x, y ([trial,] time, marker)`` with NaN for missing
values and ``units`` attributes; :meth:`Recording.write_hdf5` writes such a file (with
netCDF dimension scales, so xarray opens it too).

Units allowed: length mm, cm, m, um (µm), in; time s, ms, min, h. Everything is converted
to mm and s on reading.
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from ..errors import UserError

LENGTH_UNITS = {"mm": 1.0, "cm": 10.0, "m": 1000.0, "um": 1e-3, "µm": 1e-3, "in": 25.4}
TIME_UNITS = {"s": 1.0, "ms": 1e-3, "min": 60.0, "h": 3600.0}
REQUIRED_2D = ("time", "marker", "X", "Y", "x", "y")
HDF5_SUFFIXES = (".nc", ".nc4", ".h5", ".hdf5", ".he5", ".cdf")
#: tracked positions (marker × frame × trial) a diagnosis needs: one position is fitted
#: exactly, so neither a fit's error nor the noise can be estimated; two — two markers
#: of a frame with --noise, or one marker seen twice — leave something over
MIN_TRACKED = 2


@dataclass
class Recording:
    """Tracked marker positions over time, in mm and s.

    ``positions`` has shape (trials, frames, markers, dim) with NaN where a marker was
    not seen; ``reference`` (markers, dim) holds the as-printed coordinates.
    """

    times: np.ndarray
    markers: list[str]
    reference: np.ndarray
    positions: np.ndarray
    trials: list[str] = field(default_factory=lambda: ["1"])
    metadata: dict[str, str] = field(default_factory=dict)
    source: str = "<memory>"

    def __post_init__(self):
        self.times = np.asarray(self.times, float)
        self.reference = np.asarray(self.reference, float)
        self.positions = np.asarray(self.positions, float)
        if self.positions.ndim == 3:
            self.positions = self.positions[None]
        nt, nm, dim = self.positions.shape[1:]
        if self.times.shape != (nt,) or self.reference.shape != (nm, dim) or \
                len(self.markers) != nm or len(self.trials) != self.positions.shape[0]:
            raise ValueError("recording arrays do not agree in shape")

    # -- sizes ---------------------------------------------------------------------------
    @property
    def dim(self) -> int:
        return self.reference.shape[1]

    @property
    def n_frames(self) -> int:
        return self.times.size

    @property
    def n_markers(self) -> int:
        return len(self.markers)

    @property
    def n_trials(self) -> int:
        return len(self.trials)

    @property
    def observed(self) -> np.ndarray:
        """(trials, frames, markers): True where every coordinate was tracked."""
        return np.all(np.isfinite(self.positions), axis=-1)

    @property
    def n_observations(self) -> int:
        """Number of scalar observations (coordinates) present."""
        return int(np.isfinite(self.positions).sum())

    def mean_positions(self) -> np.ndarray:
        """(frames, markers, dim): the mean over trials (NaN where never observed)."""
        with np.errstate(invalid="ignore"):
            counts = np.isfinite(self.positions).sum(axis=0)
            total = np.nansum(self.positions, axis=0)
            return np.where(counts > 0, total / np.maximum(counts, 1), np.nan)

    def select(self, frames=None, markers=None) -> "Recording":
        """A recording restricted to some frame and marker indices."""
        f = np.arange(self.n_frames) if frames is None else np.asarray(frames)
        m = np.arange(self.n_markers) if markers is None else np.asarray(markers)
        return Recording(self.times[f], [self.markers[i] for i in m], self.reference[m],
                         self.positions[:, f][:, :, m], list(self.trials), dict(self.metadata),
                         self.source)

    # -- writing -------------------------------------------------------------------------
    def write_csv(self, path: str | Path) -> Path:
        """Write the long CSV format (mm, s); the ``trial`` column only with several."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        axes = "xyz"[:self.dim]
        header = ["time", "marker"] + [a.upper() for a in axes] + list(axes)
        if self.n_trials > 1:
            header = ["trial"] + header
        meta = {"units": "mm, s", **{k: v for k, v in self.metadata.items() if k != "units"}}
        buf = io.StringIO()
        for key, value in meta.items():
            buf.write(f"# {key}: {value}\n")
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(header)
        for r, trial in enumerate(self.trials):
            for k, t in enumerate(self.times):
                for m, name in enumerate(self.markers):
                    pos = self.positions[r, k, m]
                    row = [_num(t), name] + [_num(v) for v in self.reference[m]] + \
                        ["" if not np.isfinite(v) else _num(v) for v in pos]
                    w.writerow(([trial] if self.n_trials > 1 else []) + row)
        path.write_text(buf.getvalue(), encoding="utf-8")
        return path

    def write_hdf5(self, path: str | Path) -> Path:
        """Write netCDF-4/HDF5 (dims trial × time × marker), readable by
        :func:`read_recording` and by ``xarray.open_dataset``."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        axes = "xyz"[:self.dim]
        with h5py.File(path, "w") as f:
            for key, value in self.metadata.items():
                if key != "units":
                    f.attrs[key] = value
            f.attrs["units"] = "mm, s"
            t = f.create_dataset("time", data=self.times)
            t.attrs["units"] = "s"
            t.make_scale("time")
            mk = f.create_dataset("marker", data=np.array(self.markers, dtype=h5py.string_dtype()))
            mk.make_scale("marker")
            trial = None
            if self.n_trials > 1:
                trial = f.create_dataset("trial", data=np.array(self.trials,
                                                                dtype=h5py.string_dtype()))
                trial.make_scale("trial")
            for i, a in enumerate(axes):
                ref = f.create_dataset(a.upper(), data=self.reference[:, i])
                ref.attrs.update(units="mm", long_name=f"as-printed {a} of the marker")
                ref.dims[0].attach_scale(mk)
                values = self.positions[..., i] if trial is not None else self.positions[0, ..., i]
                d = f.create_dataset(a, data=values)
                d.attrs.update(units="mm", long_name=f"tracked {a} of the marker")
                scales = ([trial] if trial is not None else []) + [t, mk]
                for j, s in enumerate(scales):
                    d.dims[j].attach_scale(s)
        return path


def _num(v: float) -> str:
    return repr(float(v))


# --- reading ---------------------------------------------------------------------------

def read_recording(path: str | Path) -> Recording:
    """Read a CSV or netCDF-4/HDF5 recording and check it (one-line :class:`UserError`
    naming the file, the field and what is allowed)."""
    path = Path(path)
    if not path.is_file():
        raise UserError("recording not found", file=str(path))
    if path.suffix.lower() in HDF5_SUFFIXES or h5py.is_hdf5(path):
        return _read_hdf5(path)
    return _read_csv(path)


def _units(text: str, where: str, line: int | None = None) -> tuple[float, float]:
    """``mm, s`` → (length factor to mm, time factor to s)."""
    parts = [p.strip() for p in text.replace(";", ",").split(",") if p.strip()]
    length, tscale = 1.0, 1.0
    seen = set()
    for p in parts:
        key = p.lower() if p != "µm" else p
        if key in LENGTH_UNITS and "length" not in seen:
            length = LENGTH_UNITS[key]
            seen.add("length")
        elif key in TIME_UNITS and "time" not in seen:
            tscale = TIME_UNITS[key]
            seen.add("time")
        else:
            raise UserError(f"unknown unit {p!r}; allowed: length "
                            + ", ".join(LENGTH_UNITS) + "; time " + ", ".join(TIME_UNITS),
                            file=where, field="units", line=line)
    return length, tscale


def _read_csv(path: Path) -> Recording:
    where = str(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError:
        raise UserError("not UTF-8 text (is it a binary file?)", file=where) from None
    metadata: dict[str, str] = {}
    meta_lines: dict[str, int] = {}
    rows: list[tuple[int, list[str]]] = []
    header = None
    for lineno, line in enumerate(text.splitlines(), start=1):
        stripped = line.strip()
        if not stripped:
            continue
        if stripped.startswith("#"):
            body = stripped.lstrip("#").strip()
            if ":" in body:
                key, value = body.split(":", 1)
                metadata[key.strip().lower()] = value.strip()
                meta_lines[key.strip().lower()] = lineno
            continue
        cells = next(csv.reader([line]))
        if header is None:
            header = [c.strip() for c in cells]
            header_line = lineno
        else:
            rows.append((lineno, cells))
    if header is None:
        raise UserError("no header line; expected time,marker,X,Y,x,y (3D adds Z,z)",
                        file=where)
    length, tscale = _units(metadata.get("units", "mm, s"), where, meta_lines.get("units"))
    dim = 3 if ("Z" in header or "z" in header) else 2
    required = REQUIRED_2D + (("Z", "z") if dim == 3 else ())
    for name in required:
        if name not in header:
            raise UserError(f"missing column {name!r}; the header must have "
                            + ",".join(required) + " (optional: trial)",
                            file=where, field=name, line=header_line)
    if len(set(header)) != len(header):
        dup = next(h for h in header if header.count(h) > 1)
        raise UserError(f"column {dup!r} appears twice", file=where, field=dup,
                        line=header_line)
    col = {name: header.index(name) for name in header}
    has_trial = "trial" in col
    if not rows:
        raise UserError("no data rows after the header", file=where)

    axes = "xyz"[:dim]
    records = []              # (line, trial, time, marker, ref, pos)
    last_time: dict[tuple[str, str], tuple[float, int]] = {}
    for lineno, cells in rows:
        if len(cells) != len(header):
            raise UserError(f"{len(cells)} cells but the header has {len(header)}",
                            file=where, line=lineno)
        get = {name: cells[i].strip() for name, i in col.items()}
        trial = get["trial"] if has_trial else "1"
        if has_trial and not trial:
            raise UserError("empty trial", file=where, field="trial", line=lineno)
        t = _cell_number(get["time"], where, "time", lineno, required=True) * tscale
        marker = get["marker"]
        if not marker:
            raise UserError("empty marker name", file=where, field="marker", line=lineno)
        ref = [_cell_number(get[a.upper()], where, a.upper(), lineno) for a in axes]
        pos = [_cell_number(get[a], where, a, lineno) for a in axes]
        prev = last_time.get((trial, marker))
        if prev is not None and t <= prev[0]:
            raise UserError(f"time {t / tscale:g} does not increase after {prev[0] / tscale:g} "
                            f"(line {prev[1]}): each marker's rows must be in increasing time"
                            + (" within each trial" if has_trial else ""),
                            file=where, field="time", line=lineno)
        last_time[(trial, marker)] = (t, lineno)
        records.append((lineno, trial, t, marker, ref, pos))

    times = np.array(sorted({r[2] for r in records}))
    markers = list(dict.fromkeys(r[3] for r in records))
    trials = list(dict.fromkeys(r[1] for r in records))
    t_index = {t: i for i, t in enumerate(times)}
    m_index = {m: i for i, m in enumerate(markers)}
    r_index = {r: i for i, r in enumerate(trials)}
    reference = np.full((len(markers), dim), np.nan)
    ref_line = {}
    positions = np.full((len(trials), len(times), len(markers), dim), np.nan)
    for lineno, trial, t, marker, ref, pos in records:
        m = m_index[marker]
        for i, (a, v) in enumerate(zip(axes, ref)):
            if v is None:
                continue
            if np.isnan(reference[m, i]):
                reference[m, i] = v * length
                ref_line[m] = lineno
            elif abs(reference[m, i] - v * length) > 1e-9 * max(1.0, abs(v * length)):
                raise UserError(f"marker {marker!r} has {a.upper()} = {v:g} here but "
                                f"{reference[m, i] / length:g} on line {ref_line[m]}: the "
                                "as-printed place of a marker must not change",
                                file=where, field=a.upper(), line=lineno)
        key = (r_index[trial], t_index[t], m)
        present = [v is not None for v in pos]
        if any(present) and not all(present):
            raise UserError(f"marker {marker!r} has only some of {', '.join(axes)}: leave "
                            "all empty for a missing observation", file=where,
                            field=axes[present.index(False)], line=lineno)
        if all(present):
            positions[key] = np.array(pos) * length
    for m, name in enumerate(markers):
        if np.any(np.isnan(reference[m])):
            a = axes[int(np.flatnonzero(np.isnan(reference[m]))[0])].upper()
            raise UserError(f"marker {name!r} has no reference coordinate {a} on any row "
                            "(its as-printed place is required)", file=where, field=a)
    return _checked(Recording(times, markers, reference, positions, trials,
                              metadata, where))


def _cell_number(text: str, where: str, name: str, line: int, required: bool = False):
    if text == "":
        if required:
            raise UserError("is empty; every row needs a time", file=where, field=name,
                            line=line)
        return None
    try:
        value = float(text)
    except ValueError:
        raise UserError(f"not a number: {text!r}", file=where, field=name, line=line) from None
    if not np.isfinite(value):
        raise UserError(f"must be finite, got {text!r} (leave the cell empty for a missing "
                        "observation)", file=where, field=name, line=line)
    return value


def _read_hdf5(path: Path) -> Recording:
    where = str(path)
    try:
        f = h5py.File(path, "r")
    except OSError:
        raise UserError("not an HDF5 / netCDF-4 file (netCDF-3 classic files are not "
                        "supported: convert with `nccopy -k nc4`)", file=where) from None
    with f:
        dim = 3 if ("z" in f or "Z" in f) else 2
        axes = "xyz"[:dim]
        for name in ("time",) + tuple(axes) + tuple(a.upper() for a in axes):
            if name not in f:
                raise UserError(f"missing variable {name!r}; needed: time, "
                                + ", ".join(axes) + ", " + ", ".join(a.upper() for a in axes)
                                + " (optional: marker, trial)", file=where, field=name)
        length, tscale = _units(_attr(f, "units") or "mm, s", where)
        t_unit = _attr(f["time"], "units")
        if t_unit:
            tscale = _units(t_unit.split(" since")[0], where)[1]
        times = np.asarray(f["time"][()], float).ravel() * tscale
        nt = times.size
        ref = []
        for a in axes:
            u = _attr(f[a.upper()], "units")
            scale = _units(u, where)[0] if u else length
            ref.append(np.asarray(f[a.upper()][()], float).ravel() * scale)
        nm = ref[0].size
        if any(r.size != nm for r in ref):
            raise UserError("X, Y (, Z) must all have one value per marker", file=where,
                            field="X")
        reference = np.column_stack(ref)
        pos = []
        for a in axes:
            d = f[a]
            values = np.asarray(d[()], float)
            fill = d.attrs.get("_FillValue")
            if fill is not None:
                values = np.where(values == np.asarray(fill, float).ravel()[0], np.nan, values)
            u = _attr(d, "units")
            values = values * (_units(u, where)[0] if u else length)
            if values.ndim == 2:
                values = values[None]
            if values.ndim != 3 or values.shape[1:] != (nt, nm):
                raise UserError(f"variable {a!r} must have dims ([trial,] time, marker) = "
                                f"([n,] {nt}, {nm}), got shape {tuple(d.shape)}", file=where,
                                field=a)
            pos.append(values)
        if any(p.shape != pos[0].shape for p in pos):
            raise UserError("x, y (, z) must have the same shape", file=where, field="y")
        positions = np.stack(pos, axis=-1)
        markers = [_text(v) for v in f["marker"][()]] if "marker" in f else \
            [f"m{i + 1}" for i in range(nm)]
        if len(markers) != nm:
            raise UserError(f"{len(markers)} marker names for {nm} markers", file=where,
                            field="marker")
        ntrial = positions.shape[0]
        trials = [_text(v) for v in f["trial"][()]] if "trial" in f else \
            [str(i + 1) for i in range(ntrial)]
        if len(trials) != ntrial:
            raise UserError(f"{len(trials)} trial names for {ntrial} trials", file=where,
                            field="trial")
        metadata = {k: _text(v) for k, v in f.attrs.items()}
    if len(times) and np.any(np.diff(times) <= 0):
        k = int(np.flatnonzero(np.diff(times) <= 0)[0])
        raise UserError(f"time must be strictly increasing; entry {k + 1} ({times[k + 1]:g} s) "
                        f"follows {times[k]:g} s", file=where, field="time")
    return _checked(Recording(times, markers, reference, positions, trials, metadata, where))


def _attr(obj, key):
    v = obj.attrs.get(key)
    return None if v is None else _text(v)


def _text(v) -> str:
    if isinstance(v, bytes):
        return v.decode("utf-8")
    if isinstance(v, np.ndarray) and v.size == 1:
        return _text(v.ravel()[0])
    return str(v)


def _checked(rec: Recording) -> Recording:
    """Checks common to both formats: frames, markers seen at least once, finite refs,
    enough tracked positions to estimate anything."""
    where = rec.source
    if rec.n_frames == 0 or rec.n_markers == 0:
        raise UserError("the recording has no frames or no markers", file=where)
    if not np.all(np.isfinite(rec.reference)):
        m = int(np.flatnonzero(~np.all(np.isfinite(rec.reference), axis=1))[0])
        raise UserError(f"marker {rec.markers[m]!r} has no finite reference coordinates",
                        file=where, field="X")
    seen = rec.observed.any(axis=(0, 1))
    if not np.all(seen):
        names = [rec.markers[i] for i in np.flatnonzero(~seen)]
        raise UserError(f"marker{'s' if len(names) > 1 else ''} {', '.join(map(repr, names))} "
                        "has no observation in any frame (every x, y is empty): remove it or "
                        "fill in its track", file=where, field="x")
    if len(set(rec.markers)) != rec.n_markers:
        raise UserError("marker names must be unique", file=where, field="marker")
    tracked = int(rec.observed.sum())
    if tracked < MIN_TRACKED:
        raise UserError(f"{tracked} tracked position (marker × frame × trial) is too few to "
                        f"diagnose: at least {MIN_TRACKED} are needed — any explanation with "
                        "as many parameters as one position has coordinates matches it "
                        "exactly, and no noise level can be told from it", file=where)
    return rec
