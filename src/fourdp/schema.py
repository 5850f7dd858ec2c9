"""One table of every recorded variable: its dims, unit and long name.

The HDF5 writer (h5py) and the xarray readers both take units and names from here, so a
file written today reads back with the same attributes (xarray cannot append to HDF5 and
drops attrs in arithmetic, so the table, not the arrays, is the source of truth).
"""

from __future__ import annotations

from pathlib import Path

from .errors import UserError

VARIABLES: dict[str, tuple[tuple[str, ...], str, str]] = {
    "time": (("time",), "s", "time since the stimulus started"),
    "position": (("time", "node", "axis"), "mm", "current nodal position"),
    "displacement": (("time", "node", "axis"), "mm", "nodal displacement from the as-printed shape"),
    "reference_position": (("node", "axis"), "mm", "as-printed (reference) nodal position"),
    "connectivity": (("element", "local_node"), "1", "element node indices"),
    "element_material": (("element",), "1", "index into the material list"),
    "reaction": (("node", "axis"), "N", "constraint reaction at the final time"),
    "node_sets": (("node_set", "node"), "1", "1 where the node is in the named node set (left, right_top, …)"),
    "element_sets": (("element_set", "element"), "1", "1 where the element is in the named element set (the layers, the base, all)"),
    # one row per forward simulation of an inverse design (Algorithm 1)
    "design_value": (("iteration", "variable"), "", "design variable values (units per variable)"),
    "metric": (("iteration",), "", "predicted shape metric D_pred (unit in the metric attr)"),
    "objective": (("iteration",), "", "J = (D_pred − D_target)², metric unit squared"),
    "wall_time": (("iteration",), "s", "wall time of the forward simulation"),
    "steps": (("iteration",), "1", "time steps of the forward simulation"),
    "newton_iterations": (("iteration",), "1", "Newton iterations of the forward simulation"),
    "final_position": (("iteration", "node", "axis"), "mm", "nodal positions at the final time"),
    "as_printed_position": (("iteration", "node", "axis"), "mm", "as-printed nodal positions of the design"),
    "signed_metric": (("iteration",), "", "the metric with its natural sign (root finding; unit in the metric attr)"),
    "history_time": (("iteration", "time"), "s", "output times of the simulation (study histories = true)"),
    "history_position": (("iteration", "time", "node", "axis"), "mm", "nodal positions at every output time (study histories = true)"),
    # rows only designs with sensitivities or several metrics hold; their units depend on
    # the design's metrics and variables (fourdp.design.record.row_attrs)
    "metrics": (("iteration", "quantity"), "", "every metric of the design: the objectives', then the constraints'"),
    "metric_jacobian": (("iteration", "quantity", "variable"), "", "d(metric)/d(design variable) from the direct sensitivities"),
    "objective_gradient": (("iteration", "variable"), "", "dJ/d(design variable) from the direct sensitivities"),
    "residuals": (("iteration", "residual"), "", "the objectives as residuals r with sum r^2 = J: (D - T)/s, or a metric's own residuals / s when its target is 0"),
    "residual_jacobian": (("iteration", "residual", "variable"), "", "dr/d(design variable) from the direct sensitivities"),
    # one entry per case of a design study; in a study record (fourdp.open_study) every
    # variable, these and the ones above, gets the sweep's dims in front: (h, target, ...)
    "case": ((), "", "key of the case's group in the study record (cases/<key>)"),
    "status": ((), "", "case status: pending, running, done or failed"),
    "failure": ((), "", "why a failed case failed: out_of_reach, solver or error"),
    "reason": ((), "", "one-line reason of a failure, or the optimiser's message"),
    "optimum": (("variable",), "", "best design found (the closest one when out of reach); units per variable"),
    "optimum_metric": ((), "", "D_pred at the optimum (unit in the metric attr)"),
    "design_target": ((), "", "D_target of the case (unit in the metric attr)"),
    "error": ((), "", "D_pred − D_target at the optimum (unit in the metric attr)"),
    "simulations": ((), "1", "forward simulations the case used"),
    "reached": ((), "1", "1 when |D_pred − D_target| ≤ tolerance, else 0"),
    "converged": ((), "1", "1 when the optimiser met its own criterion, else 0"),
    "case_wall_time": ((), "s", "simulation wall time of the case, summed over its iterations"),
    "n_nodes": ((), "1", "nodes of the case's mesh (the node dim is padded with NaN to the largest)"),
    "iterations": ((), "1", "evaluations recorded for the case (the iteration dim is padded with NaN)"),
}

AXIS_NAMES = ("x", "y", "z")


def open_record(path: str | Path, what: str):
    """An HDF5 file of fourdp's opened for reading (an ``h5py.File``; close it, e.g. in a
    ``with``); a missing or unreadable file is one line naming it and ``what`` it should
    be."""
    import h5py             # the table above is read where h5py is not wanted
    path = Path(path)
    if not path.exists():
        raise UserError("file not found", file=str(path))
    try:
        return h5py.File(path, "r")
    except OSError as exc:
        raise UserError(f"cannot read as {what} ({exc})", file=str(path)) from None


def attrs(name: str) -> dict:
    dims, units, long_name = VARIABLES[name]
    return {"units": units, "long_name": long_name}


def dims(name: str) -> tuple[str, ...]:
    return VARIABLES[name][0]
