"""Diagnosis on traced contours: one photo per state, no marker identity (issue 9 item 4).

A traced contour (a Kappa export or an ``x,y`` CSV, :mod:`fourdp.contours.io`) says
where the strip lies in one photo, but not which material point is where. So the
residual is not "marker minus simulated marker" but the **signed point-to-curve
distance** from the contour to the simulated traced line after the rigid registration
that fits best, located by the **arc length along the contour**; the candidate fits,
ranking and held-out check are the marker diagnosis's. On top, what a shape can say and
a marker track cannot: contact the model leaves out, the curvature along the strip, and
what one photo per state cannot decide, in plain words.

Modules: :mod:`.stations` (which files are contours, the stations along one, the model
seen through them), :mod:`.contact` (touching ends, a self-penetrating simulation),
:mod:`.curvature` (κ(s) of the photo against the model's, signatures of the causes),
:mod:`.diagnosis` (the workflow and its verdict), :mod:`.report` (Markdown, JSON and
PNG), :mod:`.study` (the PNIPAM/PDMS states from a ``[diagnose]`` file).

``studyctl contours diagnose studies/diagnose_pnipam/diagnose.toml`` diagnoses the
PNIPAM/PDMS states (model and calibrated values from the calibration study) and writes a
report per state; ``studyctl diagnose MODEL.toml CONTOUR.csv --scale S --noise σ`` one
contour against one model file.
"""

from __future__ import annotations

from .contact import Contact, _end_gaps, contact_check, self_crossings
from .curvature import PROFILE_SAMPLES, CurvatureAnalysis, Signature, curvature_analysis
from .diagnosis import TIME_COURSE, ContourDiagnosis, diagnose_contour
from .report import contour_markdown, write_contour_report
from .stations import STATIONS, ContourSimulated, ContourSimulator, contour_stations, \
    is_contour_file, match_length
from .study import ContourStudy, load_contour_study, run_contour_study, study_states, \
    summary_markdown, write_calibration

__all__ = ["PROFILE_SAMPLES", "STATIONS", "TIME_COURSE", "Contact", "ContourDiagnosis",
           "ContourSimulated", "ContourSimulator", "ContourStudy", "CurvatureAnalysis",
           "Signature", "contact_check", "contour_markdown", "contour_stations",
           "curvature_analysis", "diagnose_contour", "is_contour_file", "load_contour_study",
           "match_length", "run_contour_study", "self_crossings", "study_states",
           "summary_markdown", "write_calibration", "write_contour_report",
           "_end_gaps"]         # private, but the tests check it against closed forms
