"""The run journal: the part of a study record that survives ``kill -9``.

HDF5 is not crash-safe — a process killed while h5py writes can leave a file that no
longer opens — so while a study runs, the truth is an append-only journal beside the
record, ``runs/<name>.h5.journal/``:

    manifest.json      the study as run: files' text, hash, axes, cases (written once,
                       atomically: temp file, fsync, rename)
    lock               held (flock) by the one ``studyctl run`` writing this journal
    sessions.log       one record per run session (start, end, executor, outcome)
    cases/<key>.log    one record per event of a case: start, every evaluation, the end

A ``.log`` file is a sequence of frames ``magic (4 bytes) · length (u32) · crc32 (u32) ·
JSON payload``, each appended with ``write`` + ``fsync`` before the event counts as
recorded. A process killed mid-append leaves a torn last frame: readers stop at the first
frame whose magic, length or checksum is wrong, and the writer cuts the file back to the
last whole frame before appending again. So a record is either entirely there or not at
all, and nothing after a bad frame is trusted. Floats go through JSON's ``repr``, which
round-trips float64 exactly — a replayed evaluation is bit-identical to the simulated one.

Evaluation records carry everything a replay needs to stand for the simulation (every
metric and, from a sensitivity run, the jacobians: :mod:`fourdp.study.case`) and their
index ``i`` in the case's history; one whose index is
below the number already recorded replaces the history from there on (a resumed
optimiser that took another path), so the log always reads as one history.

The HDF5 record (:mod:`fourdp.study.record`) is rewritten from this journal atomically
(temp file + ``os.replace``); when every case has finished, the journal is removed and
the HDF5 file alone is the record.
"""

from __future__ import annotations

import fcntl
import json
import os
import shutil
import struct
import zlib
from pathlib import Path

from ..atomic import fsync_dir, write_atomic
from ..errors import UserError
from .manifest import check_manifest

MAGIC = b"4DPj"
_FRAME = struct.Struct("<4sII")


def read_frames(path: Path) -> tuple[list[dict], list[int], int]:
    """The whole records of a log, the byte offset of each, and where the last whole
    record ends (a torn or corrupt tail is ignored)."""
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return [], [], 0
    records, offsets, pos = [], [], 0
    while pos + _FRAME.size <= len(data):
        magic, length, crc = _FRAME.unpack_from(data, pos)
        start, end = pos + _FRAME.size, pos + _FRAME.size + length
        if magic != MAGIC or end > len(data) or zlib.crc32(data[start:end]) != crc:
            break
        try:
            record = json.loads(data[start:end])
        except ValueError:
            break
        records.append(record)
        offsets.append(pos)
        pos = end
    return records, offsets, pos


class Log:
    """One append-only file of framed JSON records, opened for appending."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self.records, self.offsets, end = read_frames(self.path)
        self._file = open(self.path, "ab")    # O_APPEND: every write goes to the end
        if self._file.tell() != end:          # a torn frame from a killed writer
            self._file.truncate(end)
            os.fsync(self._file.fileno())
        self._end = end

    def append(self, record: dict) -> None:
        payload = json.dumps(record, separators=(",", ":")).encode()
        frame = _FRAME.pack(MAGIC, len(payload), zlib.crc32(payload)) + payload
        self._file.write(frame)
        self._file.flush()
        os.fsync(self._file.fileno())
        self.records.append(record)
        self.offsets.append(self._end)
        self._end += len(frame)

    def truncate(self, n: int) -> None:
        """Keep the first ``n`` records."""
        if n >= len(self.records):
            return
        self._end = self.offsets[n]
        self._file.flush()
        self._file.truncate(self._end)
        self._file.seek(self._end)            # (a file created here is not in append mode)
        os.fsync(self._file.fileno())
        del self.records[n:], self.offsets[n:]

    def close(self) -> None:
        self._file.close()


class RunJournal:
    """The journal directory of one study record (``<record>.journal``)."""

    def __init__(self, record_path: str | Path):
        record_path = Path(record_path)
        self.dir = record_path.with_name(record_path.name + ".journal")
        self._lock_fd: int | None = None
        self._logs: dict[str, Log] = {}

    # -- existence and the manifest --------------------------------------------------------
    def exists(self) -> bool:
        return (self.dir / "manifest.json").is_file()

    def create(self, manifest: dict) -> None:
        """A new, empty journal for ``manifest`` (the directory must not hold one)."""
        (self.dir / "cases").mkdir(parents=True, exist_ok=True)
        self.lock()
        write_atomic(self.dir / "manifest.json",
                     json.dumps(manifest, separators=(",", ":")).encode())
        fsync_dir(self.dir.parent)

    def manifest(self) -> dict:
        path = self.dir / "manifest.json"
        try:
            manifest = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise UserError(f"the run journal's manifest cannot be read ({exc}); start again "
                            "with --restart", file=str(self.dir)) from None
        return check_manifest(manifest, str(path))

    # -- the writer's lock ------------------------------------------------------------------
    def lock(self) -> None:
        """Become the one writer; a second ``studyctl run`` of the same record is refused."""
        if self._lock_fd is not None:
            return
        self.dir.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.dir / "lock", os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            owner = os.read(fd, 200).decode(errors="replace").strip()
            os.close(fd)
            raise UserError(f"another studyctl run is writing this record ({owner or 'pid ?'});"
                            " wait for it or stop it first", file=str(self.dir.parent /
                                                                         self.dir.stem)) from None
        os.ftruncate(fd, 0)
        os.write(fd, f"pid {os.getpid()} on {os.uname().nodename}".encode())
        self._lock_fd = fd

    def live(self) -> bool:
        """Whether a run holds the lock now (for ``studyctl status``)."""
        if self._lock_fd is not None:
            return True
        try:
            fd = os.open(self.dir / "lock", os.O_RDONLY)
        except OSError:
            return False
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            return True
        finally:
            os.close(fd)
        return False

    def unlock(self) -> None:
        if self._lock_fd is not None:
            os.close(self._lock_fd)
            self._lock_fd = None

    # -- logs -------------------------------------------------------------------------------
    def case_records(self, key: str) -> list[dict]:
        if key in self._logs:
            return list(self._logs[key].records)
        return read_frames(self.dir / "cases" / f"{key}.log")[0]

    def session_records(self) -> list[dict]:
        if "sessions" in self._logs:
            return list(self._logs["sessions"].records)
        return read_frames(self.dir / "sessions.log")[0]

    def case_log(self, key: str) -> Log:
        if key not in self._logs:
            self._logs[key] = Log(self.dir / "cases" / f"{key}.log")
        return self._logs[key]

    def session_log(self) -> Log:
        if "sessions" not in self._logs:
            self._logs["sessions"] = Log(self.dir / "sessions.log")
        return self._logs["sessions"]

    def close(self) -> None:
        for log in self._logs.values():
            log.close()
        self._logs.clear()
        self.unlock()

    def remove(self) -> None:
        """Delete the journal (its record is complete); the caller holds the lock."""
        for log in self._logs.values():
            log.close()
        self._logs.clear()
        shutil.rmtree(self.dir, ignore_errors=True)
        self.unlock()
        fsync_dir(self.dir.parent)
