"""Design studies: sweeps of inverse designs, every iteration recorded, resumable.

    studyctl run studies/table1.toml      # → runs/table1.h5 (resumes if interrupted)
    studyctl status runs/table1.h5
    studyctl table runs/table1.h5 --csv table1.csv --markdown table1.md

One module per concept: :mod:`.studyfile` (the TOML format and its checks),
:mod:`.sweep` (axes → cases), :mod:`.case` (one case on a worker), :mod:`.executors`
(serial, processes, Dask), :mod:`.journal` (the crash-safe run journal),
:mod:`.record` (the HDF5 record and :func:`open_study`), :mod:`.runner` (run and
resume), :mod:`.progress`, :mod:`.status`, :mod:`.tables` (paper-style tables).
"""

from .record import open_study
from .runner import (EXIT_CASES_FAILED, EXIT_INTERRUPTED, EXIT_OK, EXIT_OUT_OF_REACH,
                     RunResult, run_study)
from .status import study_status
from .studyfile import StudySpec, load_study

__all__ = ["EXIT_CASES_FAILED", "EXIT_INTERRUPTED", "EXIT_OK", "EXIT_OUT_OF_REACH",
           "RunResult", "StudySpec", "load_study", "open_study", "run_study", "study_status"]
