"""Simulation against a recording: residuals, the noise level, where the mismatch lies.

The residual of a marker at a frame is what the model misses, r = x_recorded − x_simulated
(mm, model frame). Three questions are answered here:

* **simulate at the recording's frames** (:class:`Simulator`): build the model from its
  tables, run it from before the first frame (a pre-roll lets dead loads settle, so a
  strip that sags before the stimulus is sagged in the first frame), interpolate the
  nodal positions to the markers with the element shape functions;
* **the noise level** (:func:`estimate_noise`): given (the tracker's accuracy), or from
  repeated trials when present (the pooled scatter of the trials about their mean: pure
  error), else from what a smooth field cannot explain — in every frame and axis the
  residual is fitted by a low-order polynomial in the markers' reference coordinates
  and the scatter left, RSS/(n − p), is the noise (its robust MAD counterpart replaces
  it when outliers inflate it). The same split gives the classical lack-of-fit F test: does a smooth field
  explain more of the residual than noise would?
* **where** (:func:`locate`): the residual grouped by region of the part (near the
  constraint, along the length, at the tip), by time window (before the stimulus, the
  transient, the steady state) and by direction (x, y; along and normal to the strip),
  each with χ² against the noise and its p-value.
"""

from __future__ import annotations

import copy
import os
import time as _time
from dataclasses import dataclass

import numpy as np

from ..errors import SolverError
from ..forked import forked_map
from ..modelfile import build_model
from .markers import MarkerMap, map_markers
from .recording import Recording

#: p-values below this count as significant (a 1-in-1000 chance under noise alone)
ALPHA = 1e-3
#: the MAD scale replaces the least-squares one when it is smaller than this fraction
#: of it (outliers: Gaussian noise gives a ratio of 1 ± 0.1 at 100 degrees of freedom)
OUTLIER_RATIO = 0.7
#: a frame is in the steady state when every marker is within this fraction of the
#: model's largest motion from its final position, for the rest of the recording
STEADY_FRACTION = 0.01


# --- simulating at the recording's frames ---------------------------------------------

@dataclass
class Simulated:
    """One forward run seen through the markers."""

    markers: np.ndarray        # (nt, nm, dim) simulated marker positions at the frames
    tangents: np.ndarray       # (nt, nm, dim) unit strip direction at the markers
    nodal: np.ndarray          # (nt, nn, dim) nodal positions at the frames
    model: object
    stats: dict


