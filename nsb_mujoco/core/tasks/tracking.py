"""The tracking task: follow the NSB layer's reference, nothing else (id ``EscortTracking2D-v0``).

The escort scene, episode and observation (core.tasks.escort), with a reward that pays only for the inner
layer's job: per robot i, averaged over robots,

    c_i = w_tracking·‖q_d,i − q_i‖/L + w_ctrl·mean_a (τ_ia/τ_max)² + termination_cost·terminated
    r_i = −c_i (reward_bound 0, L = 1 m), or −b·tanh(c_i/b) (reward_bound b > 0, L = R): in [−b, 0]

The ring and the obstacles enter only through the reference (the NSB layer keeps composing them); a policy in
force mode is the inner controller, scored against the reference it is given.
"""

from __future__ import annotations

from ..jit import jit
from .base import Task, bounded, effort, episode_outputs, never_ends
from .escort import OBSERVATION, escort_bounds, escort_observe


@jit
def tracking_reward(params, step, env, j, episode_step):
    """The tracking reward's terms into row j's info and each robot's reward into info_robots.reward_robots."""
    b = step.b
    info, robots = env.info[j, b], env.info_robots[j, b]
    n, p = step.q.shape
    termination = params.termination_cost if episode_step.charged else 0.0
    live = 1.0 if episode_step.live else 0.0
    tracking_term, ctrl_term, total = 0.0, 0.0, 0.0
    for i in range(n):
        tracking_cost = params.tracking_cost_weight * robots[i].tracking_error / params.reward_length_unit
        ctrl_cost = params.ctrl_cost_weight / p * effort(step.tau, i, params.force_max)
        robot = bounded(tracking_cost + ctrl_cost + termination, params.reward_bound) * live
        robots[i].reward_robots = robot
        tracking_term += tracking_cost
        ctrl_term += ctrl_cost
        total += robot
    info.reward_tracking = -(tracking_term / n) * live
    info.reward_ctrl = -(ctrl_term / n) * live
    info.reward_termination = -termination
    info.reward = total / n


@jit
def tracking_outputs(params, step, env, j):
    """The tracking task after a step (or a reset) of row step.b; GO_ON or STOP."""
    return episode_outputs(params, step, env, j, never_ends, tracking_reward, escort_observe)


class TrackingTask(Task):
    """The tracking task (module docstring)."""

    name = "tracking"
    keywords = {"tracking_cost_weight": 1.0, "ctrl_cost_weight": 0.1, "termination_cost": 100.0}
    reward_terms = ("reward_tracking", "reward_ctrl", "reward_termination")
    observation = OBSERVATION
    outputs = tracking_outputs

    kind_bounds = staticmethod(escort_bounds)
