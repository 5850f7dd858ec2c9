"""Which of fourdp's HDF5 files a path holds: a simulation result (``studyctl simulate``),
a design record (``studyctl design``) or a study record (``studyctl run``) — so that a
command taking any of them (``plot``, ``export``, ``serve``) reads each the right way."""

from __future__ import annotations

from pathlib import Path

from ..study.manifest import FORMAT as STUDY_FORMAT

KINDS = ("result", "design", "study")


def record_kind(path: str | Path) -> str | None:
    """``"result"``, ``"design"`` or ``"study"``; None for a missing, non-HDF5 or other
    file."""
    import h5py
    try:
        with h5py.File(path, "r") as f:
            if f.attrs.get("format") == STUDY_FORMAT:
                return "study"
            if "design" in f:
                return "design"
            if "position" in f and "reference_position" in f and "time" in f:
                return "result"
    except OSError:
        pass
    return None
