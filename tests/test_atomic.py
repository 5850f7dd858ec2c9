"""fourdp.atomic: a file is replaced by a complete new one or stays as it was."""

import os
import subprocess
import sys

import pytest

from fourdp.atomic import replacing, write_atomic


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    target = tmp_path / "rec.h5"
    target.write_bytes(b"old complete record")
    with pytest.raises(RuntimeError):
        with replacing(target) as tmp:
            tmp.write_bytes(b"half")
            raise RuntimeError("the design failed")
    assert target.read_bytes() == b"old complete record"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rec.h5"]


def test_interrupt_also_keeps_the_old_file(tmp_path):
    target = tmp_path / "rec.h5"
    target.write_bytes(b"old")
    with pytest.raises(KeyboardInterrupt):
        with replacing(target) as tmp:
            tmp.write_bytes(b"new")
            raise KeyboardInterrupt
    assert target.read_bytes() == b"old" and len(list(tmp_path.iterdir())) == 1


def test_success_replaces_and_creates_the_directory(tmp_path):
    target = tmp_path / "runs" / "rec.h5"
    write_atomic(target, b"first")
    write_atomic(target, b"second")
    assert target.read_bytes() == b"second"
    assert [p.name for p in target.parent.iterdir()] == ["rec.h5"]


def test_a_killed_writers_temporary_is_removed_by_the_next_write(tmp_path):
    """``kill -9`` cannot clean up: the next write of the same target removes the
    temporary of a process that no longer exists, and never a living one's."""
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True).stdout.strip()
    target = tmp_path / "rec.h5"
    stale = tmp_path / f".rec.h5.tmp-{dead}"
    stale.write_bytes(b"torn")
    alive = tmp_path / f".rec.h5.tmp-{os.getppid()}"      # our parent: still running
    alive.write_bytes(b"someone else's")
    write_atomic(target, b"new")
    assert not stale.exists() and alive.exists() and target.read_bytes() == b"new"
