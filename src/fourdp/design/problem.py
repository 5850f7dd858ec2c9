"""The design problem of Algorithm 1: design values in, one simulation, metric and J out.

Optimisers see only :class:`DesignProblem`; it runs a forward simulation per new design
point, remembers every evaluation (so nothing is simulated twice and the record holds
every iteration), and tells the caller after each one (live tables, the HDF5 record).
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


@dataclass
class DesignProblem:
    """J(x) = ‖D_pred(x) − D_target‖² over box bounds, one simulation per new x."""

    variables: list[Variable]
    target: float
    simulate: Callable[[np.ndarray], tuple[float, float, np.ndarray, dict]]
    on_evaluation: Callable[[Evaluation], None] | None = None
    history: list[Evaluation] = field(default_factory=list)
    _cache: dict = field(default_factory=dict)
    _seeded: dict = field(default_factory=dict)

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
        deterministic optimiser then retraces its earlier path without re-simulating."""
        for ev in evaluations:
            x = np.atleast_1d(np.asarray(ev.x, float))
            self._seeded[tuple(np.round(x, 12))] = ev

    def evaluate(self, x) -> Evaluation:
        x = np.atleast_1d(np.asarray(x, float))
        key = tuple(np.round(x, 12))
        if key in self._cache:
            return self._cache[key]
        seeded = self._seeded.pop(key, None)
        if seeded is not None:
            ev = dataclasses.replace(seeded, x=x.copy(), iteration=len(self.history),
                                     objective=float((seeded.metric - self.target) ** 2),
                                     replayed=True)
        else:
            t0 = time.perf_counter()
            metric, signed, positions, stats = self.simulate(x)
            ev = Evaluation(x.copy(), float(metric), float(signed),
                            float((metric - self.target) ** 2), positions, stats,
                            time.perf_counter() - t0, iteration=len(self.history))
        self._cache[key] = ev
        self.history.append(ev)
        if self.on_evaluation is not None:
            self.on_evaluation(ev)
        return ev

    def objective(self, x) -> float:
        return self.evaluate(x).objective

    def best(self) -> Evaluation:
        return min(self.history, key=lambda e: e.objective)
