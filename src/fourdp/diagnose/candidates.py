"""Candidate missing physics, and fitting one to a recording with the FE in the loop.

A candidate plugin subclasses :class:`Candidate`: it says whether it applies to a model,
declares a few :class:`Parameter` s with plausible ranges and starting values, and
transforms the model file's merged tables (:func:`fourdp.read_model_data`) into those of
a model that has the physics, at given parameter values. Nothing else: the fit, the
ranking and the report are the same for every candidate.

    class Gravity(Candidate):
        name = "gravity"
        title = "gravity (self-weight)"
        def parameters(self, ctx):
            return [Parameter("g", "mm/s²", 0.0, 2 * 9810.0, 9810.0, nominal=0.0)]
        def apply(self, data, values, ctx):
            data.setdefault("loads", []).append({"kind": "gravity", "g": [0.0, -values["g"]]})
            return data

What a candidate plugin returns is checked where the diagnosis calls it
(:func:`candidate_parameters`, :func:`candidate_apply`), with the plugin system's one-line
errors (:mod:`fourdp.plugins.checks`). The fit is :mod:`.fitting`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

from ..errors import SolverError, UserError
from ..plugins.checks import error, raised, show


@dataclass(frozen=True)
class Parameter:
    """One parameter of a candidate: unit, plausible range, start and nominal value.

    ``nominal`` is the value at which the candidate's model is the nominal model
    (``None`` when it is only reached in a limit, such as an infinitely stiff clamp);
    ``log`` maps the range log-uniformly (for ranges spanning decades).
    """

    name: str
    unit: str
    lower: float
    upper: float
    start: float
    log: bool = False
    nominal: float | None = None
    description: str = ""

    def __post_init__(self):
        if not self.lower < self.upper:
            raise ValueError(f"parameter {self.name}: lower must be < upper")
        if self.log and self.lower <= 0:
            raise ValueError(f"parameter {self.name}: a log range needs lower > 0")

    def to_unit(self, value: float) -> float:
        """Parameter value → normalised z in [0, 1]."""
        v = min(max(float(value), self.lower), self.upper)
        if self.log:
            return math.log(v / self.lower) / math.log(self.upper / self.lower)
        return (v - self.lower) / (self.upper - self.lower)

    def from_unit(self, z: float) -> float:
        z = min(max(float(z), 0.0), 1.0)
        if self.log:
            return self.lower * (self.upper / self.lower) ** z
        return self.lower + z * (self.upper - self.lower)

    def derivative(self, z: float) -> float:
        """dθ/dz, to carry uncertainties from z to the parameter's unit."""
        if self.log:
            return self.from_unit(z) * math.log(self.upper / self.lower)
        return self.upper - self.lower


@dataclass
class ModelContext:
    """What candidates may know about the nominal model and the recording."""

    data: dict                       # the model file's merged tables (do not modify)
    source: object                   # the model file's path
    spec: object                     # the nominal ModelSpec
    plugins: object
    active: list[str]                # materials with a stimulus strain (data keys)
    t_start: float                   # s, first recorded frame
    t_end: float                     # s, last recorded frame
    recording: object = None

    @property
    def model(self):
        return self.spec.model

    @property
    def span(self) -> float:
        """s from the stimulus onset (t = 0) — or the first frame, if earlier — to the
        last frame: the time the recorded response had (a single final frame too)."""
        return max(self.t_end - min(self.t_start, 0.0), 1e-9)

    def active_in(self, data: dict) -> list[str]:
        """The active materials of ``data`` — the nominal ones and copies a candidate made
        of them (named ``<material>__<suffix>``)."""
        return [name for name in data.get("materials", {})
                if name in self.active or name.split("__")[0] in self.active]

    def active_layers(self, data: dict) -> list[int]:
        """Indices of ``geometry.layers`` made of an active material."""
        active = set(self.active_in(data))
        return [i for i, layer in enumerate(data["geometry"]["layers"])
                if layer.get("material") in active]

    def stiffness_scale(self) -> float:
        """E·width (N/mm) of the stiffest material: a natural scale for supports."""
        model = self.model
        return max(m.E for m in model.materials) * (model.width if model.mesh.dim == 2 else 1.0)


