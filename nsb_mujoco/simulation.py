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
The same for a run in which MuJoCo warned (its warning counters are read after every
control step: MuJoCo resets a simulation with a huge acceleration and zeroes the
controls of one with a NaN control, and only prints) or raised an error; a non-finite
command is never handed to MuJoCo. The scenario's faults (:mod:`nsb_mujoco.faults`)
act at control steps: actuator gains, command bias, frozen measurements, and the
outer layer's ring once robots are lost.

``ClosedLoop.run`` hands a built-in controller's runs without faults or contacts to the compiled
loop (:mod:`nsb_mujoco.fused`), which does these same steps for every row inside one numba call per
chunk of steps and gives the same numbers; ``run(compiled=False)`` takes the stepping API's path.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import NamedTuple

import mujoco
import mujoco.batch
import numpy as np

from . import fused
from .controllers import ControlInput, make_scenario_controller
from .disturbance import Disturbance, MeasurementNoise
from .errors import ScenarioError
from .faults import FaultSchedule
from .metrics import MetricAccumulator
from .model import build_model
from .nsb import OuterLayer, Reference
from .scenario import MAX_CONTROL_STEPS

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

    def fault_arrays(self) -> dict:
        """The faults of the run for trajectory.npz (empty without faults): ``fault_t`` (F,) start times
        (−inf: from the start) and ``fault_label`` (F,) descriptions; ``ring_t`` (r,) times at which
        robots were lost, ``ring_orders`` (r, n) the ring from then on (padded with −1), ``ring_l`` (r,)."""
        faults, rings = self.meta.get("faults", []), self.meta.get("ring_changes", [])
        if not faults:
            return {}
        n = self.arrays["q"].shape[2]
        orders = np.full((len(rings), n), -1)
        for i, (_, order, _) in enumerate(rings):
            orders[i, :len(order)] = order
        return {"fault_t": np.array([t for t, _ in faults], dtype=float),
                "fault_label": np.array([label for _, label in faults], dtype=str),
                "ring_t": np.array([k * self.meta["dt"] for k, _, _ in rings], dtype=float),
                "ring_orders": orders, "ring_l": np.array([l for _, _, l in rings], dtype=float)}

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
                 duration=None, nthread: int = 0, log_every: int | None = None, plants=None, initial_positions=None):
        self.scenario = scenario
        self.seeds = [scenario.seed] if seeds is None else [int(s) for s in seeds]
        self.B = len(self.seeds)
        self.n, self.p = scenario.n, scenario.dim
        self.duration = float(scenario.duration if duration is None else duration)
        self.h = scenario.control_dt
        self.steps, self.log_every = check_size(scenario, self.B, self.duration, log_every)
        self.controller = controller if not isinstance(controller, str) else make_scenario_controller(
            controller, scenario.controller, scenario.source, controller_options)
        self.controller_name = getattr(self.controller, "name", str(controller))
        self.sm = build_model(scenario)
        self.nthread = min(nthread or 2, self.B)
        self.batch = mujoco.batch.Batch(self.sm.model, self.B, nthread=self.nthread)
        # per-row physics: each row's MjModel (the batch's own, or one of plants' with their numbers expanded)
        self.row_models = [self.sm.model] * self.B if plants is None else self._expand_plants(plants)
        self.initial_positions = (None if initial_positions is None
                                  else self._row_positions(initial_positions, "initial_positions"))
        self._qpos, self._qvel = self.batch.bind("qpos"), self.batch.bind("qvel")
        self._ctrl, self._qfrc = self.batch.bind("ctrl"), self.batch.bind("qfrc_applied")
        self._force = self.batch.bind("actuator_force")
        self._mocap_pos = self.batch.bind("mocap_pos").reshape(self.B, -1, 3)
        # MuJoCo's warning counters per run, (B, mjNWARNING): a warning means it reset or zeroed something
        self._warnings = self.batch.warning[:, :, 1]
        self.faults = FaultSchedule(scenario.faults, self.n, self.p)
        # a failed actuator is its gain: MuJoCo then applies scale · clip(ctrl), and actuator_force shows it
        self._gain = self.batch.expand("actuator_gainprm")[:, :, 0] if self.faults.has_gain else None
        self.outer = OuterLayer(scenario.outer, self.h)
        self._fused = None  # the compiled loop (fused.FusedRun), made at the first run() it covers
        self.k = 0
        self.row_k = np.zeros(self.B, dtype=int)  # each row's own step count (differs after reset_rows)
        self._restarted = None
        self._in_step = True  # all rows on one clock (self.k)
        self._static_obstacles = (None if any(o.motion.moving for o in scenario.obstacles)
                                  else scenario.obstacle_positions(0.0))
        if self._static_obstacles is not None:
            self._static_obstacles.setflags(write=False)  # shared by every step's Sensed

    def _expand_plants(self, plants) -> list:
        """Rows on their own plants: scenarios (one per row) that differ from this one at most in
        PLANT_KEYS. Every model number that differs from the batch's model is expanded (Batch.expand)
        and set per row, so that a row is the separate run of its plant."""
        plants = list(plants)
        if len(plants) != self.B:
            raise ValueError(f"plants: expected one scenario per batch row ({self.B}), got {len(plants)}")
        base = _without_plant_keys(self.scenario.raw)
        models, built = [], {}
        for b, plant in enumerate(plants):
            if _without_plant_keys(plant.raw) != base:
                raise ValueError(f"plants[{b}] ({plant.source}): differs from {self.scenario.source} in more than "
                                 f"{', '.join(PLANT_KEYS)}")
            key = repr(plant.raw.get("robots"))
            if key not in built:
                built[key] = build_model(plant).model
            models.append(built[key])
        reference = self.sm.model
        for name in mujoco.batch.MODEL_FIELDS:
            ours = getattr(reference, name, None)
            if not isinstance(ours, np.ndarray):
                continue
            if all(np.array_equal(getattr(m, name), ours) for m in built.values()):
                continue
            rows = self.batch.expand(name)
            for b, m in enumerate(models):
                rows[b] = np.asarray(getattr(m, name)).reshape(rows[b].shape)
        return models

    def _row_positions(self, positions, what: str) -> np.ndarray:
        q0 = np.asarray(positions, dtype=float)
        if q0.shape != (self.B, self.n, self.p) or not np.isfinite(q0).all():
            raise ValueError(f"{what}: expected {self.B} × {self.n} × {self.p} finite numbers (rows × robots × axes), "
                             f"got shape {q0.shape}")
        return q0

    # ------------------------------------------------------------ stepping

    def reset(self, seeds=None, initial_positions=None) -> None:
        """Back to t = 0: the keyframe (or ``initial_positions`` (B, n, p)), fresh random streams."""
        sc, B, n, p = self.scenario, self.B, self.n, self.p
        if seeds is not None:
            if len(seeds) != B:
                raise ValueError(f"reset: expected {B} seeds, got {len(seeds)}")
            self.seeds = [int(s) for s in seeds]
        try:
            self.batch.reset(keyframe=0)
            failed = ()
        except mujoco.batch.SimulationError as err:  # those runs are marked diverged at step 0, below
            failed = err.ids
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
        self.batch.warning[:] = 0
        for b in failed:
            self._diverge(int(b), 0, f"MuJoCo error at reset: {_first_line(self.batch.error(int(b)))}")
        self.fault_state = None  # the faults.FaultState in effect, None while no fault acts
        self._fault_active = None
        self._fault_span = (np.inf, -np.inf)  # the time span over which _fault_active holds
        self._held = None  # the last measurement, for sensor dropout
        self.ring_changes = []  # (step, outer config) each time robots were lost
        self.outer.set_config(sc.outer)
        if self._gain is not None:
            self._gain[:] = 1.0

    def mujoco_warnings(self) -> np.ndarray:
        """(B, W) MuJoCo warning counters of each run since its reset, W = mjNWARNING, in
        ``mujoco.mjtWarning`` order; any non-zero entry has marked that run diverged."""
        return self._warnings.copy()

    def reset_rows(self, ids, seeds, initial_positions=None) -> None:
        """Restart batch rows ids at t = 0 (a per-env reset) while the others go on.

        Their physics, random streams (from ``seeds``), controller state and reference
        restart; from then on each row keeps its own clock, so ``sense()`` gives times (B,)
        and per-row target and obstacle positions. The controller must have ``reset_rows``.
        """
        ids = np.atleast_1d(np.asarray(ids, dtype=int))
        if self.faults.has_lost:
            raise ValueError(f"{self.scenario.source}: a scenario with robot_lost faults changes the ring of every "
                             "batch row at once: it cannot restart single batch rows")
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
        self.batch.warning[ids] = 0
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
        if self._static_obstacles is not None and np.ndim(t) == 0:
            obstacles = self._static_obstacles  # none moves: the same (m, p) array every step
        else:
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
        if self.faults:
            q_meas, qdot_meas = self._apply_faults(t, q_meas, qdot_meas)
        if self.k == 0:
            self.outer.reset(q_meas)
        elif self._restarted is not None:
            self.outer.reset_rows(self._restarted, q_meas[self._restarted])
            self._restarted = None
        return Sensed(self.k, t, q, qdot, q_meas, qdot_meas, target, target_vel, obstacles)

    def _apply_faults(self, t, q_meas, qdot_meas):
        """Bring the fault state to time t (actuator gains, ring) and freeze the dropped-out measurements."""
        scalar = np.ndim(t) == 0
        if scalar and self._fault_span[0] < t <= self._fault_span[1]:
            active = self._fault_active  # nothing starts or ends before t: as at the last step
        else:
            active = self.faults.active(t, self.B)
            self._fault_span = self.faults.span(t) if scalar else (np.inf, -np.inf)
        if self._fault_active is None or not np.array_equal(active, self._fault_active):
            self._fault_active = active.copy()
            st = self.fault_state = self.faults.state(active) if active.any() else None
            if self._gain is not None:
                self._gain[:] = 1.0 if st is None else st.gain.reshape(self.B, -1)
            outer = self.scenario.outer if st is None or st.outer is None else st.outer
            if outer is not self.outer.cfg:
                self.outer.set_config(outer)
                self.ring_changes.append((self.k, outer))
        st = self.fault_state
        if self.faults.has_dropout:
            if st is not None and st.any_frozen and self._held is not None:
                frozen = st.frozen.copy()
                if self._restarted is not None:  # a restarted row has nothing to hold yet
                    frozen[self._restarted] = False
                q_meas = np.where(frozen[..., None], self._held[0], q_meas)
                qdot_meas = np.where(frozen[..., None], self._held[1], qdot_meas)
            self._held = (q_meas, qdot_meas)
        return q_meas, qdot_meas

    def reference(self, s: Sensed) -> Reference:
        """The NSB outer layer at this step (advances q_d)."""
        return self.outer.step(s.q_meas, s.qdot_meas, s.target, s.target_vel, s.obstacles)

    def command(self, s: Sensed, ref: Reference) -> np.ndarray:
        """The inner controller's commanded forces (B, n, p) (advances its state); zero for a lost robot."""
        tau = self.controller(ControlInput(s.t, s.q_meas, s.qdot_meas, ref.q_d, ref.qdot_d, ref.qddot_d))
        if self.fault_state is not None and self.fault_state.any_lost:
            tau = np.where(self.fault_state.lost[..., None], 0.0, tau)
        return tau

    def check(self, s: Sensed, tau: np.ndarray) -> np.ndarray:
        """Mark runs whose state or command is non-finite or out of bounds; returns τ with theirs zeroed."""
        sc = self.scenario
        pos_bound, vel_bound = sc.position_bound, sc.velocity_bound
        q, qdot = s.q, s.qdot
        if self.fault_state is not None and self.fault_state.any_lost:  # a lost robot is out of the bounds' reach
            lost = self.fault_state.lost[..., None]
            q, qdot = np.where(lost, 0.0, q), np.where(lost, 0.0, qdot)
        # one scalar test per array in the common case; NaN fails it too
        if np.abs(q).max() <= pos_bound and np.abs(qdot).max() <= vel_bound and np.isfinite(tau).all():
            return tau
        bad = self.alive & ~(np.isfinite(tau).all(axis=(1, 2))
                             & (np.abs(q) <= pos_bound).all(axis=(1, 2))
                             & (np.abs(qdot) <= vel_bound).all(axis=(1, 2)))
        for b in np.flatnonzero(bad):
            self.diverged_step[b] = s.k
            self.diverged_reason[b] = _divergence_reason(q[b], qdot[b], tau[b], pos_bound, vel_bound)
        self.alive &= ~bad
        return np.where(self.alive[:, None, None], tau, 0.0)

    def actuate(self, s: Sensed, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Apply τ for one control period to the live runs; returns (τ applied, τ^d at t_k), (B, n, p)."""
        B, n, p = self.B, self.n, self.p
        dt = self.scenario.timestep
        if not np.isfinite(tau).all():
            # never hand MuJoCo a NaN: it would zero every actuator of that run for the step, with only a warning
            bad = ~np.isfinite(tau).all(axis=(1, 2))
            for b in np.flatnonzero(bad & self.alive):
                robot = int(np.argwhere(~np.isfinite(tau[b]))[0][0])
                self._diverge(b, s.k, f"command of robot {robot} non-finite (not sent to MuJoCo)")
            tau = np.where(bad[:, None, None], 0.0, tau)
        ids = None if self.alive.all() else np.flatnonzero(self.alive)
        self.row_k += 1
        if self.fault_state is not None and self.fault_state.any_bias:
            tau = tau + self.fault_state.bias  # the actuator's offset, clipped by MuJoCo with the command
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
                ids = self._step(ids, s.k)
        self.k += 1
        if self._warnings.any():  # a few ns per row: checked every control step
            self._check_warnings(s.k)
        return self._force.reshape(B, n, p).copy(), first

    def _step(self, ids, k: int):
        """One physics step of the runs ids (None: all). A run MuJoCo raised an error in (arena or stack
        overflow, ...) kept its state; it is marked diverged at step k. Returns the ids still to step."""
        try:
            self.batch.step(ids)
        except mujoco.batch.SimulationError as err:
            for b in err.ids:
                self._diverge(int(b), k, f"MuJoCo error: {_first_line(self.batch.error(int(b)))}")
            ids = np.flatnonzero(self.alive)
        return ids

    def _diverge(self, b: int, k: int, reason: str) -> None:
        self.diverged_step[b] = k
        self.diverged_reason[b] = reason
        self.alive[b] = False

    def _check_warnings(self, k: int) -> None:
        """A run whose MuJoCo warning counters rose is marked diverged at step k: MuJoCo has reset its
        state (bad qpos, qvel or qacc), zeroed its controls or run out of arena, and only printed a warning."""
        for b in np.flatnonzero(self.alive & self._warnings.any(axis=1)):
            self._diverge(b, k, _warning_reason(self.batch.warning[b], self.p))

    # ------------------------------------------------------------ a whole run

    def run(self, progress=None, compiled: bool | None = None) -> Trajectory:
        """Step every run to the end; metrics are accumulated at every step, the log every ``log_every``.

        ``compiled``: None runs the compiled loop (:mod:`nsb_mujoco.fused`) where it covers the scenario
        and the controller, else step by step; True requires it (ValueError saying why it cannot);
        False steps through ``sense``/``reference``/``command``/``check``/``actuate``. Both give the
        same numbers.
        """
        sc, B, n, p, T, K = self.scenario, self.B, self.n, self.p, self.steps, self.log_every
        why_not = fused.unsupported(self) if compiled is not False else "not asked for"
        if compiled and why_not:
            raise ValueError(f"the compiled loop cannot run this: {why_not}")
        self.reset(initial_positions=self.initial_positions)
        L = (T + K - 1) // K
        log = np.full((len(PER_RUN_KEYS), B, L, n, p), np.nan)
        logs = dict(zip(PER_RUN_KEYS, log))
        logs["t"] = np.arange(L) * (K * self.h)
        logs["target"] = np.zeros((L, p))
        logs["obstacles"] = np.zeros((L, len(sc.obstacles), p))
        acc = MetricAccumulator(B, n, R=sc.outer.R, l=sc.outer.l, d=sc.outer.d, order=sc.outer.ring_order,
                                ctrlrange=sc.ctrlrange, dt=self.h, duration=self.duration, steps=T)
        start = time.perf_counter()
        if why_not is None:
            if self._fused is None:
                self._fused = fused.FusedRun(self)
            self._fused.run(acc, log, logs["target"], logs["obstacles"], K, progress)
        else:
            self._run_steps(acc, logs, progress)
        wall = time.perf_counter() - start
        return Trajectory(arrays=logs, diverged_step=self.diverged_step.copy(),
                          diverged_reason=list(self.diverged_reason), wall_time_s=wall, steps=T,
                          metrics=acc.result(self.diverged_step >= 0), log_every=K,
                          meta={"scenario": sc.name, "controller": self.controller_name,
                                "seeds": list(self.seeds), "dt": self.h, "duration": self.duration,
                                "faults": self.faults.events(),
                                "ring_changes": [(k, cfg.ring_order.tolist(), cfg.l) for k, cfg in self.ring_changes],
                                "compiled": why_not is None})

    def _run_steps(self, acc, logs, progress) -> None:
        """run()'s loop through the stepping API, one control step at a time."""
        T, K = self.steps, self.log_every
        rings = 0
        for k in range(T):
            s = self.sense()
            if len(self.ring_changes) > rings:  # robots lost: the metrics follow the ring of the others
                rings = len(self.ring_changes)
                acc.set_ring(self.outer.cfg.ring_order, self.outer.cfg.l)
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


def _first_line(text: str) -> str:
    return text.strip().splitlines()[0] if text.strip() else "(no message)"


def _warning_reason(warning: np.ndarray, p: int) -> str:
    """'MuJoCo warning mjWARN_BADQACC: <MuJoCo's text> (robot i)' for the first warning raised."""
    w = int(np.flatnonzero(warning[:, 1])[0])
    kind, info = mujoco.mjtWarning(w), int(warning[w, 0])
    text = mujoco.mju_warningText(kind, info).rstrip(". ")
    robot = f" (robot {info // p})" if kind.name in ("mjWARN_BADQPOS", "mjWARN_BADQVEL", "mjWARN_BADQACC",
                                                     "mjWARN_BADCTRL") else ""
    effect = {"mjWARN_BADCTRL": "MuJoCo zeroed every control of the run",
              "mjWARN_INERTIA": "MuJoCo found a bad inertia"}.get(kind.name, "MuJoCo reset the simulation")
    if kind.name in ("mjWARN_CONTACTFULL", "mjWARN_CNSTRFULL"):
        effect = "MuJoCo ran out of arena memory"
    return f"MuJoCo warning {kind.name}: {text}{robot}; {effect}"


def _divergence_reason(q, qdot, tau, pos_bound, vel_bound) -> str:
    for label, value, bound in (("command", tau, np.inf), ("position", q, pos_bound),
                                ("velocity", qdot, vel_bound)):
        bad = ~np.isfinite(value) | (np.abs(value) > bound)
        if bad.any():
            robot = int(np.argwhere(bad)[0][0])
            what = "non-finite" if not np.isfinite(value[robot]).all() else f"beyond {bound:g}"
            return f"{label} of robot {robot} {what}"
    return "unknown"


# the scenario keys that may differ between the rows of one batch (ClosedLoop's plants): model numbers
PLANT_KEYS = ("robots.mass", "robots.damping")


def _without_plant_keys(raw: dict) -> dict:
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
                            f"control steps of {h:g} s (limit {MAX_CONTROL_STEPS:.0e}): shorten it")
    steps = max(1, int(round(duration / h)))
    every = default_log_every(steps, batch, n, p) if log_every is None else int(log_every)
    if every < 1:
        raise ScenarioError(f"--log-every: expected a positive number of steps, got {log_every}")
    log = log_bytes(steps, batch, n, p, every)
    need = log + working_bytes(batch, n, p, len(scenario.obstacles))
    if need > MAX_LOG_BYTES:
        raise ScenarioError(
            f"{scenario.source}: {batch} run(s) × {steps} steps × {n} robots would need "
            f"{need / 2 ** 30:.1f} GiB (limit {MAX_LOG_BYTES / 2 ** 30:.0f} GiB): {log / 2 ** 30:.1f} GiB of log and "
            f"{(need - log) / 2 ** 30:.1f} GiB of working arrays; log fewer steps (--log-every), run fewer seeds "
            "at once, or shorten the duration")
    return steps, every


def working_bytes(batch: int, n: int, p: int, obstacles: int = 0) -> int:
    """Bytes a run holds besides its log, an upper estimate: the metric accumulator's chunk buffers and
    temporaries (with the robot-obstacle offsets), the random streams' chunks, MuJoCo's state and outputs."""
    per_step = batch * n * p * 8
    return (256 * per_step * (9 + 2 * obstacles) + 1024 * per_step * 3
            + batch * (n * p * 32 + 64 * (obstacles + 2)) * 8)


def default_log_every(steps: int, batch: int, n: int, p: int) -> int:
    """Every step while the log fits in LOG_BUDGET_BYTES, else the smallest decimation that does."""
    return max(1, -(-log_bytes(steps, batch, n, p) // LOG_BUDGET_BYTES))


def simulate(scenario, controller="irpd_smc", seeds=None, duration=None, progress=None, **kw) -> Trajectory:
    """Run a scenario closed-loop; B = len(seeds) runs in one batch (default: the scenario's seed).

    ``plants`` (one scenario per row, differing at most in PLANT_KEYS: robot masses and damping) and
    ``initial_positions`` (B, n, p) give the rows their own physics and starts."""
    return ClosedLoop(scenario, controller, seeds=seeds, duration=duration, **kw).run(progress)