class Simulator:
    """Model tables → simulated marker positions at the recording's frames.

    Counts simulations and their wall time; a model whose solver fails returns None
    (a fit then steps away from it) and the failure is counted.
    """

    def __init__(self, recording: Recording, source, plugins, progress=None,
                 workers: int = 1):
        self.recording = recording
        self.source = source
        self.plugins = plugins
        self.progress = progress
        #: processes :meth:`spread` may use (independent fits, a jacobian's columns)
        self.workers = workers
        self.simulations = 0
        self.failures = 0
        self.wall_time = 0.0
        self._maps: dict = {}
        #: defect correction: the nominal model's markers on a converged mesh (mm,
        #: (frames, markers, dim)) and the nominal tables. A simulation on any mesh is
        #: then corrected by that mesh's own error, reference − nominal model on the same
        #: mesh (computed once per mesh), so no candidate absorbs discretisation error —
        #: also a candidate that refines the mesh or splits a layer
        self.reference: np.ndarray | None = None
        self.nominal_data: dict | None = None
        self.corrections: dict[tuple, np.ndarray] = {}

    def build(self, data):
        return build_model(data, self.source, self.plugins)

    def spread(self, job, items: list) -> list:
        """``[job(item, in_child) for item in items]`` over :attr:`workers` forked
        processes (:func:`fourdp.forked.forked_map`; ``in_child`` tells the job whether its
        result must travel back), the simulations each child ran added to the counts here."""
        home = os.getpid()

        def counted(item):
            before = (self.simulations, self.failures, self.wall_time)
            in_child = os.getpid() != home
            if in_child:
                self.progress = None           # the parent's console is not the child's
            value = job(item, in_child)
            spent = (self.simulations - before[0], self.failures - before[1],
                     self.wall_time - before[2])
            self.simulations, self.failures, self.wall_time = before  # counted below
            return value, spent

        out = []
        for value, spent in forked_map(counted, items, self.workers):
            self.simulations += spent[0]
            self.failures += spent[1]
            self.wall_time += spent[2]
            out.append(value)
        return out

    def marker_map(self, mesh) -> MarkerMap:
        key = (mesh.X.shape, float(mesh.X.sum()), mesh.family.name)
        if key not in self._maps:
            rec = self.recording
            self._maps[key] = map_markers(mesh, rec.reference, rec.markers, rec.source)
        return self._maps[key]

    def times(self, model) -> tuple[np.ndarray, int]:
        """Simulation output times and the index of the first recorded frame in them."""
        return simulation_times(model, self.recording.times), 1

    def correct_towards(self, reference: np.ndarray, nominal_data: dict,
                        known: dict[tuple, np.ndarray] | None = None) -> None:
        """Correct every later simulation towards ``reference`` (see ``reference``);
        ``known``: corrections already measured, by :func:`mesh_key`."""
        self.reference, self.nominal_data = reference, nominal_data
        self.corrections = dict(known or {})

    def correction(self, data: dict, model) -> np.ndarray | None:
        """The defect correction of ``model``'s mesh (None without a reference)."""
        if self.reference is None:
            return None
        key = mesh_key(model.mesh)
        if key not in self.corrections:
            sim = self.run(_copy_mesh(self.nominal_data, data), corrected=False)
            self.corrections[key] = (np.zeros_like(self.reference) if sim is None
                                     else self.reference - sim.markers)
        return self.corrections[key]

    def correction_state(self) -> tuple:
        """What :meth:`correct_towards` set, to put back with :meth:`restore`."""
        return self.reference, self.nominal_data, self.corrections

    def restore(self, state: tuple) -> None:
        self.reference, self.nominal_data, self.corrections = state

    def run(self, data, corrected: bool = True) -> Simulated | None:
        """The model of ``data`` at the recording's frames; ``corrected`` False: without
        the defect correction (the mesh's raw result)."""
        spec = self.build(data)
        model = spec.model
        mmap = self.marker_map(model.mesh)
        times, first = self.times(model)
        t0 = _time.perf_counter()
        self.simulations += 1
        try:
            result = model.simulate(times, spec.options)
        except SolverError:
            self.failures += 1
            self.wall_time += _time.perf_counter() - t0
            return None
        self.wall_time += _time.perf_counter() - t0
        nodal = result.positions[first:]
        if self.progress is not None:
            self.progress(self.simulations)
        markers = mmap.positions(nodal)
        correction = self.correction(data, model) if corrected else None
        if correction is not None:
            markers = markers + correction
        return Simulated(markers, mmap.tangents(nodal, model.mesh.X), nodal, model,
                         result.stats)


def mesh_key(mesh) -> tuple:
    """Identifies a mesh by its element family and node coordinates (to 1 nm)."""
    X = np.round(mesh.X, 6)
    return (mesh.family.name, X.shape, float(X.sum()), float((X * X).sum()))


def _copy_mesh(nominal: dict, data: dict) -> dict:
    """The nominal tables on ``data``'s mesh (its node counts, element and base-block
    grid): the nominal physics discretised as a candidate's model is."""
    out = copy.deepcopy(nominal)
    out["mesh"] = copy.deepcopy(data["mesh"])
    base, own = data.get("geometry", {}).get("base"), out.get("geometry", {}).get("base")
    if base and own:
        for k in ("intervals", "intervals_x"):
            if k in base:
                own[k] = base[k]
    return out


def simulation_times(model, frames: np.ndarray) -> np.ndarray:
    """Output times for a run seen at ``frames``: a start before the first frame and
    before the stimulus (t = 0), then the frames.

    With dead loads (gravity, forces) the start is earlier by a pre-roll of ten viscous
    time constants (at least 2% of the span), so the loads have crept to equilibrium by
    the first frame — a strip that sags before the stimulus is sagged in the record."""
    frames = np.asarray(frames, float)
    t0 = min(float(frames[0]), 0.0)
    loaded = model.loads.gravity is not None or bool(model.loads.nodal)
    if loaded:
        tau_v = max([m.viscosity / m.E for m in model.materials] + [0.0])
        span = max(float(frames[-1]) - t0, 1e-9)
        t0 -= max(10.0 * tau_v, 0.02 * span)
    elif t0 >= float(frames[0]):
        t0 -= 1e-3 * max(float(frames[-1]) - t0, 1e-6)
    return np.concatenate([[t0], frames])


