"""What a plugin returns, checked where the core calls it (issue 17, item 6).

A plugin's method that returns the wrong shape, a NaN or infinity, or raises, is a
:class:`PluginError`: a :class:`~fourdp.errors.UserError` (exit code 2) whose one line
names the plugin's file, the plugin (material and kind, metric, term, candidate), the
method and where it was called (the time, the frame)::

    error: /…/my_gel.py: material 'gel' (model = "my_gel", class MyGel):
    stimulus_strain(t = 30 s) returned [0.05 nan 0.05]; it must return 3 finite
    numbers (u_x, u_y, u_z along the material's axes)

One path for every hook kind: the call sites in the core ask :func:`material_at`,
:func:`term_evaluate` and :func:`metric_call` (the diagnosis asks its candidates through
:func:`fourdp.diagnose.candidates.candidate_parameters` and ``candidate_apply``, built on
:func:`error`, :func:`raised` and :func:`show` here), which call the plugin, turn an
exception that is not already a user or solver error into a :class:`PluginError` (the
traceback stays attached for ``--debug``), and check the value with :func:`_array`.
A plugin is named by its base class's ``plugin_role`` (material, metric, term,
candidate), so this module knows no layer above it. The checks are cheap where the
integrators call them: a material is checked once per material and step time (its
eigenstrain and moduli, never per quadrature point), and only when that check fails is
the material's own ``stimulus_strain`` / ``stimulus_strain_rate`` called again to name the
method at fault; a term's residual and triplets are checked by shape, one finiteness
reduction each and the index range.
"""

from __future__ import annotations

import inspect
import math
import sys

import numpy as np

from ..errors import SolverError, UserError

_isfinite = math.isfinite


class PluginError(UserError):
    """A plugin returned nonsense or raised: names its file, the plugin and where."""


# -- naming the plugin ----------------------------------------------------------------------

def plugin_file(obj) -> str:
    """The file that defines the plugin's class (``<unknown file>`` when it has none)."""
    cls = obj if isinstance(obj, type) else type(obj)
    module = sys.modules.get(getattr(cls, "__module__", ""), None)
    if getattr(module, "__file__", None):
        return module.__file__
    # a one-file plugin is not in sys.modules: its functions know their file
    for value in vars(cls).values():
        code = getattr(getattr(value, "__func__", value), "__code__", None)
        if code is not None:
            return code.co_filename
    try:
        return inspect.getfile(cls)
    except (TypeError, OSError):
        return f"<{getattr(cls, '__module__', '?')}>"


def describe(obj) -> str:
    """'material 'gel' (model = "hydrogel", class Hydrogel)', 'metric 'chord_length'
    (class ChordLength)', 'term 'springs' (class NodalSprings)', 'candidate …'."""
    cls = type(obj)
    role = getattr(obj, "plugin_role", None)
    if role == "material":
        return (f"material {getattr(obj, 'name', '?')!r} (model = "
                f"\"{getattr(obj, 'kind', '') or '?'}\", class {cls.__name__})")
    if role == "term":
        return f"term {getattr(obj, 'kind', '') or '?'!r} (class {cls.__name__})"
    if role is None:        # a candidate need not subclass Candidate: it quacks like one
        role = "candidate" if hasattr(obj, "apply") and hasattr(obj, "parameters") else "plugin"
    return f"{role} {getattr(obj, 'name', '') or '?'!r} (class {cls.__name__})"


def _inherited(obj, method: str) -> str:
    """' (inherited from fourdp.stimuli.materials.Material)' when the method is not the plugin's."""
    for klass in type(obj).__mro__:
        if method in vars(klass):
            if klass is type(obj) or klass.__module__ == type(obj).__module__:
                return ""
            return f" (inherited from {klass.__module__}.{klass.__qualname__})"
    return ""


def error(obj, call: str, problem: str, method: str | None = None) -> PluginError:
    """One line: file, plugin, the call (method and where) and what is wrong."""
    inherited = _inherited(obj, method) if method else ""
    return PluginError(f"{describe(obj)}: {call}{inherited} {problem}", file=plugin_file(obj))


def show(value) -> str:
    """A short rendering of what a plugin returned."""
    if value is None:
        return "None"
    if isinstance(value, np.ndarray):
        if value.ndim == 0:
            return f"a scalar {value.item()!r}"
        if value.size <= 8:
            return np.array2string(value, precision=4, separator=" ")
        return f"an array of shape {value.shape}"
    if isinstance(value, (int, float, np.number)) and not isinstance(value, bool):
        return f"a scalar {value!r}"
    text = repr(value)
    return text if len(text) <= 60 else f"a {type(value).__name__} ({text[:40]}…)"


def raised(obj, call: str, exc: Exception, method: str) -> PluginError:
    msg = " ".join(str(exc).split())
    return error(obj, call, f"raised {type(exc).__name__}" + (f": {msg}" if msg else ""),
                 method)


