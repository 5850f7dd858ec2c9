"""The design problem of Algorithm 1: design values in, one simulation, metric and J out.

Optimisers see only :class:`DesignProblem`; it runs a forward simulation per new design
point, remembers every evaluation (so nothing is simulated twice and the record holds
every iteration), and tells the caller after each one (live tables, the HDF5 record).

Beyond the paper's one metric: several objectives J = Σ_i ((D_i − T_i)/s_i)² (one
simulation measures them all), metric constraints lower ≤ D_j ≤ upper (for ``slsqp``),
the gradient dJ/dx from the sensitivities of the same run (:meth:`value_and_gradient`),
and a batch of points simulated in parallel (:meth:`evaluate_many`, for population
optimisers).
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from typing import Callable, Iterable

import numpy as np


@dataclass(frozen=True)
class Variable:
    """A design variable: any numeric model field named by its path
    (``geometry.length``, ``geometry.layers[1].thickness``, ``materials.gel.E``)."""

    path: str
    lower: float
    upper: float
    initial: float | None = None
    unit: str = ""
    #: further fields that take the same value (a parameter a model file repeats, like
    #: the c_g of each EAP layer's material table)
    also: tuple[str, ...] = ()
    #: the fields receive scale × the variable (an active fraction 0..1 of a swelling strain)
    scale: float = 1.0

    @property
    def paths(self) -> tuple[str, ...]:
        return (self.path,) + self.also

    @property
    def name(self) -> str:
        """Short name for tables and coordinates: the last path component."""
        return self.path.rsplit(".", 1)[-1]

    def start(self) -> float:
        return self.initial if self.initial is not None else 0.5 * (self.lower + self.upper)


def variable_names(variables: list[Variable]) -> list[str]:
    """Short names where they are unique, full paths where two would collide
    (``layers[0].thickness`` and ``layers[1].thickness``)."""
    short = [v.name for v in variables]
    return [v.name if short.count(v.name) == 1 else v.path for v in variables]


@dataclass
class Simulated:
    """What a design simulator returns for one point: every metric of the design
    (objectives first, then constraints), the first objective's signed value, the final
    and as-printed positions, solver statistics and, when asked, d(metrics)/dx."""

    metrics: np.ndarray
    signed: float
    positions: np.ndarray
    stats: dict
    jacobian: np.ndarray | None = None
    as_printed: np.ndarray | None = None
    #: the objectives as residuals r (Σ r² = J) and dr/dx, for least-squares optimisers:
    #: (D − T)/s per objective, or a metric's own residuals / s when its target is 0
    residuals: np.ndarray | None = None
    residual_jacobian: np.ndarray | None = None


@dataclass(frozen=True)
class Constraint:
    """lower ≤ metric j ≤ upper (metric index counted after the objectives)."""

    name: str
    index: int
    lower: float | None
    upper: float | None


@dataclass
class Evaluation:
    """One forward simulation at design point ``x``."""

    x: np.ndarray
    metric: float            # D_pred, as the metric defines it
    signed: float            # the metric with its natural sign (root finding)
    objective: float         # J = (D_pred − D_target)²
    positions: np.ndarray    # final nodal positions (nn, dim), mm
    stats: dict
    wall_time_s: float
    iteration: int = 0
    replayed: bool = False   # taken from an earlier run (see DesignProblem.seed), not simulated
    as_printed: np.ndarray | None = None   # as-printed nodal positions of the design (nn, dim)
    #: the forward Result (every output time) while ``on_evaluation`` runs, then dropped
    result: object | None = None
    #: every metric (objectives, then constraints) and, from a sensitivity run, d/dx
    metrics: np.ndarray | None = None
    jacobian: np.ndarray | None = None
    gradient: np.ndarray | None = None        # dJ/dx
    residuals: np.ndarray | None = None       # see Simulated
    residual_jacobian: np.ndarray | None = None


@dataclass
class DesignProblem:
    """J(x) = Σ ((D_i(x) − T_i)/s_i)² over box bounds, one simulation per new x.

    ``simulate(x)`` returns (metric, signed, positions, stats) for one metric, or a
    :class:`Simulated`; ``simulate(x, gradient=True)`` must then add the jacobian.
    ``targets``/``scales`` default to ``[target]``/``[1]``: the paper's (D − D_target)².
    """

    variables: list[Variable]
    target: float
    simulate: Callable
    on_evaluation: Callable[[Evaluation], None] | None = None
    history: list[Evaluation] = field(default_factory=list)
    targets: np.ndarray | None = None
    scales: np.ndarray | None = None
    constraints: list[Constraint] = field(default_factory=list)
    recorded: int = 0                # metrics measured after the constraints, not optimised
    _cache: dict = field(default_factory=dict)
    _seeded: dict = field(default_factory=dict)

    def __post_init__(self):
        self.targets = np.atleast_1d(np.asarray(
            self.target if self.targets is None else self.targets, float))
        self.scales = np.ones_like(self.targets) if self.scales is None else \
            np.atleast_1d(np.asarray(self.scales, float))

    def objective_of(self, metrics) -> float:
        r = (np.asarray(metrics, float)[:self.targets.size] - self.targets) / self.scales
        return float(r @ r)

    @property
    def bounds(self) -> np.ndarray:
        return np.array([(v.lower, v.upper) for v in self.variables], float)

    @property
    def x0(self) -> np.ndarray:
        return np.array([v.start() for v in self.variables], float)

    @property
    def simulations(self) -> int:
        return len(self.history)

    @property
    def replayed(self) -> int:
        """How many evaluations of the history came from :meth:`seed`, not a simulation."""
        return sum(ev.replayed for ev in self.history)

    def seed(self, evaluations: Iterable[Evaluation]) -> None:
        """Evaluations made earlier (a study resumed after a crash): when the optimiser asks
        for one of these points, the recorded result is used instead of simulating, and it
        enters the history (and ``on_evaluation``) as if just made, marked ``replayed``. A
        deterministic optimiser then retraces its earlier path without re-simulating. A
        request with ``gradient`` takes only a record with the jacobian; a point recorded
        twice (without, then with it) replays in that order."""
        n_metrics = self.targets.size + len(self.constraints) + self.recorded
        for ev in evaluations:
            if n_metrics > 1 and (ev.metrics is None or len(ev.metrics) != n_metrics):
                continue         # a record of the first metric only cannot stand for all
            x = np.atleast_1d(np.asarray(ev.x, float))
            self._seeded.setdefault(tuple(np.round(x, 12)), []).append(ev)

    def _replay(self, key, x, gradient: bool) -> Evaluation | None:
        """The first seeded record at ``key`` that answers the request, as a new evaluation
        computed from its recorded outputs exactly as from a simulation's."""
        seeds = self._seeded.get(key, [])
        k = next((k for k, ev in enumerate(seeds) if not gradient or ev.jacobian is not None),
                 None)
        if k is None:
            return None
        ev = seeds.pop(k)
        if not seeds:
            del self._seeded[key]
        metrics = ev.metrics if ev.metrics is not None else [ev.metric]
        out = Simulated(np.asarray(metrics, float), ev.signed, ev.positions, ev.stats,
                        ev.jacobian, ev.as_printed, ev.residuals, ev.residual_jacobian)
        return dataclasses.replace(self._evaluation(x, out, ev.wall_time_s), replayed=True)

    def evaluate(self, x, gradient: bool = False) -> Evaluation:
        """The evaluation at x — from the cache, a seeded record, or a new simulation (with
        sensitivities if ``gradient``; a cached point without them is simulated again)."""
        x = np.atleast_1d(np.asarray(x, float))
        key = tuple(np.round(x, 12))
        cached = self._cache.get(key)
        if cached is not None and (not gradient or cached.jacobian is not None):
            return cached
        ev = self._replay(key, x, gradient)
        if ev is None:
            t0 = time.perf_counter()
            out = self.simulate(x, gradient=True) if gradient else self.simulate(x)
            ev = self._evaluation(x, out, time.perf_counter() - t0)
        return self._add(key, ev)

    def _evaluation(self, x, out, wall_time_s: float) -> Evaluation:
        if not isinstance(out, Simulated):          # (metric, signed, positions, stats)
            metric, signed, positions, stats = out
            out = Simulated(np.array([metric], float), signed, positions, stats)
        metrics = np.asarray(out.metrics, float)
        ev = Evaluation(x.copy(), float(metrics[0]), float(out.signed),
                        self.objective_of(metrics), out.positions, out.stats, wall_time_s,
                        iteration=len(self.history), as_printed=out.as_printed,
                        metrics=metrics, jacobian=out.jacobian, residuals=out.residuals,
                        residual_jacobian=out.residual_jacobian)
        if out.jacobian is not None:
            n = self.targets.size
            r = (metrics[:n] - self.targets) / self.scales
            ev.jacobian = np.asarray(out.jacobian, float)
            ev.gradient = 2.0 * (r / self.scales) @ ev.jacobian[:n]
        return ev

    def _add(self, key, ev: Evaluation) -> Evaluation:
        self._cache[key] = ev
        self.history.append(ev)
        if self.on_evaluation is not None:
            self.on_evaluation(ev)
        return ev

    def evaluate_many(self, points, map_=None) -> list[Evaluation]:
        """Evaluations at many points (a population): the new ones are simulated through
        ``map_(simulate, points)`` — an executor's parallel map — and enter the history
        in the order given."""
        xs = [np.atleast_1d(np.asarray(x, float)) for x in points]
        keys = [tuple(np.round(x, 12)) for x in xs]
        todo, seen = [], set()
        for x, key in zip(xs, keys):
            if key not in self._cache and key not in self._seeded and key not in seen:
                todo.append(x)
                seen.add(key)
        outs = {}
        if todo:
            t0 = time.perf_counter()
            results = (map_ or _serial_map)(self.simulate, todo)
            wall = (time.perf_counter() - t0) / len(todo)
            for x, out in zip(todo, results):
                outs[tuple(np.round(x, 12))] = out
        evs = []
        for x, key in zip(xs, keys):
            if key in outs:
                out = outs.pop(key)
                stats = out.stats if isinstance(out, Simulated) else out[3]
                self._add(key, self._evaluation(x, out, stats.get("wall_time_s", wall)))
            evs.append(self.evaluate(x))
        return evs

    def objective(self, x) -> float:
        return self.evaluate(x).objective

    def value_and_gradient(self, x) -> tuple[float, np.ndarray]:
        """J and dJ/dx at x from one simulation with sensitivities."""
        ev = self.evaluate(x, gradient=True)
        return ev.objective, ev.gradient

    def reached(self, ev: Evaluation, tolerances) -> bool:
        """Every objective within its tolerance, every constraint met."""
        metrics = ev.metrics if ev.metrics is not None else np.array([ev.metric])
        n = self.targets.size
        ok = bool(np.all(np.abs(metrics[:n] - self.targets) <= np.asarray(tolerances)))
        for c in self.constraints:
            v = metrics[n + c.index]
            ok &= (c.lower is None or v >= c.lower - 1e-12) and \
                (c.upper is None or v <= c.upper + 1e-12)
        return ok

    def best(self) -> Evaluation:
        return min(self.history, key=lambda e: e.objective)


def _serial_map(fn, items):
    return [fn(x) for x in items]
