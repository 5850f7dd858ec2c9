"""Where a study stands: cases done / running / failed / pending, iterations, time.

Read from the freshest source (the run journal while one exists, else the HDF5 record),
so ``studyctl status`` is exact during a run and after a crash. A case that is
"running" while no run holds the journal's lock was interrupted: ``studyctl run``
resumes it.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

from .record import load
from .stages import chain_results


def study_status(path: str | Path, record=None) -> dict:
    """The status of the study recorded at ``path`` (``record``: its freshest record,
    :func:`~fourdp.study.record.load`, when the caller has it already)."""
    record = load(path) if record is None else record
    cases = []
    for c in record.cases:
        final = c.final or {}
        outcome = final.get("outcome") or {}
        cases.append({
            "key": c.key, "label": c.label, "coords": c.info["coords"], "status": c.status,
            "failure": final.get("failure", ""), "reason": final.get("reason", ""),
            "iterations": len(c.rows),
            "simulation_time_s": round(sum(r["wall_time"] for r in c.rows), 3),
            "optimum": json.loads(outcome["optimum"]) if outcome.get("optimum") else None,
            "metric": outcome.get("optimum_metric"),
        })
    counts = record.counts()
    return {
        "name": record.manifest["name"], "file": str(path), "read_from": record.source,
        "live": record.live, "complete": record.complete,
        "interrupted": bool(counts["running"] and not record.live),
        "counts": counts, "cases_total": len(record.cases),
        "iterations": sum(c["iterations"] for c in cases),
        "simulation_time_s": round(sum(c["simulation_time_s"] for c in cases), 3),
        "elapsed_s": round(sum(s.get("elapsed_s", _running_for(s, record.live))
                               for s in record.sessions), 3),
        "sessions": len(record.sessions), "study_hash": record.manifest["hash"],
        "cases": cases,
        **({"results": chain_results(record)} if record.manifest.get("results") else {}),
    }


def _running_for(session: dict, live: bool) -> float:
    """A session without an end: still running (count until now) or killed (unknown: 0)."""
    return time.time() - session.get("started_unix", time.time()) if live else 0.0
