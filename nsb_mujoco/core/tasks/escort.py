"""The escort task: surround the target on an evenly spaced ring, clear of obstacles (ids ``EscortPaper*``,
``Escort*``).

Reward, per robot i, averaged over robots (``help(nsb_mujoco.envs.EscortEnv)``):

    c_i = w_radius·|‖q_i − q_t‖ − R|/L + w_spacing·|edge ending at i − l|/L + w_tracking·‖q_d,i − q_i‖/L
          + w_ctrl·mean_a (τ_ia/τ_max)² + w_obstacle·Σ_o max(d − ‖q_i − q_o‖, 0)/L + termination_cost·terminated
    r_i = −c_i (reward_bound 0, L = 1 m), or −b·tanh(c_i/b) (reward_bound b > 0, L = R): in [−b, 0]

The observation: the loop's measured state, the target, the obstacles, the reference the inner layer
tracks and the NSB tasks' errors (OBSERVATION).
"""

from __future__ import annotations

import math

import numpy as np

from ..jit import jit
from .base import (ObservationPart, Task, bounded, effort, episode_outputs, never_ends, put, put_matrix, put_points,
                   put_vector, reference)

REWARD_TERMS = ("reward_radius", "reward_spacing", "reward_tracking", "reward_ctrl", "reward_obstacle",
                "reward_termination")

# the observation's layout, in the order observe() writes it: the env's spaces, bounds, observation_structure
# and PettingZoo's per-agent split are made from this table (tests/test_env.py checks observe against it)
OBSERVATION = (
    ObservationPart("time", "1", "time", False, "s"),
    ObservationPart("q", "n p", "position", True, "m"),
    ObservationPart("qdot", "n p", "velocity", False, "m/s"),
    ObservationPart("target", "p", "target", False, "m"),
    ObservationPart("target_velocity", "p", "velocity", False, "m/s"),
    ObservationPart("obstacles", "m p", "position", True, "m"),
    ObservationPart("q_d", "n p", "position", True, "m"),
    ObservationPart("qdot_d", "n p", "velocity", False, "m/s"),
    ObservationPart("qddot_d", "n p", "acceleration", False, "m/s²"),
    ObservationPart("radius_error", "n", "radius_error", False, "m²"),
    ObservationPart("ring_error", "n", "ring_error", False, "m²"),
    ObservationPart("obstacle_error", "n m", "obstacle_error", False, "m"),
)


@jit
def escort_reward(params, step, env, j, episode_step):
    """The reward's terms into row j's info (weighted, averaged over robots, zero unless the episode ran) and each
    robot's reward into info_robots.reward_robots (n,)."""
    b = step.b
    info, robots = env.info[j, b], env.info_robots[j, b]
    n, p = step.q.shape
    termination = params.termination_cost if episode_step.charged else 0.0
    live = 1.0 if episode_step.live else 0.0
    per_length = 1.0 / params.reward_length_unit
    spacing_by_robot = env.spacing
    order = step.ring.order
    for i in range(n):
        spacing_by_robot[i] = 0.0
    for k in range(order.shape[0]):  # the ring edge ending at robot k_j
        spacing_by_robot[order[k]] = robots[k].spacing_error
    radius_term, spacing_term, tracking_term, ctrl_term, obstacle_term = 0.0, 0.0, 0.0, 0.0, 0.0
    total = 0.0
    for i in range(n):
        radius_cost = params.radius_cost_weight * robots[i].radius_error * per_length
        spacing_cost = params.spacing_cost_weight * spacing_by_robot[i] * per_length
        tracking_cost = params.tracking_cost_weight * robots[i].tracking_error * per_length
        ctrl_cost = params.ctrl_cost_weight / p * effort(step.tau, i, params.force_max)
        obstacle_cost = params.obstacle_cost_weight * env.depth[i] * per_length
        robot = bounded(radius_cost + spacing_cost + tracking_cost + ctrl_cost + obstacle_cost + termination,
                        params.reward_bound) * live
        robots[i].reward_robots = robot
        radius_term += radius_cost
        spacing_term += spacing_cost
        tracking_term += tracking_cost
        ctrl_term += ctrl_cost
        obstacle_term += obstacle_cost
        total += robot
    info.reward_radius = -(radius_term / n) * live
    info.reward_spacing = -(spacing_term / n) * live
    info.reward_tracking = -(tracking_term / n) * live
    info.reward_ctrl = -(ctrl_term / n) * live
    info.reward_obstacle = -(obstacle_term / n) * live
    info.reward_termination = -termination
    info.reward = total / n


