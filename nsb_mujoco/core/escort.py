"""The escort task as a reinforcement-learning environment sees it: reward terms and the observation.

Row functions on one batch row, from the loop's state at the step an action led to (true state for
the reward, measured state and reference for the observation); nothing here knows Gymnasium.

Reward, per robot i, averaged over robots (``help(nsb_mujoco.envs.EscortEnv)``):

    c_i = w_radius·|‖q_i − q_t‖ − R|/L + w_spacing·|edge ending at i − l|/L + w_tracking·‖q_d,i − q_i‖/L
          + w_ctrl·mean_a (τ_ia/τ_max)² + w_obstacle·Σ_o max(d − ‖q_i − q_o‖, 0)/L + termination_cost·terminated
    r_i = −c_i (reward_bound 0, L = 1 m), or −b·tanh(c_i/b) (reward_bound b > 0, L = R): in [−b, 0]
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .jit import jit
from .records import record_type

# the env's numbers
ENV = record_type({
    "radius_cost_weight": "f8",
    "spacing_cost_weight": "f8",
    "tracking_cost_weight": "f8",
    "ctrl_cost_weight": "f8",
    "obstacle_cost_weight": "f8",
    "termination_cost": "f8",
    "terminate_on_collision": "i8",
    "max_episode_steps": "i8",
    "velocity_mode": "i8",  # 1: the action is the desired velocity; the observation's reference is what the NSB
    #                          layer would command from here
    "residual_mode": "i8",  # 1: the action is a force added to the inner controller's (residual learning)
    "action_scale": "f8",  # physical action = offset + scale · a (N, or m/s)
    "action_offset": "f8",
    "velocity_limit": "f8",  # desired velocities are kept in ±velocity_limit, m/s
    "force_max": "f8",  # the larger |ctrlrange| bound, N
    "lower": "f8",  # ctrlrange, N
    "upper": "f8",
    "d": "f8",  # safety distance, m
    "length_unit": "f8",  # m: the observation's lengths are in this unit (1, or R)
    "time_unit": "f8",  # s: the observation's time is in this unit (1, or the episode's length)
    "relative": "i8",  # 1: the observation's positions (robots, obstacles, reference) are relative to the target
    "reward_bound": "f8",  # 0: the reward is the cost's negative; b > 0: each robot's is −b·tanh(cost/b)
    "reward_length_unit": "f8",  # m: the reward's lengths are in this unit (1, or R with a reward_bound)
    "absorb_divergence": "i8",  # 1: a divergence does not end the episode; every later step pays the termination cost
})

# per batch row: the episode's flags
EPISODE = record_type({"terminated": "i8", "truncated": "i8", "live": "i8", "fresh": "i8", "steps": "i8"})

# a step's info values of one row; per robot; per robot and axis
INFO = record_type({key: "f8" for key in (
    "time", "collision", "saturation_fraction", "obstacle_clearance", "safety_violation", "diverged", "reward",
    "reward_radius", "reward_spacing", "reward_tracking", "reward_ctrl", "reward_obstacle", "reward_termination",
    "terminated", "truncated")})
INFO_ROBOT = record_type({key: "f8" for key in (
    "tracking_error", "velocity_error", "radius_error", "spacing_error", "reward_robots")})
INFO_AXIS = record_type({key: "f8" for key in ("tau_cmd", "tau_applied", "disturbance", "q", "qdot")})

REWARD_TERMS = ("reward_radius", "reward_spacing", "reward_tracking", "reward_ctrl", "reward_obstacle",
                "reward_termination")


@jit
def reward(errors, order, tau, depth, env, terminated, live, info, robots, spacing_by_robot):
    """The reward's terms into info (weighted, averaged over robots, zero unless live) and robots.reward_robots
    (n,); errors a core.metrics.StepErrors (spacing by ring position), depth (n,) from
    core.metrics.obstacle_distances(),
    spacing_by_robot (n,) scratch."""
    n, p = tau.shape
    termination = env.termination_cost if terminated else 0.0
    bound = env.reward_bound
    per_length = 1.0 / env.reward_length_unit
    for i in range(n):
        spacing_by_robot[i] = 0.0
    for j in range(order.shape[0]):  # the ring edge ending at robot k_j
        spacing_by_robot[order[j]] = errors.spacing[j]
    radius_term, spacing_term, tracking_term, ctrl_term, obstacle_term = 0.0, 0.0, 0.0, 0.0, 0.0
    total = 0.0
    saturated = 0.0
    for i in range(n):
        effort = 0.0
        for a in range(p):
            x = tau[i, a] / env.force_max
            effort += x * x
            if tau[i, a] < env.lower or tau[i, a] > env.upper:
                saturated += 1.0
        radius_cost = env.radius_cost_weight * errors.radius[i] * per_length
        spacing_cost = env.spacing_cost_weight * spacing_by_robot[i] * per_length
        tracking_cost = env.tracking_cost_weight * errors.tracking[i] * per_length
        ctrl_cost = env.ctrl_cost_weight / p * effort
        obstacle_cost = env.obstacle_cost_weight * depth[i] * per_length
        cost = radius_cost + spacing_cost + tracking_cost + ctrl_cost + obstacle_cost + termination
        if bound > 0.0:
            cost = bound * np.tanh(cost / bound) if cost == cost else bound
        robot = -cost * live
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
    info.saturation_fraction = saturated / (n * p)


@jit
def put(obs, at, x, low, high):
    """obs[at] ← x kept in [low[at], high[at]] (NaN as 0, ±inf at the bounds); returns at + 1."""
    if x != x:
        x = 0.0
    obs[at] = min(max(x, low[at]), high[at])
    return at + 1


@jit
def put_vector(obs, at, values, low, high, unit=1.0):
    """values (k,) divided by unit."""
    for i in range(values.shape[0]):
        at = put(obs, at, values[i] / unit, low, high)
    return at


@jit
def put_matrix(obs, at, values, low, high, unit=1.0):
    """values (k, p) divided by unit."""
    for i in range(values.shape[0]):
        for a in range(values.shape[1]):
            at = put(obs, at, values[i, a] / unit, low, high)
    return at


@jit
def put_points(obs, at, points, origin, relative, low, high, unit):
    """points (k, p), less origin (p,) if relative, divided by unit."""
    for i in range(points.shape[0]):
        for a in range(points.shape[1]):
            x = points[i, a] - origin[a] if relative else points[i, a]
            at = put(obs, at, x / unit, low, high)
    return at


class ObservationPart(NamedTuple):
    """One part of the flat observation: its name (``observation_structure``'s key), its axes (``n`` robots, ``p``
    axes, ``m`` obstacles; ``"1"`` one value), its kind (which bounds it takes: time, position, velocity,
    acceleration, target, radius_error, ring_error, obstacle_error), whether it is a position given relative to
    the target under ENV.relative, and its physical unit (before ENV's length and time units)."""

    name: str
    axes: str
    kind: str
    relative: bool
    unit: str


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


def part_shape(part: ObservationPart, n: int, p: int, m: int) -> tuple:
    """The shape of an observation part for n robots, p axes and m obstacles."""
    sizes = {"1": 1, "n": n, "p": p, "m": m}
    return tuple(sizes[axis] for axis in part.axes.split())


class Seen(NamedTuple):
    """What one row's observation is made of (before the NSB task errors)."""

    t: float
    q_meas: np.ndarray  # (n, p) measured positions
    qdot_meas: np.ndarray  # (n, p) measured velocities
    target: np.ndarray  # (p,)
    target_velocity: np.ndarray  # (p,)
    obstacles: np.ndarray  # (m, p)
    q_ref: np.ndarray  # (n, p) the reference: q_d, q̇_d, q̈_d (velocity mode: what the NSB layer would command)
    qdot_ref: np.ndarray
    qddot_ref: np.ndarray


@jit
def observe(obs, seen, task_errors, env, low, high):
    """The flat observation (EscortEnv's docstring) of a Seen, in OBSERVATION's order: time, q̂, q̂̇, target, its
    velocity, obstacles, q_d, q̇_d, q̈_d, then the NSB task errors f̃_3 (n,), f̃_2 (n,), f̃_1 (n, m) (a
    core.outer.TaskErrors); each value
    kept in [low, high] (non-finite made finite). In the env's units (ENV): time in time_unit, lengths in
    length_unit (squared lengths in its square), velocities in length_unit/s; with ``relative`` the robots',
    obstacles' and reference positions less the target's."""
    L, rel, target = env.length_unit, env.relative != 0, seen.target
    at = put(obs, 0, seen.t / env.time_unit, low, high)
    at = put_points(obs, at, seen.q_meas, target, rel, low, high, L)
    at = put_matrix(obs, at, seen.qdot_meas, low, high, L)
    at = put_vector(obs, at, target, low, high, L)
    at = put_vector(obs, at, seen.target_velocity, low, high, L)
    at = put_points(obs, at, seen.obstacles, target, rel, low, high, L)
    at = put_points(obs, at, seen.q_ref, target, rel, low, high, L)
    at = put_matrix(obs, at, seen.qdot_ref, low, high, L)
    at = put_matrix(obs, at, seen.qddot_ref, low, high, L)
    at = put_vector(obs, at, task_errors.radius, low, high, L * L)
    at = put_vector(obs, at, task_errors.ring, low, high, L * L)
    put_matrix(obs, at, task_errors.obstacle, low, high, L)
