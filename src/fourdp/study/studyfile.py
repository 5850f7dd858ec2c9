"""The study file (TOML): a base design, a sweep over any fields by path, how to run it,
and the table to print. ``studyctl run STUDY.toml`` runs it; ``load_study`` checks it.

    [study]
    name = "table1"                  # default: the file's stem; the record is runs/<name>.h5
    design = "table1_design.toml"    # a design file (its [design] table), relative to this
                                     # file — or write the [design] table inline in this file
    executor = "processes"           # serial | processes (default: one per core) | dask
    workers = 2                      # optional: processes / LocalCluster workers
    scheduler = "tcp://host:8786"    # optional, dask only: an existing Dask scheduler
    histories = false                # true: record every simulation's positions at every
                                     # output time, not only the final shape
    plugins = ["my_plugins"]         # optional: plugin directories or .py files, relative
                                     # to this file (also loaded by the workers)
    [study.set]                      # optional: fields fixed for every case, by path
    "model.mesh.nodes" = [31, 9]

    [[sweep.axes]]                   # the cases: the cartesian product of the axes
    name = "h"                       # the coordinate (and dim) name in open_study
    path = "model.geometry.layers[1].thickness"   # model.<path in the model file> or
                                                  # design.<path in [design]>
    values = [1.0, 2.0, 3.0]         # numbers or strings, distinct: the coordinate values
    units = "mm"                     # optional (a default is guessed from the path)
    long_name = "hydrogel thickness" # optional
    zip = { "design.variables[0].bounds" = [[40.0, 90.0], [40.0, 70.0], [50.0, 80.0]] }
                                     # optional: fields set together with this axis, one
                                     # entry per value (an axis with zip needs no path)
    [[sweep.axes]]
    name = "target"
    path = "design.target"
    values = [10.0, 20.0]

    [table]                          # optional: what `studyctl table` prints
    title = "Table 1"
    names = { length = "l", chord_fixed = "l_c" }   # symbols for headers and notes
    columns = [ { value = "h", header = "h (mm)", format = ".0f" }, ... ]
                                     # value: an axis name, or one of tables.QUANTITIES

A chained study — a calibration whose result feeds a design — has ``[[stages]]`` instead
of a design and a sweep (format in :mod:`.stages`).

Settings are applied in this order: the model file, the design's ``[design.set]``,
``[study.set]``, then the axes. Every case is checked before anything runs (its design
table and its model at the design's start point), so a bad value fails in one line that
names this file and the axis. Unknown fields are rejected everywhere.

Change detection: the study's *hash* covers the parsed content of every file it reads
(this file, the design file, the model file and its includes) — not comments, and not
the fields that only say how to run (``executor``, ``workers``, ``scheduler``). A record
started from a study with another hash is never resumed into.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from .. import schema
from ..config import Table, load_toml
from ..design import paths
from ..design.designfile import DesignSpec, design_from_table, field_unit
from ..design.check import check_design
from ..design.record import header_attrs
from ..errors import UserError
from ..modelfile import ModelData
from ..plugins import Plugins, plugin_manager, plugin_paths_of
from . import sweep, tables
from .manifest import FORMAT
from .stages import Stage, parse_stages
from .sweep import Axis, Case

EXECUTORS = ("serial", "processes", "dask")
RUN_FIELDS = ("executor", "workers", "scheduler")      # how to run, not what: not hashed
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
RESERVED = frozenset(schema.VARIABLES) | {"iteration", "variable", "node", "axis", "element",
                                          "local_node", "time"}


@dataclass
class CaseTask:
    """What a worker needs to run one case: plain data, picklable, no open files."""

    key: str
    label: str
    design: dict                 # the case's [design] table (its [design.set] applied)
    design_source: str           # the file the [design] table came from
    design_text: str
    model_data: dict             # the model's tables with every model.* setting applied
    replay: list = field(default_factory=list)      # journaled evaluations to replay
    plugin_dirs: tuple = ()
    histories: bool = False      # record every output time, not only the final shape

    def design_spec(self, plugins: Plugins) -> DesignSpec:
        dt = Table(self.design, file=self.design_source, prefix="design", text=self.design_text)
        return design_from_table(dt, Path(self.design_source), plugins,
                                 model_data=self.model_data)


@dataclass
class StudySpec:
    """A checked study: its cases, what each needs, and what the record stores."""

    name: str
    source: Path
    axes: list[Axis]
    fixed: dict
    cases: list[Case]
    executor: str
    workers: int | None
    scheduler: str | None
    table: dict
    files: list[dict]            # {"path" (relative to the study file), "sha256", "text"}
    hash: str
    design: dict                 # the base [design] table, without [design.set]
    design_source: Path
    design_text: str
    model_data: ModelData        # the design's model with its [design.set] applied
    case_info: dict              # key → header attrs, mesh sizes, connectivity
    histories: bool = False
    stages: list[Stage] = field(default_factory=list)    # a chained study (stages.py)
    results: dict = field(default_factory=dict)          # its named results
    plugin_paths: tuple = ()     # the study's own plugins = [...] (absolute)

    def task(self, case: Case, replay: list | None = None, plugin_dirs: tuple = (),
             extra: dict | None = None) -> CaseTask:
        """What a worker needs for ``case``; ``extra`` settings (a stage's inputs) go last."""
        if self.stages:
            st = self.stages[int(case.key)]
            base = (st.design, st.design_source, st.design_text, st.model_data)
        else:
            base = (self.design, self.design_source, self.design_text, self.model_data)
        design, model_data = sweep.apply({**case.settings, **(extra or {})}, base[0], base[3])
        dirs = tuple(str(Path(d).resolve()) for d in plugin_dirs) + tuple(
            p for p in self.plugin_paths if p not in plugin_dirs)
        return CaseTask(case.key, case.label, design, str(base[1]), base[2], model_data,
                        list(replay or []), dirs, self.histories)

    def manifest(self) -> dict:
        """Everything the record needs to describe the study without the files or plugins."""
        from .. import __version__
        return {
            "format": FORMAT, "name": self.name, "study_file": self.source.name,
            "hash": self.hash, "files": self.files, "fourdp_version": __version__,
            "units": "mm, s, N, MPa", "axes": [a.to_json() for a in self.axes],
            "fixed": self.fixed, "table": self.table, "histories": self.histories,
            "stages": [st.to_json(self.source.parent) for st in self.stages],
            "results": self.results, "plugins": list(self.plugin_paths),
            "cases": [{"key": c.key, "index": list(c.index), "coords": c.coords,
                       "settings": c.settings, "label": c.label, **self.case_info[c.key]}
                      for c in self.cases],
        }


def load_study(path: str | Path, plugins: Plugins | None = None) -> StudySpec:
    """Read and check a study file and every case it makes."""
    plugins = plugins or plugin_manager()
    path = Path(path)
    top = load_toml(path)
    st = top.table("study")
    name = st.string("name", path.stem)
    if not re.match(r"^[A-Za-z0-9_.\-]+$", name):
        raise st.error("name", f"must be a file-name-safe word (letters, digits, _ . -), "
                       f"got {name!r}")
    plugin_paths = plugin_paths_of(st, path.parent)
    if plugin_paths:
        plugins = plugins.with_paths(plugin_paths)
    chained = "stages" in top

    # the base design: a design file, or [design] inline (a chained study: its stages')
    inline = "design" in top
    if chained and (inline or "design" in st):
        raise (st if "design" in st else top).error(
            "design", "a study with [[stages]] takes its designs from the stages, not here")
    if inline and "design" in st:
        raise st.error("design", "give either design = \"FILE\" here or an inline [design] "
                       "table, not both")
    stage_list, results = [], {}
    if chained:
        stage_list, results = parse_stages(top, path, plugins)
        first = stage_list[0]
        design_source, base_design, design_text = (first.design_source, first.design,
                                                   first.design_text)
        base_model = first.model_data
    else:
        if inline:
            design_source, design_top = path, None
            dt = top.table("design")
        else:
            if "design" not in st:
                raise st.error("design", "is required: a design file (design = \"FILE.toml\") "
                               "or an inline [design] table (or [[stages]])")
            design_source = path.parent / st.string("design")
            if not design_source.is_file():
                raise st.error("design", f"design file {design_source} not found")
            design_top = load_toml(design_source)
            dt = design_top.table("design")
        base_design = {k: v for k, v in dt.data.items() if k != "set"}
        design_text = dt.text or ""
        base = design_from_table(dt, design_source, plugins, design_top)
        base_model = base.model_data

    executor = st.string("executor", "processes", choices=EXECUTORS)
    workers = st.integer("workers", None, minimum=1) if "workers" in st else None
    scheduler = st.string("scheduler", None)
    if scheduler is not None and executor != "dask":
        raise st.error("scheduler", f"is for executor = \"dask\" (this study's executor is "
                       f"{executor!r})")
    histories = st.boolean("histories", False)
    fixed = _fixed(st.table("set", None))
    st.finish()

    sw = top.table("sweep", {})
    if chained:
        if sw.data:
            raise sw.error("axes", "a study with [[stages]] runs each stage once: it has no "
                           "sweep (make a sweep a stage of its own study)")
        axes = [Axis("stage", tuple(s.name for s in stage_list), None, (), "",
                     "stage of the chained study")]
    else:
        axes = [_axis(at, base, base_design) for at in sw.tables("axes", [])]
    sw.finish()
    _check_axes(axes, fixed, sw)
    table = tables.parse_table(top.table("table", None), axes)
    top.finish()

    cases = sweep.expand(axes, fixed)
    sources = ([(s.design_source, s.model_data) for s in stage_list] if chained
               else [(design_source, base_model)])
    files = _files(path, sources, plugin_paths)
    spec = StudySpec(name=name, source=path, axes=axes, fixed=fixed, cases=cases,
                     executor=executor, workers=workers, scheduler=scheduler, table=table,
                     files=files, hash=study_hash(files, path.name), design=base_design,
                     design_source=design_source, design_text=design_text,
                     model_data=base_model, case_info={}, histories=histories,
                     stages=stage_list, results=results, plugin_paths=plugin_paths)
    _check_cases(spec, plugins, top, sw)
    return spec


def _fixed(table: Table | None) -> dict:
    if table is None:
        return {}
    out = {}
    for key in list(table.keys()):
        # a quoted path ("design.optimizer" = {...}) sets its value whole; an unquoted
        # dotted key (model.mesh.nodes = [...]) arrives as nested tables: one path per leaf
        value = table.raw(key)
        for p, value in ([(key, value)] if "." in key else _flatten(key, value)):
            try:
                sweep.split(p)
            except UserError as exc:
                raise table.error(key, exc.message) from None
            out[p] = value
    return out


def _flatten(prefix: str, value) -> list[tuple[str, object]]:
    if isinstance(value, dict):
        return [item for k, v in value.items() for item in _flatten(f"{prefix}.{k}", v)]
    return [(prefix, value)]


def _axis(at: Table, base: DesignSpec, base_design: dict) -> Axis:
    name = at.string("name")
    if not _NAME.match(name):
        raise at.error("name", f"must be an identifier (letters, digits, _), got {name!r}")
    if name in RESERVED:
        raise at.error("name", f"{name!r} is a name the study record uses itself; choose "
                       f"another (reserved: {', '.join(sorted(RESERVED))})")
    values = at.raw("values")
    if not (isinstance(values, list) and values and (
            all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)
            or all(isinstance(v, str) for v in values))):
        raise at.error("values", "must be a non-empty list of numbers or of strings (the "
                       "coordinate values; to sweep lists or tables, give the axis label "
                       f"values and zip the field), got {values!r}")
    if isinstance(values[0], str) or all(isinstance(v, int) for v in values):
        values = tuple(values)
    else:
        values = tuple(float(v) for v in values)
    if len(set(values)) != len(values):
        raise at.error("values", f"must be distinct (they are coordinates), got {list(values)}")
    path = at.string("path", None)
    if path is not None:
        _check_path(at, "path", path, base, base_design)
    zipped = []
    zt = at.table("zip", None)
    if zt is not None:
        for key in list(zt.keys()):
            entries = zt.raw(key)
            _check_path(zt, key, key, base, base_design)
            if not isinstance(entries, list) or len(entries) != len(values):
                raise zt.error(key, f"must be a list with one entry per value of axis "
                               f"{name!r} ({len(values)}), got {entries!r}")
            zipped.append((key, tuple(entries)))
        zt.finish()
    if path is None and not zipped:
        raise at.error("path", "is required (or zip = { ... }: an axis must set something)")
    units = at.string("units", _default_units(path, base))
    long_name = at.string("long_name", "")
    at.finish()
    return Axis(name, values, path, tuple(zipped), units, long_name)


