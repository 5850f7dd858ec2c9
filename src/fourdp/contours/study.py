"""Calibrate a bilayer model on traced contours of some states, predict the others.

The study of issue 9 (studies/pnipam_pdms.toml): free PNIPAM/PDMS strips photographed at
20–60 °C, thickness ratios 1:1 and 3:1 for calibration (train), 5:1 for prediction (test).

    studyctl contours study studies/pnipam_pdms.toml

What happens (:func:`run_study`; the study file: :mod:`fourdp.contours.studyfile`):

1. the **train** folders are read (and only they): each state's contour, its thickness
   ratio and temperature (from the folder names), its traced length and descriptors
   (:mod:`fourdp.contours.measured`);
2. a **warm start** from the thick-bilayer closed form, then **least squares with the FE
   model in the loop** on the θ_tip residuals of the train states
   (:mod:`fourdp.contours.calibrate`; each state's model: :mod:`fourdp.contours.simulator`);
3. **prediction** of the test states with the fitted values (their contours are opened
   only now) and comparison with their contours (:mod:`fourdp.contours.predict`), and the
   same prediction without the test strips' traced lengths (each given the mean train
   length at its temperature, as the data-driven model knows only ratio and temperature);
4. a table per state — measured vs predicted θ_tip, mean curvature and its spread, chord,
   and the registered contour distance — beside the dataset's own data-driven model
   (:mod:`fourdp.contours.reference`), as Markdown and JSON (:mod:`fourdp.contours.report`).

Signs: θ is compared signed, in the data's own convention (Kappa's ``Point Curvature
Sign``; the reader returns y-up curves whose counter-clockwise turn equals it), with the
active layer on top of the model (y up) and the strip traversed along +x. One global sign
convention, no per-photo flip: a swelling active layer then curls the strip clockwise
(θ < 0), as the data's cold states do. The contour *distance* may allow a mirror image
(see :mod:`fourdp.contours.predict`); θ carries the sign.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..plugins import plugin_manager
from .calibrate import Calibration, calibrate
from .measured import StateData, read_states
from .predict import StateResult, evaluate_states
from .reference import file_theta, polynomial_reference
from .simulator import Simulator
from .studyfile import StudySpec


@dataclass
class StudyOutcome:
    spec: StudySpec
    calibration: Calibration
    results: list[StateResult]
    train_mae: float
    test_mae: float
    reference_mae: float | None
    reference_mae_published: float | None
    wall_time_s: float
    test_mae_without_lengths: float | None = None
    length_free: list[tuple[str, float]] = field(default_factory=list)


def run_study(spec: StudySpec, *, plugins=None, max_nfev: int | None = None,
              progress=None, length_free: bool = True) -> StudyOutcome:
    t0 = time.perf_counter()
    plugins = plugins or plugin_manager()
    cal = calibrate(spec, spec.train, plugins=plugins, max_nfev=max_nfev, progress=progress)
    # the test contours are opened only now, after the calibration has ended
    test = read_states(spec.test, spec.scale)
    sim = Simulator(spec, plugins)
    results = evaluate_states(spec, cal.values, cal.states, "train", sim=sim) + \
        evaluate_states(spec, cal.values, test, "test", sim=sim)
    ref_mae = None
    if spec.reference.get("reproduce", True):
        ref = polynomial_reference(cal.states, test)
        for r, v in zip([r for r in results if r.split == "test"], ref):
            r.reference_theta = float(v)
        ref_mae = float(np.mean([abs(r.reference_theta - file_theta(r.sd))
                                 for r in results if r.split == "test"]))

    def mae(split):
        e = [abs(r.theta_pred - r.sd.measured["theta_deg"]) for r in results
             if r.split == split]
        return float(np.mean(e)) if e else float("nan")

    outcome = StudyOutcome(spec, cal, results, mae("train"), mae("test"), ref_mae,
                           spec.reference.get("theta_mae_deg"), 0.0)
    if length_free:
        # the same prediction without the test strips' traced lengths: each test state
        # gets the mean traced length of the train states at its temperature
        errs = []
        for r in [r for r in results if r.split == "test"]:
            same_T = [s.length for s in cal.states
                      if abs(s.state.temperature_C - r.sd.state.temperature_C) < 1e-6]
            if not same_T:
                continue
            L = float(np.mean(same_T))
            proxy = StateData(r.sd.state, r.sd.points, dict(r.sd.measured, length=L))
            first = sim.run(proxy, cal.values, 1.0)
            run = sim.run(proxy, cal.values, first.traced_length / first.reference_length)
            outcome.length_free.append((r.sd.key, run.theta))
            errs.append(abs(run.theta - r.sd.measured["theta_deg"]))
        outcome.test_mae_without_lengths = float(np.mean(errs)) if errs else None
    outcome.wall_time_s = time.perf_counter() - t0
    return outcome
