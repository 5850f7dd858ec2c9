"""Running a study: start or resume its record, hand the unfinished cases to an executor,
write every event into the journal as it arrives, keep the HDF5 record current.

    >>> spec = load_study("studies/table1.toml")                      # doctest: +SKIP
    >>> result = run_study(spec, executor="processes", workers=2)     # doctest: +SKIP
    >>> result.exit_code, result.record.counts()                      # doctest: +SKIP

Resume rules, for a record path (default ``runs/<name>.h5``):

- nothing there: a new run (manifest written, every case pending);
- a journal there (an earlier run was interrupted, killed, or is still running): the
  same study (same hash) continues — finished cases are skipped, unfinished ones are
  replayed from their journaled evaluations and go on; a different study is refused
  with a one-line message, and a run still holding the journal's lock too;
- only the HDF5 file (the earlier run finished): nothing to do if it is the same study;
  a different one is refused;
- ``restart=True``: the old record and journal are deleted first.

Failed cases (target out of reach, solver failure, an error in the case) are final: they
are recorded with their reason and not retried; the other cases go on.

Exit codes (:attr:`RunResult.exit_code`, used by ``studyctl run``): 0 every case done;
4 some case failed and every failure is "target out of reach"; 5 some case failed for
another reason (solver, error) or a worker process died; 130 interrupted (Ctrl-C) —
resumable.
"""

from __future__ import annotations

import os
import socket
import time
from dataclasses import dataclass
from pathlib import Path

from ..errors import UserError
from . import record as rec
from .executors import WorkerLost, make_executor
from .journal import RunJournal
from ..errors import EXIT_CASES_FAILED, EXIT_INTERRUPTED, EXIT_OK, EXIT_OUT_OF_REACH
from .progress import Reporter
from .record import FINAL, StudyRecord
from .stages import chain_results, run_stages
from .studyfile import StudySpec, changed_files



@dataclass
class RunResult:
    """What one ``run_study`` call did and where the study stands."""

    output: Path
    record: StudyRecord
    executor: str = ""
    interrupted: bool = False
    lost: str = ""                 # why the run stopped early (a worker died)
    nothing_to_do: bool = False
    simulated: int = 0             # forward simulations run in this session
    resumed: int = 0               # unfinished cases picked up from an earlier session
    wall_time_s: float = 0.0

    @property
    def results(self) -> dict:
        """A chained study's named results (:func:`.stages.chain_results`); {} otherwise."""
        return chain_results(self.record)

    def failures(self) -> dict[str, int]:
        out: dict[str, int] = {}
        for c in self.record.cases:
            if c.status == "failed":
                kind = (c.final or {}).get("failure", "error")
                out[kind] = out.get(kind, 0) + 1
        return out

    @property
    def exit_code(self) -> int:
        if self.interrupted:
            return EXIT_INTERRUPTED
        # a stage stopped by an earlier one's failure: that failure decides the code
        failures = {k: n for k, n in self.failures().items() if k != "upstream"}
        if self.lost or any(k != "out_of_reach" for k in failures):
            return EXIT_CASES_FAILED
        if failures:
            return EXIT_OUT_OF_REACH
        return EXIT_OK


def default_output(spec: StudySpec) -> Path:
    return Path("runs") / f"{spec.name}.h5"


