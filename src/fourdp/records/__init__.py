"""fourdp's records read by kind: which of its HDF5 files a path holds (:mod:`.kind`), and
any of them written as fields for ParaView (:mod:`.export`)."""

from __future__ import annotations

from .kind import KINDS, record_kind

__all__ = ["KINDS", "record_kind"]