# --- observations ------------------------------------------------------------------------

@dataclass
class Observations:
    """The recording's scalar observations, flattened: value and where it belongs."""

    values: np.ndarray         # (n,) mm
    trial: np.ndarray
    frame: np.ndarray
    marker: np.ndarray
    axis: np.ndarray

    @classmethod
    def of(cls, rec: Recording) -> "Observations":
        idx = np.nonzero(np.isfinite(rec.positions))
        return cls(rec.positions[idx], *idx)

    @property
    def n(self) -> int:
        return self.values.size

    def subset(self, mask: np.ndarray) -> "Observations":
        return Observations(self.values[mask], self.trial[mask], self.frame[mask],
                            self.marker[mask], self.axis[mask])

    def residual(self, markers: np.ndarray) -> np.ndarray:
        """Recorded − simulated for every observation, from simulated marker positions
        (nt, nm, dim)."""
        return self.values - markers[self.frame, self.marker, self.axis]


def residual_field(rec: Recording, markers: np.ndarray) -> np.ndarray:
    """(trials, frames, markers, dim): recorded − simulated, NaN where not observed."""
    return rec.positions - markers[None]


def rms(values: np.ndarray) -> float:
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    return float(np.sqrt(np.mean(v * v))) if v.size else float("nan")


# --- the noise level ---------------------------------------------------------------------

@dataclass
class NoiseEstimate:
    """The tracking noise σ (mm per coordinate) and the lack-of-fit test of a residual.

    ``F`` and ``p`` test whether a smooth field explains significantly more of the
    residual than noise would (p < :data:`ALPHA`: a systematic mismatch).
    """

    sigma: float
    dof: int
    method: str
    F: float = float("nan")
    p: float = 1.0
    smooth_terms: int = 0
    robust_sigma: float = float("nan")     # MAD scale of the same leftovers (outlier check)

    @property
    def significant(self) -> bool:
        return self.p < ALPHA

    @property
    def reliable(self) -> bool:
        """False when σ had to be taken from the residual itself (too few markers)."""
        return not self.method.startswith("too few")


def _basis(X: np.ndarray) -> np.ndarray:
    """Smooth field basis in reference coordinates: cubic along the length (x), linear
    through the thickness (y), and their products; in 3D also linear across (z)."""
    lo, hi = X.min(axis=0), X.max(axis=0)
    s = 2.0 * (X - lo) / np.where(hi > lo, hi - lo, 1.0) - 1.0
    x, y = s[:, 0], s[:, 1]
    cols = [np.ones_like(x), x, x * x, x ** 3, y, x * y]
    if X.shape[1] == 3:
        cols += [s[:, 2]]
    return np.column_stack(cols)


def _smooth_split(rec: Recording, r: np.ndarray):
    """Per frame and axis: fit the (trial-mean) residual by the smooth basis.

    Returns (rss_total, rss_left, terms, dof_left, leftovers): the residual's sum of
    squares before and after the smooth fit, the number of fitted terms, the degrees of
    freedom left, and the leftover values (for the robust scale)."""
    B_all = _basis(rec.reference)
    mean = np.nanmean(r, axis=0) if rec.n_trials > 1 else r[0]
    rss_total = rss_left = 0.0
    terms = dof = 0
    leftovers = []
    for k in range(rec.n_frames):
        for a in range(rec.dim):
            v = mean[k, :, a]
            ok = np.isfinite(v)
            n = int(ok.sum())
            if n < 3:
                continue
            B = B_all[ok][:, :max(1, min(B_all.shape[1], n - 2))]   # lowest orders first
            coef, *_ = np.linalg.lstsq(B, v[ok], rcond=None)
            p = int(np.linalg.matrix_rank(B))
            e = v[ok] - B @ coef
            rss_total += float(v[ok] @ v[ok])
            rss_left += float(e @ e)
            terms += p
            dof += n - p
            leftovers.append(e * np.sqrt(n / max(n - p, 1)))
    return rss_total, rss_left, terms, dof, (np.concatenate(leftovers) if leftovers else
                                             np.zeros(0))


