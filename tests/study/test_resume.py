"""Resume: a study interrupted at any moment — Ctrl-C, ``kill -9``, a torn journal frame
— continues where it stopped, and its final record equals an uninterrupted run's.

Reference: the uninterrupted serial run of the same study (``small_reference``); every
recorded value except wall times must be identical (bit for bit: replayed evaluations
come from the journal's exact float64 values and the optimiser is deterministic).
"""

from __future__ import annotations

import os
import random
import shutil
import signal
import struct
import subprocess
import sys
import time
import zlib
from pathlib import Path

import h5py
import pytest
from click.testing import CliRunner

from fourdp.cli import studyctl
from fourdp.errors import UserError
from fourdp.study import load_study, open_study, run_study
from fourdp.study.journal import MAGIC, Log, RunJournal, read_frames
from fourdp.study.progress import Reporter

from .conftest import SMALL, make_dir, same_results

STUDYCTL = Path(sys.executable).with_name("studyctl")


class StopAfter(Reporter):
    """Ctrl-C after ``n`` recorded evaluations (raised where the runner handles events)."""

    def __init__(self, n: int):
        self.n, self.seen = n, 0

    def event(self, case, event):
        if event.get("t") == "eval":
            self.seen += 1
            if self.seen >= self.n:
                raise KeyboardInterrupt


def test_interrupted_run_resumes_without_resimulating(small_reference, plugins, tmp_path):
    spec = load_study(make_dir(tmp_path), plugins)
    out = tmp_path / "runs" / "small.h5"
    first = run_study(spec, output=out, reporter=StopAfter(10))
    assert first.interrupted and first.exit_code == 130 and first.simulated == 10
    assert RunJournal(out).exists()
    mid = open_study(out)                     # readable, from the journal, mid-run
    assert mid.attrs["read_from"] == "journal" and int(mid.iterations.sum()) == 10
    assert "running" in list(mid.status.values.ravel())
    second = run_study(spec, output=out)
    ref = open_study(small_reference)
    total = int(ref.iterations.sum())
    assert second.exit_code == 0 and second.simulated == total - 10   # nothing twice
    assert second.resumed == 1
    assert same_results(open_study(out), ref) == []
    again = run_study(spec, output=out)
    assert again.nothing_to_do and again.simulated == 0


def test_kill_9_at_random_moments_then_resume_equals_uninterrupted(small_reference, tmp_path):
    """SIGKILL the whole `studyctl run` process at seeded random moments, four times, once
    also tearing the last journal frame as a kill inside a write would; then let it finish.
    (The study has ~36 journal records; every kill comes at least three records before
    the uninterrupted run's last, so that none can land after the run has ended.)"""
    study = make_dir(tmp_path)
    out = tmp_path / "runs" / "small.h5"
    journal = RunJournal(out).dir
    ref = open_study(small_reference)
    latest = int(ref.iterations.sum()) + 2 * ref["case"].size - 3   # start + end per case
    rng = random.Random(20261213)
    cmd = [str(STUDYCTL), "run", "small.toml", "--executor", "serial"]
    killed = 0
    for attempt in range(4):
        proc = subprocess.Popen(cmd, cwd=tmp_path, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL, start_new_session=True)
        # a random moment: after a random number (1–8) of further journal records, then
        # a random fraction of half the time between two records (machine-speed independent)
        n = _records(journal)
        target = min(n + rng.randint(1, 8), latest)
        t0 = last = time.monotonic()
        gap = 0.05                             # s between two records, as last observed
        while proc.poll() is None and n < target and time.monotonic() - t0 < 120:
            time.sleep(0.002)
            m = _records(journal)
            if m != n:
                n, gap, last = m, time.monotonic() - last, time.monotonic()
        time.sleep(rng.uniform(0.0, 0.5) * gap)
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            killed += 1
        proc.wait()
        if out.exists():                       # the HDF5 record is never half-written
            with h5py.File(out, "r") as f:
                assert f.attrs["format"] == "fourdp-study"
        if attempt == 1 and journal.exists():  # a frame torn by a kill inside write()
            logs = sorted((journal / "cases").glob("*.log"), key=lambda p: p.stat().st_mtime)
            if logs:
                with open(logs[-1], "ab") as f:
                    f.write(struct.pack("<4sII", MAGIC, 5000, 0) + b'{"t": "eval", "i"')
    assert killed == 4                         # every kill interrupted the run
    done = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert not journal.exists()
    assert same_results(open_study(out), open_study(small_reference)) == []


