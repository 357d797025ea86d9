"""Oracle: the benchmark's metrics of one run from its full log (time-leading arrays), in plain numpy."""

from __future__ import annotations

import numpy as np

from .tasks import obstacle_offsets, ring_edges

METRIC_KEYS = ("tracking_rms", "tracking_final", "velocity_error_final", "radius_error_final",
               "spacing_error_final", "torque_peak", "torque_applied_peak", "torque_final", "saturation_fraction",
               "control_variation", "obstacle_clearance_min", "safety_violation_time", "robot_separation_min",
               "robot_separation_final", "collision_time", "obstacle_collision_time", "reference_capped_steps",
               "settling_time", "diverged", "success")


def final_window_length(duration: float) -> float:
    return 10.0 if duration >= 50.0 else 0.2 * duration


def moving_mean(x: np.ndarray, steps: int) -> np.ndarray:
    """Mean over the last min(k + 1, steps) rows at each row k of x (T, ...)."""
    out = np.empty_like(x)
    for k in range(len(x)):
        out[k] = x[max(0, k - steps + 1):k + 1].mean(axis=0)
    return out


def radius_errors(q: np.ndarray, target: np.ndarray, R: float) -> np.ndarray:
    """|‖q_i − q_t‖ − R|: (T, n) from q (T, n, p), target (T, p)."""
    return np.abs(np.linalg.norm(q - target[:, None], axis=-1) - R)


def spacing_errors(q: np.ndarray, order, l: float) -> np.ndarray:
    """|‖q_{k_j} − q_{k_{j−1}}‖ − l| per ring edge: (T, n)."""
    return np.abs(np.linalg.norm(ring_edges(q, np.asarray(order)), axis=-1) - l)


def obstacle_distances(q: np.ndarray, obstacles: np.ndarray) -> np.ndarray:
    """‖q_i − q_o‖: (T, n, m) from q (T, n, p), obstacles (T, m, p)."""
    return np.linalg.norm(obstacle_offsets(q, obstacles), axis=-1)


def settling_time(t: np.ndarray, beyond: np.ndarray):
    """First time after which beyond (T,) bool stays false; None if it is true at the end."""
    above = np.flatnonzero(beyond)
    if len(above) == 0:
        return float(t[0])
    if above[-1] == len(t) - 1:
        return None
    return float(t[above[-1] + 1])


def _final_mask(t: np.ndarray, duration: float, dt: float, t_end: float | None) -> np.ndarray:
    t_end = t[-1] if t_end is None else t_end
    return t >= t_end - final_window_length(duration) + 0.5 * dt


def first_time(t: np.ndarray, hit: np.ndarray):
    """The first t at which hit (T,) bool holds; None if never."""
    at = np.flatnonzero(hit)
    return float(t[at[0]]) if len(at) else None


def compute_metrics(run: dict, *, R: float, l: float, d: float, order, ctrlrange, dt: float,
                    duration: float, diverged: bool, tolerances, robot_radius: float, obstacle_radii=(),
                    t_end: float | None = None) -> dict:
    """The metrics of one run from its full log (every control step).

    ``run`` holds t, q, qdot, q_d, qdot_d, tau_cmd, tau_applied, target, obstacles (time-leading).
    The final window ends at ``t_end`` (default: the last logged step; the planned end for a
    run that diverged, whose final-window metrics are then None if it stopped before it).
    tolerances: tracking, radius, spacing, clearance_margin (m), collisions (forbid | allow). Robots are
    spheres of robot_radius, obstacles of obstacle_radii: two bodies overlap where their centres are closer than
    the sum of their radii.
    """
    t, q, tau = run["t"], run["q"], run["tau_cmd"]
    e = np.linalg.norm(run["q_d"] - q, axis=-1)  # (T, n), true position
    edot = np.linalg.norm(run["qdot_d"] - run["qdot"], axis=-1)
    final = _final_mask(t, duration, dt, t_end)
    radius = radius_errors(q, run["target"], R)
    spacing = spacing_errors(q, order, l)
    lo, hi = ctrlrange
    abs_tau = np.abs(tau)
    window = final.any()
    n = q.shape[1]
    pairs = [(i, j) for i in range(n) for j in range(i + 1, n)]
    gaps = np.stack([np.linalg.norm(q[:, i] - q[:, j], axis=-1) for i, j in pairs], axis=1)  # (T, pairs)

    def final_mean(x):
        return float(x[final].mean(axis=0).max()) if window else None

    out = {
        "tracking_rms": float(np.sqrt(np.mean(e ** 2))),
        "tracking_final": final_mean(e),
        "velocity_error_final": final_mean(edot),
        "radius_error_final": final_mean(radius),
        "spacing_error_final": final_mean(spacing),
        "torque_peak": float(abs_tau.max()),
        "torque_applied_peak": float(np.nanmax(np.abs(run["tau_applied"]))),
        "torque_final": float(abs_tau[final].max()) if window else None,
        "saturation_fraction": float(np.mean((tau < lo) | (tau > hi))),
        "control_variation": float(np.mean(np.abs(np.diff(tau, axis=0)))) if len(t) > 1 else 0.0,
        "obstacle_clearance_min": None,
        "safety_violation_time": 0.0,
        "robot_separation_min": float(gaps.min()),
        "robot_separation_final": float(gaps[final].min()) if window else None,
        "collision_time": first_time(t, (gaps < 2 * robot_radius).any(axis=1)),
        "obstacle_collision_time": None,
        "reference_capped_steps": 0,  # a log does not say where the outer layer capped its reference
        "diverged": bool(diverged),
    }
    spacing_by_robot = np.zeros_like(spacing)
    spacing_by_robot[:, np.asarray(order)] = spacing
    steps = max(1, int(round(1.0 / dt)))
    beyond = ((moving_mean(e, steps) > tolerances.tracking) | (moving_mean(radius, steps) > tolerances.radius)
              | (moving_mean(spacing_by_robot, steps) > tolerances.spacing)).any(axis=1)
    out["settling_time"] = settling_time(t, beyond)
    obstacles = run["obstacles"]
    if obstacles.shape[1]:
        dist = obstacle_distances(q, obstacles)
        out["obstacle_clearance_min"] = float(dist.min())
        out["safety_violation_time"] = float(np.count_nonzero((dist < d).any(axis=(1, 2))) * dt)
        touching = dist < np.asarray(obstacle_radii, dtype=float) + robot_radius  # (T, n, m)
        out["obstacle_collision_time"] = first_time(t, touching.any(axis=(1, 2)))
    collided = out["collision_time"] is not None or out["obstacle_collision_time"] is not None
    out["success"] = bool(window and not diverged and out["tracking_final"] <= tolerances.tracking
                          and out["radius_error_final"] <= tolerances.radius
                          and out["spacing_error_final"] <= tolerances.spacing
                          and (out["obstacle_clearance_min"] is None
                               or out["obstacle_clearance_min"] >= d - tolerances.clearance_margin)
                          and out["robot_separation_final"] >= getattr(tolerances, "final_separation", 0.0)
                          and not (collided and tolerances.collisions == "forbid"))
    return out
