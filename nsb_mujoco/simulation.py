"""The closed loop: MuJoCo plant + NSB outer layer + inner controller, for a batch of runs.

B runs of one scenario and one controller (different seeds) step together through
``mujoco.batch.Batch``; every per-step quantity is a ``(B, n, p)`` array. The
controller runs every ``control_decimation`` physics steps; the disturbance and
the mocap bodies are updated every physics step.

Per control step k (t_k = k·h):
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

import mujoco
import mujoco.batch
import numpy as np

from .controllers import ControlInput, controller_overrides, make_controller, option_paths
from .disturbance import Disturbance, MeasurementNoise
from .errors import ScenarioError
from .model import build_model
from .nsb import OuterLayer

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
    steps: int
    meta: dict = field(default_factory=dict)

    def __getattr__(self, name):
        try:
            return self.__dict__["arrays"][name]
        except KeyError:
            raise AttributeError(name) from None

    def row(self, b: int) -> dict:
        """Arrays of batch row b, truncated at its divergence step."""
        end = self.steps if self.diverged_step[b] < 0 else self.diverged_step[b] + 1
        return {key: value[b, :end] if key in PER_RUN_KEYS else value[:end]
                for key, value in self.arrays.items()}


class ClosedLoop:
    """A batch of closed-loop runs; ``run()`` steps them to the end and returns the Trajectory."""

    def __init__(self, scenario, controller="irpd_smc", seeds=None, controller_options=None,
                 duration=None, nthread: int = 0):
        self.scenario = scenario
        self.seeds = [scenario.seed] if seeds is None else [int(s) for s in seeds]
        self.B = len(self.seeds)
        self.n, self.p = scenario.n, scenario.dim
        self.duration = float(scenario.duration if duration is None else duration)
        self.h = scenario.control_dt
        self.steps = max(1, int(round(self.duration / self.h)))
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
        self.outer = OuterLayer(scenario.outer, self.h)
        self.disturbance = Disturbance(scenario.disturbance, self.B, self.n, self.p, self.seeds)
        self.noise = MeasurementNoise(scenario.position_noise_std, scenario.velocity_noise_std,
                                      self.B, self.n, self.p, self.seeds)

    def _mocap(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        sc, p = self.scenario, self.p
        target = sc.target.position(t)
        obstacles = sc.obstacle_positions(t)
        self._mocap_pos[:, self.sm.target_mocap, :p] = target
        for k, idx in enumerate(self.sm.obstacle_mocap):
            if idx >= 0:
                self._mocap_pos[:, idx, :p] = obstacles[k]
        return target, sc.target.velocity_at(t), obstacles

    def run(self, progress=None) -> Trajectory:
        sc, B, n, p, T = self.scenario, self.B, self.n, self.p, self.steps
        batch = self.batch
        batch.reset(keyframe=0)
        qpos, qvel = batch.bind("qpos"), batch.bind("qvel")
        ctrl, qfrc = batch.bind("ctrl"), batch.bind("qfrc_applied")
        force = batch.bind("actuator_force")
        self._mocap_pos = batch.bind("mocap_pos").reshape(B, -1, 3)
        m = len(sc.obstacles)

        shape = (B, T, n, p)
        logs = {key: np.full(shape, np.nan) for key in PER_RUN_KEYS}
        logs["t"] = np.arange(T) * self.h
        logs["target"] = np.zeros((T, p))
        logs["obstacles"] = np.zeros((T, m, p))
        diverged = np.full(B, -1)
        reasons = [""] * B
        alive = np.ones(B, dtype=bool)
        self.controller.reset(B, n, p, self.h)
        decimation, dt = sc.control_decimation, sc.timestep
        pos_bound, vel_bound = sc.position_bound, sc.velocity_bound

        start = time.perf_counter()
        for k in range(T):
            t = k * self.h
            target, target_vel, obstacles = self._mocap(t)
            q = qpos.reshape(B, n, p).copy()
            qdot = qvel.reshape(B, n, p).copy()
            q_meas, qdot_meas = self.noise.measure(q, qdot)
            if k == 0:
                self.outer.reset(q_meas)
            ref = self.outer.step(q_meas, qdot_meas, target, target_vel, obstacles)
            tau = self.controller(ControlInput(t, q_meas, qdot_meas, ref.q_d, ref.qdot_d, ref.qddot_d))

            # one scalar test per array in the common case; NaN fails it too
            if not (np.abs(q).max() <= pos_bound and np.abs(qdot).max() <= vel_bound
                    and np.isfinite(tau).all()):
                bad = alive & ~(np.isfinite(tau).all(axis=(1, 2))
                                & (np.abs(q) <= pos_bound).all(axis=(1, 2))
                                & (np.abs(qdot) <= vel_bound).all(axis=(1, 2)))
            else:
                bad = None
            if bad is not None and bad.any():
                for b in np.flatnonzero(bad):
                    diverged[b] = k
                    reasons[b] = _divergence_reason(q[b], qdot[b], tau[b], pos_bound, vel_bound)
                alive &= ~bad
                tau = np.where(alive[:, None, None], tau, 0.0)

            logs["target"][k] = target
            logs["obstacles"][k] = obstacles
            logs["q"][:, k], logs["qdot"][:, k], logs["q_meas"][:, k] = q, qdot, q_meas
            logs["q_d"][:, k], logs["qdot_d"][:, k], logs["qddot_d"][:, k] = ref.q_d, ref.qdot_d, ref.qddot_d
            logs["tau_cmd"][:, k] = tau
            if not alive.any():
                break
            ids = None if alive.all() else np.flatnonzero(alive)
            ctrl[:] = tau.reshape(B, n * p)
            for j in range(decimation):
                dist = self.disturbance.force(t + j * dt)
                if j == 0:
                    logs["disturbance"][:, k] = dist
                qfrc[:] = -dist.reshape(B, n * p)  # plant: M q̈ + τ^d = τ
                if j:
                    self._mocap(t + j * dt)
                batch.step(ids)
            logs["tau_applied"][:, k] = force.reshape(B, n, p)
            if progress is not None and (k % 1000 == 0 or k == T - 1):
                progress(k + 1, T)
        wall = time.perf_counter() - start
        return Trajectory(arrays=logs, diverged_step=diverged, diverged_reason=reasons,
                          wall_time_s=wall, steps=T,
                          meta={"scenario": sc.name, "controller": self.controller_name,
                                "seeds": self.seeds, "dt": self.h, "duration": self.duration})


def _divergence_reason(q, qdot, tau, pos_bound, vel_bound) -> str:
    for label, value, bound in (("command", tau, np.inf), ("position", q, pos_bound),
                                ("velocity", qdot, vel_bound)):
        bad = ~np.isfinite(value) | (np.abs(value) > bound)
        if bad.any():
            robot = int(np.argwhere(bad)[0][0])
            what = "non-finite" if not np.isfinite(value[robot]).all() else f"beyond {bound:g}"
            return f"{label} of robot {robot} {what}"
    return "unknown"


def simulate(scenario, controller="irpd_smc", seeds=None, duration=None, progress=None, **kw) -> Trajectory:
    """Run a scenario closed-loop; B = len(seeds) runs in one batch (default: the scenario's seed)."""
    return ClosedLoop(scenario, controller, seeds=seeds, duration=duration, **kw).run(progress)
