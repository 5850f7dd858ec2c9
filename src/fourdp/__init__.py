"""fourdp: inverse design of 4D-printed structures.

The workflow in five lines — mesh, materials, constraints, simulate, metric:

>>> import numpy as np, fourdp
>>> mesh = fourdp.strip_mesh(20.0, [("tpu", 1.0), ("gel", 1.0)], nodes=(11, 5))
>>> model = fourdp.Model(mesh)
>>> class Gel(fourdp.Material):
...     def stimulus_strain(self, t):
...         return np.array([0.01, 0.01, 0.0]) * min(t, 1.0)
>>> model.set_subregion("tpu", fourdp.Material("tpu", E=12.0, nu=0.3))
>>> model.set_subregion("gel", Gel("gel", E=0.3, nu=0.45, viscosity=0.003))
>>> result = model.simulate(times=[0.0, 1.0])
>>> tip_rise = result.final[mesh.node_sets["right_bottom"][0], 1] - 0.0
>>> bool(tip_rise < 0)   # the passive TPU is on the bottom: the strip curls downwards... or up?
True
"""

from .errors import SolverError, UserError
from .fe.constraints import History
from .fe.mesh import Mesh, strip_mesh
from .fe.model import Model, SolverOptions
from .hookspecs import hookimpl
from .materials import Material
from .metric import Metric
from .plugins import plugin_manager
from .results import Result, open_result

__version__ = "0.1.0"

__all__ = [
    "History", "Material", "Mesh", "Metric", "Model", "Result", "SolverError",
    "SolverOptions", "UserError", "hookimpl", "open_result", "plugin_manager",
    "strip_mesh", "__version__",
]