def _check_path(table: Table, key: str, path: str, base: DesignSpec, base_design: dict):
    try:
        head, rest = sweep.split(path)
    except UserError as exc:
        raise table.error(key, exc.message) from None
    first = paths.parse(rest)[0]
    if head == "design" and first in ("model", "set"):
        raise table.error(key, f"{path!r} cannot be swept: set model fields directly with "
                          "'model.<path>'")
    if head == "design" and first == "name":
        raise table.error(key, "the design's name is not a swept field")


def _default_units(path: str | None, base: DesignSpec) -> str:
    if path is None:
        return ""
    head, rest = sweep.split(path)
    if head == "design" and rest == "target":
        return type(base.metric).unit
    return field_unit(rest) if head == "model" else ""


def _check_axes(axes: list[Axis], fixed: dict, sw: Table) -> None:
    names = [a.name for a in axes]
    for n in names:
        if names.count(n) > 1:
            i = names.index(n, names.index(n) + 1)
            raise sw.error("axes", f"axis name {n!r} is used twice (axes[{names.index(n)}] "
                           f"and axes[{i}])")
    seen = {p: "[study.set]" for p in fixed}
    for i, a in enumerate(axes):
        for p in ([a.path] if a.path else []) + [p for p, _ in a.zipped]:
            if p in seen:
                raise sw.error("axes", f"{p!r} is set twice: by {seen[p]} and by axes[{i}] "
                               f"({a.name!r})")
            seen[p] = f"axes[{i}] ({a.name!r})"


