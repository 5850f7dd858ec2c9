"""The model file (TOML): read it, merge its includes, check every field, build a Model.

Two stages, so that a design study can change one value by its path
(``geometry.length``, ``materials.gel.E``) and rebuild without re-reading files:
:func:`read_model_data` returns the merged raw tables, :func:`build_model` checks and
builds them; :func:`load_model` does both. Every value remembers the file it came from,
so an error in an included file names that file.

    include = ["materials.toml"]   # relative to this file; deep-merged, this file wins
    plugins = ["my_plugins/", "light.py"]   # one-file plugins, relative to this file
    [model]      name, plane = "strain" | "stress", width (mm), stimulus_zz
    [geometry]   length (mm), layers = [{ name, thickness (mm), material }, ...] bottom up
    [geometry.base]   optional block under the left end: name, length, thickness, material,
                      intervals (through it), intervals_x (along it, of the strip's nx − 1)
                 mirror_y (mm): optional, adds the part's mirror image across y = mirror_y
                 (a second body: two gripper fingers; node and element sets hold both)
    [mesh]       nodes = [nx, ny], element = "quad9" | "quad4" | "tri3";
                 3D: nodes = [nx, ny, nz], element = "hex27" | "hex8", [model] width = z extent;
                 a mesh whose simulation would not fit in memory is refused before it is
                 built (:mod:`fourdp.fe.memory`; FOURDP_MAX_MEMORY_GB overrides the limit)
    [materials.NAME]  model = a registered material kind, then that kind's fields
    [[subregions]]    material = NAME, elements = set name | { box = ... } | { fraction = ... }
                      (elements by centroid; after the layers, later entries win)
    [[constraints]]   kind = "fix" (axes) | "prescribe" (axis, value + ramp or table)
                      | "tie" (with, axes); nodes = set name | { box = [[x0, y0], [x1, y1]] }
    [[loads]]         kind = "gravity" (g, mm/s²) | "force" (nodes, force, N per node)
    [[terms]]         kind = a registered physics term ("springs", "rigid_plane", …) and its fields
    [time]       start = 0, end, frames = 11 — or times = [...] (s)
    [solver]     the fields of :class:`fourdp.SolverOptions`
"""

from __future__ import annotations

import difflib
import math
import re
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .config import _MISSING, Table, load_toml
from .errors import SolverError, UserError
from .fe import linsolve
from .fe.bodies import mirrored_pair
from .fe.constraints import History, axis_index
from .fe.mesh import Base, Mesh, strip_mesh
from .fe.model import Model, SolverOptions
from .fe.memory import too_big
from .plugins import Plugins, plugin_manager, plugin_paths_of

ELEMENTS = ("quad9", "quad4", "tri3", "hex27", "hex8")
ELEMENTS_3D = ("hex27", "hex8")
DEFAULT_FRAMES = 11


@dataclass
class ModelSpec:
    """A built model and how to run it: output times (s) and solver options."""

    model: Model
    times: np.ndarray
    options: SolverOptions
    source: Path
    name: str


class ModelData(dict):
    """The merged raw tables of a model file; ``origins`` maps key paths to the
    (file, text) they were read from, so errors name the right file and line."""

    def __init__(self, data: dict, origins: dict[tuple[str, ...], tuple[str, str]]):
        super().__init__(data)
        self.origins = origins


def load_model(path: str | Path, plugins: Plugins | None = None) -> ModelSpec:
    """Read, check and build a model file."""
    return build_model(read_model_data(path), Path(path), plugins)


def read_model_data(path: str | Path) -> ModelData:
    """The file's tables with its includes deep-merged (the including file wins)."""
    return _read(Path(path), ())


