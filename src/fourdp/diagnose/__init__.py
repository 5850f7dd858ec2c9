"""Diagnose a mismatch between a model and a recording (SPEC §5, issue 6).

When simulation and recorded marker tracks differ, locate the mismatch (where on the
part, when, in which direction, against the noise), rule out discretisation, fit candidate
missing physics with the FE model in the loop, rank them, and say honestly whether the
data can tell the explanations apart.

    from fourdp.diagnose import diagnose, write_report
    d = diagnose("model.toml", "recording.csv")
    print(d.verdict.text)
    write_report(d, "runs/diagnose")

Modules: :mod:`.recording` (read/write recordings), :mod:`.markers` (markers as material
points), :mod:`.residuals` (simulate at the frames, noise, location), :mod:`.candidates`
(the plugin base class and the fit), :mod:`.ranking` (information criteria, held-out
check, combinations, discretisation), :mod:`.diagnosis` (the workflow), :mod:`.report`
(Markdown and PNG), :mod:`.synthetic` (recordings from a model, and the concealed-effect
cases the tests and ``bench/diagnose.py`` share), :mod:`.contour` (diagnosis on traced
contours: one photo, no marker identity), :mod:`.command` (the ``diagnose`` click command,
``diagnose_command``). Candidate physics are plugins
(``fourdp_register_candidates``; the built-ins are in ``plugins/candidates.py``).
"""

from .candidates import Candidate, Combination, Fit, ModelContext, Parameter, fit
from .diagnosis import Diagnosis, Verdict, diagnose
from .markers import MarkerMap, map_markers
from .recording import Recording, read_recording
from .residuals import Location, NoiseEstimate, Observations, Simulator, estimate_noise, locate
from .synthetic import strip_markers, synthesize

__all__ = [
    "Candidate", "Combination", "Diagnosis", "Fit", "Location", "MarkerMap", "ModelContext",
    "NoiseEstimate", "Observations", "Parameter", "Recording", "Simulator", "Verdict",
    "diagnose", "estimate_noise", "fit", "locate", "map_markers", "read_recording",
    "strip_markers", "synthesize", "write_report",
]


def __getattr__(name):
    if name == "write_report":            # matplotlib only when a report is written
        from .report import write_report
        return write_report
    raise AttributeError(name)
