"""The base class of optimisers (implemented by plugins, see ``fourdp_register_optimizers``)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ..config import Table


@dataclass
class Outcome:
    """What an optimiser reports: its best design and whether it met its own criterion."""

    x: np.ndarray
    converged: bool
    message: str


class Optimizer:
    """Minimises a :class:`~fourdp.design.problem.DesignProblem` inside its bounds.

    ``max_variables`` says how many design variables the method handles (1 for scalar
    methods); options come from the ``[design.optimizer]`` table.
    """

    name: ClassVar[str] = ""
    description: ClassVar[str] = ""
    max_variables: ClassVar[int | None] = None
    #: whether the method honours metric constraints ([[design.constraints]])
    constraints: ClassVar[bool] = False
    #: option name → default; the type of the default is the type the file must give
    #: (a positive float, an integer ≥ 1 — ≥ 0 if the default is 0, "automatic" —, a
    #: boolean, or one of ``choices[name]``)
    defaults: ClassVar[dict] = {}
    choices: ClassVar[dict] = {}

    def __init__(self, **options):
        unknown = set(options) - set(self.defaults)
        if unknown:
            raise TypeError(f"{self.name}: unknown options {sorted(unknown)}")
        self.options = dict(self.defaults) | options
        for key, value in self.options.items():
            setattr(self, key, value)

    @classmethod
    def from_table(cls, table: Table | None) -> "Optimizer":
        """Read the options named in ``defaults`` from ``[design.optimizer]``; unknown
        fields are rejected."""
        if table is None:
            return cls()
        options = {}
        for key, default in cls.defaults.items():
            if isinstance(default, bool):
                options[key] = table.boolean(key, default)
            elif isinstance(default, str):
                options[key] = table.string(key, default, choices=cls.choices.get(key))
            elif isinstance(default, int):
                # a default of 0 means "automatic" (population size, one worker per core)
                options[key] = table.integer(key, default, minimum=0 if default == 0 else 1)
            else:
                options[key] = table.number(key, default, positive=True)
        table.finish(allowed_extra=("name",))
        return cls(**options)

    def run(self, problem) -> Outcome:
        raise NotImplementedError