def _read(path: Path, chain: tuple[Path, ...]) -> ModelData:
    top = load_toml(path)
    includes = top.raw("include", [])
    if isinstance(includes, str):
        includes = [includes]
    if not isinstance(includes, list) or not all(isinstance(p, str) for p in includes):
        raise top.error("include", f"must be a list of file names, got {includes!r}")
    data: dict = {}
    origins: dict = {}
    for name in includes:
        inc = path.parent / name
        if not inc.is_file():
            raise top.error("include", f"included file {inc} not found")
        if inc.resolve() in chain + (path.resolve(),):
            raise top.error("include", f"{inc} is already being read: includes form a cycle")
        sub = _read(inc, chain + (path.resolve(),))
        _merge(data, sub)
        origins.update(sub.origins)
    own = {k: v for k, v in top.data.items() if k != "include"}
    _merge(data, own)
    origins.update(_origins_of(own, (str(path), top.text)))
    return ModelData(data, origins)


def _merge(into: dict, new: dict) -> None:
    for key, value in new.items():
        if isinstance(value, dict) and isinstance(into.get(key), dict):
            _merge(into[key], value)
        else:
            into[key] = value


def _origins_of(data: dict, origin: tuple[str, str], prefix: tuple[str, ...] = ()) -> dict:
    out = {prefix: origin}
    for key, value in data.items():
        if isinstance(value, dict):
            out.update(_origins_of(value, origin, prefix + (key,)))
        else:
            out[prefix + (key,)] = origin
    return out


class _SourcedTable(Table):
    """A :class:`Table` whose fields may come from different files (includes)."""

    def __init__(self, data: dict, origins: dict, prefix: str = ""):
        self.origins = origins
        file, text = self.origin(prefix)
        super().__init__(data, file=file, prefix=prefix, text=text)

    def origin(self, dotted: str) -> tuple[str, str]:
        parts = tuple(re.sub(r"\[\d+\]$", "", p) for p in dotted.split(".")) if dotted else ()
        while parts not in self.origins:
            parts = parts[:-1]
        return self.origins[parts]

    def raw(self, key, default=_MISSING):
        """A missing required field next to an unread look-alike is most likely misspelt:
        name the misspelling rather than the missing field."""
        if default is _MISSING and key not in self.data:
            unread = [k for k in self.data if k not in self._used]
            close = difflib.get_close_matches(key, unread, n=1)
            if close:
                raise self.error(close[0], f"unknown field; is it a misspelling of the "
                                 f"required {key!r}?")
        return super().raw(key, default)

    def error(self, key, message):
        file, text = self.origin(self.path(key) if key is not None else self.prefix)
        return Table(self.data, file=file, prefix=self.prefix, text=text).error(key, message)

    def table(self, key, *default):
        t = super().table(key, *default)
        return None if t is None else _SourcedTable(t.data, self.origins, t.prefix)

    def tables(self, key, *default):
        return [_SourcedTable(t.data, self.origins, t.prefix)
                for t in super().tables(key, *default)]


@contextmanager
def _field(table: Table, key: str | None = None):
    """Give a core error that knows no file the file and field that caused it."""
    try:
        yield
    except UserError as exc:
        if exc.file:
            raise
        raise table.error(key, exc.message) from None


