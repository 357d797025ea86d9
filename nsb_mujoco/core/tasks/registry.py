"""The shipped tasks, their one params record and one info record, and the compiled choice among them.

A task's code is its index in :data:`TASKS`. The params record (:data:`TASK_PARAMS`) holds the numbers every
task takes (``base.COMMON_PARAMS``) and each task's numbers (``Task.keywords``, a name two tasks share meaning
the same number in both); the info record (:data:`INFO`) the info values every task writes and each task's
reward terms. :func:`task_outputs` picks the task's row function by ``params.task``, so the loop's driver has
one type for every task and compiles once per installation (as ``controllers.laws.control_law`` does for the
laws). A new task is its file, a line in :data:`TASKS` and a branch in :func:`task_outputs`; a test checks that
the two agree.
"""

from __future__ import annotations

import numpy as np

from ...errors import ScenarioError
from ..jit import jit
from ..records import record_type
from .base import COMMON_INFO, COMMON_PARAMS, Task
from .escort import EscortTask, escort_outputs
from .follow import FollowTask, follow_outputs
from .tracking import TrackingTask, tracking_outputs

TASKS = (EscortTask, TrackingTask, FollowTask)  # a task's code is its index
ESCORT, TRACKING, FOLLOW = range(3)


def task_record_types(tasks) -> tuple[np.dtype, np.dtype]:
    """(params, info) record types of ``tasks``: the common fields, then each task's own, a shared name once."""
    params = dict(COMMON_PARAMS)
    info = {key: "f8" for key in COMMON_INFO}
    for task in tasks:
        params.update({name: "f8" for name in task.keywords})
        info.update({name: "f8" for name in (*task.reward_terms, *task.info_fields)})
    return record_type(params), record_type(info)


TASK_PARAMS, INFO = task_record_types(TASKS)
TASK_NAMES = tuple(task.name for task in TASKS)


def get_task(name) -> Task:
    """The shipped task called ``name`` (``escort``, ``tracking``, ``follow``)."""
    if not isinstance(name, str) or name not in TASK_NAMES:
        raise ScenarioError(f"task: expected one of {', '.join(TASK_NAMES)}, got {name!r}")
    code = TASK_NAMES.index(name)
    return TASKS[code](code)


@jit
def task_outputs(params, step, env, j):
    """The outputs of the task of ``params.task`` after a step (or a reset) of row step.b (base's docstring):
    GO_ON, STOP, or the robot at which the task ended the episode."""
    task = params.task
    if task == TRACKING:
        return tracking_outputs(params, step, env, j)
    if task == FOLLOW:
        return follow_outputs(params, step, env, j)
    return escort_outputs(params, step, env, j)
