"""Gain tuning (``nsb-mujoco tune``): a controller's gains searched on a set of scenarios with Optuna, resumably.

:mod:`.space` the search space (from the controller's ``Gains``, a ``--space`` file), :mod:`.objective` what a
trial costs (the bench's runs, one batch of seeds per scenario, against the default gains), :mod:`.study` the
Optuna study (storage, resume, workers, held-out seeds), :mod:`.output` best.yaml, trials.csv, figures, report.
Optuna is the optional extra ``tune``.
"""

from .objective import OBJECTIVES, Cases
from .space import default_space, read_space
from .study import TuneSettings, tune

__all__ = ["OBJECTIVES", "Cases", "TuneSettings", "default_space", "read_space", "tune"]
