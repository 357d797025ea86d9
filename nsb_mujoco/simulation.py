"""The closed loop: MuJoCo plant + NSB outer layer + inner controller, for a batch of runs.

B runs of one scenario and one controller (different seeds) step together through
``mujoco.batch.Batch``; every per-step quantity is a ``(B, n, p)`` array. The
controller runs every ``control_decimation`` physics steps; the disturbance and
the mocap bodies are updated every physics step.

Per control step k (t_k = k·h), as ``ClosedLoop``'s methods:
  1. read the true state, add measurement noise → q̂, q̂̇;
  2. outer layer → q_d, q̇_d, q̈_d (reference mode: integrated, SPEC §3);
  3. controller → τ_cmd; MuJoCo clips it to ``ctrlrange`` (τ_applied);
  4. ``qfrc_applied = −τ^d(t)`` and the physics steps.

A run whose command or state becomes non-finite, or leaves the scenario's
bounds, is marked diverged at that step and no longer stepped; its log stops there.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import NamedTuple

import mujoco
import mujoco.batch
import numpy as np

from .controllers import ControlInput, controller_overrides, make_controller, option_paths
from .disturbance import Disturbance, MeasurementNoise
from .errors import ScenarioError
from .metrics import MetricAccumulator
from .model import build_model
from .nsb import OuterLayer, Reference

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
    "obstacles": "(T, m, p) obstacle centres, m",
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
    metrics: list = field(default_factory=list)  # SPEC §6 metrics per row, from every step
    log_every: int = 1  # control steps per logged row
    meta: dict = field(default_factory=dict)

    def __getattr__(self, name):
        try:
            return self.__dict__["arrays"][name]
        except KeyError:
            raise AttributeError(name) from None

    def row(self, b: int) -> dict:
        """Arrays of batch row b, truncated at its divergence step."""
        end = len(self.arrays["t"]) if self.diverged_step[b] < 0 else self.diverged_step[b] // self.log_every + 1
        return {key: value[b, :end] if key in PER_RUN_KEYS else value[:end]
                for key, value in self.arrays.items()}


class Sensed(NamedTuple):
    """What the loop knows at control step k: true and measured state, target, obstacles."""

    k: int
    t: float
    q: np.ndarray  # true positions (B, n, p)
    qdot: np.ndarray
    q_meas: np.ndarray  # measured (noisy) positions
    qdot_meas: np.ndarray
    target: np.ndarray  # (p,)
    target_vel: np.ndarray  # (p,)
    obstacles: np.ndarray  # (m, p)


class ClosedLoop:
    """A batch of closed-loop runs of one scenario and one controller.

    ``run()`` steps them to the end and returns the Trajectory. For step-by-step use
    (the Gymnasium env), per control step: ``s = sense()`` (once per step: it draws
    the measurement noise), ``ref = reference(s)``, ``tau = command(s, ref)`` (or a
    policy's forces), then ``actuate(s, tau)``; ``reset()`` starts over.
    """

    def __init__(self, scenario, controller="irpd_smc", seeds=None, controller_options=None,
                 duration=None, nthread: int = 0, log_every: int | None = None):
        self.scenario = scenario
        self.seeds = [scenario.seed] if seeds is None else [int(s) for s in seeds]
        self.B = len(self.seeds)
        self.n, self.p = scenario.n, scenario.dim
        self.duration = float(scenario.duration if duration is None else duration)
        self.h = scenario.control_dt
        self.steps = max(1, int(round(self.duration / self.h)))
        self.log_every = default_log_every(self.steps, self.B, self.n, self.p) if log_every is None else int(log_every)
        if self.log_every < 1:
            raise ScenarioError(f"--log-every: expected a positive number of steps, got {log_every}")
        need = log_bytes(self.steps, self.B, self.n, self.p, self.log_every)
        if need > MAX_LOG_BYTES:
            raise ScenarioError(
                f"{scenario.source}: the log of {self.B} run(s) × {self.steps} steps × {self.n} robots would need "
                f"{need / 2 ** 30:.1f} GiB (limit {MAX_LOG_BYTES / 2 ** 30:.0f} GiB): log fewer steps (--log-every), "
                "run fewer seeds at once, or shorten the duration")
        try:
            if not isinstance(controller, str):
                self.controller = controller
            elif controller_options is not None:
                self.controller = make_controller(controller, controller_options)
            else:
                self.controller = make_controller(controller, controller_overrides(controller, scenario.controller),
                                                  option_paths(controller, scenario.controller))
        except ScenarioError as err:
            raise ScenarioError(f"{scenario.source}: {err}") from None
        self.controller_name = getattr(self.controller, "name", str(controller))
        self.sm = build_model(scenario)
        self.batch = mujoco.batch.Batch(self.sm.model, self.B, nthread=min(nthread or 2, self.B))
        self._qpos, self._qvel = self.batch.bind("qpos"), self.batch.bind("qvel")
        self._ctrl, self._qfrc = self.batch.bind("ctrl"), self.batch.bind("qfrc_applied")
        self._force = self.batch.bind("actuator_force")
        self._mocap_pos = self.batch.bind("mocap_pos").reshape(self.B, -1, 3)
        self.outer = OuterLayer(scenario.outer, self.h)
        self.k = 0
        self.row_k = np.zeros(self.B, dtype=int)  # each row's own step count (differs after reset_rows)
        self._restarted = None
        self._in_step = True  # all rows on one clock (self.k)

    # ------------------------------------------------------------ stepping

    def reset(self, seeds=None, initial_positions=None) -> None:
        """Back to t = 0: the keyframe (or ``initial_positions`` (B, n, p)), fresh random streams."""
        sc, B, n, p = self.scenario, self.B, self.n, self.p
        if seeds is not None:
            if len(seeds) != B:
                raise ValueError(f"reset: expected {B} seeds, got {len(seeds)}")
            self.seeds = [int(s) for s in seeds]
        self.batch.reset(keyframe=0)
        if initial_positions is not None:
            self._qpos[:] = np.asarray(initial_positions, dtype=float).reshape(B, n * p)
        self.disturbance = Disturbance(sc.disturbance, B, n, p, self.seeds)
        self.noise = MeasurementNoise(sc.position_noise_std, sc.velocity_noise_std, B, n, p, self.seeds)
        self.controller.reset(B, n, p, self.h)
        self.k = 0
        self.row_k[:] = 0
        self._restarted = None
        self._in_step = True
        self.alive = np.ones(B, dtype=bool)
        self.diverged_step = np.full(B, -1)
        self.diverged_reason = [""] * B

    def reset_rows(self, ids, seeds, initial_positions=None) -> None:
        """Restart batch rows ids at t = 0 (a per-env reset) while the others go on.

        Their physics, random streams (from ``seeds``), controller state and reference
        restart; from then on each row keeps its own clock, so ``sense()`` gives times (B,)
        and per-row target and obstacle positions. The controller must have ``reset_rows``.
        """
        ids = np.atleast_1d(np.asarray(ids, dtype=int))
        if not hasattr(self.controller, "reset_rows"):
            raise TypeError(f"controller {self.controller_name!r} has no reset_rows(ids): "
                            "it cannot restart single batch rows")
        self.batch.reset(ids=ids, keyframe=0)
        if initial_positions is not None:
            self._qpos[ids] = np.asarray(initial_positions, dtype=float).reshape(len(ids), -1)
        for b, s in zip(ids, seeds):
            self.seeds[b] = int(s)
        self.noise.reset_rows(ids, seeds)
        self.disturbance.reset_rows(ids, seeds)
        self.controller.reset_rows(ids)
        self.row_k[ids] = 0
        self._in_step = False
        self.alive[ids] = True
        self.diverged_step[ids] = -1
        for b in ids:
            self.diverged_reason[b] = ""
        self._restarted = ids if self._restarted is None else np.union1d(self._restarted, ids)

    def _time(self):
        """The time of this step: a float while every row is in step, else one per row (B,)."""
        if self._restarted is None and self._in_step:
            return self.row_k[0] * self.h
        k = self.row_k
        self._in_step = bool((k == k[0]).all())
        return k[0] * self.h if self._in_step else k * self.h

    def _mocap(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        sc, p = self.scenario, self.p
        target = sc.target.position(t)
        obstacles = sc.obstacle_positions(t)
        self._mocap_pos[:, self.sm.target_mocap, :p] = target
        for k, idx in enumerate(self.sm.obstacle_mocap):
            if idx >= 0:
                self._mocap_pos[:, idx, :p] = obstacles[..., k, :]
        return target, sc.target.velocity_at(t), obstacles

    def sense(self) -> Sensed:
        """State at t_k, with measurement noise; at k = 0 it also starts the reference q_d(0) = q̂(0)."""
        B, n, p = self.B, self.n, self.p
        t = self._time()
        target, target_vel, obstacles = self._mocap(t)
        q = self._qpos.reshape(B, n, p).copy()
        qdot = self._qvel.reshape(B, n, p).copy()
        q_meas, qdot_meas = self.noise.measure(q, qdot)
        if self.k == 0:
            self.outer.reset(q_meas)
        elif self._restarted is not None:
            self.outer.reset_rows(self._restarted, q_meas[self._restarted])
            self._restarted = None
        return Sensed(self.k, t, q, qdot, q_meas, qdot_meas, target, target_vel, obstacles)

    def reference(self, s: Sensed) -> Reference:
        """The NSB outer layer at this step (advances q_d)."""
        return self.outer.step(s.q_meas, s.qdot_meas, s.target, s.target_vel, s.obstacles)

    def command(self, s: Sensed, ref: Reference) -> np.ndarray:
        """The inner controller's commanded forces (B, n, p) (advances its state)."""
        return self.controller(ControlInput(s.t, s.q_meas, s.qdot_meas, ref.q_d, ref.qdot_d, ref.qddot_d))

    def check(self, s: Sensed, tau: np.ndarray) -> np.ndarray:
        """Mark runs whose state or command is non-finite or out of bounds; returns τ with theirs zeroed."""
        sc = self.scenario
        pos_bound, vel_bound = sc.position_bound, sc.velocity_bound
        # one scalar test per array in the common case; NaN fails it too
        if np.abs(s.q).max() <= pos_bound and np.abs(s.qdot).max() <= vel_bound and np.isfinite(tau).all():
            return tau
        bad = self.alive & ~(np.isfinite(tau).all(axis=(1, 2))
                             & (np.abs(s.q) <= pos_bound).all(axis=(1, 2))
                             & (np.abs(s.qdot) <= vel_bound).all(axis=(1, 2)))
        for b in np.flatnonzero(bad):
            self.diverged_step[b] = s.k
            self.diverged_reason[b] = _divergence_reason(s.q[b], s.qdot[b], tau[b], pos_bound, vel_bound)
        self.alive &= ~bad
        return np.where(self.alive[:, None, None], tau, 0.0)

    def actuate(self, s: Sensed, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Apply τ for one control period to the live runs; returns (τ applied, τ^d at t_k), (B, n, p)."""
        B, n, p = self.B, self.n, self.p
        dt = self.scenario.timestep
        ids = None if self.alive.all() else np.flatnonzero(self.alive)
        self.row_k += 1
        self._ctrl[:] = tau.reshape(B, n * p)
        first = None
        for j in range(self.scenario.control_decimation):
            dist = self.disturbance.force(s.t + j * dt)
            if j == 0:
                first = dist.copy()
            self._qfrc[:] = -dist.reshape(B, n * p)  # plant: M q̈ + τ^d = τ
            if j:
                self._mocap(s.t + j * dt)
            if ids is None or len(ids):
                self.batch.step(ids)
        self.k += 1
        return self._force.reshape(B, n, p).copy(), first

    # ------------------------------------------------------------ a whole run

    def run(self, progress=None) -> Trajectory:
        """Step every run to the end; metrics are accumulated at every step, the log every ``log_every``."""
        sc, B, n, p, T, K = self.scenario, self.B, self.n, self.p, self.steps, self.log_every
        self.reset()
        L = (T + K - 1) // K
        shape = (B, L, n, p)
        logs = {key: np.full(shape, np.nan) for key in PER_RUN_KEYS}
        logs["t"] = np.arange(L) * (K * self.h)
        logs["target"] = np.zeros((L, p))
        logs["obstacles"] = np.zeros((L, len(sc.obstacles), p))
        acc = MetricAccumulator(B, n, R=sc.outer.R, l=sc.outer.l, d=sc.outer.d, order=sc.outer.ring_order,
                                ctrlrange=sc.ctrlrange, dt=self.h, duration=self.duration, steps=T)
        start = time.perf_counter()
        for k in range(T):
            s = self.sense()
            ref = self.reference(s)
            logged = self.alive.copy()
            tau = self.check(s, self.command(s, ref))
            acc.update(k, s.t, s.q, s.qdot, ref.q_d, ref.qdot_d, tau, s.target, s.obstacles, logged)
            row = k // K if k % K == 0 else None
            if row is not None:
                logs["target"][row] = s.target
                logs["obstacles"][row] = s.obstacles
                logs["q"][:, row], logs["qdot"][:, row], logs["q_meas"][:, row] = s.q, s.qdot, s.q_meas
                logs["q_d"][:, row], logs["qdot_d"][:, row] = ref.q_d, ref.qdot_d
                logs["qddot_d"][:, row], logs["tau_cmd"][:, row] = ref.qddot_d, tau
            if not self.alive.any():
                break
            applied, dist = self.actuate(s, tau)
            if row is not None:
                logs["tau_applied"][:, row], logs["disturbance"][:, row] = applied, dist
            if progress is not None and (k % 1000 == 0 or k == T - 1):
                progress(k + 1, T)
        wall = time.perf_counter() - start
        return Trajectory(arrays=logs, diverged_step=self.diverged_step.copy(),
                          diverged_reason=list(self.diverged_reason), wall_time_s=wall, steps=T,
                          metrics=acc.result(self.diverged_step >= 0), log_every=K,
                          meta={"scenario": sc.name, "controller": self.controller_name,
                                "seeds": list(self.seeds), "dt": self.h, "duration": self.duration})


def _divergence_reason(q, qdot, tau, pos_bound, vel_bound) -> str:
    for label, value, bound in (("command", tau, np.inf), ("position", q, pos_bound),
                                ("velocity", qdot, vel_bound)):
        bad = ~np.isfinite(value) | (np.abs(value) > bound)
        if bad.any():
            robot = int(np.argwhere(bad)[0][0])
            what = "non-finite" if not np.isfinite(value[robot]).all() else f"beyond {bound:g}"
            return f"{label} of robot {robot} {what}"
    return "unknown"


LOG_BUDGET_BYTES = 64 * 2 ** 20  # the default log decimates beyond this
MAX_LOG_BYTES = 4 * 2 ** 30  # a log larger than this is refused before anything is allocated


def log_bytes(steps: int, batch: int, n: int, p: int, log_every: int = 1) -> int:
    """Bytes of a run's log: the per-run arrays of PER_RUN_KEYS, float64."""
    return -(-steps // log_every) * batch * n * p * len(PER_RUN_KEYS) * 8


def default_log_every(steps: int, batch: int, n: int, p: int) -> int:
    """Every step while the log fits in LOG_BUDGET_BYTES, else the smallest decimation that does."""
    return max(1, -(-log_bytes(steps, batch, n, p) // LOG_BUDGET_BYTES))


def simulate(scenario, controller="irpd_smc", seeds=None, duration=None, progress=None, **kw) -> Trajectory:
    """Run a scenario closed-loop; B = len(seeds) runs in one batch (default: the scenario's seed)."""
    return ClosedLoop(scenario, controller, seeds=seeds, duration=duration, **kw).run(progress)