@jit
def observe(obs, params, step, low, high):
    """The flat observation (EscortEnv's docstring) of a row, in OBSERVATION's order: time, q̂, q̂̇, target, its
    velocity, obstacles, q_d, q̇_d, q̈_d (velocity mode: what the NSB layer would command from here), then the NSB
    task errors f̃_3 (n,), f̃_2 (n,), f̃_1 (n, m); each value kept in [low, high] (non-finite made finite). In the
    params' units: time in time_unit, lengths in length_unit (squared lengths in its square), velocities in
    length_unit/s; with ``relative`` the robots', obstacles' and reference positions less the target's."""
    L, rel, target = params.length_unit, params.relative != 0, step.target
    q_ref, v_ref, a_ref = reference(params, step)
    errors = step.task_errors
    at = put(obs, 0, step.t / params.time_unit, low, high)
    at = put_points(obs, at, step.q_meas, target, rel, low, high, L)
    at = put_matrix(obs, at, step.qdot_meas, low, high, L)
    at = put_vector(obs, at, target, low, high, L)
    at = put_vector(obs, at, step.target_velocity, low, high, L)
    at = put_points(obs, at, step.obstacles, target, rel, low, high, L)
    at = put_points(obs, at, q_ref, target, rel, low, high, L)
    at = put_matrix(obs, at, v_ref, low, high, L)
    at = put_matrix(obs, at, a_ref, low, high, L)
    at = put_vector(obs, at, errors.radius, low, high, L * L)
    at = put_vector(obs, at, errors.ring, low, high, L * L)
    put_matrix(obs, at, errors.obstacle, low, high, L)


@jit
def escort_observe(params, step, env, fresh):
    """observe() into row step.b of the env's observation."""
    observe(env.obs[step.b], params, step, env.low, env.high)


@jit
def escort_outputs(params, step, env, j):
    """The escort task after a step (or a reset) of row step.b; GO_ON or STOP."""
    return episode_outputs(params, step, env, j, never_ends, escort_reward, escort_observe)


def escort_bounds(scenario, normalized: bool, max_episode_steps: int, dt: float, velocity_limit: float,
                  keywords=None) -> dict:
    """The bounds of each part of OBSERVATION (Task.observation_bounds). Physical: finite, far beyond the
    divergence bounds (values only reach them in a diverging last step, and are clipped there). Normalised
    (lengths in R, positions but the target's relative to the target, time in episodes): tight, a robot's relative
    position within P = 2 + 2·(the farthest start from the target, randomized starts included)/R, velocities
    within V = 2·max(outer.max_reference_speed, velocity_limit)/R (R/s: the reference never reaches it); values
    beyond are clipped."""
    sc, p = scenario, scenario.dim
    if normalized:
        R = sc.outer.R
        start = np.asarray(sc.initial_positions, dtype=float) - sc.target.position(np.array(0.0))
        farthest = float(np.linalg.norm(start, axis=1).max())
        if sc.randomize is not None:
            farthest = max(farthest + sc.randomize.jitter * math.sqrt(p),
                           sc.randomize.annulus[1] if sc.randomize.annulus is not None else 0.0)
        pos = 2.0 + 2.0 * farthest / R
        vel = 2.0 * min(max(sc.outer.max_reference_speed, velocity_limit), sc.velocity_bound) / R
        time, target, radius_hi = 1.0, sc.target.reach(sc.duration) / R + 1.0, 0.5
        ring_hi, obstacle_hi = 0.5 * (sc.outer.l / R) ** 2, sc.outer.d / R
    else:
        pos = 10.0 * sc.divergence_distance + sc.target.reach(sc.duration)
        vel = 10.0 * sc.velocity_bound
        time, target, radius_hi = max_episode_steps * dt, pos, 0.5 * max(sc.outer.R, sc.outer.l) ** 2
        ring_hi, obstacle_hi = 0.5 * sc.outer.l ** 2, sc.outer.d
    err_lo = -2.0 * p * pos * pos
    return {"time": (0.0, time), "position": (-pos, pos), "velocity": (-vel, vel),
            "acceleration": (-2.0 * vel / dt, 2.0 * vel / dt), "target": (-target, target),
            "radius_error": (err_lo, radius_hi), "ring_error": (err_lo, ring_hi), "obstacle_error": (0.0, obstacle_hi)}


class EscortTask(Task):
    """The escort task (module docstring)."""

    name = "escort"
    keywords = {
        "radius_cost_weight": 1.0,
        "spacing_cost_weight": 1.0,
        "tracking_cost_weight": 1.0,
        "ctrl_cost_weight": 0.1,
        "obstacle_cost_weight": 10.0,
        "termination_cost": 100.0,
    }
    reward_terms = REWARD_TERMS
    observation = OBSERVATION
    outputs = escort_outputs

    kind_bounds = staticmethod(escort_bounds)
