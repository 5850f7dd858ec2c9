"""Fit a hydrogel's free-swelling kinetics to a measured strain history.

``studyctl fit-strain DATA.csv`` reads a CSV of ``time`` (s) and ``strain`` (engineering
strain of a free sample; ``#`` lines are comments, rows with an empty strain are missing
observations) and fits the hydrogel plugin's exponential forms:

* ``exp``    u(t) = u∞ (1 − e^(−t/τ))                                  (2 parameters)
* ``biexp``  u(t) = u∞ [(1 − w)(1 − e^(−t/τ)) + w (1 − e^(−t/τ₂))],  τ < τ₂   (4)
  — two time constants, as Momeni et al. (the paper's ref. 19) fit swelling hydrogels;

by least squares (several starts for ``biexp``), with 1-sd parameter errors from the
Jacobian. ``--form auto`` fits both and keeps the one with the lower BIC
(n ln(RSS/n) + k ln n), saying why (ΔBIC, and the AIC beside it). It writes a material
TOML (``[materials.<name>]`` with ``model = "hydrogel"`` and the swelling fields only:
include it after the file that gives E, ν, viscosity, density) and a PNG of the data,
the fits and the residuals.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import UserError
from ..viz.figures import pyplot, save_figure

FORMS = ("exp", "biexp")
N_PARAMS = {"exp": 2, "biexp": 4}


@dataclass
class StrainData:
    time: np.ndarray        # s
    strain: np.ndarray      # engineering strain (–)
    source: str


@dataclass
class Fit:
    """One fitted form: parameters (u_inf, tau [s], tau2 [s], weight2), their 1-sd errors,
    and the goodness of fit."""

    form: str
    params: dict
    sd: dict
    rss: float
    n: int
    residuals: np.ndarray = field(repr=False)

    @property
    def k(self) -> int:
        return N_PARAMS[self.form]

    @property
    def aic(self) -> float:
        return self.n * math.log(max(self.rss, 1e-300) / self.n) + 2 * self.k

    @property
    def bic(self) -> float:
        return self.n * math.log(max(self.rss, 1e-300) / self.n) + self.k * math.log(self.n)

    @property
    def rms(self) -> float:
        return math.sqrt(self.rss / self.n)

    def predict(self, t) -> np.ndarray:
        p = self.params
        return swelling(np.asarray(t, float), p["u_inf"], p["tau"], p.get("tau2"),
                        p.get("weight2", 0.0))

    def summary(self) -> dict:
        return {"form": self.form, "params": self.params, "sd": self.sd, "rss": self.rss,
                "rms": self.rms, "n": self.n, "aic": self.aic, "bic": self.bic}


def swelling(t, u_inf, tau, tau2=None, weight2=0.0):
    """The hydrogel plugin's exponential form (its ``stimulus_strain`` for one axis),
    vectorised over t (clipped at 0: no swelling before the stimulus)."""
    t = np.maximum(t, 0.0)
    shape = (1.0 - weight2) * (1.0 - np.exp(-t / tau))
    if weight2:
        shape = shape + weight2 * (1.0 - np.exp(-t / tau2))
    return u_inf * shape


# --- reading ----------------------------------------------------------------------------

def read_strain_csv(path: str | Path) -> StrainData:
    """``time,strain`` (more columns are ignored); errors name the file, line and column."""
    path = Path(path)
    where = str(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise UserError("file not found", file=where) from None
    except OSError as exc:
        raise UserError(f"cannot read ({exc.strerror})", file=where) from None
    lines = [(n, line) for n, line in enumerate(text.splitlines(), 1)
             if line.strip() and not line.lstrip().startswith("#")]
    if not lines:
        raise UserError("no header line: needs columns time (s) and strain", file=where)
    rows = list(csv.reader(line for _, line in lines))
    header = [h.strip() for h in rows[0]]
    missing = [c for c in ("time", "strain") if c not in header]
    if missing:
        raise UserError(f"needs columns 'time' (s) and 'strain'; missing "
                        f"{', '.join(repr(m) for m in missing)} (header has: "
                        f"{', '.join(header)})", file=where, line=lines[0][0],
                        field=missing[0])
    it, iu = header.index("time"), header.index("strain")
    times, strains = [], []
    for (lineno, _), row in zip(lines[1:], rows[1:]):
        cells = [c.strip() for c in row] + [""] * len(header)
        if not cells[iu]:
            continue                                  # a missing observation
        values = []
        for col, i in (("time", it), ("strain", iu)):
            try:
                v = float(cells[i])
            except ValueError:
                raise UserError(f"{cells[i]!r} is not a number", file=where, line=lineno,
                                field=col) from None
            if not math.isfinite(v):
                raise UserError(f"{cells[i]!r} is not finite", file=where, line=lineno,
                                field=col)
            values.append(v)
        if times and values[0] <= times[-1][0]:
            raise UserError(f"time must be strictly increasing: {values[0]:g} s follows "
                            f"{times[-1][0]:g} s (line {times[-1][1]})", file=where,
                            line=lineno, field="time")
        if values[0] < 0:
            raise UserError(f"time must be >= 0 s (the stimulus starts at t = 0), got "
                            f"{values[0]:g}", file=where, line=lineno, field="time")
        times.append((values[0], lineno))
        strains.append(values[1])
    return StrainData(np.array([t for t, _ in times]), np.array(strains), where)


# --- fitting ----------------------------------------------------------------------------

def _check_points(data: StrainData, form: str) -> None:
    k = N_PARAMS[form]
    if len(data.time) < k + 1:
        raise UserError(f"too few points for the {form} form: it has {k} parameters and "
                        f"needs at least {k + 1} observations, got {len(data.time)}",
                        file=data.source, field="strain")


def fit(data: StrainData, form: str) -> Fit:
    """Least-squares fit of one form (several starts for ``biexp``)."""
    from scipy import optimize
    _check_points(data, form)
    t, u = data.time, data.strain
    span = float(t.max()) or 1.0
    u_end = float(u[np.argmax(np.abs(u))]) or 1e-3
    dt = float(np.min(np.diff(t))) if len(t) > 1 else span
    # time constants are searched in log space, between a tenth of the sampling step
    # and a hundred times the record: beyond those the data cannot tell
    lo_tau, hi_tau = max(dt / 10, span * 1e-6), 100 * span
    if form == "exp":
        def resid(p):
            return swelling(t, p[0], math.exp(p[1])) - u
        starts = [[u_end, math.log(tau)] for tau in np.geomspace(max(lo_tau, span / 50),
                                                                 span, 5)]
        bounds = ([-np.inf, math.log(lo_tau)], [np.inf, math.log(hi_tau)])
    else:
        def resid(p):
            return swelling(t, p[0], math.exp(p[1]), math.exp(p[1] + p[2]), p[3]) - u
        starts = [[u_end, math.log(tau), math.log(ratio), w]
                  for tau in np.geomspace(max(lo_tau, span / 100), span / 2, 4)
                  for ratio in (3.0, 10.0, 30.0) for w in (0.3, 0.6)]
        # p[2] = ln(τ₂/τ) > 0 keeps the modes ordered (τ the fast one)
        bounds = ([-np.inf, math.log(lo_tau), 1e-6, 0.0],
                  [np.inf, math.log(hi_tau), math.log(hi_tau / lo_tau), 1.0])
    best = None
    for p0 in starts:
        p0 = np.clip(p0, np.array(bounds[0]) + 1e-9, np.array(bounds[1]) - 1e-9)
        r = optimize.least_squares(resid, p0, bounds=bounds, x_scale="jac",
                                   xtol=1e-14, ftol=1e-14, gtol=1e-14, max_nfev=4000)
        if best is None or r.cost < best.cost:
            best = r
    p = best.x
    rss = float(np.sum(best.fun ** 2))
    n = len(t)
    # 1-sd errors in the physical parameters: covariance s²(JᵀJ)⁻¹ in the fitted ones,
    # mapped through d(physical)/d(fitted)
    if form == "exp":
        values = {"u_inf": p[0], "tau": math.exp(p[1])}
        grad = np.diag([1.0, math.exp(p[1])])
    else:
        tau, tau2 = math.exp(p[1]), math.exp(p[1] + p[2])
        values = {"u_inf": p[0], "tau": tau, "tau2": tau2, "weight2": p[3]}
        grad = np.array([[1, 0, 0, 0], [0, tau, 0, 0], [0, tau2, tau2, 0], [0, 0, 0, 1.0]])
    k = N_PARAMS[form]
    s2 = rss / (n - k) if n > k else math.nan
    try:
        cov = s2 * np.linalg.inv(best.jac.T @ best.jac)
        var = np.diag(grad @ cov @ grad.T)
        sd = {name: float(math.sqrt(v)) if v >= 0 else math.nan
              for name, v in zip(values, var)}
    except np.linalg.LinAlgError:
        sd = {name: math.nan for name in values}
    return Fit(form, {k_: float(v) for k_, v in values.items()}, sd, rss, n, best.fun)


def choose(data: StrainData, form: str) -> tuple[Fit, list[Fit], str]:
    """The fit to keep, every fit made, and why (``form = "auto"``: by BIC)."""
    if form in FORMS:
        f = fit(data, form)
        return f, [f], f"{form} as asked (--form {form})"
    single = fit(data, "exp")
    if len(data.time) < N_PARAMS["biexp"] + 1:
        return single, [single], (f"exp: only {len(data.time)} points, too few for the "
                                  "4-parameter biexp form")
    double = fit(data, "biexp")
    d_bic, d_aic = single.bic - double.bic, single.aic - double.aic
    if d_bic > 0:
        strength = ("very strong" if d_bic > 10 else "strong" if d_bic > 6 else
                    "positive" if d_bic > 2 else "weak")
        why = (f"biexp: its BIC is lower by {d_bic:.1f} ({strength} evidence for a second "
               f"time constant; AIC lower by {d_aic:.1f}), RMS {double.rms:.3g} vs "
               f"{single.rms:.3g}")
        return double, [single, double], why
    why = (f"exp: the second time constant does not pay for its two parameters (biexp's "
           f"BIC is higher by {-d_bic:.1f}, AIC by {-d_aic:.1f}; RMS {double.rms:.3g} vs "
           f"{single.rms:.3g})")
    return single, [single, double], why


# --- writing ----------------------------------------------------------------------------

def material_toml(chosen: Fit, data: StrainData, material: str, why: str,
                  command: str) -> str:
    """The ``[materials.<name>]`` table of the fitted swelling (swelling fields only)."""
    p, sd = chosen.params, chosen.sd
    label = {"exp": "single exponential", "biexp": "bi-exponential"}[chosen.form]
    lines = [f"# Free-swelling strain fitted by `{command}`",
             f"# to {Path(data.source).name}: {chosen.n} points, {data.time.min():g}-"
             f"{data.time.max():g} s; {label}, RMS residual {chosen.rms:.3g}.",
             f"# Form chosen: {why}.",
             "# Swelling fields only: include this file after the one that gives this "
             "material's E, nu,",
             "# viscosity and density, e.g. include = [\"materials.toml\", \"<this file>\"].",
             "", f"[materials.{material}]", 'model = "hydrogel"', 'swelling = "exponential"',
             f"u_inf = {p['u_inf']:.8g}          # engineering strain, ± {sd['u_inf']:.2g} "
             "(1 sd)",
             f"tau = {p['tau']:.8g}            # s, ± {sd['tau']:.2g}"]
    if chosen.form == "biexp":
        lines += [f"tau2 = {p['tau2']:.8g}           # s, ± {sd['tau2']:.2g}",
                  f"weight2 = {p['weight2']:.8g}        # share of u_inf, ± "
                  f"{sd['weight2']:.2g}"]
    else:
        lines += ["weight2 = 0.0           # one time constant"]
    return "\n".join(lines) + "\n"


def plot_fits(data: StrainData, fits: list[Fit], chosen: Fit, path: Path) -> Path:
    """Data, every fitted curve (the chosen one solid) and the residuals, as a PNG."""
    plt = pyplot()
    fig, (ax, ar) = plt.subplots(2, 1, figsize=(6.4, 5.6), sharex=True,
                                 gridspec_kw={"height_ratios": [3, 1]})
    tt = np.linspace(0.0, data.time.max(), 400)
    ax.plot(data.time, data.strain, "o", ms=3, color="k", label="measured")
    for f in fits:
        style = "-" if f is chosen else "--"
        ax.plot(tt, f.predict(tt), style, label=f"{f.form} (RMS {f.rms:.2g}, BIC {f.bic:.1f})")
        ar.plot(data.time, f.residuals, style + "o" if f is chosen else style, ms=2,
                label=f.form)
    ax.set_ylabel("strain (–)")
    ax.set_title(f"free swelling: {Path(data.source).name}")
    ax.legend()
    ar.axhline(0.0, color="0.5", lw=0.8)
    ar.set_xlabel("time (s)")
    ar.set_ylabel("fit − data")
    return save_figure(fig, path)
