"""Algorithm 1: simulate, measure, compare, update — until the shape matches.

:func:`run_design` builds the model at each design point from the model file's tables
(with the variables' paths set), runs the forward simulation, measures the metric on the
final shape and lets the optimiser choose the next point. The design is checked first
(:func:`~fourdp.design.check.check_design`: the model at its start and bounds), before a
record is opened. Every evaluation goes to the record as it is made — a temporary file
beside it, which replaces the record only when the design has ended
(:mod:`fourdp.atomic`), so a failed or interrupted design leaves an earlier record as it
was. A target the bounds cannot reach ends with the closest design and ``reached =
False``, never with a silent "optimum".
"""

from __future__ import annotations

import time
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from ..atomic import replacing
from ..errors import SolverError, UserError
from ..plugins.checks import metric_call, metric_value
from ..plugins import Plugins, plugin_manager
from . import record
from .check import check_design, model_at
from .problem import DesignProblem, Evaluation, Simulated, variable_names
from .sensitivity import metric_sensitivity, residual_sensitivity, simulate_with_sensitivities


@dataclass
class DesignOutcome:
    """The result of one inverse design."""

    x: np.ndarray
    metric: float
    target: float
    simulations: int
    converged: bool            # the optimiser met its criterion
    reached: bool              # |D_pred − D_target| ≤ tolerance
    message: str
    wall_time_s: float
    best: Evaluation
    problem: DesignProblem

    def summary(self, spec) -> dict:
        return {"optimum": float(self.x[0]) if len(self.x) == 1 else [float(v) for v in self.x],
                "variables": [v.path for v in spec.variables],
                "metric": self.metric, "metric_name": spec.metric_name,
                "metrics": dict(zip(record.metric_names(spec), map(float, self.best.metrics)))
                if self.best.metrics is not None else {spec.metric_name: self.metric},
                "unit": type(spec.metric).unit, "target": self.target,
                "simulations": self.simulations, "converged": bool(self.converged and self.reached),
                "reached": bool(self.reached), "message": self.message,
                "wall_time_s": self.wall_time_s}


class DesignSimulator:
    """x → :class:`Simulated`: one forward run and every metric of the design (with
    d(metrics)/dx by the direct method when ``gradient``). Picklable — plain data plus
    the plugin directories — so a process or Dask worker can run a population's points;
    the model and Result of the last run here are ``last_model``/``last_result``."""

    def __init__(self, spec, plugins: Plugins):
        self.spec = spec
        self.plugin_dirs = tuple(getattr(plugins, "paths", ()) or ())
        self._plugins = plugins
        self.last_model = self.last_result = self.last_x = None

    def __getstate__(self):
        return {"spec": self.spec, "plugin_dirs": self.plugin_dirs}

    def __setstate__(self, state):
        from ..plugins import worker_plugins
        self.__dict__.update(state)
        self._plugins = worker_plugins(self.plugin_dirs)
        self.last_model = self.last_result = self.last_x = None

    def model_at(self, x):
        """The model at design point x, built but not run."""
        return model_at(self.spec, x, self._plugins)

    def __call__(self, x, gradient: bool = False) -> Simulated:
        spec = self.spec
        x = np.atleast_1d(np.asarray(x, float))
        ms = self.model_at(x)
        try:
            if gradient:
                sens = simulate_with_sensitivities(
                    lambda z: self.model_at(z).model, x, ms.times, ms.options,
                    typical=[v.upper - v.lower for v in spec.variables], model=ms.model)
                result = sens.result
            else:
                result = ms.model.simulate(ms.times, ms.options)
        except SolverError as exc:       # say at which design point the solver gave up
            point = ", ".join(f"{v.name} = {xi:.6g}" for v, xi in zip(spec.variables, x))
            raise SolverError(f"at {point}: {exc}", time=exc.time) from exc
        except UserError as exc:         # e.g. a gradient optimiser on the paper integrator
            if exc.file or not gradient:
                raise
            raise UserError(f"optimizer {spec.optimizer_name!r} needs sensitivities: "
                            f"{exc.message}", file=str(spec.source), field="optimizer") from None
        metrics = np.array([metric_value(m, result.positions, ms.model, result.times)
                            for m in spec.metrics])
        signed = metric_call(spec.metric, "evaluate_signed", result.positions, ms.model,
                             result.times)[-1]
        jac = res = rjac = None
        if gradient:
            # recorded metrics are not optimised: no derivative asked (NaN rows)
            jac = np.array([metric_sensitivity(m, sens) for m in spec.optimised_metrics]
                           + [np.full(x.size, np.nan)] * len(spec.recorded))
            res, rjac = _residuals(spec.objectives, metrics, jac, sens, result, ms.model)
        self.last_model, self.last_result, self.last_x = ms.model, result, x.copy()
        return Simulated(metrics, float(signed), result.final, result.stats, jac,
                         ms.model.mesh.X, res, rjac)


