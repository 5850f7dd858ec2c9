"""The model at a design point, and the check of a design before anything runs.

A design reaches the model only through values it sets (its variables, its
``[design.set]``), so a model value it makes bad is the design's mistake: the error names
the design field that set it (``design.variables[0].bounds``, ``design.set``), not the
model file's line holding the value the design replaced. :func:`check_design` builds the
model (without running it) at the start point and with each variable at each bound, so a
design the model refuses fails before a record is opened or a simulation is started.
"""

from __future__ import annotations

import numpy as np

from ..config import Table
from ..errors import UserError
from ..modelfile import ModelSpec, build_model
from ..plugins import Plugins
from . import paths


def model_at(spec, x, plugins: Plugins, point: str | tuple[int, str] | None = None
             ) -> ModelSpec:
    """The model of design ``spec`` at ``x``, built but not run. ``point`` says what x is
    for the message: ``"start"``, ``(i, "lower" | "upper")`` (variable i at that bound,
    the others at the start) or None (a point the optimiser chose)."""
    values = {p: v.scale * xi for v, xi in zip(spec.variables, x) for p in v.paths}
    try:
        return build_model(paths.with_values(spec.model_data, values), spec.model_source,
                           plugins)
    except UserError as exc:
        raise _design_error(spec, np.atleast_1d(x), exc, point) from exc


def check_design(spec, plugins: Plugins) -> ModelSpec:
    """Build the model at the start and at every variable's bounds; returns the model at
    the start. Cheap (no simulation): a few milliseconds a build for the shipped models."""
    x0 = np.array([v.start() for v in spec.variables], float)
    start = model_at(spec, x0, plugins, "start")
    for i, v in enumerate(spec.variables):
        for side, bound in (("lower", v.lower), ("upper", v.upper)):
            x = x0.copy()
            x[i] = bound
            model_at(spec, x, plugins, (i, side))
    return start


def _about(setter: str, field: str | None) -> bool:
    """Whether an error at model field ``field`` is about the value set at ``setter``
    (the same field, a part of it, or the entry of a list it belongs to)."""
    if not field or "." not in field and "[" not in field:
        return False              # a whole top-level table is nobody's single value
    return any(a == b or a.startswith(b + ".") or a.startswith(b + "[")
               for a, b in ((field, setter), (setter, field)))


def _design_error(spec, x: np.ndarray, exc: UserError, point) -> UserError:
    """``exc`` from building the model at ``x``, named at the design field responsible
    (unchanged when nothing the design set is to blame)."""
    def at(prefix: str, key: str, message: str) -> UserError:
        return Table({}, file=str(spec.source), prefix=prefix, text=spec.text or None
                     ).error(key, message)

    for i, v in enumerate(spec.variables):
        side = point[1] if isinstance(point, tuple) and point[0] == i else None
        where = (f"the {side} bound " if side else
                 "the initial value " if point == "start" and v.initial is not None else
                 "the start (mid-bounds) " if point == "start" else "")
        key = "initial" if point == "start" and v.initial is not None else "bounds"
        prefix = f"{spec.prefix}.variables[{i}]"
        if any(_about(p, exc.field) for p in v.paths):
            return at(prefix, key, f"{where}{v.name} = {x[i]:g} makes {exc.field} invalid: "
                                   f"{exc.message}")
        if side:                  # only this variable moved from a start that builds
            return at(prefix, key, f"{where}{v.name} = {x[i]:g} makes the model invalid: "
                                   f"{exc}")
    for p, value in spec.overrides.items():
        if _about(p, exc.field):
            return at(f"{spec.prefix}.set", p, f"{p} = {value!r} is refused by the model: "
                                               f"{exc.message}")
    return exc
