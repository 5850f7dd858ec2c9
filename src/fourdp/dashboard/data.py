"""What the dashboard shows, read from a runs folder without writing anything."""

from __future__ import annotations

from pathlib import Path

from ..errors import UserError
from ..study.journal import RunJournal
from ..records import record_kind
from ..study.record import load
from ..study.status import study_status

JOURNAL = ".journal"


def study_paths(runs: Path) -> dict[str, Path]:
    """Every study in ``runs``: its record path by name (the file's stem) — a finished
    record, or the journal of a run in progress whose record is not written yet."""
    found = {}
    for p in sorted(runs.glob("*.h5")):
        if record_kind(p) == "study":
            found[p.stem] = p
    for j in sorted(runs.glob(f"*.h5{JOURNAL}")):
        record = j.with_name(j.name[: -len(JOURNAL)])
        if RunJournal(record).exists():
            found[record.stem] = record
    return found


def summaries(runs: Path) -> list[dict]:
    """One line per study: name, counts of cases by status, live or complete."""
    out = []
    for name, path in study_paths(runs).items():
        s = study_status(path)
        out.append({"name": name, "file": str(path), "live": s["live"],
                    "complete": s["complete"], "counts": s["counts"],
                    "cases_total": s["cases_total"], "iterations": s["iterations"]})
    return out


def detail(runs: Path, name: str) -> dict:
    """One study: its status, every case's iterations (design values and objective per
    evaluation), its results table once complete, and the files exported from it."""
    paths = study_paths(runs)
    if name not in paths:
        raise UserError(f"no study {name!r} in {runs}; there are: "
                        + (", ".join(paths) or "none"))
    path = paths[name]
    record = load(path)                       # read once: the status and the series
    status = study_status(path, record)
    series = {c.key: [{"i": r["i"], "x": r["x"], "objective": r["objective"],
                       "metric": r["metric"], "wall_time": r["wall_time"]} for r in c.rows]
              for c in record.cases}
    for case in status["cases"]:
        case["series"] = series.get(case["key"], [])
    table = None
    if status["complete"] and path.is_file():
        from ..study.record import open_study
        from ..study.tables import case_table, to_json
        table = to_json(case_table(open_study(path)))
    exported = sorted(p.name for p in path.parent.glob(f"{path.stem}_*fields*.pvd"))
    return status | {"name": name, "table": table, "exported": exported}
