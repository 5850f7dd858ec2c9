"""The design file (TOML): which model, which variables, which metric and target.

    [design]
    name = "fig2_free"
    model = "fig2b_forward.toml"        # a model file, relative to this one
    metric = "chord_length"             # or a table: [design.metric] name = "...", options
    target = 0.0                        # in the metric's unit
    tolerance = 0.01                    # |D_pred − D_target| that counts as reached
    optimizer = "bounded_scalar"        # or a table: [design.optimizer] name = "...", options
    [design.set]                        # optional: model fields fixed for this design
    "time.end" = 30.0
    [[design.variables]]
    path = "geometry.length"            # or paths = [...]: one value set in several fields
    bounds = [50.0, 100.0]
    initial = 70.0                      # optional (nelder_mead starts there)
    scale = 1.0                         # optional: the fields get scale × the variable

Several metrics at once replace ``metric``/``target``/``tolerance`` by objectives,
J = Σ ((D_i − T_i)/scale_i)², and ``slsqp`` honours metric constraints::

    [[design.objectives]]
    metric = "chord_fixed"              # or a table with name and options
    target = 20.0
    scale = 1.0                         # what one unit of misfit weighs (metric's unit)
    tolerance = 0.01
    [[design.constraints]]
    metric = "displacement"
    upper = 30.0                        # and/or lower

``[[design.records]]`` (``metric = ...``) are metrics measured and recorded at every
evaluation without being optimised — a grasp's contact force, slip and the object's
motion beside the holding force it is designed for.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from ..config import Table, load_toml
from ..errors import UserError
from ..modelfile import ModelData, read_model_data
from ..plugins import Plugins, plugin_manager
from . import paths
from .optimizer import Optimizer
from .problem import Constraint, Variable

#: the unit of a model field, by its last name (:func:`field_unit`; tables and records)
FIELD_UNITS = {"length": "mm", "thickness": "mm", "width": "mm", "E": "MPa", "viscosity": "MPa s",
          "density": "t/mm3", "tau": "s", "center": "mm", "radius": "mm", "point": "mm",
          "mirror_y": "mm"}


def field_unit(path: str) -> str:
    """The unit of the model field at ``path``, by its last name (``terms[0].center[0]``:
    center's, mm); "" where unknown."""
    return FIELD_UNITS.get([k for k in paths.parse(path) if isinstance(k, str)][-1], "")


@dataclass(frozen=True)
class Objective:
    """One term ((D − target)/scale)² of J."""

    name: str
    metric: object
    target: float
    scale: float
    tolerance: float


@dataclass
class DesignSpec:
    """A checked design problem, ready for :func:`fourdp.design.loop.run_design`."""

    name: str
    source: Path
    model_source: Path
    model_data: ModelData
    variables: list[Variable]
    metric: object
    metric_name: str
    target: float
    tolerance: float
    optimizer: Optimizer
    optimizer_name: str
    text: str = ""
    overrides: dict = field(default_factory=dict)
    objectives: list[Objective] = field(default_factory=list)
    constraints: list = field(default_factory=list)      # problem.Constraint
    constraint_metrics: list = field(default_factory=list)
    recorded: list = field(default_factory=list)         # (name, metric): measured only
    prefix: str = "design"          # where the [design] table sits in ``source`` (errors)

    @property
    def optimised_metrics(self) -> list:
        """The metrics the optimiser sees: the objectives', then the constraints'."""
        return [o.metric for o in self.objectives] + list(self.constraint_metrics)

    @property
    def metrics(self) -> list:
        """Every metric one simulation measures: the optimised ones, then the recorded."""
        return self.optimised_metrics + [metric for _, metric in self.recorded]


def load_design(path: str | Path, plugins: Plugins | None = None) -> DesignSpec:
    plugins = plugins or plugin_manager()
    path = Path(path)
    top = load_toml(path)
    return design_from_table(top.table("design"), path, plugins, top)


def design_from_table(dt: Table, path: Path, plugins: Plugins, top: Table | None = None,
                      model_data: dict | None = None) -> DesignSpec:
    """Check a ``[design]`` table; ``model_data`` replaces reading ``model`` (studies pass
    a model they already changed)."""
    name = dt.string("name", path.stem)
    model_file = path.parent / dt.string("model")
    if model_data is None:
        if not model_file.is_file():
            raise dt.error("model", f"model file {model_file} not found")
        model_data = read_model_data(model_file)
    overrides = {}
    st = dt.table("set", {})
    for key in list(st.keys()):
        # an unquoted dotted key (mesh.nodes = ...) arrives as a nested table: flatten it
        # into paths, so it sets one field instead of replacing the whole model table
        for field_path, value in _flatten(key, st.raw(key)):
            try:
                paths.get(model_data, field_path)
            except UserError as exc:
                raise st.error(key, exc.message) from None
            overrides[field_path] = value
    if overrides:
        model_data = paths.with_values(model_data, overrides, numbers_only=False)
    if "objectives" in dt:
        for key in ("metric", "target", "tolerance"):
            if key in dt:
                raise dt.error(key, "give either metric/target/tolerance or "
                               "[[design.objectives]], not both")
        objectives = [_objective(ot, plugins) for ot in dt.tables("objectives")]
        if not objectives:
            raise dt.error("objectives", "needs at least one [[design.objectives]]")
    else:
        metric_name, metric = _plugin_choice(dt, "metric", plugins.metrics)
        objectives = [Objective(metric_name, metric, dt.number("target"), 1.0,
                                dt.number("tolerance", 1e-3, positive=True))]
    constraints, constraint_metrics = [], []
    for ct in dt.tables("constraints", []):
        cname, cmetric = _plugin_choice(ct, "metric", plugins.metrics)
        lower, upper = ct.number("lower", None), ct.number("upper", None)
        if lower is None and upper is None:
            raise ct.error(None, "needs lower = ... and/or upper = ...")
        if lower is not None and upper is not None and not lower < upper:
            raise ct.error("upper", f"must be above lower = {lower:g}, got {upper:g}")
        ct.finish()
        constraints.append(Constraint(cname, len(constraints), lower, upper))
        constraint_metrics.append(cmetric)
    recorded = []
    for rt in dt.tables("records", []):
        recorded.append(_plugin_choice(rt, "metric", plugins.metrics))
        rt.finish()
    metric_name, metric = objectives[0].name, objectives[0].metric
    target, tolerance = objectives[0].target, objectives[0].tolerance
    opt_name, optimizer = _plugin_choice(dt, "optimizer", plugins.optimizers,
                                         default="bounded_scalar")
    variables = []
    for vt in dt.tables("variables"):
        variables.append(_variable(vt, model_data))
    if not variables:
        raise dt.error("variables", "needs at least one [[design.variables]]")
    limit = type(optimizer).max_variables
    if limit is not None and len(variables) > limit:
        raise dt.error("optimizer", f"{opt_name!r} handles {limit} variable(s), the design has "
                       f"{len(variables)}; use nelder_mead")
    if constraints and not type(optimizer).constraints:
        raise dt.error("constraints", f"{opt_name!r} handles bounds only; use slsqp for "
                       "metric constraints")
    dt.finish()
    if top is not None:
        top.finish()
    return DesignSpec(name=name, source=path, model_source=model_file, model_data=model_data,
                      variables=variables, metric=metric, metric_name=metric_name,
                      target=target, tolerance=tolerance, optimizer=optimizer,
                      optimizer_name=opt_name, text=dt.text or "", overrides=overrides,
                      objectives=objectives, constraints=constraints,
                      constraint_metrics=constraint_metrics, recorded=recorded,
                      prefix=dt.prefix)


def _objective(ot: Table, plugins: Plugins) -> Objective:
    name, metric = _plugin_choice(ot, "metric", plugins.metrics)
    obj = Objective(name, metric, ot.number("target"), ot.number("scale", 1.0, positive=True),
                    ot.number("tolerance", 1e-3, positive=True))
    ot.finish()
    return obj


def _flatten(prefix: str, value) -> list[tuple[str, object]]:
    if isinstance(value, dict):
        return [item for k, v in value.items() for item in _flatten(f"{prefix}.{k}", v)]
    return [(prefix, value)]


def _plugin_choice(dt: Table, key: str, registry, default: str | None = None):
    """``key = "name"`` or a table ``[design.key]`` with ``name`` and the plugin's options."""
    value = dt.raw(key, default)
    if value is None:
        raise dt.error(key, "is required but missing")
    if isinstance(value, str):
        try:
            cls = registry.get(value)
        except UserError as exc:
            raise dt.error(key, exc.message) from None
        table = None
        name = value
    else:
        table = dt.table(key)
        name = table.string("name")
        try:
            cls = registry.get(name)
        except UserError as exc:
            raise table.error("name", exc.message) from None
    try:
        return name, cls.from_table(table)
    except UserError as exc:
        if exc.file:
            raise
        raise dt.error(key, exc.message) from None


def _variable(vt: Table, model_data: dict) -> Variable:
    """``path = "..."``, or ``paths = [...]`` for one value set in several fields."""
    if ("path" in vt) == ("paths" in vt):
        raise vt.error(None, "needs either path = \"...\" or paths = [\"...\", ...]")
    if "path" in vt:
        names = [vt.string("path")]
    else:
        names = vt.raw("paths")
        if not (isinstance(names, list) and names and all(isinstance(n, str) for n in names)):
            raise vt.error("paths", f"must be a non-empty list of paths, got {names!r}")
    key = "path" if "path" in vt else "paths"
    for name in names:
        try:
            paths.get_number(model_data, name)
        except UserError as exc:
            raise vt.error(key, exc.message) from None
    bounds = vt.vector("bounds", length=2)
    if not bounds[0] < bounds[1]:
        raise vt.error("bounds", f"lower bound must be below the upper one, got {bounds}")
    initial = vt.number("initial", None)
    if initial is not None and not bounds[0] <= initial <= bounds[1]:
        raise vt.error("initial", f"{initial:g} lies outside the bounds {bounds}")
    scale = vt.number("scale", 1.0)
    if scale == 0.0:
        raise vt.error("scale", "must not be 0 (the fields get scale × the variable)")
    vt.finish()
    unit = field_unit(names[0]) if scale == 1.0 else ""
    return Variable(names[0], bounds[0], bounds[1], initial, unit=unit, also=tuple(names[1:]),
                    scale=scale)
