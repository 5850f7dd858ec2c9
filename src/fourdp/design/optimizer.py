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

    def __init__(self, **options):
        self.options = options

    @classmethod
    def from_table(cls, table: Table | None) -> "Optimizer":
        """Default: no options. Subclasses read theirs and call ``table.finish()``."""
        if table is not None:
            table.finish()
        return cls()

    def run(self, problem) -> Outcome:
        raise NotImplementedError