class Candidate:
    """Base class of candidate missing physics (a ``fourdp_register_candidates`` plugin).

    ``name`` is the registry key, ``title`` the physics in a few plain words,
    ``explanation`` one sentence saying what the model left out, and ``measurement``
    what independent measurement would pin the candidate down.
    """

    name: ClassVar[str] = ""
    title: ClassVar[str] = ""
    explanation: ClassVar[str] = ""
    measurement: ClassVar[str] = ""
    #: what the plugin is, in the one-line errors of :mod:`fourdp.plugins.checks`
    plugin_role: ClassVar[str] = "candidate"
    #: order of application when candidates are combined (tables split last)
    order: ClassVar[int] = 0

    def applies(self, ctx: ModelContext) -> str | None:
        """None when the candidate applies to this model, else the reason it does not."""
        return None

    def parameters(self, ctx: ModelContext) -> list[Parameter]:
        raise NotImplementedError

    def apply(self, data: dict, values: dict[str, float], ctx: ModelContext) -> dict:
        """Return model tables with the physics added at ``values`` ({name: value}).
        ``data`` is a private deep copy: modify it in place and return it."""
        raise NotImplementedError

    def note(self, ctx: ModelContext) -> str:
        """Anything the report should say about how the candidate was built."""
        return ""

    def describe(self, values: dict[str, float]) -> str:
        """The fitted physics in plain words (default: the parameter values)."""
        return ", ".join(f"{k} = {v:.4g}" for k, v in values.items())


class Combination(Candidate):
    """Two (or more) candidates at once: parameters prefixed ``name.param``."""

    def __init__(self, parts: list[Candidate]):
        self.parts = sorted(parts, key=lambda c: c.order)
        self.name = " + ".join(p.name for p in parts)
        self.title = " and ".join(p.title for p in parts)
        self.explanation = " ".join(p.explanation for p in parts)
        self.measurement = " ".join(p.measurement for p in parts)

    def applies(self, ctx):
        for p in self.parts:
            why = p.applies(ctx)
            if why:
                return why
        return None

    def parameters(self, ctx):
        return [Parameter(f"{c.name}.{q.name}", q.unit, q.lower, q.upper, q.start, q.log,
                          q.nominal, q.description)
                for c in self.parts for q in candidate_parameters(c, ctx)]

    def apply(self, data, values, ctx):
        for c in self.parts:
            mine = {k.split(".", 1)[1]: v for k, v in values.items()
                    if k.split(".", 1)[0] == c.name}
            data = candidate_apply(c, data, mine, ctx)
        return data

    def note(self, ctx):
        return " ".join(n for n in (c.note(ctx) for c in self.parts) if n)

    def describe(self, values):
        return "; ".join(c.describe({k.split(".", 1)[1]: v for k, v in values.items()
                                     if k.split(".", 1)[0] == c.name}) for c in self.parts)


# --- what a candidate returns, checked -----------------------------------------------------

def candidate_parameters(candidate, ctx) -> list:
    """``candidate.parameters(ctx)`` checked: a non-empty list of
    :class:`Parameter` with unique names, finite bounds and a start inside
    them."""
    call = "parameters(ctx)"
    try:
        params = candidate.parameters(ctx)
    except (UserError, SolverError):
        raise
    except Exception as exc:
        raise raised(candidate, call, exc, "parameters") from exc
    if not isinstance(params, (list, tuple)) or not params or \
            not all(isinstance(p, Parameter) for p in params):
        raise error(candidate, call, f"returned {show(params)}; it must return a non-empty "
                    "list of fourdp.diagnose.Parameter", "parameters")
    names = [p.name for p in params]
    for p in params:
        if names.count(p.name) > 1:
            raise error(candidate, call, f"returned the parameter name {p.name!r} twice; "
                        "names must be unique", "parameters")
        try:
            lo, hi, start = float(p.lower), float(p.upper), float(p.start)
        except (TypeError, ValueError):
            raise error(candidate, call, f"returned parameter {p.name!r} with a bound or "
                        "start that is not a number", "parameters") from None
        if not (math.isfinite(lo) and math.isfinite(hi) and math.isfinite(start)
                and lo <= start <= hi):
            raise error(candidate, call, f"returned parameter {p.name!r} with lower = {lo!r}, "
                        f"upper = {hi!r}, start = {start!r}; they must be finite with lower "
                        "<= start <= upper", "parameters")
    return list(params)


def candidate_apply(candidate, data: dict, values: dict, ctx) -> dict:
    """``candidate.apply(data, values, ctx)`` checked: it must return the model's tables
    (a dict with the model file's tables)."""
    shown = ", ".join(f"{k} = {v:.4g}" for k, v in values.items())
    call = f"apply(data, {{{shown}}}, ctx)"
    try:
        out = candidate.apply(data, values, ctx)
    except (UserError, SolverError):
        raise
    except Exception as exc:
        raise raised(candidate, call, exc, "apply") from exc
    if not isinstance(out, dict):
        raise error(candidate, call, f"returned {show(out)}; it must return the model's "
                    "tables (the dict it was given, changed)", "apply")
    missing = [k for k in ("geometry", "mesh", "materials") if k in data and k not in out]
    if missing:
        raise error(candidate, call, f"returned tables without {', '.join(missing)}; it "
                    "must return the whole model (the dict it was given, changed)", "apply")
    return out
