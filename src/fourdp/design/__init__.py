"""Inverse design (the paper's Algorithm 1): variables by path, objective, optimisers."""

from .optimizer import Optimizer, Outcome
from .problem import DesignProblem, Evaluation, Variable

__all__ = ["DesignProblem", "Evaluation", "Optimizer", "Outcome", "Variable"]