def _records(journal: Path) -> int:
    return sum(len(read_frames(p)[0]) for p in (journal / "cases").glob("*.log"))


def test_torn_and_corrupt_tails_are_cut_back(tmp_path):
    path = tmp_path / "case.log"
    log = Log(path)
    for i in range(3):
        log.append({"t": "eval", "i": i, "x": [0.1 * i]})
    log.close()
    good = path.stat().st_size
    with open(path, "ab") as f:                                 # torn: length beyond EOF
        f.write(struct.pack("<4sII", MAGIC, 100, 0) + b'{"t"')
    records, _, end = read_frames(path)
    assert [r["i"] for r in records] == [0, 1, 2] and end == good
    log = Log(path)                                             # the writer cuts it back
    assert path.stat().st_size == good
    log.append({"t": "eval", "i": 3, "x": [0.3]})
    log.close()
    data = bytearray(path.read_bytes())
    data[-3] ^= 0xFF                                            # a flipped bit: bad crc
    path.write_bytes(bytes(data))
    assert [r["i"] for r in read_frames(path)[0]] == [0, 1, 2]
    payload = b'{"t":"eval","i":9}'
    assert zlib.crc32(payload) != 0                             # (frames carry real crcs)


def test_changed_study_is_refused_in_one_line_or_restarted(tmp_path, plugins):
    study = make_dir(tmp_path)
    out = tmp_path / "runs" / "small.h5"
    run_study(load_study(study, plugins), output=out, reporter=StopAfter(1))
    old_hash = open_study(out).attrs["study_hash"]
    # how to run is not what is run: another executor (and a comment) resumes
    study.write_text(study.read_text().replace('executor = "serial"',
                                               'executor = "processes"  # was serial'))
    resumed = run_study(load_study(study, plugins), output=out, executor="serial",
                        reporter=StopAfter(1))
    assert resumed.resumed == 1 and resumed.simulated == 1
    # a changed model value is a different study: refused before anything runs
    model = tmp_path / "table1_model.toml"
    model.write_text(model.read_text().replace("length = 10.0", "length = 12.0"))
    refused = CliRunner().invoke(studyctl, ["run", str(study), "-o", str(out)])
    assert refused.exit_code == 2
    line = refused.output.strip()
    assert "\n" not in line and "table1_model.toml" in line and "--restart" in line
    assert line.startswith(f"error: {out}: this record changed since it started")
    assert open_study(out).attrs["study_hash"] == old_hash
    assert int(open_study(out).iterations.sum()) == 2           # the old results, untouched
    restarted = run_study(load_study(study, plugins), output=out, restart=True,
                          reporter=StopAfter(1))
    assert restarted.resumed == 0
    ds = open_study(out)
    assert ds.attrs["study_hash"] != old_hash and int(ds.iterations.sum()) == 1


def test_a_second_writer_is_refused(tmp_path, plugins):
    spec = load_study(make_dir(tmp_path), plugins)
    out = tmp_path / "runs" / "small.h5"
    run_study(spec, output=out, reporter=StopAfter(1))
    holder = RunJournal(out)
    holder.lock()                              # another `studyctl run` holds the journal
    try:
        with pytest.raises(UserError, match="another studyctl run is writing"):
            run_study(spec, output=out)
    finally:
        holder.unlock()


def _running_in_group(pgid: int, wait: float) -> list[str]:
    """Processes of the group that are not zombies, after giving helper processes that
    exit on their own (multiprocessing's forkserver and resource tracker notice their
    parent is gone) up to ``wait`` seconds: on a loaded machine that takes a moment."""
    deadline = time.monotonic() + wait
    while True:
        lines = subprocess.run(["ps", "-o", "stat=,args=", "-g", str(pgid)],
                               capture_output=True, text=True).stdout.splitlines()
        running = [ln.strip() for ln in lines if ln.strip() and not ln.strip().startswith("Z")]
        if not running or time.monotonic() > deadline:
            return running
        time.sleep(0.1)


