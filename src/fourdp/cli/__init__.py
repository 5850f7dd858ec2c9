"""``studyctl``: the command line, one module per command group, all on one click group.

:mod:`.app` holds the group, its options, the :class:`~.app.App` every command shares and
the one error path (a user's mistake is one line and exit 2, a solver's failure exit 3, a
traceback only with ``--debug``). The commands: :mod:`.model` (``simulate``, ``plugins``),
:mod:`.design` (``design``), :mod:`.study` (``run``, ``status``, ``table``), :mod:`.view`
(``plot``, ``export``, ``serve``), :mod:`.calibration` (``fit-strain``, ``uncertainty``),
:mod:`.diagnose` (``diagnose``) and :mod:`.contours` (``contours study|diagnose``). A new
command is a ``@click.command`` taking ``@pass_app`` in the module of its group, added to
the list below. ``python -m fourdp`` runs the same group.
"""

from __future__ import annotations

from . import calibration, contours, design, diagnose, model, study, view
from .app import App, main, pass_app, studyctl

for _command in (model.simulate, model.list_plugins, design.design, study.run_study_command,
                 study.status_command, study.table_command, view.plot, view.export_command,
                 view.serve_command, calibration.fit_strain_command,
                 calibration.uncertainty_command, diagnose.diagnose_command,
                 contours.contours_command):
    studyctl.add_command(_command)

__all__ = ["App", "main", "pass_app", "studyctl"]
