"""The inverse-design record: every forward simulation, flushed to HDF5 as it is made.

Written with h5py (resizable datasets, one row per evaluation, ``flush`` after each so
a crash loses nothing), read back with :func:`open_design` as an xarray Dataset with dims
(iteration, variable, node, axis); names and units come from :mod:`fourdp.schema`.
"""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
import xarray as xr

from .. import schema
from ..errors import UserError
from .problem import variable_names

_ROWS = ("design_value", "metric", "objective", "wall_time", "steps", "newton_iterations",
         "final_position", "as_printed_position")


class IterationLog:
    """Appends evaluations to an HDF5 group; the group can live in a study file too."""

    def __init__(self, group: h5py.Group, n_vars: int, n_nodes: int, dim: int):
        self.group = group
        shapes = {"design_value": (n_vars,), "final_position": (n_nodes, dim),
                  "as_printed_position": (n_nodes, dim)}
        for name in _ROWS:
            if name not in group:
                shape = shapes.get(name, ())
                d = group.create_dataset(name, shape=(0,) + shape, maxshape=(None,) + shape,
                                         dtype="f8", chunks=(1,) + shape if shape else (64,))
                d.attrs.update(schema.attrs(name))

    @property
    def count(self) -> int:
        return self.group["metric"].shape[0]

    def append(self, ev, as_printed: np.ndarray) -> None:
        row = {"design_value": ev.x, "metric": ev.metric, "objective": ev.objective,
               "wall_time": ev.wall_time_s, "steps": ev.stats.get("steps", 0),
               "newton_iterations": ev.stats.get("newton_iterations", 0),
               "final_position": ev.positions, "as_printed_position": as_printed}
        n = self.count
        for name, value in row.items():
            d = self.group[name]
            d.resize(n + 1, axis=0)
            d[n] = value
        self.group.file.flush()

    def extend(self, rows: dict[str, np.ndarray]) -> None:
        """Append a block of rows at once: ``rows[name]`` has one entry per evaluation for
        every name of the log (a study record writes a whole case this way)."""
        n, k = self.count, len(rows["metric"])
        for name in _ROWS:
            d = self.group[name]
            d.resize(n + k, axis=0)
            if k:
                d[n:] = np.asarray(rows[name], float).reshape((k,) + d.shape[1:])
        self.group.file.flush()


def header_attrs(spec) -> dict:
    """The attributes :func:`write_header` writes (a study stores them per case)."""
    from .. import __version__
    return {
        "name": spec.name, "metric_name": spec.metric_name,
        "metric_unit": type(spec.metric).unit, "target": spec.target,
        "tolerance": spec.tolerance, "optimizer": spec.optimizer_name,
        "variables": json.dumps([v.path for v in spec.variables]),
        "variable_names": json.dumps(variable_names(spec.variables)),
        "variable_units": json.dumps([v.unit for v in spec.variables]),
        "bounds": json.dumps([[v.lower, v.upper] for v in spec.variables]),
        "design_file": spec.text, "fourdp_version": __version__, "units": "mm, s, N, MPa",
    }


def write_header(group: h5py.Group, spec, connectivity: np.ndarray) -> None:
    """What the design was: names, units, target, the files' text, connectivity."""
    group.attrs.update(header_attrs(spec))
    if "connectivity" not in group:
        group.create_dataset("connectivity", data=connectivity).attrs.update(
            schema.attrs("connectivity"))


def outcome_attrs(outcome) -> dict:
    """The attributes :func:`write_outcome` writes (a study stores them per case)."""
    return {"optimum": json.dumps(list(map(float, outcome.x))),
            "optimum_metric": float(outcome.metric), "converged": bool(outcome.converged),
            "reached": bool(outcome.reached), "message": outcome.message,
            "simulations": int(outcome.simulations), "wall_time_s": float(outcome.wall_time_s)}


def write_outcome(group: h5py.Group, outcome) -> None:
    group.attrs.update(outcome_attrs(outcome))
    group.file.flush()


def read_iterations(group: h5py.Group) -> xr.Dataset:
    """One design's iterations as a Dataset (also used for each case of a study)."""
    attrs = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in group.attrs.items()}
    names = json.loads(attrs["variable_names"])
    data = {}
    for name in _ROWS:
        a = schema.attrs(name)
        if name == "metric":
            a["units"] = attrs.get("metric_unit", "")
        data[name] = xr.Variable(schema.dims(name), group[name][()], attrs=a)
    if "connectivity" in group:
        data["connectivity"] = xr.Variable(schema.dims("connectivity"),
                                           group["connectivity"][()],
                                           attrs=schema.attrs("connectivity"))
    dim = group["final_position"].shape[-1]
    coords = {"variable": xr.Variable(("variable",), names,
                                      attrs={"paths": attrs["variables"],
                                             "units": attrs["variable_units"]}),
              "axis": list(schema.AXIS_NAMES[:dim])}
    ds = xr.Dataset(data, coords=coords, attrs=attrs)
    return ds.assign_coords(iteration=np.arange(ds.sizes["iteration"]))


def open_design(path: str | Path) -> xr.Dataset:
    """Read a design record written by ``studyctl design``."""
    path = Path(path)
    if not path.exists():
        raise UserError("file not found", file=str(path))
    try:
        with h5py.File(path, "r") as f:
            if "design" not in f:
                raise UserError("not a fourdp design record (no 'design' group)", file=str(path))
            return read_iterations(f["design"])
    except OSError as exc:
        raise UserError(f"cannot read ({exc})", file=str(path)) from None
