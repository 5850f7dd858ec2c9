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

__version__ = "0.1.0"

from .lazy import alias_moved_modules, lazy_exports  # noqa: E402

#: the public names and the module each lives in: imported on first use (PEP 562), so that
#: ``studyctl --help`` or a worker process pays only for what it touches
_PUBLIC = {
    "SolverError": "errors", "UserError": "errors", "History": "fe.constraints",
    "Mesh": "fe.mesh", "strip_mesh": "fe.mesh", "Model": "fe.model",
    "SolverOptions": "fe.model", "Term": "fe.terms", "hookimpl": "plugins.hookspecs",
    "Material": "stimuli.materials", "Metric": "design.metric", "ModelSpec": "modelfile",
    "build_model": "modelfile", "load_model": "modelfile", "read_model_data": "modelfile",
    "plugin_manager": "plugins", "Result": "fe.results", "open_result": "fe.results",
    "open_study": "study.record",
}

__getattr__, __dir__ = lazy_exports(__name__, _PUBLIC)

#: modules that moved when the package was grouped into layers (issue 16): old path → new
MOVED = {f"fourdp.{old}": f"fourdp.{new}" for old, new in {
    "hookspecs": "plugins.hookspecs", "plugin_checks": "plugins.checks",
    "materials": "stimuli.materials", "programmes": "stimuli.programmes",
    "results": "fe.results", "memory": "fe.memory", "metric": "design.metric",
    "fitstrain": "calibration.fitstrain", "uncertainty": "calibration.uncertainty",
    "export": "records.export", "uncertainty_command": "cli.calibration",
    "diagnose.command": "cli.diagnose", "contours.command": "cli.contours",
}.items()}
alias_moved_modules(MOVED)

__all__ = [*_PUBLIC, "__version__"]
