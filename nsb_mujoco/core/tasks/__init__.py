"""The reinforcement-learning tasks of the escort scene: the contract (``base``), one file per task, the registry.

``escort`` (the ids ``EscortPaper*`` and ``Escort*``) surrounds the target on a ring; ``tracking``
(``EscortTracking2D-v0``) scores following the NSB reference; ``follow`` (``EscortFollow2D-v0``) is that job
posed for a learner in force mode (a positive reward with a slope everywhere, an arena, an error observation). A task owns what an action commands, the episode's end,
the reward's terms, the info and the observation's layout; the loop (``nsb_mujoco.sim``) runs its stages and
calls the task's row function after each env step. docs/developing.md, "Adding an RL task".
"""

from .base import ACTION_MODES, ObservationPart, Task, part_shape
from .registry import INFO, TASK_NAMES, TASK_PARAMS, TASKS, get_task

__all__ = ["ACTION_MODES", "INFO", "ObservationPart", "TASKS", "TASK_NAMES", "TASK_PARAMS", "Task", "get_task",
           "part_shape"]
