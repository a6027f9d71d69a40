"""Tuning a controller for any plant FMU from a study file (``pyco tune STUDY.toml``).

One module per step: :mod:`~pyco.tune.study` reads and checks the file, :mod:`~pyco.tune.controllers`
builds the controller library's blocks, :mod:`~pyco.tune.problem` makes the closed loop a
:class:`pyco.optim.ControllerProblem`, :mod:`~pyco.tune.run` searches it, :mod:`~pyco.tune.front`
tabulates the evaluations, front and picked points, :mod:`~pyco.tune.report` writes the files.
"""

from .study import Study, StudyError, load_study

__all__ = ["Study", "StudyError", "load_study"]
