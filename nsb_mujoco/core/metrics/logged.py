"""The metrics of a logged run (every control step): the same compiled fold as the loop's, over the log
(:func:`log_metrics`), and the per-step errors themselves (:func:`error_series`, for figures and the oracle)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..jit import jit
from ..outer import Ring
from .step import accumulate, obstacle_distances, step_errors
from .sums import RECENT, Step, StepErrors, metric_params, settling_steps, start_sums
from .values import metric_values


class Motion(NamedTuple):
    """A logged run's motion, time-leading (T, ...): true state, reference, target and obstacles."""

    q: np.ndarray  # (T, n, p)
    qdot: np.ndarray
    q_d: np.ndarray
    qdot_d: np.ndarray
    target: np.ndarray  # (T, p)
    obstacles: np.ndarray  # (T, m, p)


@jit(nrt=True)
def _fold_log(sums, robot_sums, tau_last, recent, t, tau, tau_applied, motion, lost, ctrlrange, contact, ring, params,
              errors):
    """Every logged step of a run (Motion; t (T,), tau and tau_applied (T, n, p); ctrlrange (2,); contact (m,) the
    centre distances at which a robot's and an obstacle's bodies touch) into its sums."""
    scratch, no_cap = np.empty(motion.q.shape[1]), np.zeros(motion.q.shape[1])  # a log holds no capping
    for k in range(t.shape[0]):
        accumulate(sums[0], robot_sums[0], tau_last, recent,
                   Step(k, t[k], motion.q[k], motion.qdot[k], motion.q_d[k], motion.qdot_d[k], tau[k], tau_applied[k],
                        motion.target[k], motion.obstacles[k], lost, ctrlrange[0], ctrlrange[1], no_cap, contact),
                   ring, params[0], errors, scratch)


@jit(nrt=True)
def _series(motion, ring, R, series, clearance):
    """The per-step errors of a run (Motion) into series (StepErrors of (T, n) arrays) and clearance (T,)."""
    n = motion.q.shape[1]
    lost, depth = np.zeros(n), np.empty(n)
    for k in range(motion.q.shape[0]):
        step_errors(motion.q[k], motion.qdot[k], motion.q_d[k], motion.qdot_d[k], motion.target[k], ring, R,
                    StepErrors(series.tracking[k], series.velocity[k], series.radius[k], series.spacing[k]))
        obstacles = motion.obstacles[k]
        clearance[k] = obstacle_distances(motion.q[k], obstacles, lost, 0.0, obstacles[:, 0], depth)[0]


def _motion(run: dict) -> Motion:
    """The Motion of a logged run's dict (float64, C-contiguous; obstacles (T, m, p) also where m = 0)."""
    q = np.ascontiguousarray(run["q"], dtype=float)
    T, _, p = q.shape
    return Motion(q, *(np.ascontiguousarray(run[key], dtype=float) for key in ("qdot", "q_d", "qdot_d", "target")),
                  np.ascontiguousarray(np.reshape(run["obstacles"], (T, -1, p)), dtype=float))


def error_series(run: dict, *, R, l, order) -> dict:
    """The per-step errors of a logged run (time-leading arrays q, qdot, q_d, qdot_d, target, obstacles): tracking,
    velocity, radius (T, n) per robot, spacing (T, n) by ring position (past the ring's length 0), clearance (T,)
    the closest robot-obstacle distance (inf without obstacles); the quantities the metrics sum."""
    motion = _motion(run)
    T, n, _ = motion.q.shape
    series = StepErrors(*(np.zeros((T, n)) for _ in StepErrors._fields))
    clearance = np.empty(T)
    ring = Ring(np.asarray(order, dtype=np.int64), np.ones(len(order)), float(l))
    _series(motion, ring, float(R), series, clearance)
    return {"tracking": series.tracking, "velocity": series.velocity, "radius": series.radius,
            "spacing": series.spacing, "clearance": clearance}


def log_metrics(run: dict, *, R, d, l, order, ctrlrange, dt: float, duration: float, diverged: bool, tolerances,
                robot_radius: float, obstacle_radii=(), t_end: float | None = None) -> dict:
    """The metrics of one run from its full log (every control step): ``run`` holds t, q, qdot, q_d,
    qdot_d, tau_cmd, tau_applied, target, obstacles (time-leading). The final window ends at ``t_end``
    (default: the last logged step; a diverged run's planned end, whose final-window metrics are then
    None). tolerances: the success tolerances (tracking, radius, spacing, clearance_margin; m; collisions);
    robots are spheres of ``robot_radius``, obstacles of ``obstacle_radii`` (m,), m."""
    t = np.ascontiguousarray(run["t"], dtype=float)
    motion = _motion(run)
    n, p = motion.q.shape[1:]
    end = t[-1] if t_end is None else t_end
    steps = int(round(end / dt)) + 1
    params = metric_params(R, d, dt, duration, steps, tolerances, robot_radius)
    m = motion.obstacles.shape[1]
    contact = np.asarray(obstacle_radii, dtype=float).reshape(m) + robot_radius
    sums, robot_sums = start_sums(1, n)
    tau = np.ascontiguousarray(run["tau_cmd"], dtype=float)
    tau_applied = np.ascontiguousarray(run["tau_applied"], dtype=float)
    recent = np.zeros((settling_steps(dt), n, RECENT))
    errors = StepErrors(np.empty(n), np.empty(n), np.empty(n), np.empty(n))
    ring = Ring(np.asarray(order, dtype=np.int64), np.ones(len(order)), float(l))
    _fold_log(sums, robot_sums, np.zeros((n, p)), recent, t, tau, tau_applied, motion, np.zeros(n),
              np.asarray(ctrlrange, dtype=float), contact, ring, params, errors)
    return metric_values(sums, robot_sums, [diverged], params, dt, m)[0]
