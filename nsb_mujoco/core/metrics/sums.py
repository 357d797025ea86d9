"""What the compiled fold of a run's steps takes and keeps: the run's :data:`METRIC_PARAMS`, a row's sums
(:data:`SUMS`, per robot :data:`ROBOT_SUMS`), one step as the sums take it (:class:`Step`) and its errors
(:class:`StepErrors`); the final window and the settling window."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..records import record_type, records

SETTLING_WINDOW = 1.0  # s: settling_time judges 1 s moving means of the errors

# what the sums need to know of the task and the run
METRIC_PARAMS = record_type({
    "R": "f8",  # distance to the target, m
    "d": "f8",  # safety distance, m
    "window_start": "f8",  # first time (s) in the final window
    "tracking_tolerance": "f8",  # the success tolerances (m), which settling_time applies to moving means
    "radius_tolerance": "f8",
    "spacing_tolerance": "f8",
    "minimum_clearance": "f8",  # d − the clearance margin: closer to an obstacle fails the task
    "minimum_separation": "f8",  # with robot avoidance, two robots closer than this fail the task; else 0
    "final_separation": "f8",  # two robots closer than this in the final window fail the task (0: not judged)
    "collision_distance": "f8",  # 2 × robots.radius: two robots' centres closer than this are bodies that overlap
    "forbid_collisions": "i8",  # 1: a collision (of two robots, or of a robot and an obstacle) fails the task
    "reference_speed_cap": "f8",  # outer.max_reference_speed, m/s
    "settling_steps": "i8",  # control steps in a moving mean (SETTLING_WINDOW)
})

# a row's sums over its steps (counts as floats)
SUMS = record_type({
    "steps": "f8",  # control steps folded in
    "robot_steps": "f8",  # Σ over steps of the robots that count
    "actuator_steps": "f8",
    "sum_e2": "f8",  # Σ ‖e_i‖²
    "win_steps": "f8",  # steps in the final window
    "peak": "f8",  # max |τ_cmd|
    "applied_peak": "f8",  # max |τ applied| (clipped by MuJoCo)
    "peak_final": "f8",  # max |τ_cmd| in the final window
    "saturated": "f8",  # actuator-steps with the command outside ctrlrange
    "variation": "f8",  # Σ |Δτ| over actuator-steps with a previous step
    "diff_steps": "f8",  # those actuator-steps
    "clearance": "f8",  # min ‖q_i − q_o‖
    "separation": "f8",  # min ‖q_i − q_j‖ over pairs of robots
    "separation_final": "f8",  # the same over the final window
    "separation_pair": "f8",  # its pair's robots i < j as i·n + j (−1: none)
    "violations": "f8",  # steps with some robot inside d of an obstacle
    "last_unsettled": "f8",  # last step at which a moving mean was beyond its tolerance (−1: none)
    "capped_steps": "f8",  # steps at which some counted robot's reference speed was capped
    "capped_robot": "f8",  # at the first such step, the robot whose reference was the fastest before its cap (−1)
    "capped_speed": "f8",  # that speed, m/s
    "collision_step": "f8",  # first step at which two counted robots' bodies overlapped (−1: none)
    "collision_pair": "f8",  # its pair i < j as i·n + j
    "collision_gap": "f8",  # the pair's closest approach from then on (centre distance, m)
    "contact_step": "f8",  # first step at which a counted robot's body overlapped an obstacle's (−1: none)
    "contact_pair": "f8",  # its robot and obstacle as i·m + o
    "contact_gap": "f8",  # their closest approach from then on (centre distance, m)
})

# a row's per-robot sums over the final window
ROBOT_SUMS = record_type({
    "tracking": "f8",  # Σ ‖e_i‖
    "velocity": "f8",  # Σ ‖ė_i‖
    "radius": "f8",  # Σ |‖q_i − q_t‖ − R|
    "spacing": "f8",  # Σ |‖q_{k_j} − q_{k_{j−1}}‖ − l| of the ring edge ending at robot i
    "edge_count": "f8",  # window steps in which that edge counted (both its ends working)
    "count": "f8",  # window steps in which the robot counted
    "disabled_steps": "f8",  # steps in which it did not (disabled)
    "recent_tracking": "f8",  # Σ over the last settling_steps steps (the moving means' sums)
    "recent_radius": "f8",
    "recent_spacing": "f8",
})

RECENT = 3  # errors kept per robot and step for the moving means: tracking, radius, spacing


class StepErrors(NamedTuple):
    """The errors of one step, each (n,): per robot, and per ring position for spacing."""

    tracking: np.ndarray  # ‖q_d,i − q_i‖
    velocity: np.ndarray  # ‖q̇_d,i − q̇_i‖
    radius: np.ndarray  # |‖q_i − q_t‖ − R|
    spacing: np.ndarray  # |‖q_{k_j} − q_{k_{j−1}}‖ − l| at ring position j


class Step(NamedTuple):
    """One control step of one batch row as the sums take it (true state, state at t_k before the step)."""

    k: int
    t: float
    q: np.ndarray  # (n, p)
    qdot: np.ndarray
    q_d: np.ndarray
    qdot_d: np.ndarray
    tau: np.ndarray  # commanded force
    tau_applied: np.ndarray  # the force MuJoCo applied (NaN: none)
    target: np.ndarray  # (p,)
    obstacles: np.ndarray  # (m, p)
    lost: np.ndarray  # (n,) nonzero for a robot that does not count (disabled: lost, or its actuators dead)
    lower: float  # the row's actuator range (ctrlrange, N): a command outside it saturates
    upper: float
    capped: np.ndarray  # (n,) the robot's reference speed before its cap where it was capped, else 0
    #                     (outer.bound_reference_speed)
    contact: np.ndarray  # (m,) obstacle radius + robot radius: centres closer than this are bodies that overlap


def final_window_length(duration: float) -> float:
    """The final window: the last 10 s, or the last 20 % of a run shorter than 50 s."""
    return 10.0 if duration >= 50.0 else 0.2 * duration


def settling_steps(dt: float) -> int:
    return max(1, int(round(SETTLING_WINDOW / dt)))


def metric_params(R, d, dt: float, duration: float, steps: int, tolerances, robot_radius: float,
                  reference_speed_cap: float = np.inf) -> np.ndarray:
    """The METRIC_PARAMS record of a run of ``steps`` control steps of dt (its final window ends at the
    planned last step); tolerances as the scenario's ``success`` (tracking, radius, spacing, m; collisions
    forbid | allow), robots spheres of ``robot_radius`` (m)."""
    return records(METRIC_PARAMS, R=R, d=d, window_start=(steps - 1) * dt - final_window_length(duration) + 0.5 * dt,
                   tracking_tolerance=tolerances.tracking, radius_tolerance=tolerances.radius,
                   spacing_tolerance=tolerances.spacing, minimum_clearance=d - tolerances.clearance_margin,
                   minimum_separation=tolerances.minimum_separation, final_separation=tolerances.final_separation,
                   collision_distance=2.0 * robot_radius, forbid_collisions=int(tolerances.collisions == "forbid"),
                   reference_speed_cap=reference_speed_cap, settling_steps=settling_steps(dt))


def start_sums(batch: int, n: int):
    """Zeroed sums of a batch: SUMS (B,), ROBOT_SUMS (B, n)."""
    sums = records(SUMS, batch, clearance=np.inf, separation=np.inf, separation_final=np.inf, separation_pair=-1.0,
                   last_unsettled=-1.0, capped_robot=-1.0, collision_step=-1.0, collision_pair=-1.0,
                   collision_gap=np.inf, contact_step=-1.0, contact_pair=-1.0, contact_gap=np.inf)
    return sums, records(ROBOT_SUMS, (batch, n))