def _array(value, obj, call: str, shape: tuple, what: str, method: str,
           frames=None) -> np.ndarray:
    """``value`` as a float array of ``shape`` (None: any length there), all finite; else
    a :class:`PluginError` naming the first bad entry (``frames``: the entries are frames,
    named by index and, when given, their times)."""
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise error(obj, call, f"returned {show(value)}; {what}", method) from None
    if a.ndim != len(shape) or any(s is not None and s != n for s, n in zip(shape, a.shape)):
        got = show(value) if a.size <= 8 else f"an array of shape {a.shape}"
        raise error(obj, call, f"returned {got}; {what}", method)
    if a.size and not _isfinite(float(a.sum())) and not np.isfinite(a).all():
        bad = tuple(int(i) for i in np.argwhere(~np.isfinite(a))[0])
        if a.ndim == 1 and frames is not None and len(frames) == a.size:
            where = f" at frame {bad[0]} of {a.size} (t = {float(frames[bad[0]]):g} s)"
        elif a.ndim == 1 and a.size > 8:
            where = f" at index {bad[0]} of {a.size}"
        elif a.size > 8:
            where = f" at index {list(bad)}"
        else:
            where = ""
        raise error(obj, call, f"returned {float(a[bad])!r}{where}"
                    + (f" in {show(a)}" if 1 < a.size <= 8 else "") + f"; {what}", method)
    return a


# -- materials ------------------------------------------------------------------------------

STRAIN = "it must return 3 finite numbers (u_x, u_y, u_z along the material's axes)"


def material_at(mat, t: float):
    """(E, ν, c, ε⁴ᴰ, ε̇⁴ᴰ) of a material at time t, checked: ``moduli(t)`` three finite
    numbers with E > 0, −1 < ν < 0.5, c ≥ 0; the eigenstrain and its rate 3 finite
    numbers each. Called once per material and step (or output) time."""
    try:
        moduli = mat.moduli(t)
    except (UserError, SolverError):
        raise
    except Exception as exc:
        raise raised(mat, f"moduli(t = {t:g} s)", exc, "moduli") from exc
    try:
        E, nu, c = moduli
        E, nu, c = float(E), float(nu), float(c)
    except (TypeError, ValueError):
        raise error(mat, f"moduli(t = {t:g} s)", f"returned {show(moduli)}; it must return "
                    "(E, nu, viscosity): three finite numbers", "moduli") from None
    if not (E > 0.0 and -1.0 < nu < 0.5 and c >= 0.0 and _isfinite(E + c)):
        raise _moduli_error(mat, t, E, nu, c)
    try:
        eps, rate = mat.eigenstrain(t)
    except (UserError, SolverError):
        raise
    except Exception as exc:
        _blame_strain(mat, t, exc)
        raise raised(mat, f"eigenstrain(t = {t:g} s)", exc, "eigenstrain") from exc
    if type(eps) is not np.ndarray or type(rate) is not np.ndarray or eps.shape != (3,) \
            or rate.shape != (3,) or not _isfinite(sum(eps.tolist()) + sum(rate.tolist())):
        _blame_strain(mat, t, None)
        call = f"eigenstrain(t = {t:g} s)"
        eps = _array(eps, mat, call, (3,), STRAIN.replace("(u_x, u_y, u_z", "(ε_x, ε_y, ε_z"),
                     "eigenstrain")
        rate = _array(rate, mat, call + " rate", (3,), STRAIN, "eigenstrain")
    return E, nu, c, eps, rate


def _moduli_error(mat, t, E, nu, c) -> PluginError:
    if not (_isfinite(E) and E > 0.0):
        problem = f"E = {E!r}: E must be a finite number > 0 (MPa)"
    elif not -1.0 < nu < 0.5:
        problem = f"nu = {nu!r}: nu must be a number in (-1, 0.5)"
    else:
        problem = f"viscosity = {c!r}: it must be a finite number >= 0 (MPa·s)"
    return error(mat, f"moduli(t = {t:g} s)", f"returned {problem}", "moduli")


def _blame_strain(mat, t: float, exc) -> None:
    """The eigenstrain at t failed: call the methods it is built from (at the stimulus
    clock's time, t − delay) and raise the error of the first that is at fault."""
    delay = float(getattr(mat, "delay", 0.0) or 0.0)
    ts = t - delay
    clock = f"; model time {t:g} s, delay {delay:g} s" if delay else ""
    calls = [("stimulus_strain", 0.0)] if ts < 0.0 else \
        [("stimulus_strain", ts), ("stimulus_strain_rate", ts)]
    for method, at in calls:
        call = f"{method}(t = {at:g} s{clock})"
        try:
            value = getattr(mat, method)(at)
        except (UserError, SolverError):
            raise
        except Exception as inner:
            raise raised(mat, call, inner, method) from inner
        _array(value, mat, call, (3,), STRAIN, method)


def materials_at(model, times) -> None:
    """Check every material of ``model`` at every output time (before a simulation: a
    time no step lands on is checked too)."""
    for t in np.asarray(times, float).tolist():
        for mat in model.materials:
            material_at(mat, t)


