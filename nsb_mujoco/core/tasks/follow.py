"""The follow task: the inner layer's job, posed so that a standard learner can learn it (id ``EscortFollow2D-v0``).

The escort scene and its NSB reference (the outer layer keeps composing the ring, the radius and the obstacles
into q_d, q̇_d, q̈_d); the policy, in force mode, is the inner controller. What makes it learnable, where the
escort task's force mode is not (BENCHMARKS.md, "Learning the follow task", has the measurements):

- **a reward with a gradient at every distance that matters, and always positive**: per robot i, with its
  tracking error e_i = ‖q_d,i − q_i‖/R and velocity error v_i = ‖q̇_d,i − q̇_i‖/(R/s) (true state),

      r_i = alive + w_p·(τ(e_i/σ_p) + τ(e_i/σ_f))/2 + w_v·τ(v_i/σ_v) − w_a·mean_a a_ia²,   τ(x) = 1/(1 + x²)

  τ is dm_control's ``tolerance`` with a long tail (value 1/2 at x = 1, a slope at every distance); two length
  scales, a coarse one (σ_p = 0.2 R) that pulls from far and a fine one (σ_f = 0.01 R) that pays for precision;
  a the normalised action. With the defaults r_i ∈ [0, 1.1] and the reward is the robots' mean: ending an
  episode early only forgoes reward, so it never pays (as in Gymnasium's "healthy" envs);
- **an episode that ends when a robot leaves its arena**: farther than ``arena_radius``·R from the target or
  ``reference_margin``·R from its reference (terminated; ``info["out_of_bounds_robot"]`` names it), besides the
  loop's own divergence; a robot is never far from where it should be;
- **an observation that makes the step Markov enough**: per robot, the position error q_d − q̂ and velocity error
  q̇_d − q̂̇ (in R, R/s), the reference's feedforward q̇_d, q̈_d, the integral of the position error (the memory a
  constant disturbance needs; kept in ±``integral_limit``·R·s, zeroed at each reset), the previous action and,
  in residual mode, the inner controller's own force (τ/τ_max; zero otherwise); and time;
- **an action range fitted to the task**: force mode maps the action space's [−1, 1] to ±``force_range`` (20 N:
  what IRPD-SMC commands on these episodes, its peak 40 N in the first second aside), not the actuators' ±100 N
  (an action outside the space is not clipped by the env: MuJoCo clips its force at ``ctrlrange``, and the
  reward's range above holds for actions in the space, as SB3's policies give).

A frozen diverged episode (``absorb_divergence``) would go on collecting the positive reward, and the reward is
bounded by construction: the task refuses both options.
"""

from __future__ import annotations

import numpy as np

from ..jit import jit
from .base import ObservationPart, Task, episode_outputs, put, put_matrix, reference
from .escort import escort_bounds

FOLLOW_OBSERVATION = (
    ObservationPart("time", "1", "time", False, "s"),
    ObservationPart("position_error", "n p", "position_error", False, "m"),
    ObservationPart("velocity_error", "n p", "velocity", False, "m/s"),
    ObservationPart("qdot_d", "n p", "velocity", False, "m/s"),
    ObservationPart("qddot_d", "n p", "acceleration", False, "m/s²"),
    ObservationPart("error_integral", "n p", "integral", False, "m·s"),
    ObservationPart("last_action", "n p", "action", False, "1"),
    ObservationPart("inner_force", "n p", "action", False, "1"),
)
INTEGRAL = 0  # the memory slot of the error's integral


@jit
def tolerance(x):
    """1/(1 + x²): 1 at 0, 1/2 at |x| = 1, a slope everywhere (dm_control's long-tail tolerance, margin 1)."""
    return 1.0 / (1.0 + x * x)


@jit
def gap_row(x, y, i):
    """‖x_i − y_i‖ of rows i of x and y (n, p)."""
    total = 0.0
    for a in range(x.shape[1]):
        u = x[i, a] - y[i, a]
        total += u * u
    return np.sqrt(total)


