"""The result of one forward simulation, as arrays, as xarray and as an HDF5 file.

How to read one is in ``docs/results.md``: dims (time, node, axis), the as-printed
positions and connectivity, and the mesh's node and element sets (``node_sets``,
``element_sets``: boolean masks over nodes and elements, one row per set name) so that a
result file alone says which nodes are the tips, ends and layers.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import h5py
import numpy as np

from .. import schema
from ..errors import UserError

if TYPE_CHECKING:
    import xarray as xr


@dataclass
class Result:
    """Nodal positions over time plus solver statistics.

    ``positions`` (nt, nn, dim) in mm at ``times`` (s); ``stats`` counts steps, Newton
    iterations and wall time; ``reactions`` (ndof,) are constraint forces (N) at the end.
    """

    times: np.ndarray
    positions: np.ndarray
    model: object
    stats: dict
    integrator: str
    reactions: np.ndarray | None = None
    attrs: dict = field(default_factory=dict)

    @property
    def final(self) -> np.ndarray:
        return self.positions[-1]

    @property
    def displacements(self) -> np.ndarray:
        return self.positions - self.model.mesh.X[None]

    def to_xarray(self) -> xr.Dataset:
        """Dataset with dims (time, node, axis); units and long names in attrs."""
        data, sets = self._fields()
        return _dataset(data, self.times, self.model.mesh.dim, self._attrs(), sets)

    def _fields(self) -> tuple[dict, dict]:
        """The arrays of the record by variable name, and the names of the node and element
        sets (the file and the Dataset are written from these)."""
        mesh = self.model.mesh
        data = {
            "position": self.positions,
            "displacement": self.displacements,
            "reference_position": mesh.X,
            "connectivity": mesh.conn,
            "element_material": self.model.element_material,
        }
        sets = {}
        for var, dim, named, n in (("node_sets", "node_set", mesh.node_sets, mesh.n_nodes),
                                   ("element_sets", "element_set", mesh.element_sets,
                                    mesh.n_elements)):
            names = sorted(named)
            mask = np.zeros((len(names), n), bool)
            for k, name in enumerate(names):
                mask[k, named[name]] = True
            data[var] = mask
            sets[dim] = names
        if self.reactions is not None:
            data["reaction"] = self.reactions.reshape(mesh.X.shape)
        return data, sets

    def _attrs(self) -> dict:
        from .. import __version__
        mesh = self.model.mesh
        return {
            "model": self.model.name,
            "integrator": self.integrator,
            "element": mesh.family.name,
            "materials": json.dumps([m.describe() | {"name": m.name}
                                     for m in self.model.materials]),
            "stats": json.dumps(self.stats),
            "fourdp_version": __version__,
            "units": "mm, s, N, MPa",
            **self.attrs,
        }

    def write(self, path: str | Path) -> Path:
        """Write an HDF5 file that :func:`open_result` reads back as the same Dataset."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        data, sets = self._fields()
        with h5py.File(path, "w") as f:       # straight from the arrays: no xarray to import
            for k, v in self._attrs().items():
                f.attrs[k] = v
            f.create_dataset("time", data=np.asarray(self.times)).attrs.update(
                schema.attrs("time"))
            for name, values in data.items():
                d = f.create_dataset(name, data=np.asarray(values), compression="gzip",
                                     compression_opts=1)
                d.attrs.update(schema.attrs(name))
                d.attrs["dims"] = json.dumps(list(schema.dims(name)))
                if name in ("node_sets", "element_sets"):
                    d.attrs["names"] = json.dumps(sets[schema.dims(name)[0]])
        return path


def _dataset(data: dict, times: np.ndarray, dim: int, attrs: dict,
             sets: dict | None = None) -> xr.Dataset:
    import xarray as xr
    variables = {}
    for name, values in data.items():
        variables[name] = xr.Variable(schema.dims(name), np.asarray(values),
                                      attrs=schema.attrs(name))
    coords = {"time": xr.Variable(("time",), np.asarray(times), attrs=schema.attrs("time")),
              "axis": list(schema.AXIS_NAMES[:dim])}
    coords.update({name: list(values) for name, values in (sets or {}).items()})
    return xr.Dataset(variables, coords=coords, attrs=attrs)


def open_result(path: str | Path) -> xr.Dataset:
    """Read a result file written by :meth:`Result.write` into an xarray Dataset."""
    with schema.open_record(path, "a fourdp result file") as f:
        attrs = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in f.attrs.items()}
        times = f["time"][()]
        data = {name: f[name][()] for name in f if name != "time"}
        sets = {schema.dims(name)[0]: json.loads(f[name].attrs["names"])
                for name in ("node_sets", "element_sets") if name in f}
    dim = data["reference_position"].shape[1]
    return _dataset(data, times, dim, attrs, sets)


def node_set(ds: xr.Dataset, name: str) -> np.ndarray:
    """The node indices of a named node set of a result (``open_result`` or
    ``Result.to_xarray``), ascending; a one-line error lists the names it has."""
    return _members(ds, "node_sets", "node_set", name)


def element_set(ds: xr.Dataset, name: str) -> np.ndarray:
    """The element indices of a named element set of a result, ascending."""
    return _members(ds, "element_sets", "element_set", name)


def _members(ds, var: str, dim: str, name: str) -> np.ndarray:
    if var not in ds:
        raise UserError(f"this result has no {var} (written before fourdp recorded them)")
    names = [str(n) for n in ds[dim].values]
    if name not in names:
        raise UserError(f"unknown {dim.replace('_', ' ')} {name!r}; the result has: "
                        + ", ".join(names))
    return np.flatnonzero(ds[var].values[names.index(name)])
