"""Metrics of a logged run (SPEC §6), from plain arrays of one run (time-leading).

"Final window" = the last 10 s, or the last 10 % of a run shorter than 100 s
(``final_window_length``). Norms are Euclidean per robot; "max" is over robots.
A metric that does not apply (no obstacle, never settled) is ``None``.
"""

from __future__ import annotations

import numpy as np

from .tasks import obstacle_offsets, ring_edges

METRIC_KEYS = ("tracking_rms", "tracking_final", "velocity_error_final", "radius_error_final",
               "spacing_error_final", "torque_peak", "torque_final", "saturation_fraction",
               "control_variation", "obstacle_clearance_min", "safety_violation_time",
               "settling_time", "diverged")

SETTLING_THRESHOLD = 0.05


def final_window_length(duration: float) -> float:
    return min(10.0, 0.1 * duration)


def radius_errors(q: np.ndarray, target: np.ndarray, R: float) -> np.ndarray:
    """|‖q_i − q_t‖ − R|: (T, n) from q (T, n, p), target (T, p)."""
    return np.abs(np.linalg.norm(q - target[:, None], axis=-1) - R)


def spacing_errors(q: np.ndarray, order, l: float) -> np.ndarray:
    """|‖q_{k_j} − q_{k_{j−1}}‖ − l| per ring edge: (T, n)."""
    return np.abs(np.linalg.norm(ring_edges(q, np.asarray(order)), axis=-1) - l)


def obstacle_distances(q: np.ndarray, obstacles: np.ndarray) -> np.ndarray:
    """‖q_i − q_o‖: (T, n, m) from q (T, n, p), obstacles (T, m, p)."""
    return np.linalg.norm(obstacle_offsets(q, obstacles), axis=-1)


def settling_time(t: np.ndarray, error: np.ndarray, threshold: float = SETTLING_THRESHOLD):
    """First time after which error (T,) stays below threshold; None if it never does."""
    above = np.flatnonzero(~(error < threshold))
    if len(above) == 0:
        return float(t[0])
    if above[-1] == len(t) - 1:
        return None
    return float(t[above[-1] + 1])


def compute_metrics(run: dict, *, R: float, l: float, d: float, order, ctrlrange, dt: float,
                    duration: float, diverged: bool) -> dict:
    """SPEC §6 metrics of one run; ``run`` holds t, q, qdot, q_d, qdot_d, tau_cmd, target, obstacles."""
    t, q, tau = run["t"], run["q"], run["tau_cmd"]
    e = np.linalg.norm(run["q_d"] - q, axis=-1)  # (T, n), true position
    edot = np.linalg.norm(run["qdot_d"] - run["qdot"], axis=-1)
    final = t >= t[-1] - final_window_length(duration) + 0.5 * dt if len(t) > 1 else np.ones(len(t), bool)
    if not final.any():
        final[-1] = True
    radius = radius_errors(q, run["target"], R)
    spacing = spacing_errors(q, order, l)
    lo, hi = ctrlrange
    abs_tau = np.abs(tau)
    out = {
        "tracking_rms": float(np.sqrt(np.mean(e ** 2))),
        "tracking_final": float(e[final].mean(axis=0).max()),
        "velocity_error_final": float(edot[final].mean(axis=0).max()),
        "radius_error_final": float(radius[final].mean(axis=0).max()),
        "spacing_error_final": float(spacing[final].mean(axis=0).max()),
        "torque_peak": float(abs_tau.max()),
        "torque_final": float(abs_tau[final].max()),
        "saturation_fraction": float(np.mean((tau < lo) | (tau > hi))),
        "control_variation": float(np.mean(np.abs(np.diff(tau, axis=0)))) if len(t) > 1 else 0.0,
        "obstacle_clearance_min": None,
        "safety_violation_time": 0.0,
        "settling_time": settling_time(t, np.maximum(radius.max(axis=1), spacing.max(axis=1))),
        "diverged": bool(diverged),
    }
    obstacles = run["obstacles"]
    if obstacles.shape[1]:
        dist = obstacle_distances(q, obstacles)
        out["obstacle_clearance_min"] = float(dist.min())
        out["safety_violation_time"] = float(np.count_nonzero((dist < d).any(axis=(1, 2))) * dt)
    return out


def trajectory_metrics(traj, scenario) -> list[dict]:
    """compute_metrics for every batch row of a simulation.Trajectory."""
    out = []
    for b in range(len(traj.diverged_step)):
        out.append(compute_metrics(
            traj.row(b), R=scenario.outer.R, l=scenario.outer.l, d=scenario.outer.d,
            order=scenario.outer.ring_order, ctrlrange=scenario.ctrlrange, dt=traj.meta["dt"],
            duration=traj.meta["duration"], diverged=traj.diverged_step[b] >= 0))
    return out