@jit
def action_given(params, step, i, a):
    """The action (normalised, as the policy gave it) that reached robot i's axis a this step."""
    if params.velocity_mode != 0:
        u = step.command.qdot_given[i, a]
    elif params.residual_mode != 0:
        u = step.command.residual[i, a]
    else:
        u = step.command.tau[i, a]
    return (u - params.action_offset) / params.action_scale


@jit
def out_of_bounds(params, step):
    """The first robot (not lost) farther than arena_radius·R from the target or reference_margin·R from its
    reference (true state), −1 if none."""
    q_ref, _, _ = reference(params, step)
    n, p = step.q.shape
    for i in range(n):
        if step.lost[i] != 0.0:
            continue
        far = 0.0
        for a in range(p):
            u = step.q[i, a] - step.target[a]
            far += u * u
        if np.sqrt(far) > params.arena_radius * step.R or gap_row(q_ref, step.q, i) > params.reference_margin * step.R:
            return i
    return -1


@jit
def follow_reward(params, step, env, j, episode_step):
    """The follow reward's terms into row j's info and each robot's reward into info_robots.reward_robots."""
    b = step.b
    info, robots = env.info[j, b], env.info_robots[j, b]
    n, p = step.q.shape
    live = 1.0 if episode_step.live else 0.0
    R = step.R
    position_term, velocity_term, action_term, total = 0.0, 0.0, 0.0, 0.0
    for i in range(n):
        e = robots[i].tracking_error / R
        v = robots[i].velocity_error / R
        position = params.position_weight * 0.5 * (tolerance(e / params.position_scale)
                                                   + tolerance(e / params.fine_position_scale))
        velocity = params.velocity_weight * tolerance(v / params.velocity_scale)
        effort = 0.0
        for a in range(p):
            u = action_given(params, step, i, a)
            effort += u * u
        action = -params.action_cost_weight * effort / p
        robot = (params.alive_reward + position + velocity + action) * live
        robots[i].reward_robots = robot
        position_term += position
        velocity_term += velocity
        action_term += action
        total += robot
    info.reward_alive = params.alive_reward * live
    info.reward_position = position_term / n * live
    info.reward_velocity = velocity_term / n * live
    info.reward_action = action_term / n * live
    info.reward = total / n


@jit
def integrate(params, step, memory, fresh):
    """The integral of the measured position error q_d − q̂ over the episode (memory (n, k, p)), kept in
    ±integral_limit·R·s; at the episode's start (fresh) it stays as EscortCore.reset left it, zero."""
    if fresh:
        return
    q_ref, _, _ = reference(params, step)
    n, p = step.q.shape
    limit = params.integral_limit * step.R
    for i in range(n):
        for a in range(p):
            x = memory[i, INTEGRAL, a] + step.h * (q_ref[i, a] - step.q_meas[i, a])
            memory[i, INTEGRAL, a] = min(max(x, -limit), limit)


@jit
def follow_observe(obs, params, step, memory, fresh, low, high):
    """FOLLOW_OBSERVATION's parts in order, in the params' units (lengths in length_unit, time in time_unit)."""
    L = params.length_unit
    q_ref, v_ref, a_ref = reference(params, step)
    n, p = step.q.shape
    at = put(obs, 0, step.t / params.time_unit, low, high)
    for i in range(n):
        for a in range(p):
            at = put(obs, at, (q_ref[i, a] - step.q_meas[i, a]) / L, low, high)
    for i in range(n):
        for a in range(p):
            at = put(obs, at, (v_ref[i, a] - step.qdot_meas[i, a]) / L, low, high)
    at = put_matrix(obs, at, v_ref, low, high, L)
    at = put_matrix(obs, at, a_ref, low, high, L)
    for i in range(n):
        for a in range(p):
            at = put(obs, at, memory[i, INTEGRAL, a] / L, low, high)
    for i in range(n):
        for a in range(p):
            at = put(obs, at, 0.0 if fresh else action_given(params, step, i, a), low, high)
    for i in range(n):
        for a in range(p):
            inner = step.tau[i, a] - step.command.residual[i, a] if params.residual_mode != 0 else 0.0
            at = put(obs, at, 0.0 if fresh else inner / params.force_max, low, high)


