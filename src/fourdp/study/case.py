"""One case of a study, as a worker runs it: build its design, replay what the journal
already holds, run Algorithm 1, and report every event through ``emit``.

Events are plain JSON-ready dicts (they cross process and network boundaries and go
into the journal as they are)::

    {"t": "start",  "case": key, "time", "pid", "host"}
    {"t": "eval",   "case": key, "i", "x", "metric", "signed", "objective", "wall_time",
                    "steps", "newton_iterations", "final_position", "as_printed_position",
                    "replayed", "time", "metrics",
                    and from a sensitivity run "jacobian", "gradient", "residuals",
                    "residual_jacobian" (see fourdp.design.record.OPTIONAL_ROWS)}
    {"t": "done",   "case": key, "outcome": {…fourdp.design.record.outcome_attrs}, …}
    {"t": "failed", "case": key, "failure": "out_of_reach" | "solver" | "error", "reason",
                    "outcome" (out of reach: the closest design), "traceback" (error)}

Resuming: the evaluations recorded earlier seed the design problem, so a deterministic
optimiser asks for the same points again and gets the recorded results without a
simulation. Only evaluations the journal does not hold already are emitted; if the
optimiser leaves the recorded path, the first new evaluation carries the index from which
the journal's history is replaced.
"""

from __future__ import annotations

import os
import socket
import time
import traceback
from typing import Callable

import numpy as np

from ..design.loop import run_design
from ..design.problem import Evaluation
from ..design.record import OPTIONAL_ROWS, outcome_attrs
from ..errors import SolverError, UserError
from ..plugins import Plugins, worker_plugins
from .studyfile import CaseTask

def _seeded(rec: dict) -> Evaluation:
    """A journaled evaluation as the design problem replays it (a record written before
    the metric vector and sensitivities were journaled has the first metric only)."""
    extra = {attr: np.asarray(rec[attr], float) for attr in OPTIONAL_ROWS if attr in rec}
    return Evaluation(np.asarray(rec["x"], float), rec["metric"], rec["signed"],
                      rec["objective"], np.asarray(rec["final_position"], float),
                      {"steps": rec["steps"], "newton_iterations": rec["newton_iterations"]},
                      rec["wall_time"], as_printed=np.asarray(rec["as_printed_position"], float),
                      **extra)


def eval_record(key: str, ev: Evaluation, history: dict | None = None) -> dict:
    """The journal record of one evaluation — everything a replay needs to stand for the
    simulation: the metric vector and, when computed, the sensitivities; ``history`` adds
    every output time."""
    extra = {attr: np.asarray(getattr(ev, attr), float).tolist() for attr in OPTIONAL_ROWS
             if getattr(ev, attr) is not None}
    return {"t": "eval", "case": key, "i": ev.iteration, "x": [float(v) for v in ev.x],
            "metric": float(ev.metric), "signed": float(ev.signed),
            "objective": float(ev.objective), "wall_time": float(ev.wall_time_s),
            "steps": int(ev.stats.get("steps", 0)),
            "newton_iterations": int(ev.stats.get("newton_iterations", 0)),
            "final_position": np.asarray(ev.positions, float).tolist(),
            "as_printed_position": np.asarray(ev.as_printed, float).tolist(),
            "replayed": bool(ev.replayed), "time": time.time(), **extra, **(history or {})}


def _history(ev: Evaluation, recorded: list[dict]) -> dict:
    """Output times and positions of a simulation (or of the recorded one it replays)."""
    if ev.result is not None:
        return {"times": np.asarray(ev.result.times, float).tolist(),
                "positions": np.asarray(ev.result.positions, float).tolist()}
    x = list(map(float, ev.x))
    old = next((r for r in recorded if list(map(float, r["x"])) == x and "times" in r), None)
    return {"times": old["times"], "positions": old["positions"]} if old else {}


def run_case(task: CaseTask, emit: Callable[[dict], None],
             plugins: Plugins | None = None) -> None:
    """Run one case to its end, reporting through ``emit``; a failure of the case is an
    event, not an exception (only KeyboardInterrupt and SystemExit escape)."""
    key = task.key
    emit({"t": "start", "case": key, "time": time.time(), "pid": os.getpid(),
          "host": socket.gethostname()})
    known = [list(map(float, r["x"])) for r in task.replay]
    agreed = 0                      # history[:agreed] is what the journal holds

    def on_evaluation(ev: Evaluation) -> None:
        nonlocal agreed, known
        i = ev.iteration
        if i == agreed and i < len(known) and ev.replayed and known[i] == list(map(float, ev.x)):
            agreed += 1
            return
        emit(eval_record(key, ev, _history(ev, task.replay) if task.histories else None))
        known = known[:i] + [list(map(float, ev.x))]
        agreed = i + 1

    try:
        plugins = plugins or worker_plugins(task.plugin_dirs)
        spec = task.design_spec(plugins)
        outcome = run_design(spec, plugins, on_evaluation=on_evaluation,
                             seed=[_seeded(r) for r in task.replay])
    except SolverError as exc:
        emit({"t": "failed", "case": key, "failure": "solver", "reason": _line(exc),
              "time": time.time()})
        return
    except UserError as exc:
        emit({"t": "failed", "case": key, "failure": "error", "reason": _line(exc),
              "time": time.time()})
        return
    except Exception as exc:                    # a bug: keep the study going, keep the trace
        emit({"t": "failed", "case": key, "failure": "error",
              "reason": f"{type(exc).__name__}: {_line(exc)}",
              "traceback": traceback.format_exc(), "time": time.time()})
        return
    attrs = outcome_attrs(outcome)
    attrs["wall_time_s"] = float(sum(ev.wall_time_s for ev in outcome.problem.history))
    final = {"case": key, "outcome": attrs, "replayed": outcome.problem.replayed,
             "time": time.time()}
    if outcome.reached:
        emit({"t": "done", **final})
    else:
        emit({"t": "failed", "failure": "out_of_reach", "reason": _line(outcome.message),
              **final})


def _line(exc) -> str:
    return " ".join(str(exc).split())
