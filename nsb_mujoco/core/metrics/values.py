"""The end-of-run fold: each batch row's metrics (:data:`~.registry.METRICS`) and verdict from its sums."""

from __future__ import annotations

import math

import numpy as np

from .registry import METRIC_KEYS
from .sums import SUMS
from .verdicts import verdict


def metric_values(sums, robot_sums, diverged, params, dt: float, obstacles: int, disabled_from=None) -> list[dict]:
    """Each row's metrics and verdict from its sums (SUMS (B,), ROBOT_SUMS (B, n)), ``diverged`` (B,) bool,
    the run's METRIC_PARAMS (1,), the scene's number of obstacles. The ratios and the final-window means are
    taken for all rows at once. ``disabled_from`` (n,): the time (s) from which each robot is disabled by the
    faults (NaN: never), for ``disabled_robots`` (a list of {robot, start_time}: the robots that were disabled
    at some step the row took)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        tracking_rms = np.sqrt(sums["sum_e2"] / sums["robot_steps"]).tolist()
        saturation = (sums["saturated"] / sums["actuator_steps"]).tolist()
        variation = (sums["variation"] / sums["diff_steps"]).tolist()
        # the final-window means of each robot (of each ring edge, by its end robot, for the spacing) that has one:
        # the largest per row (NaN as the largest), and its robot
        worst_means = {}
        for key in ("tracking", "velocity", "radius", "spacing"):
            count = robot_sums["edge_count" if key == "spacing" else "count"]
            counted = count > 0
            means = robot_sums[key] / np.where(counted, count, 1.0)
            at = np.argmax(np.where(counted, np.where(np.isnan(means), np.inf, means), -np.inf), axis=1)
            worst_means[key] = (np.take_along_axis(means, at[:, None], axis=1)[:, 0].tolist(), at.tolist())
    rows = [dict(zip(SUMS.names, values)) for values in sums.tolist()]
    any_counted = (robot_sums["count"] > 0).any(axis=1).tolist()
    disabled = robot_sums["disabled_steps"] > 0
    n = robot_sums.shape[1]
    starts = np.full(n, np.nan) if disabled_from is None else np.asarray(disabled_from, dtype=float).reshape(n)
    out = []
    for b, s in enumerate(rows):
        T, W = int(s["steps"]), int(s["win_steps"])
        gone = bool(diverged[b])
        if T == 0:  # stopped before its first step: nothing to measure
            out.append({**dict.fromkeys(METRIC_KEYS), "diverged": gone, **verdict(None, {}, params[0], dt, gone),
                        "collision_pair": None, "disabled_robots": []})
            continue
        off = [{"robot": int(i), "start_time": float(starts[i]) if math.isfinite(starts[i]) else None}
               for i in np.flatnonzero(disabled[b])]
        worst = ({key: (values[b], robots[b]) for key, (values, robots) in worst_means.items()}
                 if W and any_counted[b] else {})  # final-window mean: (max over robots, the robot)
        last = int(s["last_unsettled"])
        settle = 0.0 if last < 0 else (None if last == T - 1 else (last + 1) * dt)
        metrics = {
            "tracking_rms": tracking_rms[b],
            "tracking_final": worst["tracking"][0] if worst else None,
            "velocity_error_final": worst["velocity"][0] if worst else None,
            "radius_error_final": worst["radius"][0] if worst else None,
            "spacing_error_final": worst["spacing"][0] if worst else None,
            "torque_peak": s["peak"],
            "torque_applied_peak": s["applied_peak"],
            "torque_final": s["peak_final"] if W else None,
            "saturation_fraction": saturation[b],
            "control_variation": variation[b] if T > 1 else 0.0,
            "obstacle_clearance_min": s["clearance"] if obstacles else None,
            "safety_violation_time": s["violations"] * dt,
            "robot_separation_min": s["separation"] if math.isfinite(s["separation"]) else None,
            "robot_separation_final": s["separation_final"] if math.isfinite(s["separation_final"]) else None,
            "collision_time": s["collision_step"] * dt if s["collision_step"] >= 0 else None,
            "obstacle_collision_time": s["contact_step"] * dt if s["contact_step"] >= 0 else None,
            "reference_capped_steps": int(s["capped_steps"]),
            "settling_time": settle,
            "diverged": gone,
        }
        if W and not any_counted[b]:
            worst["all disabled"] = off
        if s["capped_steps"]:
            worst["reference"] = (int(s["capped_steps"]), int(s["capped_robot"]), s["capped_speed"])
        if s["separation_pair"] >= 0:
            worst["separation"] = (s["separation_final"], divmod(int(s["separation_pair"]), n))
        pair = None
        if s["collision_step"] >= 0:
            pair = divmod(int(s["collision_pair"]), n)
            worst["collision"] = (s["collision_step"], pair, s["collision_gap"])
        if s["contact_step"] >= 0:
            worst["contact"] = (s["contact_step"], divmod(int(s["contact_pair"]), obstacles), s["contact_gap"])
        out.append({**metrics, **verdict(metrics, worst, params[0], dt, gone),
                    "collision_pair": None if pair is None else f"{pair[0]}-{pair[1]}",
                    "disabled_robots": off})
    return out