def _check_cases(spec: StudySpec, plugins: Plugins, top: Table, sw: Table) -> None:
    """Build every case's design and its model at the start and bounds (not simulated)
    before anything runs; a failure names the case and the axis values that made it."""
    for case in spec.cases:
        try:
            task = spec.task(case)
            dspec = task.design_spec(plugins)
            model = check_design(dspec, plugins).model
        except UserError as exc:
            where = sw if spec.axes else top
            raise where.error("axes" if spec.axes else None,
                              f"case {case.label or case.key} is not a valid design: "
                              f"{exc}") from None
        spec.case_info[case.key] = {
            "header": _jsonable(header_attrs(dspec)),
            "n_nodes": int(model.mesh.n_nodes), "dim": int(model.mesh.dim),
            "connectivity": model.mesh.conn.tolist(),
        }


def _jsonable(attrs: dict) -> dict:
    return {k: (v.item() if hasattr(v, "item") else v) for k, v in attrs.items()}


def _files(study: Path, sources: list[tuple[Path, ModelData]],
           plugin_paths: tuple = ()) -> list[dict]:
    """Every file the study reads (its designs, their models and includes, its plugin
    files), with its text; paths relative to the study file."""
    found: dict[str, str] = {}
    for p in [study] + [d for d, _ in sources]:
        found.setdefault(str(p), p.read_text(encoding="utf-8"))
    for _, model_data in sources:
        for file, text in getattr(model_data, "origins", {}).values():
            if file and file not in found:
                found[file] = text if text is not None else Path(file).read_text(
                    encoding="utf-8")
    for p in plugin_paths:
        for f in ([Path(p)] if Path(p).is_file() else sorted(Path(p).glob("*.py"))):
            found.setdefault(str(f), f.read_text(encoding="utf-8"))
    out = {}
    for file, text in found.items():
        rel = os.path.normpath(os.path.relpath(file, study.parent))
        out.setdefault(rel, {"path": rel, "sha256": hashlib.sha256(text.encode()).hexdigest(),
                             "text": text})
    return sorted(out.values(), key=lambda f: (f["path"] != study.name, f["path"]))


def study_hash(files: list[dict], study_name: str) -> str:
    """sha256 of the parsed content of every TOML file (comments and run fields excluded)
    and of the text of any other (a plugin file)."""
    content = {}
    for f in files:
        if not f["path"].endswith(".toml"):          # a plugin's source: its text counts
            content[f["path"]] = f["sha256"]
            continue
        data = tomllib.loads(f["text"])
        if f["path"] == study_name and isinstance(data.get("study"), dict):
            data["study"] = {k: v for k, v in data["study"].items() if k not in RUN_FIELDS}
        content[f["path"]] = data
    blob = json.dumps(content, sort_keys=True, default=str, separators=(",", ":"))
    return hashlib.sha256(blob.encode()).hexdigest()


def changed_files(old: list[dict], new: list[dict]) -> list[str]:
    """Paths whose text differs between two file lists (for the refusal message)."""
    before = {f["path"]: f["sha256"] for f in old}
    after = {f["path"]: f["sha256"] for f in new}
    return sorted(p for p in before.keys() | after.keys() if before.get(p) != after.get(p))
