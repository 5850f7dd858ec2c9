"""The study record: one self-describing HDF5 file per study run, read as xarray.

Layout (h5py; every dataset carries ``units`` and ``long_name`` from
:mod:`fourdp.schema`)::

    /                     attrs: format = "fourdp-study", format_version, name, study_hash,
                          fourdp_version, units, created, updated, complete, dims, sessions
    /manifest             the study as run (JSON): axes, cases and their settings, table
    /files/NN             the text of every file the study read (attrs: path, sha256)
    /sweep/<axis>         the coordinate values (attrs: units, long_name, path, zip)
    /cases/<key>/         one case = one design record (fourdp.design.record): the design's
                          header attrs, one row per evaluation (design_value, metric,
                          objective, wall_time, steps, newton_iterations, final_position,
                          as_printed_position, signed_metric; every metric, and from a
                          sensitivity run the jacobians: see fourdp.design.record), the
                          connectivity, the outcome attrs, status / failure / reason / coords

The file is written whole, atomically (temp file + ``os.replace``), from the run journal
(:mod:`fourdp.study.journal`): during a run every couple of seconds (less often for a big
record: at most ~10% of the time goes to it), at every case's end, and when the run stops
for any reason. A reader therefore never sees a half-written file; while a journal exists beside the file (a run in progress, or killed)
:func:`load` reads the journal instead, which is never behind.

:func:`open_study` returns one :class:`xarray.Dataset` whose dims are the sweep axes
(coordinates: their values), then ``iteration``, ``variable``, ``node``, ``axis`` (and
``quantity``, ``residual`` for the metric vector and the jacobians):

    >>> ds = fourdp.open_study("runs/table1.h5")               # doctest: +SKIP
    >>> ds.sel(h=2, target=10).optimum   # one case   # doctest: +SKIP
    >>> ds.metric.sel(h=1, target=20)   # doctest: +SKIP

Export: ``fourdp.open_study(path).to_netcdf("table1.nc")`` (netCDF4 through h5netcdf).
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import h5py
import numpy as np

from .. import schema
from ..atomic import replacing
from ..design.record import (_ROWS, OPTIONAL_ROWS, IterationLog, quantity_coords,
                             row_attrs)
from ..errors import UserError
from .journal import RunJournal
from .manifest import FORMAT, check_manifest
from .sweep import Axis

if TYPE_CHECKING:
    import xarray as xr

FORMAT_VERSION = 1
STATUSES = ("pending", "running", "done", "failed")
FINAL = ("done", "failed")
#: journal row field → record dataset name
_ROW_FIELDS = {"x": "design_value", "metric": "metric", "objective": "objective",
               "wall_time": "wall_time", "steps": "steps",
               "newton_iterations": "newton_iterations", "final_position": "final_position",
               "as_printed_position": "as_printed_position", "signed": "signed_metric"}
_COLUMNS = _ROWS + ("signed_metric",)
_HISTORIES = ("history_time", "history_position")


@dataclass
class CaseRecord:
    """One case: what the manifest says about it, its evaluations, and how it ended."""

    info: dict                       # the manifest's case entry
    rows: list[dict] = field(default_factory=list)    # journal eval records, in order
    status: str = "pending"
    final: dict | None = None        # the done/failed record
    starts: int = 0
    inputs: dict = field(default_factory=dict)   # a stage's values from earlier stages

    @property
    def key(self) -> str:
        return self.info["key"]

    @property
    def label(self) -> str:
        return self.info.get("label") or self.key

    def apply(self, rec: dict) -> None:
        """One journal record (the same rule for a reader replaying the log and for the
        live runner): an evaluation with index i replaces the history from i on."""
        kind = rec.get("t")
        if kind == "inputs":
            self.inputs = dict(rec["values"])
        elif kind == "start":
            self.starts += 1
            if self.final is None:
                self.status = "running"
        elif kind == "eval":
            i = int(rec["i"])
            if i > len(self.rows):
                return                           # a gap cannot happen; never trust one
            del self.rows[i:]
            self.rows.append(rec)
            self.final = None
            self.status = "running"
        elif kind in FINAL:
            self.final = rec
            self.status = kind

    def columns(self) -> dict[str, np.ndarray]:
        """The evaluations as arrays, one row each (the record's datasets)."""
        n_vars = len(json.loads(self.info["header"]["variables"]))
        shapes = {"design_value": (n_vars,),
                  "final_position": (self.info["n_nodes"], self.info["dim"]),
                  "as_printed_position": (self.info["n_nodes"], self.info["dim"])}
        out = {}
        for src, name in _ROW_FIELDS.items():
            shape = shapes.get(name, ())
            out[name] = np.array([r[src] for r in self.rows], float).reshape(
                (len(self.rows),) + shape)
        for src, name in OPTIONAL_ROWS.items():    # NaN where an evaluation lacks one
            have = [r[src] for r in self.rows if src in r]
            if have:
                out[name] = np.full((len(self.rows),) + np.shape(have[0]), np.nan)
                for i, r in enumerate(self.rows):
                    if src in r:
                        out[name][i] = r[src]
        if any("times" in r for r in self.rows):       # histories = true
            n, nt = len(self.rows), max(len(r.get("times", ())) for r in self.rows)
            out["history_time"] = np.full((n, nt), np.nan)
            out["history_position"] = np.full((n, nt) + shapes["final_position"], np.nan)
            for i, r in enumerate(self.rows):
                k = len(r.get("times", ()))
                if k:
                    out["history_time"][i, :k] = r["times"]
                    out["history_position"][i, :k] = r["positions"]
        return out


@dataclass
class StudyRecord:
    """A study record in memory: the manifest, every case, the run sessions."""

    manifest: dict
    cases: list[CaseRecord]
    sessions: list[dict] = field(default_factory=list)
    live: bool = False               # a run is writing it now
    source: str = ""                 # "journal" or "hdf5"

    @classmethod
    def new(cls, manifest: dict) -> "StudyRecord":
        return cls(manifest, [CaseRecord(c) for c in manifest["cases"]])

    @property
    def axes(self) -> list[Axis]:
        return [Axis.from_json(a) for a in self.manifest["axes"]]

    def case(self, key: str) -> CaseRecord:
        return self.cases[int(key)]

    @property
    def complete(self) -> bool:
        return all(c.status in FINAL for c in self.cases)

    def counts(self) -> dict[str, int]:
        return {s: sum(c.status == s for c in self.cases) for s in STATUSES}


# -- from the journal ---------------------------------------------------------------------

def from_journal(journal: RunJournal) -> StudyRecord:
    record = StudyRecord.new(journal.manifest())
    for case in record.cases:
        for rec in journal.case_records(case.key):
            case.apply(rec)
    record.sessions = _sessions(journal.session_records())
    record.live = journal.live()
    record.source = "journal"
    return record


def _sessions(records: list[dict]) -> list[dict]:
    sessions: dict[int, dict] = {}
    for r in records:
        sessions.setdefault(int(r["n"]), {}).update({k: v for k, v in r.items() if k != "t"})
    return [sessions[k] for k in sorted(sessions)]


# -- the HDF5 file ------------------------------------------------------------------------

def write(record: StudyRecord, path: str | Path) -> Path:
    """Write the whole record to ``path`` atomically (temp file, fsync, rename)."""
    path = Path(path)
    m = record.manifest
    with replacing(path) as tmp, h5py.File(tmp, "w") as f:
        f.attrs.update({
            "format": FORMAT, "format_version": FORMAT_VERSION, "name": m["name"],
            "study_file": m["study_file"], "study_hash": m["hash"],
            "fourdp_version": m["fourdp_version"], "units": m["units"],
            "created": m.get("created", ""), "updated": _now(),
            "complete": int(record.complete), "dims": json.dumps([a["name"] for a in m["axes"]]),
            "sessions": json.dumps(record.sessions),
        })
        light = {k: v for k, v in m.items() if k != "files"}
        light["files"] = [{k: v for k, v in fi.items() if k != "text"} for fi in m["files"]]
        f.create_dataset("manifest", data=json.dumps(light))
        files = f.create_group("files")
        for i, fi in enumerate(m["files"]):
            d = files.create_dataset(f"{i:02d}", data=fi["text"])
            d.attrs.update({"path": fi["path"], "sha256": fi["sha256"]})
        sw = f.create_group("sweep")
        for a in m["axes"]:
            strings = all(isinstance(v, str) for v in a["values"])
            d = sw.create_dataset(a["name"], data=np.array(
                a["values"], dtype=h5py.string_dtype() if strings else None))
            d.attrs.update({"units": a["units"], "long_name": a["long_name"] or a["name"],
                            "path": a["path"] or "", "zip": json.dumps(a["zip"])})
        cases = f.create_group("cases")
        for case in record.cases:
            _write_case(cases.create_group(case.key), case)
    return path


def _write_case(g: h5py.Group, case: CaseRecord) -> None:
    info = case.info
    g.attrs.update(info["header"])
    g.attrs.update({"key": case.key, "label": case.label, "status": case.status,
                    "coords": json.dumps(info["coords"]), "index": json.dumps(info["index"]),
                    "settings": json.dumps(info["settings"]), "n_nodes": info["n_nodes"],
                    "dim": info["dim"], "starts": case.starts,
                    "inputs": json.dumps(case.inputs)})
    final = case.final or {}
    g.attrs.update({"failure": final.get("failure", ""), "reason": final.get("reason", ""),
                    "traceback": final.get("traceback", "")})
    if final.get("outcome"):
        g.attrs.update(final["outcome"])
    cols = case.columns()
    n_vars = cols["design_value"].shape[1]
    log = IterationLog(g, n_vars, info["n_nodes"], info["dim"])
    log.extend(cols)
    g.create_dataset("signed_metric", data=cols["signed_metric"], maxshape=(None,),
                     chunks=(64,)).attrs.update(schema.attrs("signed_metric"))
    g.create_dataset("connectivity", data=np.array(info["connectivity"], dtype=np.int64)
                     ).attrs.update(schema.attrs("connectivity"))
    for name in _HISTORIES:
        if name in cols:
            g.create_dataset(name, data=cols[name]).attrs.update(schema.attrs(name))


def read(path: str | Path) -> StudyRecord:
    """Read a study record file back into memory."""
    with schema.open_record(path, "a fourdp study record") as f:
        if f.attrs.get("format") != FORMAT:
            raise UserError("not a fourdp study record (written by `studyctl run`)",
                            file=str(path))
        try:
            manifest = check_manifest(json.loads(f["manifest"][()]), str(path))
            texts = {f["files"][k].attrs["path"]: f["files"][k][()] for k in f["files"]}
            groups = [f["cases"][c["key"]] for c in manifest["cases"]]
        except (KeyError, ValueError) as exc:       # h5py: KeyError for a missing object
            raise UserError(f"not a complete fourdp study record ({exc})",
                            file=str(path)) from None
        for fi in manifest["files"]:
            t = texts.get(fi["path"], b"")
            fi["text"] = t.decode() if isinstance(t, bytes) else str(t)
        record = StudyRecord.new(manifest)
        record.sessions = json.loads(f.attrs.get("sessions", "[]"))
        for case, g in zip(record.cases, groups):
            _read_case(g, case)
    record.source = "hdf5"
    return record


def _read_case(g: h5py.Group, case: CaseRecord) -> None:
    a = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in g.attrs.items()}
    case.status = a["status"]
    case.starts = int(a.get("starts", 0))
    case.inputs = json.loads(a.get("inputs", "{}"))
    arrays = {name: g[name][()] for name in _COLUMNS}
    optional = {src: g[name][()] for src, name in OPTIONAL_ROWS.items() if name in g}
    n = arrays["metric"].shape[0]
    for i in range(n):
        rec = {"t": "eval", "i": i}
        for src, name in _ROW_FIELDS.items():
            v = arrays[name][i]
            rec[src] = v.tolist() if np.ndim(v) else float(v)
        rec.update({src: v[i].tolist() for src, v in optional.items()
                    if not np.isnan(v[i]).all()})
        if "history_time" in g:
            t = g["history_time"][i]
            keep = ~np.isnan(t)
            if keep.any():
                rec["times"] = t[keep].tolist()
                rec["positions"] = g["history_position"][i][keep].tolist()
        case.rows.append(rec)
    if case.status in FINAL:
        outcome_keys = ("optimum", "optimum_metric", "converged", "reached", "message",
                        "simulations", "wall_time_s")
        outcome = {k: _plain(a[k]) for k in outcome_keys if k in a}
        case.final = {"t": case.status, "failure": a.get("failure", ""),
                      "reason": a.get("reason", ""), "traceback": a.get("traceback", ""),
                      "outcome": outcome or None}


