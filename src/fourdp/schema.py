"""One table of every recorded variable: its dims, unit and long name.

The HDF5 writer (h5py) and the xarray readers both take units and names from here, so a
file written today reads back with the same attributes (xarray cannot append to HDF5 and
drops attrs in arithmetic, so the table, not the arrays, is the source of truth).
"""

from __future__ import annotations

VARIABLES: dict[str, tuple[tuple[str, ...], str, str]] = {
    "time": (("time",), "s", "time since the stimulus started"),
    "position": (("time", "node", "axis"), "mm", "current nodal position"),
    "displacement": (("time", "node", "axis"), "mm", "nodal displacement from the as-printed shape"),
    "reference_position": (("node", "axis"), "mm", "as-printed (reference) nodal position"),
    "connectivity": (("element", "local_node"), "1", "element node indices"),
    "element_material": (("element",), "1", "index into the material list"),
    "reaction": (("node", "axis"), "N", "constraint reaction at the final time"),
    # one row per forward simulation of an inverse design (Algorithm 1)
    "design_value": (("iteration", "variable"), "", "design variable values (units per variable)"),
    "metric": (("iteration",), "", "predicted shape metric D_pred (unit in the metric attr)"),
    "objective": (("iteration",), "", "J = (D_pred − D_target)², metric unit squared"),
    "wall_time": (("iteration",), "s", "wall time of the forward simulation"),
    "steps": (("iteration",), "1", "time steps of the forward simulation"),
    "newton_iterations": (("iteration",), "1", "Newton iterations of the forward simulation"),
    "final_position": (("iteration", "node", "axis"), "mm", "nodal positions at the final time"),
    "as_printed_position": (("iteration", "node", "axis"), "mm", "as-printed nodal positions of the design"),
}

AXIS_NAMES = ("x", "y", "z")


def attrs(name: str) -> dict:
    dims, units, long_name = VARIABLES[name]
    return {"units": units, "long_name": long_name}


def dims(name: str) -> tuple[str, ...]:
    return VARIABLES[name][0]
