"""Inverse design (the paper's Algorithm 1): variables by path, objective, optimisers;
sensitivities for gradient optimisers (:mod:`fourdp.design.sensitivity`)."""

from .optimizer import Optimizer, Outcome
from .problem import Constraint, DesignProblem, Evaluation, Simulated, Variable

__all__ = ["Constraint", "DesignProblem", "Evaluation", "Optimizer", "Outcome", "Simulated",
           "Variable"]