def build_model(data: dict, source: str | Path, plugins: Plugins | None = None) -> ModelSpec:
    """Check the merged tables and build the model, its output times and solver options."""
    source = Path(source)
    plugins = plugins or plugin_manager()
    origins = getattr(data, "origins", None) or {(): (str(source), None)}
    root = _SourcedTable(data, origins)
    if "plugins" in root.data:          # the model's own one-file plugins, beside it
        base_dir = Path(root.origin("plugins")[0]).parent
        plugins = plugins.with_paths(plugin_paths_of(root, base_dir))

    head = root.table("model", {})
    name = head.string("name", source.stem)
    model_kw = dict(plane=head.string("plane", "strain", choices=("strain", "stress")),
                    width=head.number("width", 1.0, positive=True),
                    stimulus_zz=head.boolean("stimulus_zz", False), name=name)
    head.finish()

    materials = _materials(root.table("materials"), plugins)
    geo = root.table("geometry")
    length = geo.number("length", positive=True)
    layers = _layers(geo, materials)
    base, base_material = _base(geo, materials, [n for n, _, _ in layers])
    mirror_y = geo.number("mirror_y", None)
    geo.finish()

    mt = root.table("mesh")
    nodes = _node_counts(mt)
    element = mt.string("element", "quad9", choices=ELEMENTS)
    if (len(nodes) == 3) != (element in ELEMENTS_3D):
        raise mt.error("nodes", f"element {element!r} needs {3 if element in ELEMENTS_3D else 2} "
                       f"node counts, got {list(nodes)}")
    mt.finish()
    problem = too_big(math.prod(nodes) * (1 if mirror_y is None else 2), element)
    if problem:
        raise mt.error("nodes", problem)
    with _field(mt, "nodes"):
        mesh = strip_mesh(length, [(n, t) for n, t, _ in layers], nodes=nodes, base=base,
                          element=element,
                          width=model_kw["width"] if element in ELEMENTS_3D else None)
    if mirror_y is not None:
        with _field(geo, "mirror_y"):
            mesh = mirrored_pair(mesh, mirror_y)
    model = Model(mesh, **model_kw)
    for layer, _, material in layers:
        model.set_subregion(layer, material)
    if base is not None:
        model.set_subregion(base.name, base_material)

    for rt in root.tables("subregions", []):
        _subregion(rt, model, materials)
    for ct in root.tables("constraints", []):
        _constraint(ct, model)
    for lt in root.tables("loads", []):
        _load(lt, model)
    for tt in root.tables("terms", []):
        _term(tt, model, plugins)
    times = _times(root.table("time"))
    options = _options(root.table("solver", {}))
    root.finish()
    return ModelSpec(model=model, times=times, options=options, source=source, name=name)


def _materials(table: Table, plugins: Plugins) -> dict:
    built = {}
    for name in list(table.keys()):
        mt = table.table(name)
        kind = mt.string("model")
        with _field(mt, "model"):
            cls = plugins.materials.get(kind)
        base_dir = Path(mt.origin(mt.path("model"))[0]).parent
        with _field(mt):
            try:
                built[name] = cls.from_table(name, mt, base_dir)
            except (UserError, SolverError):
                raise
            except Exception as exc:    # a material plugin's bug: name it, do not crash
                raise mt.error(None, f"material kind {kind!r} "
                               f"({plugins.materials.sources[kind]}) failed: "
                               f"{type(exc).__name__}: {exc}") from exc
        mt.finish()
    table.finish()
    return built


def _layers(geo: Table, materials: dict) -> list[tuple[str, float, object]]:
    tables = geo.tables("layers")
    if not tables:
        raise geo.error("layers", "needs at least one layer")
    layers = []
    for lt in tables:
        name = lt.string("name")
        if name == "all":
            raise lt.error("name", "'all' is reserved (the set of every element)")
        if name in [n for n, _, _ in layers]:
            raise lt.error("name", f"layer name {name!r} is used twice")
        thickness = lt.number("thickness", positive=True)
        mat = lt.string("material")
        if mat not in materials:
            raise lt.error("material", f"unknown material {mat!r}; defined in [materials]: "
                           + (", ".join(sorted(materials)) or "none"))
        lt.finish()
        layers.append((name, thickness, materials[mat]))
    return layers


def _base(geo: Table, materials: dict, layer_names: list[str]):
    """``[geometry.base]``: a block under the strip's left end (the paper's fixed part)."""
    bt = geo.table("base", None)
    if bt is None:
        return None, None
    name = bt.string("name", "base")
    if name in layer_names or name == "all":
        raise bt.error("name", f"{name!r} is already a layer name or reserved")
    mat = bt.string("material")
    if mat not in materials:
        raise bt.error("material", f"unknown material {mat!r}; defined in [materials]: "
                       + (", ".join(sorted(materials)) or "none"))
    base = Base(name, bt.number("length", positive=True), bt.number("thickness", positive=True),
                bt.integer("intervals", 4, minimum=1), bt.integer("intervals_x", 4, minimum=1))
    bt.finish()
    return base, materials[mat]