# -- terms ----------------------------------------------------------------------------------

def term_evaluate(term, u, t: float, ndof: int):
    """``term.evaluate(u, t)`` checked: (R (ndof,), rows, cols, values) with R and the
    values finite, rows/cols integers in [0, ndof) and the three triplet arrays of one
    length. Called at every Newton iterate: shapes, one reduction per array."""
    call = f"evaluate(u, t = {t:g} s)"
    try:
        out = term.evaluate(u, t)
    except (UserError, SolverError):
        raise
    except Exception as exc:
        raise raised(term, call, exc, "evaluate") from exc
    if not (isinstance(out, tuple) and len(out) == 4):
        raise error(term, call, f"returned {show(out)}; it must return (R, rows, cols, "
                    "values): the residual (ndof,) and its tangent as triplets", "evaluate")
    r, i, j, v = out
    if type(r) is not np.ndarray or r.shape != (ndof,) or not _isfinite(float(r.sum())):
        r = _array(r, term, call + " residual R", (ndof,),
                   f"it must be {ndof} finite numbers (one per dof)", "evaluate")
    i, j, v = np.asarray(i), np.asarray(j), np.asarray(v)
    n = v.size
    if not (i.ndim == j.ndim == v.ndim == 1 and i.size == j.size == n):
        raise error(term, call, f"returned tangent triplets of shapes {i.shape}, {j.shape}, "
                    f"{v.shape}; rows, cols and values must be 1-D arrays of one length",
                    "evaluate")
    if n:
        for name, idx in (("rows", i), ("cols", j)):
            if idx.dtype.kind not in "iu":
                raise error(term, call, f"returned {name} of dtype {idx.dtype}; they must be "
                            "integer dof indices", "evaluate")
            lo, hi = int(idx.min()), int(idx.max())
            if lo < 0 or hi >= ndof:
                raise error(term, call, f"returned {name} from {lo} to {hi}; dof indices "
                            f"must be in [0, {ndof})", "evaluate")
        if not _isfinite(float(v.sum())):
            _array(v, term, call + " tangent values", (None,), "they must be finite",
                   "evaluate")
    return r, i, j, v


def term_couplings(term, n_nodes: int):
    """``term.couplings()`` checked: None, or a list of 1-D integer node arrays with
    indices in [0, n_nodes)."""
    call = "couplings()"
    try:
        out = term.couplings()
    except (UserError, SolverError):
        raise
    except Exception as exc:
        raise raised(term, call, exc, "couplings") from exc
    if out is None:
        return None
    groups = []
    for g in out:
        a = np.asarray(g)
        if a.ndim != 1 or (a.size and a.dtype.kind not in "iu"):
            raise error(term, call, f"returned a group {show(a)}; each group must be a "
                        "1-D array of integer node indices", "couplings")
        if a.size and (int(a.min()) < 0 or int(a.max()) >= n_nodes):
            raise error(term, call, f"returned nodes from {int(a.min())} to {int(a.max())}; "
                        f"node indices must be in [0, {n_nodes})", "couplings")
        groups.append(a.astype(np.int64))
    return groups


# -- metrics --------------------------------------------------------------------------------

def metric_call(metric, method: str, positions, model, times=None, rows: int | None = None):
    """``metric.<method>(positions, model)`` checked. ``evaluate`` / ``evaluate_signed``:
    one finite number per frame (nt,); ``gradient``: (nn, dim); ``residuals``: None or a
    finite vector; ``residuals_gradient``: (m, nn, dim), m = ``rows`` (the residuals'
    count) when given. ``times`` (s) name a bad frame."""
    P = np.asarray(positions)
    nt = P.shape[0] if P.ndim == 3 else 1
    nn, dim = P.shape[-2], P.shape[-1]
    call = f"{method}(positions of {nt} frame{'s' if nt != 1 else ''}, model)"
    try:
        value = getattr(metric, method)(positions, model)
    except (UserError, SolverError):
        raise
    except Exception as exc:
        raise raised(metric, call, exc, method) from exc
    if method in ("evaluate", "evaluate_signed"):
        return _array(value, metric, call, (nt,), f"it must return one finite number per "
                      f"frame (an array of shape ({nt},))", method, frames=times)
    if method == "gradient":
        return _array(value, metric, call, (nn, dim), f"it must return d(metric)/d(positions) "
                      f"of the last frame, finite, shape ({nn}, {dim})", method)
    if method == "residuals":
        if value is None:
            return None
        return _array(value, metric, call, (None,), "it must return None or a 1-D array of "
                      "finite residuals", method)
    if method == "residuals_gradient":
        m = "m" if rows is None else str(rows)
        return _array(value, metric, call, (rows, nn, dim), f"it must return finite "
                      f"d(residuals)/d(positions), shape ({m}, {nn}, {dim})", method)
    raise ValueError(f"unknown metric method {method!r}")


def metric_value(metric, positions, model, times=None) -> float:
    """The checked metric of the last frame."""
    return float(metric_call(metric, "evaluate", positions, model, times)[-1])