def estimate_noise(rec: Recording, r: np.ndarray, given: float | None = None) -> NoiseEstimate:
    """The noise σ and the lack-of-fit test of residual ``r`` (trials, frames, markers, dim).

    ``given`` (mm) is a known tracker noise; otherwise replicates are used when trials
    exist, else the robust scale of what a smooth field leaves over.
    """
    rss_total, rss_left, terms, dof, left = _smooth_split(rec, r)
    if given is not None:
        sigma, ndof, method = float(given), 10 ** 9, "given"
    elif rec.n_trials > 1 and _replicate_dof(rec) >= 10:
        sigma, ndof = _replicate_sigma(rec)
        method = f"scatter of {rec.n_trials} repeated trials about their mean"
    elif dof >= 5:
        sigma, ndof = max(float(np.sqrt(rss_left / dof)), 1e-12), dof
        method = ("scatter of the residual about a smooth field (cubic along the length × "
                  "linear through the thickness, fitted per frame and axis)")
    else:
        sigma, ndof = max(rms(r), 1e-12), max(dof, 1)
        method = "too few markers to estimate it (no trials, no --noise): the RMS residual"
    # the lack-of-fit test uses the trial means: their noise is σ / √(trials per cell)
    n_per = _trials_per_cell(rec)
    s2 = sigma ** 2 / n_per
    robust = 1.4826 * float(np.median(np.abs(left - np.median(left)))) if left.size else sigma
    if method.startswith("scatter of the residual") and robust < OUTLIER_RATIO * sigma:
        # heavy tails (lost or swapped tracks): the robust scale is the noise of the rest
        sigma = robust
        method += "; robust (MAD) scale, the least-squares one is inflated by outliers"
    if terms and dof:
        F = ((rss_total - rss_left) / terms) / s2
        p = _p_value(F, terms, ndof)
    elif method == "given" or "repeated trials" in method:
        # too few markers for a smooth field (one marker, a single frame): with σ known
        # independently of the residual (given, or from repeated trials) the test is
        # whether the trial-mean residual itself differs from zero
        F, terms = _mean_test(rec, r, s2)
        p = _p_value(F, terms, ndof) if terms else 1.0
    else:
        F, p = float("nan"), 1.0
    return NoiseEstimate(float(sigma), int(ndof), method, float(F), p, terms, robust)


def _mean_test(rec: Recording, r: np.ndarray, s2: float) -> tuple[float, int]:
    """F = mean over observed cells of (trial-mean residual)² / (σ²/trials per cell), and
    the number of cells: the lack-of-fit test when no smooth field can be fitted."""
    mean = np.nanmean(r, axis=0) if rec.n_trials > 1 else r[0]
    v = mean[np.isfinite(mean)]
    return (float(np.mean(v * v) / s2), int(v.size)) if v.size else (float("nan"), 0)


def _p_value(F: float, terms: int, ndof: int) -> float:
    """P(F' > F) for F' = (χ²_terms / terms) / (σ̂² / σ²), σ̂² with ``ndof`` degrees of
    freedom (χ² alone when σ is given)."""
    from scipy import stats
    if ndof >= 10 ** 8:
        return float(stats.chi2.sf(F * terms, terms))
    return float(stats.f.sf(F, terms, ndof))


def _trials_per_cell(rec: Recording) -> float:
    counts = np.isfinite(rec.positions).sum(axis=0)
    counts = counts[counts > 0]
    return float(np.mean(counts)) if counts.size else 1.0


def _replicate_dof(rec: Recording) -> int:
    counts = np.isfinite(rec.positions).sum(axis=0)
    return int(np.sum(np.maximum(counts - 1, 0)))


def _replicate_sigma(rec: Recording) -> tuple[float, int]:
    dev = rec.positions - rec.mean_positions()[None]
    dof = _replicate_dof(rec)
    return float(np.sqrt(np.nansum(dev * dev) / dof)), dof


def lack_of_fit(rec: Recording, r: np.ndarray, noise: NoiseEstimate) -> NoiseEstimate:
    """The lack-of-fit test of another residual (a fitted model's) against a fixed σ."""
    rss_total, rss_left, terms, dof, _ = _smooth_split(rec, r)
    s2 = noise.sigma ** 2 / _trials_per_cell(rec)
    if not terms and noise.smooth_terms and not dof:
        F, cells = _mean_test(rec, r, s2)          # as estimate_noise without a smooth fit
        return NoiseEstimate(noise.sigma, noise.dof, noise.method, F,
                             _p_value(F, cells, noise.dof) if cells else 1.0, cells,
                             noise.robust_sigma)
    if not terms:
        return NoiseEstimate(noise.sigma, noise.dof, noise.method)
    F = ((rss_total - rss_left) / terms) / s2
    return NoiseEstimate(noise.sigma, noise.dof, noise.method, float(F),
                         _p_value(F, terms, noise.dof), terms, noise.robust_sigma)


