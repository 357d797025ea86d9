"""A run's log (the Trajectory) and the sizes a batch of runs may take.

The log holds every ``log_every``-th control step of each batch row; the metrics are summed at
every step while the loop runs (:mod:`nsb_mujoco.core.metrics`), so they are exact whatever the
decimation.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import ScenarioError
from ..scenario import MAX_CONTROL_STEPS

TRAJECTORY_DOC = {
    "t": "(T,) time of each logged control step, s",
    "q": "(B, T, n, p) true positions, m",
    "qdot": "(B, T, n, p) true velocities, m/s",
    "q_meas": "(B, T, n, p) measured (noisy) positions the controllers saw, m",
    "q_d": "(B, T, n, p) reference positions from the outer layer, m",
    "qdot_d": "(B, T, n, p) reference velocities, m/s",
    "qddot_d": "(B, T, n, p) reference accelerations, m/s²",
    "tau_cmd": "(B, T, n, p) commanded forces, N",
    "tau_applied": "(B, T, n, p) forces MuJoCo applied (clipped to ctrlrange), N",
    "disturbance": "(B, T, n, p) disturbance τ^d at the control step, N",
    "target": "(T, p) target position, m",
    "obstacles": "(T, m, p) obstacle centres, m; (B, T, m, p) where the rows' obstacles differ (randomize.obstacle)",
    "diverged_step": "(B,) first control step at which the run diverged, −1 if it did not",
}

PER_RUN_KEYS = ("q", "qdot", "q_meas", "q_d", "qdot_d", "qddot_d", "tau_cmd", "tau_applied", "disturbance")


@dataclass
class Trajectory:
    """The logged run(s): arrays documented in ``TRAJECTORY_DOC``."""

    arrays: dict
    diverged_step: np.ndarray
    diverged_reason: list
    wall_time_s: float
    steps: int  # control steps planned
    metrics: list = field(default_factory=list)  # the metrics per row, from every step
    log_every: int = 1  # control steps per logged row
    meta: dict = field(default_factory=dict)

    def __getattr__(self, name):
        try:
            return self.__dict__["arrays"][name]
        except KeyError:
            raise AttributeError(name) from None

    def ring_arrays(self, b: int = 0) -> dict:
        """Batch row b's ring and faults for trajectory.npz: ``ring_order`` (n,) the ring it started with (with
        ``ring_order: auto``, from its own starts); with faults, ``fault_t`` (F,) start times (−inf: from the
        start) and ``fault_label`` (F,) descriptions, ``ring_t`` (r,) times at which robots were lost,
        ``ring_orders`` (r, n) the ring from then on (padded with −1), ``ring_l`` (r,)."""
        first, *rings = self.meta["ring_changes"][b]
        out = {"ring_order": np.asarray(first[1], dtype=np.int64)}
        faults = self.meta.get("faults", [])
        if not faults:
            return out
        n = self.arrays["q"].shape[2]
        orders = np.full((len(rings), n), -1)
        for i, (_, order, _) in enumerate(rings):
            orders[i, :len(order)] = order
        return {**out, "fault_t": np.array([t for t, _ in faults], dtype=float),
                "fault_label": np.array([label for _, label in faults], dtype=str),
                "ring_t": np.array([k * self.meta["dt"] for k, _, _ in rings], dtype=float),
                "ring_orders": orders, "ring_l": np.array([l for _, _, l in rings], dtype=float)}

    def row(self, b: int) -> dict:
        """Arrays of batch row b, truncated at its divergence step."""
        end = len(self.arrays["t"]) if self.diverged_step[b] < 0 else self.diverged_step[b] // self.log_every + 1
        return {key: value[b, :end] if key in PER_RUN_KEYS or (key == "obstacles" and value.ndim == 4) else value[:end]
                for key, value in self.arrays.items()}


# the scenario keys that may differ between the rows of one batch (ClosedLoop's plants): model numbers
PLANT_KEYS = ("robots.mass", "robots.damping", "robots.ctrlrange")


def without_plant_keys(raw: dict) -> dict:
    out = {key: value for key, value in raw.items() if key != "robots"}
    robots = dict(raw.get("robots") or {})
    for key in PLANT_KEYS:
        robots.pop(key.split(".", 1)[1], None)
    out["robots"] = robots
    return out


LOG_BUDGET_BYTES = 64 * 2 ** 20  # the default log decimates beyond this
MAX_LOG_BYTES = 4 * 2 ** 30  # a log larger than this is refused before anything is allocated


def log_bytes(steps: int, batch: int, n: int, p: int, log_every: int = 1) -> int:
    """Bytes of a run's log: the per-run arrays of PER_RUN_KEYS, float64."""
    return -(-steps // log_every) * batch * n * p * len(PER_RUN_KEYS) * 8


def check_size(scenario, batch: int, duration: float | None = None, log_every: int | None = None):
    """(control steps, log_every) of a batch of runs, or a ScenarioError with the estimate if it cannot run:
    more than MAX_CONTROL_STEPS steps, or a log and working arrays beyond MAX_LOG_BYTES. Nothing is allocated."""
    duration = float(scenario.duration if duration is None else duration)
    h, n, p = scenario.control_dt, scenario.n, scenario.dim
    if not duration / h <= MAX_CONTROL_STEPS:
        raise ScenarioError(f"{scenario.source}: duration {duration:g} s is {duration / h:.3g} "
                            f"control steps of {h:g} s (limit {MAX_CONTROL_STEPS:.0e}): shorten it (--duration), or raise "
                            "timestep or control_decimation")
    steps = max(1, int(round(duration / h)))
    every = default_log_every(steps, batch, n, p) if log_every is None else int(log_every)
    if every < 1:
        raise ScenarioError(f"--log-every: expected a positive number of steps, got {log_every}")
    log = log_bytes(steps, batch, n, p, every)
    need = log + working_bytes(batch, n, p, len(scenario.obstacles), scenario.control_decimation)
    if need > MAX_LOG_BYTES:
        raise ScenarioError(
            f"{scenario.source}: {batch} run(s) × {steps} steps × {n} robots would need "
            f"{need / 2 ** 30:.1f} GiB (limit {MAX_LOG_BYTES / 2 ** 30:.0f} GiB): {log / 2 ** 30:.1f} GiB of log and "
            f"{(need - log) / 2 ** 30:.1f} GiB of working arrays; log fewer steps (--log-every), run fewer seeds "
            "at once, or shorten the duration")
    return steps, every


def window_steps(batch: int, n: int, p: int) -> int:
    """Control steps per window of inputs (and per compiled call of a run): a power of two, 16 to 4096, so
    that a window's per-step arrays of (B, n, p) stay near 8 MB each (a window of a run is no longer than
    the steps left in it: sim.drive.StageDriver.ensure_window)."""
    steps = 4096
    while steps > 16 and steps * batch * n * p > 2 ** 20:
        steps //= 2
    return steps


def working_bytes(batch: int, n: int, p: int, obstacles: int = 0, decimation: int = 1) -> int:
    """Bytes a run holds besides its log, an upper estimate: the window of inputs (noise, disturbance and
    mocap per physics step, scene), the random streams' buffers, the state records, MuJoCo's data."""
    per_step = batch * n * p * 8
    steps = window_steps(batch, n, p)
    window = steps * (per_step * (2 + 2 * decimation) + batch * (obstacles + 2) * (p + 3) * 8 * decimation)
    streams = max(steps, 1024) * per_step * 3  # the random streams read a window ahead, in chunks of 1024 draws
    return window + streams + batch * (n * p * 40 + 64 * (obstacles + 2)) * 8


def default_log_every(steps: int, batch: int, n: int, p: int) -> int:
    """Every step while the log fits in LOG_BUDGET_BYTES, else the smallest decimation that does."""
    return max(1, -(-log_bytes(steps, batch, n, p) // LOG_BUDGET_BYTES))


def trajectory_metrics(traj: Trajectory, scenario) -> list[dict]:
    """The metrics of every batch row of a Trajectory: those summed while it ran, else (a Trajectory built by
    hand) core.metrics.log_metrics of its log, which must hold every step."""
    from ..core.metrics import log_metrics

    if traj.metrics:
        return traj.metrics
    outer = scenario.outer
    return [log_metrics(traj.row(b), R=outer.R, l=outer.l, d=outer.d, order=traj.ring_arrays(b)["ring_order"],
                        ctrlrange=scenario.ctrlrange, dt=traj.meta["dt"], duration=traj.meta["duration"],
                        diverged=traj.diverged_step[b] >= 0, tolerances=scenario.success,
                        robot_radius=scenario.robot_radius, obstacle_radii=[o.radius for o in scenario.obstacles],
                        t_end=(traj.steps - 1) * traj.meta["dt"])
            for b in range(len(traj.diverged_step))]
