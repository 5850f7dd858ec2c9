"""Reporting a study's outcome: the per-state Markdown table with the fitted parameters,
the JSON record, the figure of every contour over its simulated line, the live progress
line of a calibration, and one summary row per study run (for sensitivity variants).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from ..viz.figures import pyplot, save_figure
from .study import StudyOutcome
from .studyfile import Parameter


def _f(v, fmt):
    return "—" if v is None or (isinstance(v, float) and not math.isfinite(v)) else \
        format(v, fmt)


def table_markdown(outcome: StudyOutcome) -> str:
    spec, cal = outcome.spec, outcome.calibration
    lines = [f"# {spec.name}: calibrated on train (1:1, 3:1), predicted test (5:1)", ""]
    lines += [f"Study file `{_rel(spec.source)}`, model `{_rel(spec.model_source)}`. "
              f"Lengths in image units (scale {spec.scale:g} mm per unit). θ_tip = ∫κ ds "
              "(degrees, signed as the data's Point Curvature Sign), κ̄ = θ/L and its "
              "spread s_κ along the strip (1/unit), chord end to end, d = RMS distance "
              "between the registered contour and the simulated traced line "
              f"({'mirror image allowed' if spec.reflection else 'rotation + translation'}"
              "). ‖ = the ends meet (contact, not modelled).", ""]
    head = ("| split | state | r | T (°C) | L | θ meas | θ pred | Δθ | κ̄ meas | κ̄ pred | "
            "s_κ meas | s_κ pred | chord meas | chord pred | d | data-driven θ | Δθ dd |")
    lines += [head, "|" + "|".join(["---"] * (head.count("|") - 1)) + "|"]
    for r in outcome.results:
        m, s = r.sd.measured, r.simulated
        flag = (" ‖" if r.ends_meet_measured else "") + (" (sim ‖)" if r.ends_meet_simulated
                                                        and not r.ends_meet_measured else "")
        ref = r.reference_theta
        lines.append(
            f"| {r.split} | {r.sd.state.name}{flag} | {r.sd.state.ratio:g} | "
            f"{r.sd.state.temperature_C:g} | {m['length']:.2f} | {m['theta_deg']:.1f} | "
            f"{r.theta_pred:.1f} | {r.theta_pred - m['theta_deg']:+.1f} | "
            f"{m['mean_curvature']:.4f} | {s['mean_curvature']:.4f} | "
            f"{m['curvature_std']:.4f} | {s['curvature_std']:.4f} | {m['chord']:.2f} | "
            f"{s['chord']:.2f} | {r.distance_rms:.3f} | {_f(ref, '.1f')} | "
            f"{_f(None if ref is None else ref - m['theta_deg'], '+.1f')} |")
    lines.append("")
    pub = outcome.reference_mae_published
    lines.append(f"**θ_tip mean absolute error** — train (fitted, {len(cal.states)} states): "
                 f"{outcome.train_mae:.1f}°; **test (predicted, 5:1): "
                 f"{outcome.test_mae:.1f}°**; data-driven model on the same test states: "
                 f"{_f(outcome.reference_mae, '.1f')}° (re-implemented)"
                 + (f", {pub:.1f}° published ({spec.reference.get('source', '')})"
                    if pub is not None else "") + ".")
    if outcome.test_mae_without_lengths is not None:
        lines.append("")
        lines.append(f"Without the test strips' traced lengths (each test state given the "
                     f"mean train length at its temperature, as the data-driven model knows "
                     f"only ratio and temperature): test MAE "
                     f"{outcome.test_mae_without_lengths:.1f}°.")
    if pub is not None:
        verdict = ("beats" if outcome.test_mae < pub else "does not beat")
        lines += ["", f"Verdict: the physics model {verdict} the data-driven model on the "
                  f"test states ({outcome.test_mae:.1f}° vs {pub:.1f}°)."]
    lines += ["", "## Fitted parameters (train states only)", "",
              "| parameter | path | start (warm) | fitted | bounds |", "|---|---|---|---|---|"]
    for p, z0, z in zip(spec.parameters, cal.start, cal.z):
        lines.append(f"| {p.name} | `{p.path}` | {p.external(z0):.5g} | "
                     f"{p.external(z):.5g} | [{p.lower:g}, {p.upper:g}] |")
    lines += ["", f"Warm start: {'thick-bilayer closed form' if cal.warm_started else 'none'};"
              f" FE least squares: ½Σr² {cal.cost_start:.4g} → {cal.cost:.4g} deg² in "
              f"{cal.evaluations} evaluations, {cal.simulations} simulations, "
              f"{cal.wall_time_s:.0f} s ({cal.message}). Whole study "
              f"{outcome.wall_time_s:.0f} s.", ""]
    hp = spec.passive_thickness
    shared = ("the ratio sets the PNIPAM thickness" if spec.thickness_mode == "same_passive"
              else "total thickness shared as 1 : r")
    lines += ["## Assumed, not fitted", "",
              f"- passive (PDMS) thickness {hp:g} image units in every sample ({shared});",
              f"- traced line: `{spec.line}` face sets the length; θ from the "
              f"`{spec.theta_line}` line;"]
    lines += [f"- {n}" for n in spec.notes]
    return "\n".join(lines) + "\n"


def _rel(p: Path) -> str:
    try:
        return str(Path(p).resolve().relative_to(Path.cwd()))
    except ValueError:
        return str(p)


def outcome_json(outcome: StudyOutcome) -> dict:
    spec, cal = outcome.spec, outcome.calibration
    return {
        "study": spec.name, "model": str(spec.model_source),
        "units": {"length": f"image unit x {spec.scale:g} mm", "angle": "deg",
                  "curvature": "1/length", "temperature": "K (states also in C)"},
        "parameters": {p.name: {"path": p.path, "value": p.external(z),
                                "start": p.external(z0), "bounds": [p.lower, p.upper]}
                       for p, z, z0 in zip(spec.parameters, cal.z, cal.start)},
        "assumed": {"passive_thickness": spec.passive_thickness,
                    "thickness_mode": spec.thickness_mode, "line": spec.line,
                    "theta_line": spec.theta_line, "reflection": spec.reflection},
        "calibration": {"cost_start": cal.cost_start, "cost": cal.cost,
                        "evaluations": cal.evaluations, "simulations": cal.simulations,
                        "wall_time_s": cal.wall_time_s, "warm_started": cal.warm_started,
                        "history": cal.history, "stretch": cal.stretch,
                        "message": cal.message},
        "states": [{"split": r.split, "state": r.sd.key, "ratio": r.sd.state.ratio,
                    "temperature_C": r.sd.state.temperature_C,
                    "measured": r.sd.measured, "simulated": r.simulated,
                    "distance_rms": r.distance_rms, "distance_max": r.distance_max,
                    "reflected": r.reflected, "ends_meet_measured": r.ends_meet_measured,
                    "ends_meet_simulated": r.ends_meet_simulated,
                    "reference_theta_deg": r.reference_theta} for r in outcome.results],
        "theta_mae_deg": {"train": outcome.train_mae, "test": outcome.test_mae,
                          "reference_reimplemented": outcome.reference_mae,
                          "reference_published": outcome.reference_mae_published,
                          "test_without_test_lengths": outcome.test_mae_without_lengths},
        "length_free_predictions": dict(outcome.length_free),
        "wall_time_s": outcome.wall_time_s,
    }


def shapes_figure(outcome: StudyOutcome, path: Path) -> None:
    """Every state: the registered contour over the simulated traced line."""
    plt = pyplot()
    res = outcome.results
    series = list(dict.fromkeys(r.sd.state.series for r in res))
    temps = sorted({r.sd.state.temperature_C for r in res})
    fig, axes = plt.subplots(len(series), len(temps), figsize=(2.6 * len(temps),
                                                                2.6 * len(series)))
    axes = np.atleast_2d(axes)
    for r in res:
        ax = axes[series.index(r.sd.state.series), temps.index(r.sd.state.temperature_C)]
        ax.plot(r.line[:, 0], r.line[:, 1], "-", color="tab:blue", lw=2, label="simulated")
        X = r.comparison.registered
        ax.plot(X[:, 0], X[:, 1], "--", color="tab:red", lw=1.2, label="photo contour")
        ax.set_aspect("equal")
        ax.set_title(f"{r.sd.state.name} ({r.split})\nθ {r.sd.measured['theta_deg']:.0f}° "
                     f"vs {r.theta_pred:.0f}°, d {r.distance_rms:.2f}", fontsize=8)
        ax.tick_params(labelsize=6)
    axes[0, 0].legend(fontsize=6)
    path.parent.mkdir(parents=True, exist_ok=True)
    save_figure(fig, path, dpi=110)


def live_line(params: list[Parameter]):
    """A progress printer: one line per FE evaluation of all train states."""
    def show(ev):
        vals = " ".join(f"{k}={v:.4g}" for k, v in ev["values"].items())
        print(f"  eval {ev['evaluation']:3d}  sims {ev['simulations']:4d}  "
              f"½Σr² {ev['cost']:10.2f}  MAE {ev['theta_mae_deg']:6.2f}°  "
              f"{ev['wall_time_s']:6.1f}s  {vals}", flush=True)
    return show


def summary_markdown(json_paths) -> str:
    """One row per study run (its JSON): what was assumed, the train cost and the θ_tip
    errors, for comparing a headline study with its sensitivity variants."""
    rows = ["| study | thickness assumption | fitted | ½Σr² train (deg²) | MAE train | "
            "MAE test | MAE test, train lengths | data-driven |",
            "|---|---|---|---|---|---|---|---|"]
    for p in json_paths:
        d = json.loads(Path(p).read_text(encoding="utf-8"))
        a = d["assumed"]
        fitted = ", ".join(f"{k} = {v['value']:.3g}" for k, v in d["parameters"].items())
        h = d["parameters"].get("h_PDMS", {}).get("value", a["passive_thickness"])
        geo = (f"same PDMS {h:.3g}" if a["thickness_mode"] == "same_passive"
               else f"same total {2 * a['passive_thickness']:.3g}")
        m = d["theta_mae_deg"]
        rows.append(f"| {d['study']} | {geo} | {fitted} | {d['calibration']['cost']:.0f} | "
                    f"{m['train']:.1f}° | {m['test']:.1f}° | "
                    f"{_f(m.get('test_without_test_lengths'), '.1f')}° | "
                    f"{_f(m.get('reference_reimplemented'), '.1f')}° |")
    return "\n".join(rows) + "\n"


def to_json(obj, indent: int | None = None) -> str:
    """JSON text of an outcome (:func:`outcome_json`): arrays as lists, paths as text."""
    return json.dumps(obj, indent=indent, default=_json_default)


def _json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(type(o))