# --- where the mismatch lies -------------------------------------------------------------

@dataclass
class Group:
    """The residual of one group of observations, against the noise."""

    name: str
    n: int
    rms: float                 # mm
    ratio: float               # rms / σ
    chi2: float
    p: float
    detail: str = ""

    @property
    def significant(self) -> bool:
        return self.p < ALPHA

    def row(self) -> dict:
        return {"group": self.name, "observations": self.n, "rms_mm": self.rms,
                "rms_over_noise": self.ratio, "p_value": self.p,
                "significant": self.significant, "detail": self.detail}


def _group(name: str, values: np.ndarray, sigma: float, detail: str = "") -> Group:
    from scipy import stats
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    n = v.size
    if n == 0:
        return Group(name, 0, float("nan"), float("nan"), 0.0, 1.0, detail)
    chi2 = float(np.sum((v / sigma) ** 2))
    return Group(name, n, rms(v), rms(v) / sigma, chi2, float(stats.chi2.sf(chi2, n)), detail)


@dataclass
class Location:
    """Where, when and in which direction the residual exceeds the noise."""

    regions: list[Group]
    windows: list[Group]
    directions: list[Group]
    markers: list[Group]
    frames: list[Group]
    distance: np.ndarray               # (nm,) mm from the constraint (or the left end)
    anchor: str                        # what ``distance`` is measured from
    steady_time: float                 # s: the model's steady state starts here
    trend: str                         # plain words: how the residual varies along the part
    summary: str                       # one sentence

    def to_dict(self) -> dict:
        return {"regions": [g.row() for g in self.regions],
                "windows": [g.row() for g in self.windows],
                "directions": [g.row() for g in self.directions],
                "markers": [g.row() for g in self.markers],
                "steady_state_from_s": self.steady_time, "anchor": self.anchor,
                "trend": self.trend, "summary": self.summary}


def support_nodes(model) -> np.ndarray:
    """Nodes that hold the part: fixed ones and those of supporting terms (springs)."""
    nodes = [model.fixed_nodes()]
    for term in model.terms:
        if getattr(term, "supports", False) and getattr(term, "nodes", None) is not None:
            nodes.append(np.asarray(term.nodes))
    return np.unique(np.concatenate(nodes)).astype(np.int64)


def steady_time(times: np.ndarray, markers: np.ndarray) -> float:
    """Earliest frame time from which the model's markers stay within
    :data:`STEADY_FRACTION` of their largest motion from their final place."""
    if times.size < 2:
        return float(times[0])
    motion = np.linalg.norm(markers - markers[0], axis=-1).max()
    if motion <= 0:
        return float(times[0])
    left = np.linalg.norm(markers - markers[-1], axis=-1).max(axis=1)     # (nt,)
    settled = left <= STEADY_FRACTION * motion
    k = len(times) - 1
    while k > 0 and settled[k - 1]:
        k -= 1
    return float(times[k])


