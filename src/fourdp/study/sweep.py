"""Sweeps: the cases of a study are the cartesian product of its axes.

An axis is a coordinate — a name (``h``), its values, units — and the fields its values
set, by path: ``model.<path into the model file>`` (``model.geometry.layers[1].thickness``)
or ``design.<path into the [design] table>`` (``design.target``,
``design.variables[0].bounds``). Fields *zipped* with an axis take one entry per value and
change together with it (the length bounds that go with each thickness). An axis may set
nothing itself and only zip (a label axis: ``values = ["coarse", "fine"]`` with
``zip = { "model.mesh.nodes" = [[11, 5], [31, 9]] }``).

Cases are numbered in C order of the product — the last axis varies fastest — and keyed
"0000", "0001", … in the study record::

    >>> h = Axis("h", (1.0, 2.0), "model.geometry.layers[1].thickness",
    ...          (("design.variables[0].bounds", ([40.0, 90.0], [40.0, 70.0])),), "mm")
    >>> target = Axis("target", (10.0, 20.0), "design.target", (), "mm")
    >>> [c.label for c in expand([h, target])]
    ['h=1, target=10', 'h=1, target=20', 'h=2, target=10', 'h=2, target=20']
    >>> expand([h, target])[3].settings["design.variables[0].bounds"]
    [40.0, 70.0]
"""

from __future__ import annotations

import copy
import itertools
from dataclasses import dataclass, field

from ..design import paths
from ..errors import UserError

PREFIXES = ("model", "design")


@dataclass(frozen=True)
class Axis:
    """One sweep axis: a coordinate and the fields its values set."""

    name: str
    values: tuple
    path: str | None = None
    zipped: tuple[tuple[str, tuple], ...] = ()
    units: str = ""
    long_name: str = ""

    def settings(self, i: int) -> dict:
        out = {} if self.path is None else {self.path: self.values[i]}
        for path, values in self.zipped:
            out[path] = values[i]
        return out

    def to_json(self) -> dict:
        return {"name": self.name, "values": list(self.values), "path": self.path,
                "zip": [[p, list(v)] for p, v in self.zipped], "units": self.units,
                "long_name": self.long_name}

    @classmethod
    def from_json(cls, d: dict) -> "Axis":
        return cls(d["name"], tuple(d["values"]), d.get("path"),
                   tuple((p, tuple(v)) for p, v in d.get("zip", [])), d.get("units", ""),
                   d.get("long_name", ""))


@dataclass(frozen=True)
class Case:
    """One point of the sweep: its key, index in the grid, coordinates and settings."""

    key: str
    index: tuple[int, ...]
    coords: dict
    settings: dict = field(default_factory=dict)

    @property
    def label(self) -> str:
        return label(self.coords)


def label(coords: dict) -> str:
    """``h=2, target=10``: coordinates as a user would type them."""
    return ", ".join(f"{k}={_show(v)}" for k, v in coords.items())


def _show(v) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


def expand(axes: list[Axis], fixed: dict | None = None) -> list[Case]:
    """Every case of the product of ``axes``; ``fixed`` settings apply to all of them."""
    cases = []
    grid = itertools.product(*(range(len(a.values)) for a in axes)) if axes else [()]
    for n, index in enumerate(grid):
        settings = dict(fixed or {})
        coords = {}
        for axis, i in zip(axes, index):
            coords[axis.name] = axis.values[i]
            settings.update(axis.settings(i))
        cases.append(Case(f"{n:04d}", tuple(index), coords, settings))
    return cases


def split(path: str) -> tuple[str, str]:
    """``model.geometry.length`` → ("model", "geometry.length"); checks the prefix."""
    head, _, rest = path.partition(".")
    if head not in PREFIXES or not rest:
        raise UserError(f"path {path!r} must start with 'model.' (a field of the model "
                        f"file) or 'design.' (a field of the [design] table)")
    paths.parse(rest)
    return head, rest


def assign(data: dict, path: str, value) -> dict:
    """A deep copy of ``data`` with ``path`` set to ``value``; missing tables on the way
    are created (the model or design check that reads them rejects what does not belong),
    list entries must exist."""
    new = copy.deepcopy(data)
    keys = paths.parse(path)
    node = new
    for depth, key in enumerate(keys[:-1]):
        if isinstance(key, int):
            if not isinstance(node, list) or key >= len(node):
                raise UserError(f"path {path!r} does not exist: "
                                f"{'.'.join(map(str, keys[:depth])) or 'top'} has no entry [{key}]")
            node = node[key]
        else:
            if not isinstance(node, dict):
                raise UserError(f"path {path!r} does not exist: {key!r} is not in a table")
            node = node.setdefault(key, {})
    last = keys[-1]
    if isinstance(last, int):
        if not isinstance(node, list) or last >= len(node):
            raise UserError(f"path {path!r} does not exist: no entry [{last}]")
    elif not isinstance(node, dict):
        raise UserError(f"path {path!r} does not exist: {last!r} is not in a table")
    node[last] = copy.deepcopy(value)
    return new


def apply(settings: dict, design: dict, model_data: dict) -> tuple[dict, dict]:
    """The case's ``[design]`` table and model tables: ``design.*`` settings go into the
    design table, ``model.*`` ones into the model data (after the design's own
    ``[design.set]``, which the caller has applied already)."""
    for path, value in settings.items():
        head, rest = split(path)
        if head == "design":
            design = assign(design, rest, value)
        else:
            model_data = assign(model_data, rest, value)
    return design, model_data