@pytest.mark.parametrize("sig, group", [(signal.SIGINT, True), (signal.SIGTERM, False)],
                         ids=["ctrl-c", "sigterm"])
def test_ctrl_c_stops_the_workers_and_leaves_a_resumable_record(tmp_path, plugins, sig, group):
    """SIGINT to the whole process group (what Ctrl-C in a terminal sends), or SIGTERM to
    studyctl alone (``kill``, a batch scheduler's time limit), while two worker processes
    run cases: exit 130, no process left, record resumable. (How fast it stops is not
    asserted: speed belongs in bench/, and a loaded CI machine varies.)"""
    # more cases than the small study, so that the interrupt lands while work remains
    # however fast the machine is (a case ends in bursts of records)
    longer = SMALL.replace("values = [15.0, 30.0]", "values = [15.0, 20.0, 25.0, 30.0]")
    study = make_dir(tmp_path, study=longer)
    reference = run_study(load_study(make_dir(tmp_path / "reference", study=longer), plugins),
                          output=tmp_path / "reference" / "runs" / "small.h5").output
    out = tmp_path / "runs" / "small.h5"
    journal = RunJournal(out).dir
    for attempt in range(3):
        # a run that ends before the interrupt lands (a fast or an idle machine) proves
        # nothing: start again from scratch, at most three times
        # as from a terminal: SIGINT at its default (a shell that starts a job in the
        # background hands it SIGINT ignored, and Python then leaves it ignored)
        proc = subprocess.Popen([str(STUDYCTL), "run", "small.toml", "--executor",
                                 "processes", "--workers", "2"], cwd=tmp_path,
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                                start_new_session=True,
                                preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
        t0 = time.monotonic()
        while proc.poll() is None and _records(journal) < 6 and time.monotonic() - t0 < 120:
            time.sleep(0.01)
        if proc.poll() is None:
            if group:
                os.killpg(proc.pid, sig)
            else:
                proc.send_signal(sig)
            break
        proc.communicate(timeout=120)
        out.unlink(missing_ok=True)
        for leftover in out.parent.glob(out.name + "*"):
            if leftover.is_dir():
                shutil.rmtree(leftover)
            else:
                leftover.unlink()
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "interrupted: the record is resumable" in err and "Traceback" not in err
    running = _running_in_group(proc.pid, wait=30.0)
    assert running == [], running                         # nothing runs on (zombies at most)
    assert RunJournal(out).exists() and not RunJournal(out).live()
    with h5py.File(out, "r") as f:
        assert f.attrs["complete"] == 0
    resumed = run_study(load_study(study, plugins), output=out)
    assert resumed.resumed >= 1 and resumed.exit_code == 0, \
        [(c.key, c.status, c.final) for c in resumed.record.cases]
    assert same_results(open_study(out), open_study(reference)) == []


def test_a_history_replaced_from_an_index_reads_as_one_history(tmp_path):
    """The runner's rule when a resumed optimiser leaves its recorded path at i: the log
    is cut at evaluation i and goes on; readers see exactly the new history."""
    from fourdp.study.record import CaseRecord
    path = tmp_path / "c.log"
    log = Log(path)
    for i in range(4):
        log.append({"t": "eval", "i": i, "x": [float(i)]})
    log.truncate(2)
    log.append({"t": "eval", "i": 2, "x": [9.0]})
    log.close()
    records, _, end = read_frames(path)
    assert [r["x"] for r in records] == [[0.0], [1.0], [9.0]] and end == path.stat().st_size
    case = CaseRecord({"key": "0000"})
    for r in records + [{"t": "eval", "i": 1, "x": [7.0]}]:   # a reader's rule is the same
        case.apply(r)
    assert [r["x"] for r in case.rows] == [[0.0], [7.0]]
