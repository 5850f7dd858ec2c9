"""Files replaced whole or not at all: a temporary file beside the target, then a rename.

A record that is being written must never be what a reader (or the next run) finds after
a crash, an error or Ctrl-C: every output file is written under a hidden temporary name
in the same directory (so the rename stays on one file system), fsync'd, and moved over
the target with :func:`os.replace` only once it is complete. A failure removes the
temporary file and leaves the old target untouched; one left by a killed process (``kill
-9`` cannot clean up) is removed by the next write of the same target.
"""

from __future__ import annotations

import os
import re
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator


def fsync_dir(path: Path) -> None:
    """Make a rename in ``path`` durable (best effort: not every file system allows it)."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@contextmanager
def replacing(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path to write ``path``'s new content to. On a normal exit the
    file there replaces ``path`` atomically; on an exception it is deleted and ``path``
    is as it was. The caller closes its file before the block ends."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    _remove_stale(path)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        yield tmp
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    fsync_dir(path.parent)


def write_atomic(path: str | Path, data: bytes) -> None:
    """Write a whole file so that a reader sees the old or the new content, never a mix."""
    with replacing(path) as tmp:
        tmp.write_bytes(data)


def _remove_stale(path: Path) -> None:
    """Delete temporary files of ``path`` whose writing process no longer exists."""
    pattern = re.compile(r"^\." + re.escape(path.name) + r"\.tmp-(\d+)$")
    for other in path.parent.glob(f".{path.name}.tmp-*"):
        m = pattern.match(other.name)
        if m and int(m.group(1)) != os.getpid() and not _alive(int(m.group(1))):
            other.unlink(missing_ok=True)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:       # someone else's process
        return True
    return True