def run_study(spec: StudySpec, *, output: str | Path | None = None,
              executor: str | None = None, workers: int | None = None,
              scheduler: str | None = None, restart: bool = False,
              reporter: Reporter | None = None, plugin_dirs: tuple = (),
              snapshot_interval: float = 2.0) -> RunResult:
    """Run (or resume) ``spec``; returns when every case has ended or the run stopped."""
    t0 = time.perf_counter()
    output = Path(output) if output is not None else default_output(spec)
    output.parent.mkdir(parents=True, exist_ok=True)
    journal = RunJournal(output)
    manifest = spec.manifest()
    try:
        if restart:
            _discard(journal, output)
        if journal.exists():
            journal.lock()
            _refuse_other_study(journal.manifest(), manifest, output)
            record = rec.from_journal(journal)
        elif output.exists():
            record = _read_existing(output)
            _refuse_other_study(record.manifest, manifest, output)
            if record.complete:
                return RunResult(output, record, nothing_to_do=True)
            _journal_from(journal, record)
        else:
            manifest["created"] = rec._now()
            journal.create(manifest)
            record = StudyRecord.new(manifest)
    except BaseException:
        journal.close()                 # release the lock: nothing was started
        raise
    record.live = True

    ex = make_executor(executor or spec.executor, workers or spec.workers,
                       scheduler or spec.scheduler)
    reporter = reporter or Reporter()
    live = _Live(record, journal, output, reporter, snapshot_interval)
    todo = [c for c in record.cases if c.status not in FINAL]
    result = RunResult(output, record, executor=ex.describe(),
                       resumed=sum(1 for c in todo if c.rows or c.starts))
    session = {"t": "session", "n": len(record.sessions) + 1, "started": rec._now(),
               "started_unix": time.time(),
               "executor": ex.describe(), "pid": os.getpid(), "host": socket.gethostname(),
               "cases": len(todo)}
    journal.session_log().append(session)
    record.sessions.append({k: v for k, v in session.items() if k != "t"})
    try:
        live.snapshot()
        reporter.begin(record, len(todo), ex.describe())
        if spec.stages:            # one after another, each fed by the ones before
            run_stages(spec, record, ex.execute, live.handle, plugin_dirs)
        else:
            ex.execute([spec.task(spec.cases[int(c.key)], replay=c.rows,
                                  plugin_dirs=plugin_dirs) for c in todo], live.handle)
    except KeyboardInterrupt:
        result.interrupted = True
    except WorkerLost as exc:
        result.lost = str(exc)
    finally:
        reporter.end()
        end = {"t": "session", "n": session["n"], "ended": rec._now(),
               "elapsed_s": round(time.perf_counter() - t0, 3), "simulations": live.simulated,
               "result": "interrupted" if result.interrupted else
               ("worker lost" if result.lost else "finished")}
        journal.session_log().append(end)
        record.sessions[-1].update({k: v for k, v in end.items() if k not in ("t", "n")})
        record.live = False
        live.snapshot()
        if record.complete:
            journal.remove()
        else:
            journal.close()
    result.simulated = live.simulated
    result.wall_time_s = time.perf_counter() - t0
    return result


class _Live:
    """The one writer while a study runs: journal first (fsync), then memory, progress,
    and now and then the HDF5 record."""

    def __init__(self, record: StudyRecord, journal: RunJournal, output: Path,
                 reporter: Reporter, interval: float):
        self.record, self.journal, self.output = record, journal, output
        self.reporter, self.interval = reporter, interval
        self.simulated = 0
        self._written = 0.0

    def handle(self, event: dict) -> None:
        case = self.record.case(event["case"])
        kind = event.get("t")
        if case.status in FINAL:
            return                      # a late duplicate (e.g. a Dask retry): the case ended
        log = self.journal.case_log(case.key)
        if kind == "eval":
            i, n = int(event["i"]), len(case.rows)
            if i > n:
                return
            if i < n:
                old = case.rows[i]
                if old["x"] == event["x"] and old["metric"] == event["metric"]:
                    return              # already recorded
                evals = [j for j, r in enumerate(log.records) if r.get("t") == "eval"]
                log.truncate(evals[i])  # the optimiser left the recorded path at i
            if not event.get("replayed"):
                self.simulated += 1
        log.append(event)
        case.apply(event)
        self.reporter.event(case, event)
        if kind in FINAL or time.monotonic() - self._written > self.interval:
            self.snapshot()

    def snapshot(self) -> None:
        t0 = time.monotonic()
        rec.write(self.record, self.output)
        self._written = time.monotonic()
        # a big record takes long to rewrite: never spend more than ~10% of the run on it
        self.interval = max(self.interval, 10.0 * (self._written - t0))


def _discard(journal: RunJournal, output: Path) -> None:
    if journal.dir.exists():
        journal.lock()                  # refuses while another run writes it
        journal.remove()
    if output.exists():
        output.unlink()


def _read_existing(output: Path) -> StudyRecord:
    try:
        return rec.read(output)
    except UserError as exc:
        raise UserError(f"{exc.message}; choose another --output or rerun with --restart to "
                        "overwrite it", file=str(output)) from None


def _refuse_other_study(old: dict, new: dict, output: Path) -> None:
    if old.get("hash") == new["hash"]:
        return
    changed = changed_files(old.get("files", []), new["files"])
    what = ("changed since it started: " + ", ".join(changed)) if changed else \
        "was started from a different study"
    raise UserError(f"this record {what}; rerun with --restart to discard its results and "
                    "start again, or give another --output", file=str(output))


def _journal_from(journal: RunJournal, record: StudyRecord) -> None:
    """A finished-looking HDF5 record without a journal but with unfinished cases (a
    journal deleted by hand): rebuild the journal from it, then resume as usual."""
    journal.create(record.manifest)
    for case in record.cases:
        log = journal.case_log(case.key)
        if case.inputs:
            log.append({"t": "inputs", "case": case.key, "values": case.inputs})
        for row in case.rows:
            log.append({**row, "case": case.key})
        if case.final is not None:
            log.append({**case.final, "case": case.key})
