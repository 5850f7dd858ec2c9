"""Calibration uncertainty carried through to a design's predicted metric.

A design made with a calibrated parameter inherits the scatter of the calibration
experiment. Here that scatter — the measured calibration metric (the calibration
design's target) and any model input such as E, each read as a relative standard
deviation — is propagated to the metric of the designed part, the design variable held
at its nominal optimum (the part that was built). Each sample of the inputs p is
recalibrated, then the designed part is simulated:

    c(p)  solves  D_cal(c; p) = d_measured(p)          (the calibration, e.g. c_g)
    D(p)  =  D_des(x*, c(p); p)                          (the built design x*, e.g. l*)

Two ways, one checking the other:

* **linearised**: central finite differences of D_cal and D_des in c and in each input,
  chained through the calibration (∂c/∂d_meas = 1/∂D_cal/∂c,
  ∂c/∂q = −(∂D_cal/∂q)/(∂D_cal/∂c)), σ_D² = Σ_i (∂D/∂p_i · σ_i)²;
* **Monte Carlo**: seeded normal samples of p, each recalibrated by a secant search
  started from the nominal c with the nominal slope, then simulated.

The result is set beside repeated measurements of the built part (mean ± sd): the
difference is "within the calibration's uncertainty" when it is no larger than
``coverage`` (default 2) predicted standard deviations.

The calibration design has one parameter (a variable may set it in several tables with
``paths = [...]``, like the five EAP layers' c_g). Inputs given by model paths are
changed in both the calibration and the design model.

From the command line (the file format is :func:`load_uncertainty`'s)::

    studyctl uncertainty studies/gripper_uncertainty.toml [--json] [--method linear]
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ..config import load_toml
from ..design import paths
from ..design.designfile import DesignSpec, load_design
from ..design.loop import run_design
from ..errors import SolverError, UserError
from ..modelfile import build_model
from ..plugins.checks import metric_value
from ..plugins import Plugins, plugin_manager

METHODS = ("linear", "monte_carlo", "both")


@dataclass(frozen=True)
class Input:
    """An uncertain input: the calibration target (``paths`` empty) or model fields
    (all ``paths`` scaled together), with its relative standard deviation."""

    name: str
    relative_sd: float
    paths: tuple[str, ...] = ()

    @property
    def is_target(self) -> bool:
        return not self.paths


@dataclass
class UncertaintySpec:
    name: str
    calibration: DesignSpec
    design: DesignSpec
    inputs: list[Input]
    design_x: np.ndarray | None = None        # the built design; None: run the design
    method: str = "both"
    samples: int = 48
    seed: int = 0
    measured: np.ndarray | None = None
    coverage: float = 2.0
    step: float = 0.01                        # relative finite-difference step


@dataclass
class UncertaintyResult:
    """What :func:`propagate` found (metric values in the design metric's unit)."""

    name: str
    parameter: str                   # the calibrated parameter's path(s)
    c_nominal: float
    design_x: np.ndarray
    nominal: float                   # D at the nominal inputs
    unit: str
    inputs: list[Input]
    nominal_inputs: dict[str, float]
    linear_sd: float | None = None
    sensitivities: dict[str, float] = field(default_factory=dict)   # ∂D/∂p_i · σ_i
    dc_dinput: dict[str, float] = field(default_factory=dict)       # ∂c/∂p_i · σ_i
    mc_mean: float | None = None
    mc_sd: float | None = None
    mc_samples: np.ndarray | None = None     # (n, n_inputs) sampled inputs
    mc_c: np.ndarray | None = None
    mc_values: np.ndarray | None = None
    measured: np.ndarray | None = None
    coverage: float = 2.0
    simulations: int = 0
    wall_time_s: float = 0.0

    @property
    def predicted_sd(self) -> float:
        """The Monte Carlo spread where there is one, else the linearised one."""
        return self.mc_sd if self.mc_sd is not None else self.linear_sd

    @property
    def predicted(self) -> float:
        return self.mc_mean if self.mc_mean is not None else self.nominal

    @property
    def mc_sd_error(self) -> float | None:
        """Standard error of the Monte Carlo sd, sd/√(2(n − 1)) (normal samples)."""
        if self.mc_sd is None or self.mc_values is None or len(self.mc_values) < 2:
            return None
        return self.mc_sd / math.sqrt(2.0 * (len(self.mc_values) - 1))

    def comparison(self) -> dict | None:
        """Measured mean ± sd against the prediction, and whether the difference lies
        within ``coverage`` predicted standard deviations (and within the combined
        uncertainty of prediction and measured mean, sd/√n)."""
        if self.measured is None or len(self.measured) == 0:
            return None
        m = np.asarray(self.measured, float)
        mean = float(m.mean())
        sd = float(m.std(ddof=1)) if len(m) > 1 else 0.0
        diff = mean - self.predicted
        s_pred = self.predicted_sd
        s_comb = math.hypot(s_pred, sd / math.sqrt(len(m)))
        return {"measured_mean": mean, "measured_sd": sd, "n": int(len(m)),
                "difference": diff,
                "z_prediction": diff / s_pred if s_pred > 0 else math.copysign(math.inf, diff),
                "z_combined": diff / s_comb if s_comb > 0 else math.copysign(math.inf, diff),
                "within_calibration_uncertainty": bool(abs(diff) <= self.coverage * s_pred),
                "within_combined_uncertainty": bool(abs(diff) <= self.coverage * s_comb)}

    def summary(self) -> dict:
        out = {"name": self.name, "parameter": self.parameter, "c_nominal": self.c_nominal,
               "design_x": [float(v) for v in self.design_x], "unit": self.unit,
               "nominal": self.nominal,
               "inputs": {i.name: {"nominal": self.nominal_inputs[i.name],
                                   "relative_sd": i.relative_sd} for i in self.inputs},
               "linear_sd": self.linear_sd, "contributions": self.sensitivities,
               "c_sd_contributions": self.dc_dinput,
               "mc_mean": self.mc_mean, "mc_sd": self.mc_sd, "mc_sd_error": self.mc_sd_error,
               "mc_n": None if self.mc_values is None else int(len(self.mc_values)),
               "coverage": self.coverage, "simulations": self.simulations,
               "wall_time_s": self.wall_time_s}
        cmp = self.comparison()
        if cmp is not None:
            out["comparison"] = cmp
        return out


# --- evaluating the two models -----------------------------------------------------------

class _Evaluator:
    """Final metric of a design spec's model with some paths set; cached, counted."""

    def __init__(self, spec: DesignSpec, plugins: Plugins):
        self.spec, self.plugins = spec, plugins
        self.cache: dict = {}
        self.runs = 0

    def __call__(self, values: dict[str, float]) -> float:
        key = tuple(sorted((k, round(float(v), 14)) for k, v in values.items()))
        if key not in self.cache:
            data = paths.with_values(self.spec.model_data, values)
            ms = build_model(data, self.spec.model_source, self.plugins)
            result = ms.model.simulate(ms.times, ms.options)
            self.cache[key] = metric_value(self.spec.metric, result.positions, ms.model,
                                           result.times)
            self.runs += 1
        return self.cache[key]


def _input_values(inp: Input, spec: DesignSpec, scale: float) -> dict[str, float]:
    return {p: paths.get_number(spec.model_data, p) * scale for p in inp.paths}


def propagate(spec: UncertaintySpec, plugins: Plugins | None = None,
              progress=None) -> UncertaintyResult:
    """Propagate the inputs' scatter to the designed part's metric (module docstring).

    ``progress(message)`` is told about each stage and Monte Carlo sample.
    """
    plugins = plugins or plugin_manager()
    say = progress or (lambda message: None)
    t0 = time.perf_counter()
    cal, des = spec.calibration, spec.design
    cpaths = [p for v in cal.variables for p in v.paths]
    lo, hi = cal.variables[0].lower, cal.variables[0].upper
    f_cal, f_des = _Evaluator(cal, plugins), _Evaluator(des, plugins)
    n_design_runs = 0

    # nominal calibration (the calibration design, as `studyctl design` runs it)
    say("nominal calibration")
    out = run_design(cal, plugins)
    if not out.reached:
        raise UserError(f"the nominal calibration did not reach its target: {out.message}",
                        file=str(cal.source))
    c0 = float(out.x[0])
    cal_runs = out.simulations
    if spec.design_x is None:
        say("nominal design")
        data = paths.with_values(des.model_data, {p: c0 for p in cpaths})
        d_out = run_design(replace(des, model_data=data), plugins)
        if not d_out.reached:
            raise UserError(f"the nominal design did not reach its target: {d_out.message}",
                            file=str(des.source))
        design_x = np.asarray(d_out.x, float)
        n_design_runs = d_out.simulations
    else:
        design_x = np.asarray(spec.design_x, float)
    xvals = {v.path: float(x) for v, x in zip(des.variables, design_x)}
    target0 = float(cal.target)
    nominal_inputs = {i.name: (target0 if i.is_target else
                               paths.get_number(cal.model_data, i.paths[0]))
                      for i in spec.inputs}

    def cal_at(c, scales):
        vals = {p: c for p in cpaths}
        for inp, s in zip(spec.inputs, scales):
            vals.update(_input_values(inp, cal, s))
        return f_cal(vals)

    def des_at(c, scales):
        vals = {p: c for p in cpaths} | xvals
        for inp, s in zip(spec.inputs, scales):
            vals.update(_input_values(inp, des, s))
        return f_des(vals)

    ones = np.ones(len(spec.inputs))
    nominal = des_at(c0, ones)
    result = UncertaintyResult(spec.name, ", ".join(cpaths), c0, design_x, nominal,
                               type(des.metric).unit, list(spec.inputs), nominal_inputs,
                               measured=spec.measured, coverage=spec.coverage)

    # slopes in c (needed by both methods: the linearisation, and the secant's start)
    h = spec.step * abs(c0) if c0 != 0 else spec.step
    say("finite differences in the calibrated parameter")
    dcal_dc = (cal_at(c0 + h, ones) - cal_at(c0 - h, ones)) / (2 * h)
    ddes_dc = (des_at(c0 + h, ones) - des_at(c0 - h, ones)) / (2 * h)
    if dcal_dc == 0:
        raise UserError(f"the calibration metric does not change with {cpaths[0]}: it cannot "
                        "be calibrated", file=str(cal.source))

    if spec.method in ("linear", "both"):
        total = 0.0
        for k, inp in enumerate(spec.inputs):
            sigma = inp.relative_sd * nominal_inputs[inp.name]
            if inp.is_target:
                dc = 1.0 / dcal_dc
                dD = ddes_dc * dc
            else:
                say(f"finite differences in {inp.name}")
                e = ones.copy()
                e[k] += spec.step
                e2 = ones.copy()
                e2[k] -= spec.step
                dq = 2 * spec.step * nominal_inputs[inp.name]
                dcal_dq = (cal_at(c0, e) - cal_at(c0, e2)) / dq
                ddes_dq = (des_at(c0, e) - des_at(c0, e2)) / dq
                dc = -dcal_dq / dcal_dc
                dD = ddes_dq + ddes_dc * dc
            result.sensitivities[inp.name] = float(dD * sigma)
            result.dc_dinput[inp.name] = float(dc * sigma)
            total += (dD * sigma) ** 2
        result.linear_sd = math.sqrt(total)

    if spec.method in ("monte_carlo", "both"):
        rng = np.random.default_rng(spec.seed)
        rel = np.array([i.relative_sd for i in spec.inputs])
        z = rng.standard_normal((spec.samples, len(spec.inputs)))
        scales = 1.0 + z * rel
        if np.any(scales <= 0):
            raise UserError("a relative sd this large samples non-positive inputs; the normal "
                            "model needs relative_sd well below 1")
        cs, values = np.empty(spec.samples), np.empty(spec.samples)
        for n in range(spec.samples):
            s = scales[n]
            target = target0 * np.prod([si for si, inp in zip(s, spec.inputs) if inp.is_target])
            model_scales = np.array([1.0 if inp.is_target else si
                                     for si, inp in zip(s, spec.inputs)])
            cs[n] = _recalibrate(lambda c: cal_at(c, model_scales) - target, c0, dcal_dc,
                                 lo, hi, tol=1e-6 * max(abs(target), 1e-12))
            values[n] = des_at(cs[n], model_scales)
            say(f"sample {n + 1}/{spec.samples}: c = {cs[n]:.6g}, D = {values[n]:.6g}")
        result.mc_samples = scales * np.array([nominal_inputs[i.name] for i in spec.inputs])
        result.mc_c, result.mc_values = cs, values
        result.mc_mean = float(values.mean())
        result.mc_sd = float(values.std(ddof=1)) if spec.samples > 1 else 0.0

    result.simulations = cal_runs + n_design_runs + f_cal.runs + f_des.runs
    result.wall_time_s = time.perf_counter() - t0
    return result


def _recalibrate(residual, c0: float, slope: float, lo: float, hi: float, tol: float,
                 max_iter: int = 20) -> float:
    """Root of ``residual`` near c0: secant steps started with the nominal slope, Brent
    inside the calibration bounds if they do not converge."""
    from scipy import optimize
    x0, r0 = c0, residual(c0)
    if abs(r0) <= tol:
        return x0
    x1 = float(np.clip(x0 - r0 / slope, lo, hi))
    for _ in range(max_iter):
        r1 = residual(x1)
        if abs(r1) <= tol:
            return x1
        if r1 == r0:
            break
        x0, r0, x1 = x1, r1, float(np.clip(x1 - r1 * (x1 - x0) / (r1 - r0), lo, hi))
    try:
        return float(optimize.brentq(residual, lo, hi, xtol=1e-12 * max(abs(c0), 1.0)))
    except ValueError:
        raise SolverError("recalibration failed: no root of the calibration residual "
                          f"inside [{lo:g}, {hi:g}] for this sample") from None


# --- the file ---------------------------------------------------------------------------

def load_uncertainty(path: str | Path, plugins: Plugins | None = None) -> UncertaintySpec:
    """Read an uncertainty file::

        [uncertainty]
        name = "gripper_uncertainty"
        calibration = "gripper_calibrate.toml"   # design file: the calibration
        design = "gripper_design.toml"           # design file: the designed part
        design_value = 32.85                     # optional: the built design (else: run it)
        method = "both"                          # linear | monte_carlo | both
        samples = 48                             # Monte Carlo samples
        seed = 1                                 # of numpy's default generator
        coverage = 2.0                           # "within" = |difference| <= coverage · sd
        measured = [14.592, 15.104]              # the built part's measured metric
        [[uncertainty.inputs]]
        name = "d_measured"                      # no paths: the calibration target
        relative_sd = 0.0212
        [[uncertainty.inputs]]
        name = "E"
        paths = ["materials.eap_1.E", ...]       # scaled together, in both models
        relative_sd = 0.0822
    """
    plugins = plugins or plugin_manager()
    path = Path(path)
    top = load_toml(path)
    ut = top.table("uncertainty")
    name = ut.string("name", path.stem)
    specs = {}
    for key in ("calibration", "design"):
        f = path.parent / ut.string(key)
        if not f.is_file():
            raise ut.error(key, f"design file {f} not found")
        specs[key] = load_design(f, plugins)
    cal = specs["calibration"]
    cb = {(v.lower, v.upper) for v in cal.variables}
    if len(cb) != 1:
        raise ut.error("calibration", "the calibration's variables must share their bounds: "
                       "they are one parameter")
    design_x = None
    if "design_value" in ut:
        design_x = np.array(ut.vector("design_value", length=len(specs["design"].variables)))
    method = ut.string("method", "both", choices=METHODS)
    samples = ut.integer("samples", 48, minimum=2)
    seed = ut.integer("seed", 0, minimum=0)
    coverage = ut.number("coverage", 2.0, positive=True)
    step = ut.number("step", 0.01, positive=True)
    measured = np.array(ut.vector("measured")) if "measured" in ut else None
    inputs = []
    for it in ut.tables("inputs", []):
        iname = it.string("name")
        if iname in [i.name for i in inputs]:
            raise it.error("name", f"input {iname!r} is named twice")
        rsd = it.number("relative_sd", nonnegative=True, below=0.5)
        plist = it.raw("paths", [])
        if isinstance(plist, str):
            plist = [plist]
        if not isinstance(plist, list) or not all(isinstance(p, str) for p in plist):
            raise it.error("paths", f"must be a list of model paths, got {plist!r}")
        for p in plist:
            for s in specs.values():
                try:
                    paths.get_number(s.model_data, p)
                except UserError as exc:
                    raise it.error("paths", exc.message) from None
        it.finish()
        inputs.append(Input(iname, rsd, tuple(plist)))
    if sum(i.is_target for i in inputs) > 1:
        raise ut.error("inputs", "only one input can be the calibration target (no paths)")
    ut.finish()
    top.finish()
    return UncertaintySpec(name, cal, specs["design"], inputs, design_x, method, samples,
                           seed, measured, coverage, step)


def format_report(res: UncertaintyResult) -> str:
    """The table the command line prints."""
    u = res.unit
    lines = [f"{res.name}: calibration scatter → designed part's metric",
             f"  calibrated {res.parameter.split(',')[0]} (nominal) = {res.c_nominal:.6g}",
             f"  built design x* = {', '.join(f'{v:.6g}' for v in res.design_x)}",
             f"  D at nominal inputs = {res.nominal:.4f} {u}",
             "  input            nominal    rel. sd   → sd of c      → sd of D"]
    for i in res.inputs:
        lines.append(f"  {i.name:<15} {res.nominal_inputs[i.name]:>9.5g}  {i.relative_sd:>8.2%}"
                     f"   {res.dc_dinput.get(i.name, float('nan')):>+12.4g}"
                     f"   {res.sensitivities.get(i.name, float('nan')):>+10.4f} {u}")
    if res.linear_sd is not None:
        lines.append(f"  linearised:   D = {res.nominal:.3f} ± {res.linear_sd:.3f} {u}")
    if res.mc_sd is not None:
        lines.append(f"  Monte Carlo:  D = {res.mc_mean:.3f} ± {res.mc_sd:.3f} {u} "
                     f"(n = {len(res.mc_values)}, sd ± {res.mc_sd_error:.3f})")
    cmp = res.comparison()
    if cmp is not None:
        lines += [f"  measured:     D = {cmp['measured_mean']:.3f} ± {cmp['measured_sd']:.3f} "
                  f"{u} (n = {cmp['n']})",
                  f"  difference measured − predicted = {cmp['difference']:+.3f} {u} "
                  f"= {cmp['z_prediction']:+.2f} predicted sd "
                  f"({cmp['z_combined']:+.2f} with the measured mean's standard error)",
                  f"  within the calibration's uncertainty (|diff| ≤ {res.coverage:g} sd): "
                  + ("yes" if cmp["within_calibration_uncertainty"] else "no")
                  + "; within the combined: "
                  + ("yes" if cmp["within_combined_uncertainty"] else "no")]
    lines.append(f"  {res.simulations} simulations, {res.wall_time_s:.1f} s")
    return "\n".join(lines)
