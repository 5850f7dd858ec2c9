"""Algorithm 1: simulate, measure, compare, update — until the shape matches.

:func:`run_design` builds the model at each design point from the model file's tables
(with the variables' paths set), runs the forward simulation, measures the metric on the
final shape and lets the optimiser choose the next point. Every evaluation goes to the
record as it is made. A target the bounds cannot reach ends with the closest design and
``reached = False``, never with a silent "optimum".
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from ..errors import SolverError
from ..modelfile import build_model
from ..plugins import Plugins, plugin_manager
from . import paths, record
from .problem import DesignProblem, Evaluation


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
                "unit": type(spec.metric).unit, "target": self.target,
                "simulations": self.simulations, "converged": bool(self.converged and self.reached),
                "reached": bool(self.reached), "message": self.message,
                "wall_time_s": self.wall_time_s}


def design_simulator(spec, plugins: Plugins):
    """x → (metric, signed metric, final positions, stats): one forward run. The model of
    the last run is ``simulate.last_model``; ``simulate.model_at(x)`` builds one without
    running it."""
    def model_at(x):
        data = paths.with_values(spec.model_data, {p: xi for v, xi in zip(spec.variables, x)
                                                   for p in v.paths})
        return build_model(data, spec.model_source, plugins)

    def simulate(x):
        ms = model_at(x)
        try:
            result = ms.model.simulate(ms.times, ms.options)
        except SolverError as exc:       # say at which design point the solver gave up
            point = ", ".join(f"{v.name} = {xi:.6g}" for v, xi in zip(spec.variables, x))
            raise SolverError(f"at {point}: {exc}", time=exc.time) from exc
        metric = spec.metric.evaluate(result.positions, ms.model)[-1]
        signed = spec.metric.evaluate_signed(result.positions, ms.model)[-1]
        simulate.last_model = ms.model
        simulate.last_result = result
        return metric, signed, result.final, result.stats
    simulate.last_model = None
    simulate.last_result = None
    simulate.model_at = model_at
    return simulate


def run_design(spec, plugins: Plugins | None = None, record_path: str | Path | None = None,
               on_evaluation=None, seed=None) -> DesignOutcome:
    """Run Algorithm 1. ``on_evaluation(ev)`` sees every evaluation (with
    ``ev.as_printed`` set); ``seed`` — evaluations of an earlier, interrupted run of the
    same design — are replayed instead of simulated (:meth:`DesignProblem.seed`)."""
    plugins = plugins or plugin_manager()
    t0 = time.perf_counter()
    simulate = design_simulator(spec, plugins)
    h5 = h5py.File(record_path, "w") if record_path is not None else None
    log = None

    def after(ev: Evaluation):
        nonlocal log
        model = None if ev.replayed else simulate.last_model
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
            ev.result = None if ev.replayed else simulate.last_result
            try:
                on_evaluation(ev)
            finally:
                ev.result = None            # the history keeps final shapes only

    problem = DesignProblem(spec.variables, spec.target, simulate, on_evaluation=after)
    if seed:
        problem.seed(seed)
    try:
        out = spec.optimizer.run(problem)
        best = problem.evaluate(out.x)           # cached: the optimiser's answer
        if problem.best().objective < best.objective:
            best = problem.best()
        reached = abs(best.metric - spec.target) <= spec.tolerance
        message = out.message
        if not reached:
            bounds = ", ".join(f"{v.path} in [{v.lower:g}, {v.upper:g}]" for v in spec.variables)
            message = (f"target {spec.metric_name} = {spec.target:g} "
                       f"{type(spec.metric).unit} is out of reach for {bounds}: the closest "
                       f"design is " + ", ".join(f"{v.name} = {xi:.6g}" for v, xi in
                                                   zip(spec.variables, best.x))
                       + f" with {spec.metric_name} = {best.metric:.6g}")
        outcome = DesignOutcome(best.x, best.metric, spec.target, problem.simulations,
                                out.converged, reached, message,
                                time.perf_counter() - t0, best, problem)
        if h5 is not None and log is not None:
            record.write_outcome(h5["design"], outcome)
        return outcome
    finally:
        if h5 is not None:
            h5.close()
