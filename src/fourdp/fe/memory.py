"""Whether a model fits in memory, decided from its mesh size before anything is built.

A mesh too big for the machine otherwise fails late and badly: ``nodes = [100001,
100001]`` asks numpy for 75 GiB at the first array, ``[200001, 9]`` grows for minutes
past the machine's memory. :func:`too_big` compares an estimate of the peak memory of a
simulation with what the machine has (its physical memory, or a lower cgroup limit in a
container), or with ``FOURDP_MAX_MEMORY_GB`` when that is set — the way to allow more
(swap, a machine you know) or less (a shared one).

The estimate is measured, not derived: peak resident memory of ``studyctl simulate``
(``ru_maxrss``) minus the interpreter with numba and its kernels (~0.3 GB), per node,
for the element families at 2k–35k nodes (2D strips with SuperLU; 3D boxes with the
same fill as PARDISO's, 3D hex27 65 × 41 × 13: 2.2–2.7 GB measured, 3.1 GB estimated),
rounded up. It is an order of magnitude, to refuse what cannot work, not a budget.
"""

from __future__ import annotations

import os
from pathlib import Path

from ..errors import UserError

ENV = "FOURDP_MAX_MEMORY_GB"
GB = 1e9
#: the interpreter, numpy/scipy and the compiled kernels
BASE_BYTES = 0.3 * GB
#: peak bytes per mesh node of a simulation, by element (measured: see above)
BYTES_PER_NODE = {"tri3": 6e3, "quad4": 8e3, "quad9": 8e3, "hex8": 8e4, "hex27": 8e4}


def estimate_bytes(n_nodes: int, element: str) -> float:
    """The peak memory of simulating a mesh of ``n_nodes`` nodes of ``element``."""
    return BASE_BYTES + BYTES_PER_NODE[element] * n_nodes


def memory_limit() -> tuple[float, str]:
    """Bytes a model may use, and what set that limit (for the message)."""
    value = os.environ.get(ENV, "").strip()
    if value:
        try:
            gb = float(value)
        except ValueError:
            gb = float("nan")
        if not gb > 0 or gb == float("inf"):
            raise UserError(f"must be a positive number of GB, got {value!r}",
                            field=f"{ENV} (environment)")
        return gb * GB, f"{ENV} = {value}"
    return _machine_memory(), "this machine's memory"


def too_big(n_nodes: int, element: str) -> str | None:
    """Why a mesh cannot be simulated here, or None when it fits."""
    need = estimate_bytes(n_nodes, element)
    limit, what = memory_limit()
    if need <= limit:
        return None
    how = f"raise {ENV}" if what.startswith(ENV) else f"set {ENV} (GB) to allow more"
    return (f"{n_nodes:,} {element} nodes need about {need / GB:,.1f} GB to simulate, more "
            f"than {what} ({limit / GB:,.1f} GB); use fewer nodes, or {how}")


def _machine_memory() -> float:
    """Physical memory, or the container's (cgroup v2 or v1) limit when lower."""
    total = float(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    for limit_file in ("/sys/fs/cgroup/memory.max",
                       "/sys/fs/cgroup/memory/memory.limit_in_bytes"):
        try:
            text = Path(limit_file).read_text().strip()
        except OSError:
            continue
        if text.isdigit():
            total = min(total, float(text))
    return total
