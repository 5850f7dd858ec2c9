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
(the plugin base class and the checks of what it returns), :mod:`.fitting` (a candidate
fitted with the FE in the loop), :mod:`.ranking` (information criteria, held-out
check, combinations, discretisation), :mod:`.diagnosis` (the workflow), :mod:`.report`
(Markdown and PNG), :mod:`.synthetic` (recordings from a model, and the concealed-effect
cases the tests and ``bench/diagnose.py`` share), :mod:`.contour` (a sub-package: diagnosis
on traced contours, one photo, no marker identity). The ``studyctl diagnose`` command is
:mod:`fourdp.cli.diagnose`. Candidate physics are plugins
(``fourdp_register_candidates``; the built-ins are in ``plugins/candidates.py``).
"""

from ..lazy import lazy_exports

#: the public names and their modules, imported on first use (``studyctl --help`` loads the
#: ``diagnose`` command without the FE core; a report without matplotlib until written)
_PUBLIC = {
    **dict.fromkeys(("Candidate", "Combination", "ModelContext", "Parameter"), "candidates"),
    **dict.fromkeys(("Fit", "fit"), "fitting"),
    **dict.fromkeys(("Diagnosis", "Verdict", "diagnose"), "diagnosis"),
    **dict.fromkeys(("MarkerMap", "map_markers"), "markers"),
    **dict.fromkeys(("Recording", "read_recording"), "recording"),
    **dict.fromkeys(("Location", "NoiseEstimate", "Observations", "Simulator",
                     "estimate_noise", "locate"), "residuals"),
    **dict.fromkeys(("strip_markers", "synthesize"), "synthetic"),
    "write_report": "report",
}
__getattr__, __dir__ = lazy_exports(__name__, _PUBLIC)
__all__ = sorted(_PUBLIC)