@jit
def follow_ends(params, step, env, j):
    """The robot that left its arena (out_of_bounds) while the episode runs, −1 if none, into row j's info."""
    leaving = out_of_bounds(params, step) if env.episodes[step.b].live != 0 and not step.diverged else -1
    env.info[j, step.b].out_of_bounds_robot = leaving
    return leaving


@jit
def follow_observe_row(params, step, env, fresh):
    """The error's integral advanced (zero at the episode's start), then the observation, of row step.b."""
    memory = env.memory[step.b]
    integrate(params, step, memory, fresh)
    follow_observe(env.obs[step.b], params, step, memory, fresh, env.low, env.high)


@jit
def follow_outputs(params, step, env, j):
    """The follow task after a step (or a reset) of row step.b: GO_ON, STOP, or the robot that left its arena
    (the loop then marks the row diverged: the bench reads it as a failed run)."""
    return episode_outputs(params, step, env, j, follow_ends, follow_reward, follow_observe_row)


def follow_bounds(scenario, normalized: bool, max_episode_steps: int, dt: float, velocity_limit: float,
                  keywords: dict) -> dict:
    """Each kind's bounds (FOLLOW_OBSERVATION): errors within twice the reference margin, velocities as the escort
    task's, accelerations within twice what the force range gives the lightest robot, the integral within its
    limit, actions within [−1, 1]; lengths in R when normalised."""
    escort = escort_bounds(scenario, normalized, max_episode_steps, dt, velocity_limit)
    R = scenario.outer.R
    L = R if normalized else 1.0
    error = 2.0 * keywords["reference_margin"] * R / L
    acceleration = 2.0 * keywords["force_range"] / float(np.min(scenario.mass)) / L
    integral = keywords["integral_limit"] * R / L
    return {"time": escort["time"], "position_error": (-error, error), "velocity": escort["velocity"],
            "acceleration": (-acceleration, acceleration), "integral": (-integral, integral), "action": (-1.0, 1.0)}


class FollowTask(Task):
    """The follow task (module docstring)."""

    name = "follow"
    keywords = {
        "alive_reward": 0.1,
        "position_weight": 0.8,
        "position_scale": 0.2,  # R
        "fine_position_scale": 0.01,  # R
        "velocity_weight": 0.2,
        "velocity_scale": 0.2,  # R/s
        "action_cost_weight": 0.1,
        "arena_radius": 4.0,  # R, around the target
        "reference_margin": 1.0,  # R, around each robot's reference
        "force_range": 20.0,  # N: force mode's action range
        "integral_limit": 1.0,  # R·s
    }
    reward_terms = ("reward_alive", "reward_position", "reward_velocity", "reward_action")
    info_fields = ("out_of_bounds_robot",)
    observation = FOLLOW_OBSERVATION
    memory_slots = 1
    positive = frozenset({"position_scale", "fine_position_scale", "velocity_scale", "arena_radius",
                          "reference_margin", "force_range"})
    # a frozen diverged row would go on collecting the positive reward; the reward is bounded by construction
    unsupported_options = ("absorb_divergence", "reward_bound")
    outputs = follow_outputs
    kind_bounds = staticmethod(follow_bounds)

    def action_bounds(self, scenario, action_mode, velocity_limit, residual_scale, keywords):
        """Force mode: ±force_range (N); the other modes as every task."""
        if action_mode == "force":
            return -keywords["force_range"], keywords["force_range"]
        return super().action_bounds(scenario, action_mode, velocity_limit, residual_scale, keywords)