def _node_counts(mt: Table) -> tuple[int, ...]:
    nodes = mt.raw("nodes")
    if not (isinstance(nodes, list) and len(nodes) in (2, 3) and all(
            isinstance(n, int) and not isinstance(n, bool) and n >= 2 for n in nodes)):
        raise mt.error("nodes", f"must be two integers >= 2 (nx, ny) — or three (nx, ny, nz) "
                       f"for a 3D element — got {nodes!r}")
    return tuple(nodes)


def _subregion(rt: Table, model: Model, materials: dict) -> None:
    """``[[subregions]]``: a material for the elements a set or box selects (per-segment
    materials of a material-distribution design)."""
    name = rt.string("material")
    if name not in materials:
        raise rt.error("material", f"unknown material {name!r}; defined in [materials]: "
                       + ", ".join(sorted(materials)))
    elements = _node_selection(rt, "elements", model.mesh, elements=True)
    rt.finish()
    model.set_subregion(elements, materials[name])


def _node_selection(table: Table, key: str, mesh: Mesh, elements: bool = False) -> np.ndarray:
    """A node-set name, ``{ box = [[x0, y0], [x1, y1]] }`` (closed box, mm), or
    ``{ fraction = [[0, 0], [0.4, 0]] }`` — a box in fractions of the part's extent, which
    keeps selecting the same nodes when a design changes the length. ``elements``: the
    same for elements (a set name, or the elements whose centroid is in the box)."""
    value = table.raw(key)
    if isinstance(value, str):
        with _field(table, key):
            return mesh.element_set(value) if elements else mesh.node_set(value)
    if not isinstance(value, dict):
        raise table.error(key, f"must be a node-set name, {{ box = [[x0, y0], [x1, y1]] }} "
                          f"or {{ fraction = [[0, 0], [0.4, 0]] }}, got {value!r}")
    bt = table.table(key)
    kinds = [k for k in ("box", "fraction") if k in bt]
    if len(kinds) != 1:
        raise table.error(key, "needs exactly one of box = ... or fraction = ...")
    kind = kinds[0]
    box = bt.raw(kind)
    bt.finish()
    dim = mesh.dim
    if not (isinstance(box, list) and len(box) == 2 and all(
            isinstance(c, list) and len(c) == dim and all(
                isinstance(v, (int, float)) and not isinstance(v, bool) for v in c)
            for c in box)):
        raise bt.error(kind, f"must be two corners of {dim} numbers, got {box!r}")
    lo, hi = np.array(box[0], float), np.array(box[1], float)
    if kind == "fraction":
        origin, extent = mesh.X.min(axis=0), np.ptp(mesh.X, axis=0)
        lo, hi = origin + lo * extent, origin + hi * extent
    nodes = mesh.elements_in_box(lo, hi) if elements else mesh.nodes_in_box(lo, hi)
    if nodes.size == 0:
        raise bt.error(kind, f"selects no {'elements' if elements else 'nodes'}: {box!r}")
    return nodes


def _axes(table: Table, key: str, dim: int) -> list[int] | None:
    names = table.raw(key, None)
    if names is None:
        return None
    if isinstance(names, str):
        names = [names]
    if not isinstance(names, list) or not names or not all(isinstance(a, str) for a in names):
        raise table.error(key, f"must be a list of axis names, got {names!r}")
    with _field(table, key):
        return [axis_index(a, dim) for a in names]


def _constraint(ct: Table, model: Model) -> None:
    kind = ct.string("kind", choices=("fix", "prescribe", "tie"))
    mesh = model.mesh
    nodes = _node_selection(ct, "nodes", mesh)
    label = ct.prefix
    if kind == "fix":
        axes = _axes(ct, "axes", mesh.dim)
        with _field(ct):
            model.fix(nodes, axes, label)
    elif kind == "tie":
        other = _node_selection(ct, "with", mesh)
        axes = _axes(ct, "axes", mesh.dim)
        with _field(ct):
            model.tie(nodes, other, axes, label)
    else:
        axis_name = ct.string("axis")
        with _field(ct, "axis"):
            axis = axis_index(axis_name, mesh.dim)
        history = _history(ct)
        with _field(ct):
            model.prescribe(nodes, axis, history, label)
    ct.finish()