def _residuals(objectives, metrics, jac, sens, result, model):
    """The objectives as residuals r with Σ r² = J, and dr/dx: a metric with its own
    residuals (norm = metric) contributes them when its target is 0, else (D − T)/s."""
    res, rjac = [], []
    for i, o in enumerate(objectives):
        dr = residual_sensitivity(o.metric, sens) if o.target == 0.0 else None
        if dr is None:
            res.append([(metrics[i] - o.target) / o.scale])
            rjac.append(jac[i:i + 1] / o.scale)
        else:
            res.append(metric_call(o.metric, "residuals", result.positions, model) / o.scale)
            rjac.append(dr / o.scale)
    return np.concatenate(res), np.vstack(rjac)


def design_simulator(spec, plugins: Plugins) -> DesignSimulator:
    return DesignSimulator(spec, plugins)


def run_design(spec, plugins: Plugins | None = None, record_path: str | Path | None = None,
               on_evaluation=None, seed=None) -> DesignOutcome:
    """Run Algorithm 1. ``on_evaluation(ev)`` sees every evaluation (with
    ``ev.as_printed`` set); ``seed`` — evaluations of an earlier, interrupted run of the
    same design — are replayed instead of simulated (:meth:`DesignProblem.seed`).
    ``record_path`` is replaced only by the complete record of this design."""
    plugins = plugins or plugin_manager()
    t0 = time.perf_counter()
    check_design(spec, plugins)
    with ExitStack() as files:
        h5 = None
        if record_path is not None:
            h5 = files.enter_context(h5py.File(files.enter_context(replacing(record_path)),
                                               "w"))
        return _run(spec, plugins, h5, on_evaluation, seed, t0)


def _run(spec, plugins: Plugins, h5: h5py.File | None, on_evaluation, seed,
         t0: float) -> DesignOutcome:
    simulate = design_simulator(spec, plugins)
    log = None

    def last_run(ev: Evaluation) -> bool:
        """Whether the simulator's last run here is this evaluation's (a population's
        points ran elsewhere)."""
        return not ev.replayed and simulate.last_x is not None and \
            np.array_equal(simulate.last_x, ev.x)

    def after(ev: Evaluation):
        nonlocal log
        model = simulate.last_model if last_run(ev) else None
        if ev.as_printed is None:
            model = model if model is not None else simulate.model_at(ev.x).model
            ev.as_printed = model.mesh.X
        if h5 is not None:
            if log is None:
                model = model if model is not None else simulate.model_at(ev.x).model
                group = h5.require_group("design")
                record.write_header(group, spec, model.mesh.conn)
                log = record.IterationLog(group, len(spec.variables), model.mesh.n_nodes,
                                          model.mesh.dim)
            log.append(ev, ev.as_printed)
        if on_evaluation is not None:
            ev.result = simulate.last_result if last_run(ev) else None
            try:
                on_evaluation(ev)
            finally:
                ev.result = None            # the history keeps final shapes only

    problem = DesignProblem(spec.variables, spec.target, simulate, on_evaluation=after,
                            targets=[o.target for o in spec.objectives] or None,
                            scales=[o.scale for o in spec.objectives] or None,
                            constraints=list(spec.constraints), recorded=len(spec.recorded))
    if seed:
        problem.seed(seed)
    out = spec.optimizer.run(problem)
    best = problem.evaluate(out.x)           # cached: the optimiser's answer
    if problem.best().objective < best.objective:
        best = problem.best()
    tolerances = [o.tolerance for o in spec.objectives] or [spec.tolerance]
    reached = problem.reached(best, tolerances)
    message = out.message
    if not reached:
        names = variable_names(spec.variables)
        closest = ", ".join(f"{n} = {xi:.6g}" for n, xi in zip(names, best.x))
        if len(spec.objectives) > 1 or spec.constraints or not out.converged:
            metrics = best.metrics if best.metrics is not None else [best.metric]
            got = ", ".join(f"{o.name} = {m:.6g} (target {o.target:g})"
                            for o, m in zip(spec.objectives, metrics))
            why = "" if out.converged else f" ({spec.optimizer_name} stopped: {out.message})"
            message = (f"targets not reached within their tolerances{why}: the closest "
                       f"design is {closest} with {got}")
        else:
            bounds = ", ".join(f"{v.path} in [{v.lower:g}, {v.upper:g}]"
                               for v in spec.variables)
            message = (f"target {spec.metric_name} = {spec.target:g} "
                       f"{type(spec.metric).unit} is out of reach for {bounds}: the closest "
                       f"design is {closest} with {spec.metric_name} = {best.metric:.6g}")
    outcome = DesignOutcome(best.x, best.metric, spec.target, problem.simulations,
                            out.converged, reached, message,
                            time.perf_counter() - t0, best, problem)
    if h5 is not None and log is not None:
        record.write_outcome(h5["design"], outcome)
    return outcome
