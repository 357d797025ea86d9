"""The simulation: the scenario's MuJoCo model, the plant, the loop's stages and the closed loop.

``simulate(scenario, controller, seeds)`` runs a batch to the end; :class:`ClosedLoop` steps it.
"""

from .loop import ClosedLoop, Reference, Sensed, simulate
from .trajectory import (PER_RUN_KEYS, PLANT_KEYS, TRAJECTORY_DOC, Trajectory, check_size, default_log_every,
                         trajectory_metrics)

__all__ = ["ClosedLoop", "PER_RUN_KEYS", "PLANT_KEYS", "Reference", "Sensed", "TRAJECTORY_DOC", "Trajectory",
           "check_size", "default_log_every", "simulate", "trajectory_metrics"]
