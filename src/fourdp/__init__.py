"""fourdp: inverse design of 4D-printed structures.

The workflow — mesh, materials, constraints, simulate, metric — in a few lines (this is a
tested doctest): a 20 mm strip of hydrogel (top) on TPU (bottom) whose gel swells by 5%.

>>> import numpy as np, fourdp
>>> mesh = fourdp.strip_mesh(20.0, [("tpu", 1.0), ("gel", 1.0)], nodes=(11, 5))
>>> model = fourdp.Model(mesh)
>>> class Gel(fourdp.Material):
...     def stimulus_strain(self, t):            # measured free strain u_i(t)
...         return np.full(3, 0.05 * min(t, 1.0))
>>> model.set_subregion("tpu", fourdp.Material("tpu", E=12.0, nu=0.3))
>>> model.set_subregion("gel", Gel("gel", E=0.3, nu=0.45, viscosity=0.003))
>>> result = model.simulate(times=[0.0, 1.0])
>>> chord = fourdp.plugin_manager().metrics.get("chord_length")()
>>> round(chord.final(result.positions, model), 2)   # mm: the strip lengthens and curls
20.15
"""

from .errors import SolverError, UserError
from .fe.constraints import History
from .fe.mesh import Mesh, strip_mesh
from .fe.model import Model, SolverOptions
from .fe.terms import Term
from .hookspecs import hookimpl
from .materials import Material
from .metric import Metric
from .modelfile import ModelSpec, build_model, load_model, read_model_data
from .plugins import plugin_manager
from .results import Result, open_result

__version__ = "0.1.0"

from .study.record import open_study  # noqa: E402  (after __version__: the study records it)

__all__ = [
    "History", "Material", "Mesh", "Metric", "Model", "ModelSpec", "Result", "SolverError",
    "SolverOptions", "Term", "UserError", "build_model", "hookimpl", "load_model", "open_result",
    "open_study",
    "plugin_manager", "read_model_data", "strip_mesh", "__version__",
]
