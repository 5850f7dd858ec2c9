"""Every extension point of fourdp, in one file. Plugin authors implement these.

A plugin is any module or object with functions decorated ``@fourdp.hookimpl`` and named
after a hook below. Hooks are grouped by the phase in which they are called. Each
``register`` hook returns classes; fourdp collects them into a registry that rejects
duplicate names and lists the choices when a name is unknown (``studyctl plugins``).
Hooks take keyword arguments only, so more context can be added later without breaking
existing plugins.
"""

from __future__ import annotations

import pluggy

hookspec = pluggy.HookspecMarker("fourdp")
hookimpl = pluggy.HookimplMarker("fourdp")


# --- model building ---------------------------------------------------------------------

@hookspec
def fourdp_register_materials() -> list[type]:
    """Return material classes (subclasses of :class:`fourdp.Material`).

    Each class has a unique ``kind`` (the name used as ``model = "..."`` in a model
    file), builds itself from its TOML table with ``from_table`` and supplies its elastic
    moduli, viscosity, density and its stimulus strain history u_i(t) along its local axes.
    """


@hookspec
def fourdp_register_terms() -> list[type]:
    """Return physics-term classes (subclasses of :class:`fourdp.Term`).

    A term adds a residual R(u, t) and its tangent to the equations (springs, contact
    penalties, …); ``kind`` is how ``[[terms]]`` tables in a model file name it, and
    ``from_table`` builds it. The diagnosis library adds terms to test missing physics.
    """


# --- measuring the result ---------------------------------------------------------------

@hookspec
def fourdp_register_metrics() -> list[type]:
    """Return shape-metric classes (subclasses of :class:`fourdp.Metric`).

    A metric turns nodal positions of a deformed model into one number (a chord length,
    an angle, a displacement) with a unit; ``name`` is how model and design files refer
    to it.
    """


# --- inverse design ---------------------------------------------------------------------

@hookspec
def fourdp_register_optimizers() -> list[type]:
    """Return optimiser classes (subclasses of :class:`fourdp.Optimizer`).

    An optimiser drives a :class:`fourdp.design.DesignProblem`: it asks for the
    objective J(x) = ‖D_pred(x) − D_target‖² (or the signed residual, for root finding)
    at design points inside the bounds, and returns the best design it found. Every
    evaluation is one forward simulation, recorded by the problem, so the optimiser
    need not count or log anything itself.
    """


# --- diagnosing a mismatch with a recording --------------------------------------------

@hookspec
def fourdp_register_candidates() -> list[type]:
    """Return candidate-physics classes (subclasses of
    :class:`fourdp.diagnose.Candidate`).

    A candidate is one piece of physics a model may have left out (gravity, a compliant
    clamp, a delayed stimulus, …). It declares its parameters with plausible ranges and
    starting values, says whether it applies to a model, and transforms the model file's
    merged tables to add that physics at given parameter values; ``studyctl diagnose``
    fits it to a recording with the FE model in the loop and ranks it against the others.
    ``name`` is how ``--candidates`` and reports refer to it.
    """
