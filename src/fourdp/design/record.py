"""The inverse-design record: every forward simulation, flushed to HDF5 as it is made.

Written with h5py (resizable datasets, one row per evaluation, ``flush`` after each), read
back with :func:`open_design` as an xarray Dataset with dims (iteration, variable, node,
axis); names and units come from :mod:`fourdp.schema`. ``studyctl design`` writes it to a
temporary file beside the record's path that replaces the record only when the design
has ended (:mod:`fourdp.atomic`): an earlier record survives a failed, interrupted or
killed design (a killed one's rows stay in its ``.NAME.tmp-PID`` file until the next
write of the same record removes it).

Beside the first metric, every row keeps the full vector of metrics (objectives, then
constraints; dim ``quantity``) and, for an evaluation with sensitivities, d(metrics)/dx,
dJ/dx and the least-squares residuals with their jacobian — what a resumed gradient or
multi-objective design needs to replay an evaluation instead of simulating it again.
Those rows appear with the first evaluation that has them (earlier rows NaN); records
written before they existed simply lack them.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING

import h5py
import numpy as np

from .. import schema
from ..errors import UserError
from .problem import variable_names

if TYPE_CHECKING:
    import xarray as xr

_ROWS = ("design_value", "metric", "objective", "wall_time", "steps", "newton_iterations",
         "final_position", "as_printed_position")

#: rows a record holds only when an evaluation has them: the
#: :class:`~fourdp.design.problem.Evaluation` attribute → record name (their dims and long
#: names are in :mod:`fourdp.schema`; their units depend on the design's metrics and
#: variables: :func:`row_attrs`)
OPTIONAL_ROWS = {"metrics": "metrics", "jacobian": "metric_jacobian",
                 "gradient": "objective_gradient", "residuals": "residuals",
                 "residual_jacobian": "residual_jacobian"}

def row_attrs(name: str, metric_units: list[str], variable_units: list[str]) -> dict:
    """Units and long name of a row, from the design's metric and variable units: one
    unit when every entry has the same, else a JSON list (of lists for a jacobian)."""
    if name not in OPTIONAL_ROWS.values():
        return schema.attrs(name)
    J = f"{metric_units[0]}^2" if len(metric_units) == 1 and metric_units[0] else "1"
    units = {"metrics": metric_units,
             "metric_jacobian": [[_per(m, v) for v in variable_units] for m in metric_units],
             "objective_gradient": [_per(J, v) for v in variable_units],
             "residuals": ["1"],
             "residual_jacobian": [_per("1", v) for v in variable_units]}[name]
    flat = [str(u) for u in np.ravel(np.array(units, dtype=object))]
    one = len(set(flat)) == 1
    return {"units": flat[0] if one else json.dumps(units),
            "long_name": schema.attrs(name)["long_name"]}


def _per(a: str, b: str) -> str:
    return a if not b else f"{a or '1'}/{b}"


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
        row.update({name: getattr(ev, attr) for attr, name in OPTIONAL_ROWS.items()
                    if getattr(ev, attr) is not None})
        self.extend({name: [value] for name, value in row.items()})

    def extend(self, rows: dict[str, np.ndarray]) -> None:
        """Append a block of rows at once: ``rows[name]`` has one entry per evaluation for
        every name of the log, and for the optional rows it has (a study record writes a
        whole case this way); an optional row missing here is NaN."""
        n, k = self.count, len(rows["metric"])
        for name in _ROWS + tuple(OPTIONAL_ROWS.values()):
            if name not in self.group and name in rows:
                shape = np.shape(rows[name])[1:]
                d = self.group.create_dataset(name, shape=(n,) + shape, dtype="f8",
                                              maxshape=(None,) + shape, chunks=(1,) + shape,
                                              fillvalue=np.nan)
                d.attrs.update(self._attrs(name))
            if name not in self.group:
                continue
            d = self.group[name]
            d.resize(n + k, axis=0)
            if k:
                d[n:] = np.asarray(rows[name], float).reshape((k,) + d.shape[1:]) \
                    if name in rows else np.nan
        self.group.file.flush()

    def _attrs(self, name: str) -> dict:
        a = self.group.attrs
        return row_attrs(name, json.loads(a.get("metric_units", "[]")) or
                         [a.get("metric_unit", "")], json.loads(a.get("variable_units", "[]")))


def metric_names(spec) -> list[str]:
    """Names of the ``quantity`` coordinate: the objectives' metrics, the constraints',
    then the recorded ones', numbered where one metric appears twice."""
    names = [o.name for o in spec.objectives] + [c.name for c in spec.constraints] + \
        [name for name, _ in spec.recorded]
    return [n if names.count(n) == 1 else f"{n}[{names[:i].count(n)}]"
            for i, n in enumerate(names)]


def header_attrs(spec) -> dict:
    """The attributes :func:`write_header` writes (a study stores them per case)."""
    from .. import __version__
    return {
        "metric_names": json.dumps(metric_names(spec)),
        "metric_units": json.dumps([type(m).unit for m in spec.metrics]),
        "metric_roles": json.dumps(["objective"] * len(spec.objectives)
                                   + ["constraint"] * len(spec.constraints)
                                   + ["recorded"] * len(spec.recorded)),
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
    import xarray as xr
    attrs = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in group.attrs.items()}
    names = json.loads(attrs["variable_names"])
    data = {}
    for name in _ROWS:
        a = schema.attrs(name)
        if name == "metric":
            a["units"] = attrs.get("metric_unit", "")
        data[name] = xr.Variable(schema.dims(name), group[name][()], attrs=a)
    for name in OPTIONAL_ROWS.values():
        if name in group:
            data[name] = xr.Variable(schema.dims(name), group[name][()],
                                     attrs=dict(group[name].attrs))
    if "connectivity" in group:
        data["connectivity"] = xr.Variable(schema.dims("connectivity"),
                                           group["connectivity"][()],
                                           attrs=schema.attrs("connectivity"))
    dim = group["final_position"].shape[-1]
    coords = {"variable": xr.Variable(("variable",), names,
                                      attrs={"paths": attrs["variables"],
                                             "units": attrs["variable_units"]}),
              "axis": list(schema.AXIS_NAMES[:dim])}
    if "metrics" in group:
        coords.update(quantity_coords(attrs, group["metrics"].shape[1]))
    ds = xr.Dataset(data, coords=coords, attrs=attrs)
    return ds.assign_coords(iteration=np.arange(ds.sizes["iteration"]))


def quantity_coords(header: dict, n: int) -> dict:
    """The ``quantity`` coordinate (metric names, with their role and unit) of ``n``
    metrics; numbered when the header does not name them."""
    names = json.loads(header.get("metric_names", "[]"))
    if len(names) != n:
        return {"quantity": [f"m{i}" for i in range(n)]}
    return {"quantity": names,
            "quantity_role": ("quantity", json.loads(header["metric_roles"])),
            "quantity_unit": ("quantity", json.loads(header["metric_units"]))}


def open_design(path: str | Path) -> xr.Dataset:
    """Read a design record written by ``studyctl design``."""
    with schema.open_record(path, "a fourdp design record") as f:
        if "design" not in f:
            raise UserError("not a fourdp design record (no 'design' group)", file=str(path))
        return read_iterations(f["design"])