def locate(rec: Recording, r: np.ndarray, nominal: Simulated, sigma: float) -> Location:
    """Group residual ``r`` (trials, frames, markers, dim) by region, time and direction."""
    model = nominal.model
    X = rec.reference
    support = support_nodes(model)
    if support.size:
        d = np.linalg.norm(X[:, None, :] - model.mesh.X[support][None], axis=-1).min(axis=1)
        anchor = "the constraint"
        names = ("near the constraint", "along the length", "tip")
    else:
        d = X[:, 0] - model.mesh.X[:, 0].min()
        anchor = "the left end"
        names = ("left end", "middle", "right end")
    span = max(float(d.max()), 1e-12)
    thirds = np.minimum((3 * d / span).astype(int), 2)
    regions = []
    for i, name in enumerate(names):
        sel = thirds == i
        regions.append(_group(name, r[:, :, sel], sigma,
                              f"{int(sel.sum())} markers, {d[sel].min():.3g}–{d[sel].max():.3g} mm "
                              f"from {anchor}" if sel.any() else "no markers"))
    # trend along the part: RMS of each marker against its distance
    per_marker = np.array([rms(r[:, :, m]) for m in range(rec.n_markers)])
    trend = _trend(d, per_marker, sigma, anchor)

    t = rec.times
    t_ss = steady_time(t, nominal.markers)
    windows = []
    for name, sel in (("before the stimulus (t ≤ 0)", t <= 0),
                      (f"transient (0 < t < {t_ss:.3g} s)", (t > 0) & (t < t_ss)),
                      (f"steady state (t ≥ {t_ss:.3g} s)", (t >= t_ss) & (t > 0))):
        if sel.any():
            windows.append(_group(name, r[:, sel], sigma,
                                  f"{int(sel.sum())} frames, {t[sel].min():.3g}–{t[sel].max():.3g} s"))

    tang = nominal.tangents[None]                                # (1, nt, nm, dim)
    along = np.sum(r * tang, axis=-1)
    normal = np.sqrt(np.maximum(np.nansum(r * r, axis=-1) - along ** 2, 0.0)) * \
        np.sign(_cross2(tang, r))
    normal = np.where(np.isfinite(along), normal, np.nan)
    directions = [_group(f"{'xyz'[a]} (model frame)", r[..., a], sigma) for a in range(rec.dim)]
    directions += [_group("along the strip", along, sigma),
                   _group("normal to the strip", normal, sigma)]
    markers = [_group(name, r[:, :, m], sigma, f"{d[m]:.3g} mm from {anchor}")
               for m, name in enumerate(rec.markers)]
    frames = [_group(f"t = {tk:g} s", r[:, k], sigma) for k, tk in enumerate(t)]
    summary = _summary(regions, windows, directions, trend)
    return Location(regions, windows, directions, markers, frames, d, anchor, t_ss, trend,
                    summary)


def _cross2(t: np.ndarray, r: np.ndarray) -> np.ndarray:
    return t[..., 0] * r[..., 1] - t[..., 1] * r[..., 0]


def _trend(d: np.ndarray, per_marker: np.ndarray, sigma: float, anchor: str) -> str:
    ok = np.isfinite(per_marker)
    if ok.sum() < 3 or np.ptp(d[ok]) <= 0:
        return "too few markers to tell how the residual varies along the part"
    corr = float(np.corrcoef(d[ok], per_marker[ok])[0, 1]) if np.ptp(per_marker[ok]) > 0 else 0.0
    far = per_marker[ok][d[ok] >= np.median(d[ok])].mean()
    near = per_marker[ok][d[ok] < np.median(d[ok])].mean()
    if max(far, near) < 1.5 * sigma:
        return "at the noise level everywhere along the part"
    if corr > 0.6 and far > 1.5 * near:
        return f"grows with distance from {anchor} (correlation {corr:.2f}; far half " \
               f"{far / sigma:.1f}σ, near half {near / sigma:.1f}σ)"
    if corr < -0.6 and near > 1.5 * far:
        return f"largest near {anchor}, decaying away from it (correlation {corr:.2f})"
    return f"spread along the part without a clear trend (correlation {corr:.2f})"


def _summary(regions, windows, directions, trend) -> str:
    sig_r = [g for g in regions if g.significant]
    sig_w = [g for g in windows if g.significant]
    if not sig_r and not sig_w:
        return "no region and no time window differs from the model beyond the noise"
    where = max(regions, key=lambda g: g.ratio if g.n else -1)
    when = [g.name.split(" (")[0] for g in sig_w] or ["no window alone"]
    quiet = [g.name.split(" (")[0] for g in windows if not g.significant and g.n]
    frame_dirs = [g for g in directions if "model frame" in g.name]
    strip_dirs = [g for g in directions if "strip" in g.name]
    d1 = max(frame_dirs, key=lambda g: g.chi2)
    d2 = max(strip_dirs, key=lambda g: g.chi2)
    share = d1.chi2 / max(sum(g.chi2 for g in frame_dirs), 1e-300)
    share2 = d2.chi2 / max(sum(g.chi2 for g in strip_dirs), 1e-300)
    text = (f"largest at the {where.name} ({where.ratio:.1f}× noise); {trend}; significant in: "
            + ", ".join(when))
    if quiet:
        text += f"; at the noise level in: {', '.join(quiet)}"
    text += (f"; mostly along {d1.name.split(' (')[0]} ({100 * share:.0f}% of χ²), "
             f"{d2.name} ({100 * share2:.0f}%)")
    return text