def _plain(v):
    return v.item() if hasattr(v, "item") else v


def load(path: str | Path) -> StudyRecord:
    """The freshest record: the run journal when one exists beside ``path`` (a run in
    progress, or one that was killed), else the HDF5 file."""
    journal = RunJournal(path)
    if journal.exists():
        return from_journal(journal)
    return read(path)


def _now() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%S%z")


# -- as xarray ----------------------------------------------------------------------------

def open_study(path: str | Path) -> xr.Dataset:
    """A study record as one Dataset: dims = the sweep axes (+ iteration, variable, node,
    axis), the sweep values as coordinates, units and long names in attrs — so
    ``open_study("runs/table1.h5").sel(h=2, target=10)`` is one case."""
    return to_dataset(load(path))


def to_dataset(record: StudyRecord) -> xr.Dataset:
    import xarray as xr
    m = record.manifest
    axes = record.axes
    dims = tuple(a.name for a in axes)
    grid = tuple(len(a.values) for a in axes)
    first = m["cases"][0]["header"]
    metric_unit = first.get("metric_unit", "")
    var_names = json.loads(first["variable_names"])
    if any(json.loads(c.info["header"]["variable_names"]) != var_names for c in record.cases):
        # the stages of a chained study design different variables: number them (each
        # case's own names are in its attrs, ``case_variables``)
        n = max(len(json.loads(c.info["header"]["variable_names"])) for c in record.cases)
        var_names = [f"x{i}" for i in range(n)]
        mixed = {c.label: {k: json.loads(c.info["header"][f"variable{s}"])
                           for k, s in (("names", "_names"), ("paths", "s"),
                                        ("units", "_units"))} for c in record.cases}
    else:
        mixed = None
    n_vars = len(var_names)
    n_iter = max([len(c.rows) for c in record.cases] + [0])
    n_nodes = max(c.info["n_nodes"] for c in record.cases)
    dim = max(c.info["dim"] for c in record.cases)
    conn_shape = np.array([np.shape(c.info["connectivity"]) for c in record.cases]).max(axis=0)

    def full(shape, fill=np.nan, dtype=float):
        return np.full(grid + tuple(shape), fill, dtype=dtype)

    per_case = {
        "case": full((), "", object), "status": full((), "", object),
        "failure": full((), "", object), "reason": full((), "", object),
        "optimum": full((n_vars,)), "optimum_metric": full(()), "design_target": full(()),
        "error": full(()), "simulations": full((), 0, np.int64),
        "reached": full((), 0, np.int8), "converged": full((), 0, np.int8),
        "case_wall_time": full(()), "n_nodes": full((), 0, np.int64),
        "iterations": full((), 0, np.int64),
    }
    shapes = {"design_value": (n_vars,), "final_position": (n_nodes, dim),
              "as_printed_position": (n_nodes, dim)}
    rows = {name: full((n_iter,) + shapes.get(name, ())) for name in _COLUMNS}
    all_cols = {c.key: c.columns() for c in record.cases}
    for name in OPTIONAL_ROWS.values():     # the metric vector, jacobians: padded to the largest
        have = [cols[name].shape[1:] for cols in all_cols.values() if name in cols]
        if have:
            rows[name] = full((n_iter,) + tuple(np.max(have, axis=0)))
    n_time = max([cols["history_time"].shape[1] for cols in all_cols.values()
                  if "history_time" in cols] + [0])
    if n_time:
        rows["history_time"] = full((n_iter, n_time))
        rows["history_position"] = full((n_iter, n_time, n_nodes, dim))
    connectivity = full(tuple(conn_shape), -1, np.int64)
    for case in record.cases:
        idx = tuple(case.info["index"])
        header = case.info["header"]
        final = case.final or {}
        outcome = final.get("outcome") or {}
        per_case["case"][idx] = case.key
        per_case["status"][idx] = case.status
        per_case["failure"][idx] = final.get("failure", "")
        per_case["reason"][idx] = final.get("reason", "") or outcome.get("message", "")
        per_case["design_target"][idx] = header["target"]
        per_case["n_nodes"][idx] = case.info["n_nodes"]
        per_case["iterations"][idx] = len(case.rows)
        cols = all_cols[case.key]
        per_case["case_wall_time"][idx] = float(cols["wall_time"].sum())
        if outcome:
            per_case["optimum"][idx] = json.loads(outcome["optimum"])
            per_case["optimum_metric"][idx] = outcome["optimum_metric"]
            per_case["error"][idx] = outcome["optimum_metric"] - header["target"]
            per_case["simulations"][idx] = outcome["simulations"]
            per_case["reached"][idx] = int(bool(outcome["reached"]))
            per_case["converged"][idx] = int(bool(outcome["converged"]))
        else:
            per_case["simulations"][idx] = len(case.rows)
        for name, values in cols.items():       # into the padded grid
            rows[name][idx][tuple(slice(0, n) for n in values.shape)] = values
        c = np.array(case.info["connectivity"], dtype=np.int64)
        connectivity[idx][:c.shape[0], :c.shape[1]] = c

    var_units = json.loads(first["variable_units"]) if mixed is None else [
        "per case: see the case_variables attribute"]
    data = {}
    for name, values in per_case.items():
        d = schema.dims(name)
        data[name] = xr.Variable(dims + d, values, attrs=_attrs(name, metric_unit, var_units))
    metric_units = json.loads(first.get("metric_units", "[]")) or [metric_unit]
    for name, values in rows.items():
        a = row_attrs(name, metric_units, var_units) if name in OPTIONAL_ROWS.values() \
            else _attrs(name, metric_unit, var_units)
        data[name] = xr.Variable(dims + schema.dims(name), values, attrs=a)
    data["connectivity"] = xr.Variable(dims + schema.dims("connectivity"), connectivity,
                                       attrs=schema.attrs("connectivity"))
    coords = {}
    for a in axes:
        values = np.array(a.values, dtype=object if isinstance(a.values[0], str) else None)
        coords[a.name] = xr.Variable((a.name,), values, attrs={
            "units": a.units, "long_name": a.long_name or a.name, "path": a.path or "",
            "zip": json.dumps([[p, list(v)] for p, v in a.zipped])})
    coords["iteration"] = np.arange(n_iter)
    coords["variable"] = xr.Variable(("variable",), np.array(var_names, dtype=object), attrs={
        "paths": first["variables"], "units": first["variable_units"]})
    coords["axis"] = np.array(list(schema.AXIS_NAMES[:dim]), dtype=object)
    if "metrics" in rows:
        n_q = rows["metrics"].shape[-1]
        same = all(c.info["header"].get("metric_names") == first.get("metric_names")
                   for c in record.cases)
        coords.update(quantity_coords(first if same else {}, n_q))
    counts = record.counts()
    attrs = {
        "title": f"fourdp design study {m['name']}", "name": m["name"],
        "dims": json.dumps(list(dims)),
        "format": FORMAT, "study_hash": m["hash"], "fourdp_version": m["fourdp_version"],
        "units": m["units"], "created": m.get("created", ""), "metric_name": first["metric_name"],
        "metric_unit": metric_unit, "optimizer": first.get("optimizer", ""),
        "tolerance": float(first.get("tolerance", np.nan)),
        "study_file": m["study_file"],
        "study_file_text": next((f["text"] for f in m["files"] if f["path"] == m["study_file"]), ""),
        "files": json.dumps([f["path"] for f in m["files"]]),
        "complete": int(record.complete), "live": int(record.live),
        "read_from": record.source, "table": json.dumps(m.get("table", {})),
        **({"case_variables": json.dumps(mixed)} if mixed else {}),
        **({"results": json.dumps(m["results"])} if m.get("results") else {}),
        **{f"cases_{s}": n for s, n in counts.items()},
    }
    return xr.Dataset(data, coords=coords, attrs=attrs)


def _attrs(name: str, metric_unit: str, var_units: list[str]) -> dict:
    a = schema.attrs(name)
    if name in ("metric", "signed_metric", "optimum_metric", "design_target", "error"):
        a["units"] = metric_unit
    elif name == "objective":
        a["units"] = f"{metric_unit}^2" if metric_unit else ""
    elif name in ("optimum", "design_value"):
        a["units"] = var_units[0] if len(set(var_units)) == 1 else json.dumps(var_units)
    return a
