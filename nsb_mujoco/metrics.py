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


def _final_mask(t: np.ndarray, duration: float, dt: float, t_end: float | None) -> np.ndarray:
    t_end = t[-1] if t_end is None else t_end
    return t >= t_end - final_window_length(duration) + 0.5 * dt


def compute_metrics(run: dict, *, R: float, l: float, d: float, order, ctrlrange, dt: float,
                    duration: float, diverged: bool, t_end: float | None = None) -> dict:
    """SPEC §6 metrics of one run from its full log (every control step).

    ``run`` holds t, q, qdot, q_d, qdot_d, tau_cmd, target, obstacles (time-leading). The
    final window ends at ``t_end`` (default: the last logged step; the planned end for a
    run that diverged, whose final-window metrics are then None if it stopped before it).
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

    def final_mean(x):
        return float(x[final].mean(axis=0).max()) if window else None

    out = {
        "tracking_rms": float(np.sqrt(np.mean(e ** 2))),
        "tracking_final": final_mean(e),
        "velocity_error_final": final_mean(edot),
        "radius_error_final": final_mean(radius),
        "spacing_error_final": final_mean(spacing),
        "torque_peak": float(abs_tau.max()),
        "torque_final": float(abs_tau[final].max()) if window else None,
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


def _time_sum(x: np.ndarray) -> np.ndarray:
    """Sum over the leading (time) axis, each batch row on its own contiguous memory, so that a
    row's result does not depend on the batch it is in (numpy's summation order follows the layout)."""
    return np.ascontiguousarray(np.moveaxis(x, 0, -1)).sum(axis=-1)


class MetricAccumulator:
    """The SPEC §6 metrics of a batch, accumulated step by step (so the log may be decimated).

    ``update`` takes every control step's (B, n, p) arrays and the rows that are logged
    at that step; they are buffered and reduced a chunk of steps at a time, so that the
    per-step cost is a few copies. ``result()`` gives the same numbers as
    :func:`compute_metrics` on the full log, to round-off.
    """

    def __init__(self, batch: int, n: int, *, R, l, d, order, ctrlrange, dt, duration, steps, chunk: int = 256):
        self.R, self.l, self.d, self.order = R, l, d, np.asarray(order)
        self.lo, self.hi = ctrlrange
        self.dt, self.duration = dt, duration
        self.window_start = (steps - 1) * dt - final_window_length(duration) + 0.5 * dt
        self.batch, self.n, self.chunk = batch, n, chunk
        z = lambda *shape: np.zeros((batch, *shape))  # noqa: E731
        self.steps = np.zeros(batch, dtype=int)
        self.sum_e2 = z()
        self.win_steps = np.zeros(batch, dtype=int)
        self.win_e, self.win_edot, self.win_radius, self.win_spacing = z(n), z(n), z(n), z(n)
        self.peak, self.peak_final = z(), z()
        self.saturated, self.variation = z(), z()
        self.prev_tau = None
        self.clearance = np.full(batch, np.inf)
        self.violations = np.zeros(batch, dtype=int)
        self.last_unsettled = np.full(batch, -1)
        self.has_obstacles = False
        # the robots that count (all, unless some were lost, see set_ring), and the sizes the means divide by
        self.active = np.ones(n, dtype=bool)
        self.robot_steps = np.zeros(batch, dtype=int)  # Σ over logged steps of the robots that count
        self.actuator_steps = np.zeros(batch, dtype=int)
        self.diff_steps = np.zeros(batch, dtype=int)  # actuator-steps with a previous step (control_variation)
        self.win_count = np.zeros((batch, n), dtype=int)  # final-window steps per robot
        self.p = None
        self._buf = None
        self._fill = 0

    def _allocate(self, p: int, m: int) -> None:
        C, B, n = self.chunk, self.batch, self.n
        self.p = p
        self._buf = {key: np.empty((C, B, n, p)) for key in ("q", "qdot", "q_d", "qdot_d", "tau")}
        self._buf["target"] = np.empty((C, p))
        self._buf["obstacles"] = np.empty((C, m, p))
        self._buf["rows"] = np.empty((C, B), dtype=bool)
        self._buf["k"] = np.empty(C, dtype=int)
        self._buf["t"] = np.empty(C)

    def set_ring(self, order, l: float) -> None:
        """From the next step on, the ring ``order`` with spacing l; robots not in it (lost) no longer
        count in any metric."""
        self._flush()
        self.order, self.l = np.asarray(order), float(l)
        self.active = np.isin(np.arange(self.n), self.order)

    def update(self, k: int, t: float, q, qdot, q_d, qdot_d, tau, target, obstacles, rows) -> None:
        """Step k at time t; ``rows`` (B,) bool marks the runs logged at this step."""
        if self._buf is None:
            self._allocate(q.shape[-1], len(obstacles))
        i, buf = self._fill, self._buf
        buf["q"][i], buf["qdot"][i], buf["q_d"][i], buf["qdot_d"][i], buf["tau"][i] = q, qdot, q_d, qdot_d, tau
        buf["target"][i], buf["obstacles"][i], buf["rows"][i], buf["k"][i], buf["t"][i] = (
            target, obstacles, rows, k, t)
        self._fill += 1
        if self._fill == self.chunk:
            self._flush()

    def update_chunk(self, k, t, q, qdot, q_d, qdot_d, tau, target, obstacles, rows) -> None:
        """Steps k (C,) at times t (C,) at once: arrays (C, B, n, p), target (C, p), obstacles (C, m, p),
        rows (C, B). Chunks aligned with ``chunk`` give the same numbers as ``update`` step by step."""
        if self._buf is None:
            self._allocate(q.shape[-1], obstacles.shape[1])
        self._flush()
        self._reduce({"q": q, "qdot": qdot, "q_d": q_d, "qdot_d": qdot_d, "tau": tau, "target": target,
                      "obstacles": obstacles, "rows": rows, "k": np.asarray(k), "t": np.asarray(t)})

    def set_totals(self, *, p: int, steps, win_count, has_obstacles: bool, **sums) -> None:
        """Take a batch's sums as the compiled loop (:mod:`nsb_mujoco.fused`) accumulated them, over every
        robot of p axes: ``steps`` (B,) logged steps, ``win_count`` (B, n), and the fields of the same
        names (sum_e2, win_steps, peak, ..., win_spacing)."""
        self.p = p
        self.steps = np.asarray(steps).astype(int)
        self.robot_steps = self.steps * self.n
        self.actuator_steps = self.robot_steps * p
        self.win_count = np.asarray(win_count).astype(int)
        self.has_obstacles = bool(has_obstacles)
        for key, value in sums.items():
            current = getattr(self, key)
            setattr(self, key, np.asarray(value).astype(np.asarray(current).dtype).reshape(np.shape(current)))

    def _flush(self) -> None:
        C = self._fill
        if C == 0:
            return
        buf = {key: v[:C] for key, v in self._buf.items()}
        self._fill = 0
        self._reduce(buf)

    def _reduce(self, buf: dict) -> None:
        """Fold a chunk of steps (the arrays of ``update_chunk``) into the sums."""
        C = len(buf["k"])
        q, tau, m = buf["q"], buf["tau"], buf["rows"]  # (C, B, n, p), (C, B)
        B, n, p = self.batch, self.n, self.p
        a = self.active
        full = bool(a.all())
        on = a.astype(float)[:, None]  # (n, 1): 1 for the robots that count
        e = np.linalg.norm(buf["q_d"] - q, axis=-1)  # (C, B, n)
        radius = np.abs(np.linalg.norm(q - buf["target"][:, None, None], axis=-1) - self.R)
        if not full:
            e, radius = e * a, radius * a
        # spacing per ring edge, filed under the robot it ends at (k_j); zero for a lost robot
        spacing = np.zeros((C, B, n))
        spacing[..., self.order] = spacing_errors(q.reshape(C * B, n, p), self.order, self.l).reshape(C, B, -1)
        abs_tau = np.abs(tau if full else tau * on).max(axis=(2, 3))  # (C, B)
        saturated = (tau < self.lo) | (tau > self.hi)
        if not full:
            saturated &= a[:, None]
        mf = m.astype(float)
        counted = m.sum(axis=0)
        self.steps += counted
        self.robot_steps += counted * int(a.sum())
        self.actuator_steps += counted * int(a.sum()) * p
        self.sum_e2 += _time_sum(mf * (e * e).sum(axis=2))
        self.peak = np.maximum(self.peak, np.where(m, abs_tau, 0.0).max(axis=0))
        self.saturated += _time_sum(mf * saturated.sum(axis=(2, 3)))
        first = self.prev_tau is None
        prev = tau[:1] if first else self.prev_tau[None]
        steps_tau = np.concatenate([prev, tau], axis=0)
        change = np.abs(np.diff(steps_tau, axis=0))
        self.variation += _time_sum(mf * (change if full else change * on).sum(axis=(2, 3)))
        self.diff_steps += (counted - (m[0] if first else 0)) * int(a.sum()) * p
        self.prev_tau = tau[-1].copy()
        unsettled = m & ~(np.maximum(radius.max(axis=2), spacing.max(axis=2)) < SETTLING_THRESHOLD)
        ks = np.where(unsettled, buf["k"][:, None], -1).max(axis=0)
        self.last_unsettled = np.maximum(self.last_unsettled, ks)
        win = buf["t"] >= self.window_start
        if win.any():
            w = m[win]  # (W, B)
            wf = w.astype(float)[..., None]
            edot = np.linalg.norm(buf["qdot_d"][win] - buf["qdot"][win], axis=-1)
            if not full:
                edot = edot * a
            self.win_steps += w.sum(axis=0)
            self.win_count += w.sum(axis=0)[:, None] * a
            self.win_e += _time_sum(wf * e[win])
            self.win_edot += _time_sum(wf * edot)
            self.win_radius += _time_sum(wf * radius[win])
            self.win_spacing += _time_sum(wf * spacing[win])
            self.peak_final = np.maximum(self.peak_final, np.where(w, abs_tau[win], 0.0).max(axis=0))
        if buf["obstacles"].shape[1]:
            self.has_obstacles = True
            rel = q[:, :, :, None, :] - buf["obstacles"][:, None, None]  # (C, B, n, m, p)
            dist = np.linalg.norm(rel, axis=-1)
            if not full:
                dist = np.where(a[:, None], dist, np.inf)
            self.clearance = np.minimum(self.clearance, np.where(m, dist.min(axis=(2, 3)), np.inf).min(axis=0))
            self.violations += (m & (dist < self.d).any(axis=(2, 3))).sum(axis=0)

    def result(self, diverged) -> list[dict]:
        self._flush()
        out = []
        for b in range(self.batch):
            T, W = int(self.steps[b]), int(self.win_steps[b])
            if T == 0:  # stopped before its first step (MuJoCo failed at reset): nothing to measure
                out.append({**dict.fromkeys(METRIC_KEYS), "diverged": bool(diverged[b])})
                continue
            count = self.win_count[b]
            counted = count > 0
            mean = (lambda x: float((x[b][counted] / count[counted]).max())) if W else (lambda x: None)  # noqa: E731
            last = int(self.last_unsettled[b])
            settle = 0.0 if last < 0 else (None if last == T - 1 else (last + 1) * self.dt)
            out.append({
                "tracking_rms": float(np.sqrt(self.sum_e2[b] / self.robot_steps[b])),
                "tracking_final": mean(self.win_e),
                "velocity_error_final": mean(self.win_edot),
                "radius_error_final": mean(self.win_radius),
                "spacing_error_final": mean(self.win_spacing),
                "torque_peak": float(self.peak[b]),
                "torque_final": float(self.peak_final[b]) if W else None,
                "saturation_fraction": float(self.saturated[b] / self.actuator_steps[b]),
                "control_variation": float(self.variation[b] / self.diff_steps[b]) if T > 1 else 0.0,
                "obstacle_clearance_min": float(self.clearance[b]) if self.has_obstacles else None,
                "safety_violation_time": float(self.violations[b] * self.dt),
                "settling_time": settle,
                "diverged": bool(diverged[b]),
            })
        return out


def trajectory_metrics(traj, scenario) -> list[dict]:
    """The metrics of every batch row of a simulation.Trajectory: those accumulated while it ran,
    else (a Trajectory built by hand) compute_metrics on its log, which must hold every step."""
    if traj.metrics:
        return traj.metrics
    out = []
    for b in range(len(traj.diverged_step)):
        out.append(compute_metrics(
            traj.row(b), R=scenario.outer.R, l=scenario.outer.l, d=scenario.outer.d,
            order=scenario.outer.ring_order, ctrlrange=scenario.ctrlrange, dt=traj.meta["dt"],
            duration=traj.meta["duration"], diverged=traj.diverged_step[b] >= 0,
            t_end=(traj.steps - 1) * traj.meta["dt"]))
    return out
