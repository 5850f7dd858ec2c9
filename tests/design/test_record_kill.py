"""``kill -9`` during ``studyctl design``: the record it would replace survives byte for
byte (the new one is written beside it and renamed only when complete), and the next
run removes the killed run's temporary file and writes a record equal to an
uninterrupted run's. (The study records' kill -9 test: tests/study/test_resume.py.)"""

from __future__ import annotations

import random
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from fourdp.design.record import open_design

ROOT = Path(__file__).resolve().parents[2]
STUDYCTL = Path(sys.executable).with_name("studyctl")
FILES = ("fig2_fixed.toml", "fig2c_forward.toml", "materials.toml", "calibrated.toml")


def _design(d: Path) -> list[str]:
    for name in FILES:
        shutil.copy(ROOT / "studies" / name, d / name)
    design = d / "fig2_fixed.toml"          # a finer mesh: long enough to be killed mid-run
    text = design.read_text(encoding="utf-8")
    design.write_text(text.replace("[[design.variables]]",
                                   '[design.set]\n"mesh.nodes" = [51, 13]\n\n'
                                   "[[design.variables]]", 1), encoding="utf-8")
    return [str(STUDYCTL), "design", "fig2_fixed.toml", "-o", "rec.h5"]


def test_kill_9_keeps_the_old_record_and_the_next_run_replaces_it(tmp_path):
    command = _design(tmp_path)
    subprocess.run(command, cwd=tmp_path, check=True, capture_output=True)
    record = tmp_path / "rec.h5"
    old = record.read_bytes()
    rng = random.Random(17)
    kills = 0
    for _ in range(4):
        proc = subprocess.Popen(command, cwd=tmp_path, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL)
        tmp = tmp_path / f".rec.h5.tmp-{proc.pid}"
        t0 = time.monotonic()
        while not tmp.exists() and proc.poll() is None and time.monotonic() - t0 < 60:
            time.sleep(0.01)
        time.sleep(rng.uniform(0.0, 1.0))
        proc.kill()
        proc.wait()
        now = record.read_bytes()
        if now != old:
            # the run had renamed its complete record over the old one before the kill
            # landed: the record is then the new complete one, never a partial one
            assert not tmp.exists()
            assert open_design(record).sizes["iteration"] > 0
            old = now
            continue
        kills += 1
        assert now == old                                 # untouched, still readable
        assert open_design(record).sizes["iteration"] > 0
    assert kills >= 1, "the design ended before it could be killed: make it longer"
    assert len(list(tmp_path.glob(".rec.h5.tmp-*"))) >= 1   # what kill -9 leaves
    subprocess.run(command, cwd=tmp_path, check=True, capture_output=True)
    assert list(tmp_path.glob(".rec.h5.tmp-*")) == []       # removed by the next write
    (tmp_path / "old.h5").write_bytes(old)
    new, first = open_design(record), open_design(tmp_path / "old.h5")
    for name in ("design_value", "metric", "objective", "final_position"):
        assert np.array_equal(new[name].values, first[name].values), name


def test_sigterm_stops_a_population_design_and_its_workers(tmp_path):
    """SIGTERM (``kill``, a batch scheduler's time limit) during a CMA-ES design whose
    generation runs in worker processes: one line, exit 130 (not a traceback, not
    click's "Aborted!" and 1), and no process of the run left computing."""
    command = [str(STUDYCTL), "design", str(ROOT / "studies" / "gripper_grasp_depth_design.toml"),
               "-o", "rec.h5"]
    proc = subprocess.Popen(command, cwd=tmp_path, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    # wait for the workers (studyctl, the forkserver, the resource tracker, 2 workers):
    # a kill while the forkserver is still starting them is a different matter — the
    # half-born worker prints multiprocessing's own traceback
    t0 = time.monotonic()
    while len(_alive(proc.pid)) < 5 and proc.poll() is None and time.monotonic() - t0 < 60:
        time.sleep(0.05)
    time.sleep(2.0)                          # the workers are simulating the first points
    assert proc.poll() is None               # a generation of 41 x 21 grasps takes > 10 s
    proc.terminate()
    _, err = proc.communicate(timeout=60)    # (orphaned workers would hold stderr open)
    assert proc.returncode == 130 and "interrupted" in err and "Traceback" not in err, err
    deadline = time.monotonic() + 30
    while _alive(proc.pid) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert _alive(proc.pid) == []


def _alive(pgid: int) -> list[str]:
    """The process group's processes that are not zombies."""
    ps = subprocess.run(["ps", "-o", "stat=", "-g", str(pgid)], capture_output=True,
                        text=True).stdout.split()
    return [s for s in ps if not s.startswith("Z")]