def _history(ct: Table) -> History:
    """``value`` (mm) with an optional linear ``ramp`` (s), or ``table = [[t, v], ...]``."""
    if ("value" in ct) == ("table" in ct):
        raise ct.error(None, "needs either value = ... (with optional ramp) or "
                       "table = [[t0, v0], [t1, v1], ...]")
    if "value" in ct:
        value = ct.number("value")
        ramp = ct.number("ramp", None, positive=True)
        return History.constant(value) if ramp is None else History.ramp(value, ramp)
    rows = ct.raw("table")
    if not (isinstance(rows, list) and len(rows) >= 2 and all(
            isinstance(r, list) and len(r) == 2 and all(
                isinstance(v, (int, float)) and not isinstance(v, bool) for v in r)
            for r in rows)):
        raise ct.error("table", "must be at least two [time, value] pairs")
    data = np.array(rows, float)
    if np.any(np.diff(data[:, 0]) <= 0):
        raise ct.error("table", "times (first column) must be strictly increasing")
    return History(data[:, 0], data[:, 1])


def _load(lt: Table, model: Model) -> None:
    kind = lt.string("kind", choices=("gravity", "force"))
    dim = model.mesh.dim
    if kind == "gravity":
        if model.loads.gravity is not None:
            raise lt.error("kind", "only one gravity load is allowed")
        model.add_gravity(lt.vector("g", length=dim))
    else:
        nodes = _node_selection(lt, "nodes", model.mesh)
        model.add_nodal_force(nodes, lt.vector("force", length=dim))
    lt.finish()


def _term(tt: Table, model: Model, plugins: Plugins) -> None:
    """``[[terms]]``: a physics term from the plugin registry (springs, rigid_plane, …)."""
    kind = tt.string("kind")
    with _field(tt, "kind"):
        cls = plugins.terms.get(kind)
    with _field(tt):
        term = cls.from_table(tt, lambda table, key: _node_selection(table, key, model.mesh))
    tt.finish()
    with _field(tt):
        model.add_term(term)


def _times(tt: Table) -> np.ndarray:
    if "times" in tt:
        for key in ("start", "end", "frames"):
            if key in tt:
                raise tt.error(key, "give either times = [...] or start/end/frames, not both")
        times = np.array(tt.vector("times"))
        if times.size < 2 or np.any(np.diff(times) <= 0):
            raise tt.error("times", "must be at least two strictly increasing times")
    else:
        start = tt.number("start", 0.0)
        end = tt.number("end", above=start)
        times = np.linspace(start, end, tt.integer("frames", DEFAULT_FRAMES, minimum=2))
    tt.finish(allowed_extra=("times",))
    return times


def _options(st: Table) -> SolverOptions:
    d = SolverOptions()
    options = SolverOptions(
        integrator=st.string("integrator", d.integrator, choices=("implicit", "paper")),
        inertia=st.boolean("inertia", d.inertia),
        rtol=st.number("rtol", d.rtol, positive=True),
        atol=st.number("atol", d.atol, positive=True),
        dt_initial=st.number("dt_initial", d.dt_initial, positive=True),
        dt_max=st.number("dt_max", d.dt_max, positive=True),
        max_newton=st.integer("max_newton", d.max_newton, minimum=1),
        baumgarte_alpha=st.number("baumgarte_alpha", d.baumgarte_alpha, nonnegative=True),
        max_steps=st.integer("max_steps", d.max_steps, minimum=1),
        linear_solver=st.string("linear_solver", d.linear_solver, choices=linsolve.NAMES),
    )
    st.finish()
    return options
