"""The closed loop: MuJoCo plant + NSB outer layer + inner controller, for a batch of runs.

B runs of one scenario and one controller (different seeds, or each on its own plant) step
together; every per-step quantity is a ``(B, n, p)`` array. :class:`ClosedLoop` owns the state
(:mod:`nsb_mujoco.sim.state`) and drives the stages (:mod:`nsb_mujoco.sim.stages`) through one
compiled entry point:

* ``run()`` with a built-in controller: a chunk of control steps of every row per call (the rows
  shared among threads in parts, see ``_share``);
* with a controller in Python: per step, the stages up to the reference in one call, the
  controller, then the rest in a second call;
* ``run(compiled=False)`` and the stepping API (``sense``, ``reference``, ``command``, ``check``,
  ``actuate``): one stage per call;
* a scenario with contacts (MuJoCo may raise an error mid-run): the physics through the Python
  bindings, which catch it, one row at a time.

A run whose command or state becomes non-finite, or leaves the scenario's bounds, or in which
MuJoCo warned or raised an error, is marked diverged at that step and no longer stepped; its log
stops there. A non-finite command is never handed to MuJoCo.
"""

from __future__ import annotations

import dataclasses
import queue
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from typing import NamedTuple

import mujoco
import numba
import numpy as np

from ..core.controllers import CompiledController, ControlInput, make_scenario_controller
from ..core.controllers.base import as_controller, read_only, resets_single_rows, step_time
from ..core.controllers.laws import given_forces
from ..core.metrics import RECENT, metric_params, metric_values, settling_steps, start_sums
from ..core.outer import outer_params, workspace
from ..core.jit import DISABLED, bundle
from ..core.records import as_records, records
from ..errors import ScenarioError
from ..scenario import blamed
from ..schedules.faults import FAULT_KINDS, FaultSchedule, disabled_starts
from ..schedules.randomize import draw, draw_columns
from . import stages
from .compiles import announced
from .model import build_model
from .plant import Plant
from .state import (ACTION, ACTION_LIMIT, COMMAND, ERROR, FAULT, LOG, LOOP, POSITION, REASONS, RING, UNSENT, VELOCITY,
                    WARNING, Control, Record, Setup, allocate_state, bundle_arrays, empty_record, no_env)
from .trajectory import PER_RUN_KEYS, PLANT_KEYS, Trajectory, check_size, window_steps, without_plant_keys
from .window import Inputs

FLOAT64 = np.dtype(np.float64)
FIRST_WINDOW = 1024  # steps of inputs at most in the first window after a reset that asks for fewer (an env's)
PARTS_PER_THREAD = 4  # a chunk's rows are shared among the threads in this many parts per thread (see _share)


_DRIVER = []  # the driver's compiled entry point, once this process has it
_DRIVER_LOCK = threading.Lock()


def driver(*args) -> None:
    """stages.advance on ``args`` (ClosedLoop.driver_arguments'), through its compiled entry point: a call without
    numba's dispatch, which checks no types (the arguments always come from driver_arguments: one signature for
    every controller, option and env mode). The first call in a process loads the driver from numba's disk cache,
    or compiles it there (once per installation and version of the compiled sources), which it says once, as a
    warning on the logger ``nsb_mujoco`` (sim.compiles.announced: tens of seconds pass before it returns)."""
    if not _DRIVER:
        with _DRIVER_LOCK:  # a run's threads make their first calls at once
            if not _DRIVER:
                if DISABLED:
                    _DRIVER.append(stages.advance)
                else:
                    with announced():
                        _DRIVER.append(stages.advance.compile(tuple(numba.typeof(a) for a in args)))
    _DRIVER[0](*args)


def action_vector(action) -> np.ndarray:
    """An env's action as the compiled driver takes it: float64, C-contiguous, one axis (B·n·p,); the array
    itself (or a view of it) where it already is one, else a converted copy. The driver's entry point checks
    no types, so every action reaches it through here."""
    if type(action) is not np.ndarray or action.dtype != FLOAT64 or not action.flags.c_contiguous:
        action = np.ascontiguousarray(action, dtype=np.float64)
    return action if action.ndim == 1 else action.reshape(-1)


def command_array(tau, B: int, n: int, p: int, name: str = "controller") -> np.ndarray:
    """A Python controller's command as the loop takes it: a numpy array of real numbers (a float or integer
    dtype) of shape (B, n, p), or (n, p) when B = 1; float64 (B, n, p). Anything else raises a ValueError (a
    TypeError for the type) naming what it got and what was expected: a command is never broadcast (a
    scalar, (p,), (B, n, 1), or (n, p) with B > 1 would drive every row, robot or axis with one value) nor
    coerced (booleans, strings, complex numbers, objects)."""
    expected = f"a numpy array of real numbers of shape ({B}, {n}, {p}) (batch rows × robots × axes)" + (
        f" or ({n}, {p})" if B == 1 else "")
    if not isinstance(tau, np.ndarray):
        raise TypeError(f"controller {name!r} returned {type(tau).__name__} {_short_repr(tau)}; expected {expected}")
    if tau.dtype.kind not in "fiu":
        raise TypeError(f"controller {name!r} returned an array of {tau.dtype} (shape {tau.shape}); expected "
                        f"{expected}")
    if tau.shape == (n, p) and B == 1:
        tau = tau[None]
    if tau.shape != (B, n, p):
        raise ValueError(f"controller {name!r} returned a command of shape {tau.shape}; expected {expected}")
    return np.asarray(tau, dtype=float)


def _short_repr(value) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


class Sensed(NamedTuple):
    """What the loop knows at control step k (copies, each with the batch axis)."""

    k: int
    t: np.ndarray  # (B,) each row's time
    q: np.ndarray  # true positions (B, n, p)
    qdot: np.ndarray
    q_meas: np.ndarray  # measured (noisy) positions
    qdot_meas: np.ndarray
    target: np.ndarray  # (B, p)
    target_vel: np.ndarray  # (B, p)
    obstacles: np.ndarray  # (B, m, p)


class TaskErrors(NamedTuple):
    obstacle: np.ndarray  # (B, n, m) f̃_1, zero where inactive
    ring: np.ndarray  # (B, n) f̃_2 by ring position
    radius: np.ndarray  # (B, n) f̃_3


class Reference(NamedTuple):
    """The outer layer's reference at a step (copies)."""

    q_d: np.ndarray  # (B, n, p)
    qdot_d: np.ndarray
    qddot_d: np.ndarray
    errors: TaskErrors


def first_step_after(start: float, h: float) -> int:
    """The first control step k with k·h > start (a piece's window opens after its start)."""
    if not np.isfinite(start):
        return 0
    ratio = start / h
    if not ratio < 2.0 ** 52:  # past any run's steps (and past where k·h still moves with k): never within a run
        return 2 ** 62
    k = max(0, int(np.floor(ratio)) + 1)
    while k * h <= start:  # floor's rounding: a step or two at most
        k += 1
    while k > 0 and (k - 1) * h > start:
        k -= 1
    return k


class ClosedLoop:
    """A batch of closed-loop runs of one scenario and one controller.

    ``run()`` steps them to the end and returns the Trajectory. Step by step (one stage per call),
    per control step: ``s = sense()``, ``ref = reference(s)``, ``tau = command(s, ref)`` (or a
    policy's forces), ``tau = check(s, tau)``, then ``actuate(s, tau)``; ``reset()`` starts over.
    ``velocity_given=True``: the reference follows velocities given from outside (an env's action,
    ``run_stages(..., action=)``) instead of the NSB layer's (the env's velocity mode).
    """

    def __init__(self, scenario, controller="irpd_smc", seeds=None, controller_options=None,
                 duration=None, nthread: int = 0, log_every: int | None = None, plants=None, initial_positions=None,
                 velocity_given: bool = False, record: bool = True):
        self.scenario = sc = scenario
        self.seeds = [sc.seed] if seeds is None else [int(s) for s in seeds]
        self.B = B = len(self.seeds)
        self.n, self.p, self.m = n, p, m = sc.n, sc.dim, len(sc.obstacles)
        self.duration = float(sc.duration if duration is None else duration)
        self.h = sc.control_dt
        self.steps, self.log_every = check_size(sc, B, self.duration, log_every)
        try:
            self.controller = as_controller(controller) if not isinstance(controller, str) else (
                make_scenario_controller(controller, sc.controller, sc.source, controller_options))
        except ScenarioError as err:  # a bad option that a --set gave: the message names the --set
            raise blamed(err, sc.source, sc.overrides) from None
        self.controller_name = getattr(self.controller, "name", str(controller))
        # a built-in law runs inside the compiled driver; any other controller (a plug-in's compiled law too) is
        # called from Python once per step
        self.compiled_law = isinstance(self.controller, CompiledController) and self.controller.built_in()
        self.sm = build_model(sc)
        self.draws = None if sc.randomize is None else randomize_draws(sc, self.seeds)
        self._unscaled_plants = list(plants or [sc] * B)  # the rows' plants before a randomized mass multiplier
        if self.draws is not None:  # (drawn starts are reset()'s default)
            if sc.randomize.mass is not None:
                plants = [with_mass(plant, plant.mass * scale)
                          for plant, scale in zip(self._unscaled_plants, self.draws.mass_scale)]
        self.nthread = max(1, min(nthread or 2, B))
        self.faults = FaultSchedule(sc.faults)
        models = [self.sm.model] * B if plants is None else self._plant_models(plants)
        self.row_models = models
        # each row's actuator range [lower, upper] (B, 2), N: its plant's, as MuJoCo clips (state rows' lower, upper)
        self.ctrlrange = np.array([plant.ctrlrange for plant in (plants or [sc] * B)], dtype=float).reshape(B, 2)
        self.plant = (Plant.own_models(models, B, safe=sc.contacts) if self.faults.has_gain
                      else Plant(models, B, safe=sc.contacts))
        self.initial_positions = (None if initial_positions is None
                                  else self._row_positions(initial_positions, "initial_positions"))
        self.inputs = Inputs(sc, self.sm, B, self.seeds, self.draws)
        self.window_steps = window_steps(B, n, p)
        self._all_rows = np.arange(B, dtype=np.int64)
        self._no_action = np.zeros(0)
        self.velocity_given = bool(velocity_given)
        self._record = bool(record)
        self.env = no_env(n, p, sc.contact_distances)  # an env (nsb_mujoco.envs) sets its own
        self.state = allocate_state(B, n, p, m)
        # scratch arrays of the compiled stages, one set per thread
        self.work = [(*workspace(n, p, m, sc.outer.robot_distance > 0.0), np.empty(max(len(getattr(self.controller, "table", ())), 1)))
                     for _ in range(self.nthread)]
        self._fault_table, self._fault_robots = self._fault_tables()
        self._ring_steps = self._ring_start_steps()
        self.window = None  # the state.Window in use, and the entry of the current step in it
        self.cursor = 0
        self.errors = {}  # row → MuJoCo's error message
        self.k = 0  # control steps taken by the batch (the rows' clocks agree unless rows restarted)
        self.controller.setup(B, n, p, self.h)
        self.reset(initial_positions=self.initial_positions)

    # ------------------------------------------------------------ construction

    def _plant_models(self, plants) -> list:
        """Rows on their own plants: scenarios (one per row) that differ from this one at most in PLANT_KEYS."""
        plants = list(plants)
        if len(plants) != self.B:
            raise ValueError(f"plants: expected one scenario per batch row ({self.B}), got {len(plants)}")
        base = without_plant_keys(self.scenario.raw)
        models, built = [], {}
        for b, plant in enumerate(plants):
            if without_plant_keys(plant.raw) != base:
                raise ValueError(f"plants[{b}] ({plant.source}): differs from {self.scenario.source} in more than "
                                 f"{', '.join(PLANT_KEYS)}")
            key = tuple(np.asarray(getattr(plant, name.split(".", 1)[1]), dtype=float).tobytes() for name in PLANT_KEYS)
            if key not in built:
                built[key] = build_model(plant).model
            models.append(built[key])
        return models

    def _row_positions(self, positions, what: str) -> np.ndarray:
        q0 = np.asarray(positions, dtype=float)
        if q0.shape != (self.B, self.n, self.p) or not np.isfinite(q0).all():
            raise ValueError(f"{what}: expected {self.B} × {self.n} × {self.p} finite numbers (rows × robots × axes), "
                             f"got shape {q0.shape}")
        return q0

    def _ring_tables(self, starts: np.ndarray):
        """The ring table of rows that start at ``starts`` (B', n, p): RING (K,) each ring's size and l, and per
        row each ring's order (padded with −1) and Λ_2 by ring position, (B', K, n) (Scenario.rings: with
        ring_order auto, each row's order from its own starts)."""
        rings_of = self.scenario.rings(starts)
        rings = records(RING, len(rings_of))
        order = np.full((len(starts), len(rings_of), self.n), -1, dtype=np.int64)
        gain = np.zeros((len(starts), len(rings_of), self.n))
        for k, (ring_order, ring_gain, l) in enumerate(rings_of):
            size = ring_order.shape[1]
            rings[k] = (size, l)
            order[:, k, :size], gain[:, k, :size] = ring_order, ring_gain
        return rings, order, gain

    def _row_starts(self, initial_positions, count: int) -> np.ndarray:
        """(count, n, p) the starts of rows reset to ``initial_positions`` (None: the scenario's)."""
        if initial_positions is None:
            return np.repeat(np.asarray(self.scenario.initial_positions, dtype=float)[None], count, axis=0)
        return np.asarray(initial_positions, dtype=float).reshape(count, self.n, self.p)

    def _fault_tables(self):
        n = self.n
        table = records(FAULT, len(self.faults.pieces))
        robots = np.zeros((len(self.faults.pieces), n))
        lost = 0
        for f, pc in enumerate(self.faults.pieces):
            scale, value = np.resize(np.asarray(pc.scale, float), 3), np.resize(np.asarray(pc.value, float), 3)
            ring = 0
            if pc.kind == "robot_lost":
                lost += 1
                ring = lost
            table[f] = (FAULT_KINDS.index(pc.kind), pc.start, pc.until, *scale, *value, ring)
            robots[f, pc.robots] = 1.0
        return table, robots

    def _ring_start_steps(self) -> list[int]:
        """The first control step of each ring of the ring table: 0, then each robot_lost piece's in the order
        listed."""
        return [0] + [first_step_after(pc.start, self.h) for pc in self.faults.pieces if pc.kind == "robot_lost"]

    def ring_order(self, b: int = 0) -> np.ndarray:
        """Row b's ring order at its start (with ring_order auto, sorted from the row's own starts)."""
        return self.setup.ring_order[b, 0, :self.setup.rings[0]["robots"]].copy()

    def ring_changes(self, b: int) -> list:
        """Row b's rings within the run, in time order: (first control step, ring order, l), the first its start's."""
        order, rings = self.setup.ring_order[b], self.setup.rings
        changes = [(k, order[r, :rings[r]["robots"]].tolist(), float(rings[r]["spacing"]))
                   for r, k in enumerate(self._ring_steps) if k < self.steps]
        return sorted(changes, key=lambda change: change[0])

    def _setup(self) -> tuple[Setup, Control]:
        sc = self.scenario
        loop = records(LOOP, h=self.h, timestep=sc.timestep, decimation=sc.control_decimation,
                       divergence_distance=sc.divergence_distance, velocity_bound=sc.velocity_bound,
                       position_noise=sc.position_noise_std, velocity_noise=sc.velocity_noise_std,
                       given_velocity=int(self.velocity_given), record=int(self._record), log_every=self.log_every,
                       faults=len(self.faults.pieces), gain_faults=int(self.faults.has_gain),
                       safe=int(self.plant.safe), mj_step=self.plant.mj_step, nwarning=self.plant.nwarning)
        rings, order, gain = self._rings
        if self.compiled_law:
            gains, table, memory = self.controller.params, self.controller.table, self.controller.memory
        else:
            gains, table = given_forces(self.h), np.zeros(0)
            memory = np.zeros((self.B, self.n, 0, self.p))
        return (Setup(loop, outer_params(sc.outer), np.asarray(sc.outer.radius_gain, dtype=float), order, gain, rings,
                      self._fault_table, self._fault_robots), Control(gains, table, memory))

    # ------------------------------------------------------------ state

    @property
    def rows(self) -> np.ndarray:
        return self.state.rows

    @property
    def alive(self) -> np.ndarray:
        """(B,) bool: the rows still stepped (a copy)."""
        return self.state.rows["alive"] != 0

    @property
    def row_k(self) -> np.ndarray:
        """(B,) each row's control steps since its start."""
        return self.state.rows["clock"]

    @property
    def diverged_step(self) -> np.ndarray:
        return self.state.rows["diverged_step"]

    @property
    def diverged_reason(self) -> list[str]:
        """The reason each row diverged ('' if it did not)."""
        return [self.reason(b) for b in range(self.B)]

    def reason(self, b: int) -> str:
        row = self.state.rows[b]
        code, robot = int(row["reason"]), int(row["reason_robot"])
        if code == 0:
            return ""
        if code == WARNING:
            return warning_reason(self.plant.datas[b].warning, self.p)
        if code == ERROR:
            return self.errors.get(b, "MuJoCo error")
        if code == UNSENT:
            return f"command of robot {robot} non-finite (not sent to MuJoCo)"
        if code == ACTION:
            return f"action of robot {robot} non-finite or beyond ±{ACTION_LIMIT:g} (zero sent)"
        bound = {POSITION: self.scenario.divergence_distance, VELOCITY: self.scenario.velocity_bound}.get(code, np.inf)
        what = "non-finite" if row["nonfinite"] or code == COMMAND else f"beyond {bound:g}"
        return f"{REASONS[code]} of robot {robot} {what}"

    def mujoco_warnings(self) -> np.ndarray:
        """(B, W) MuJoCo warning counters of each run since its reset, W = mjNWARNING, in
        ``mujoco.mjtWarning`` order; any non-zero entry has marked that run diverged."""
        return self.plant.warning_counts()

    def _fail(self, failed, prefix: str) -> None:
        for b, message in failed:
            row = self.state.rows[b]
            if row["alive"]:
                row["alive"], row["diverged_step"], row["reason"] = 0, row["clock"], ERROR
                self.errors[b] = f"{prefix}: {first_line(message)}"

    def reset(self, rows=None, seeds=None, initial_positions=None) -> None:
        """Batch rows ``rows`` (None: every row) back to t = 0: the keyframe (or ``initial_positions``, one
        (n, p) per row reset; in a scenario whose ``randomize:`` draws starts, the rows' drawn starts), fresh
        random streams (from ``seeds``, one per row reset; None: the rows' own), the controller's state and the
        reference. Rows given a new seed draw the scenario's ``randomize:`` section again (starts, masses,
        disturbance multiplier, obstacle shift). Every row (``rows=None``): the run starts over, its log and
        the batch's clock too. Some rows (a vector env's autoreset): the others go on, each row keeps its own
        clock from then on, and the rows' metric sums start over with their episodes."""
        if rows is None:
            self._reset_all(seeds, initial_positions)
        else:
            self._reset_rows(np.atleast_1d(np.asarray(rows, dtype=np.int64)), seeds, initial_positions)

    def _reset_all(self, seeds, initial_positions) -> None:
        B, n, p = self.B, self.n, self.p
        if seeds is not None:
            if len(seeds) != B:
                raise ValueError(f"reset: expected {B} seeds, got {len(seeds)}")
            self._redraw(range(B), seeds)
            self.seeds = [int(s) for s in seeds]
        if initial_positions is None and draws_starts(self.scenario):
            initial_positions = self.draws.initial_positions
        qpos = None if initial_positions is None else np.asarray(initial_positions, dtype=float).reshape(B, n * p)
        failed = self.plant.reset(None, qpos)
        self._rings = self._ring_tables(self._row_starts(initial_positions, B))
        self.inputs.reset(seeds=self.seeds)
        self.controller.reset()
        self.state = allocate_state(B, n, p, self.m)
        self.state.rows["alive"] = 1
        self.state.rows["lower"], self.state.rows["upper"] = self.ctrlrange.T
        self.errors = {}
        self._fail(failed, "MuJoCo error at reset")
        self.setup, self.control = self._setup()
        sc = self.scenario
        self.metric = metric_params(sc.outer.R, sc.outer.d, self.h, self.duration, self.steps,
                                    sc.success, sc.robot_radius, sc.outer.max_reference_speed)
        self.record = self._allocate_record() if self._record else empty_record(n, p, self.m, self.metric)
        self.window, self.cursor, self.k = None, 0, 0
        self._bind()

    def _allocate_record(self) -> Record:
        B, n, p, m = self.B, self.n, self.p, self.m
        L = -(-self.steps // self.log_every)
        log = np.empty((B, L, n, p), dtype=LOG)
        log.view(np.float64).fill(np.nan)  # every field a float64: one fill (NaN: not reached)
        log = as_records(log)
        sums, robot_sums = start_sums(B, n)
        recent = np.zeros((B, settling_steps(self.h), n, RECENT))
        return Record(self.metric, sums, robot_sums, recent, log, np.full((B, L, p), np.nan),
                      np.full((B, L, m, p), np.nan))

    def _reset_rows(self, ids, seeds, initial_positions) -> None:
        """reset() of batch rows ids while the others go on."""
        if seeds is None:
            seeds = [self.seeds[b] for b in ids]
        elif len(seeds) != len(ids):
            raise ValueError(f"reset: expected {len(ids)} seeds (one per row reset), got {len(seeds)}")
        if self.faults.has_lost:
            raise ValueError(f"{self.scenario.source}: a scenario with robot_lost faults changes the ring of every "
                             "batch row at once: it cannot restart single batch rows")
        if not resets_single_rows(self.controller):
            raise TypeError(f"controller {self.controller_name!r} has no reset_rows(ids) (the controller protocol of "
                            "earlier releases): it cannot restart single batch rows")
        self._redraw(ids, seeds)
        if initial_positions is None and draws_starts(self.scenario):
            initial_positions = self.draws.initial_positions[ids]
        qpos = None if initial_positions is None else np.asarray(initial_positions, dtype=float).reshape(len(ids), -1)
        failed = self.plant.reset(ids, qpos)
        _, order, gain = self._ring_tables(self._row_starts(initial_positions, len(ids)))
        self.setup.ring_order[ids], self.setup.ring_gain[ids] = order, gain  # in place: the bundles hold them
        self.inputs.take(self.cursor)  # the window's steps so far are used; it is made again from the new clocks
        self.window, self.cursor = None, 0
        for b, s in zip(ids, seeds):
            self.seeds[b] = int(s)
        self.inputs.reset(ids, seeds=seeds)
        self.controller.reset(ids)
        fresh = allocate_state(len(ids), self.n, self.p, self.m)
        for part, new in zip(self.state, fresh):
            part[ids] = new
        self.state.rows["alive"][ids] = 1
        self.state.rows["lower"][ids], self.state.rows["upper"][ids] = self.ctrlrange[ids].T
        if self._record:  # the rows' metric sums start over with their episodes
            sums, robot_sums = start_sums(len(ids), self.n)
            self.record.sums[ids], self.record.robot_sums[ids], self.record.recent[ids] = sums, robot_sums, 0.0
        for b in ids:
            self.errors.pop(int(b), None)
        self._fail(failed, "MuJoCo error at reset")

    def _redraw(self, ids, seeds) -> None:
        """Rows ids whose seed changes to ``seeds`` draw the scenario's randomize section again: their starts,
        disturbance multiplier and obstacle shift (arrays the inputs read), and their masses (a model of their own)."""
        if self.draws is None:
            return
        changed = [(int(b), int(s)) for b, s in zip(ids, seeds) if self.seeds[int(b)] != int(s)]
        if not changed:
            return
        rows = np.array([b for b, _ in changed])
        new = randomize_draws(self.scenario, [s for _, s in changed])
        for old, drawn in zip(self.draws, new):
            old[rows] = drawn
        if self.scenario.randomize.mass is not None:
            plants = [with_mass(self._unscaled_plants[b], self._unscaled_plants[b].mass * scale)
                      for b, scale in zip(rows, new.mass_scale)]
            models = [build_model(plant).model for plant in plants]
            for b, model in zip(rows, models):
                self.row_models[b] = model
            self.plant.replace(rows, models)

    def starts(self, seeds) -> np.ndarray:
        """(len(seeds), n, p) the initial positions rows with these seeds start from when none are given: the
        scenario's, or in a scenario whose randomize section draws starts, each seed's draw."""
        sc = self.scenario
        if draws_starts(sc):
            return randomize_draws(sc, list(seeds)).initial_positions
        return np.repeat(np.asarray(sc.initial_positions, dtype=float)[None], len(seeds), axis=0)

    # ------------------------------------------------------------ stages

    def _bind(self) -> None:
        """The bundles of the loop's arrays (one per thread: each its own workspace), made again whenever one of
        the arrays is replaced (a reset, a new window of inputs, a run's log, the env's info block)."""
        if self.window is None:
            self._bundles = None
            return
        self._bundles = [bundle(stages.LOOP_BUNDLE, stages.LOOP_SPEC, bundle_arrays(
            {"setup": self.setup, "control": self.control, "state": self.state,
             "window": self.window, "plant": self.plant.rows, "record": self.record, "work": work[:-1],
             "scratch": work[-1], "env": self.env})) for work in self.work]

    def attach_env(self, env) -> None:
        """The env's arrays (state.Env) for the env stage (nsb_mujoco.envs)."""
        self.env = env
        self._bind()

    def _ensure_window(self, steps: int = 1) -> None:
        """A window that holds the current step and the next ``steps − 1``: window_steps of them (the first
        after a reset at most FIRST_WINDOW, unless ``steps`` asks for more: a reset stays cheap), or as many as
        the run has left (the least advanced row's; at least 16), if that is fewer."""
        if self.window is not None and self.cursor + steps <= len(self.window.target):
            return
        size = self.window_steps
        if self.window is not None:
            self.inputs.take(self.cursor)
        else:
            size = min(size, FIRST_WINDOW)
        clocks = self.state.rows["clock"]
        left = max(self.steps - int(clocks.min()), 16)
        self.window = self.inputs.window(clocks, max(min(size, left), steps))
        self.cursor = 0
        self._bind()

    def run_stages(self, begin: int, count: int, rows=None, info_at: int = -1, action=None) -> None:
        """``count`` stages from stage ``begin`` (stages.SENSE …) of the current step for ``rows`` (default
        all), in one compiled call, after an env's ``action`` (B·n·p,) and then (``info_at`` ≥ 0) the env's
        stage into that row of its info block; the window's cursor moves past the steps completed."""
        ids = self._all_rows if rows is None else np.ascontiguousarray(rows, dtype=np.int64)
        ahead = (begin + count - 1) // stages.STAGES
        if self.window is None or self.cursor + ahead >= len(self.window.target):
            self._ensure_window(ahead + 1)
        if action is not None:
            action = action_vector(action)
        driver(*self.driver_arguments(ids, begin, count, info_at, action))
        done = (begin + count) // stages.STAGES
        self.cursor += done
        self.k += done

    def driver_arguments(self, rows, begin: int, count: int, info_at: int = -1, action=None, bundle: int = 0) -> tuple:
        """stages.advance's arguments for ``count`` stages from ``begin`` of the window's current entry for
        ``rows`` (int64), then (``info_at`` ≥ 0) the env's stage into that row of its info block, after an env's
        ``action`` (float64 (B·n·p,), or None: none); ``bundle`` the thread's."""
        return (rows, self.cursor, begin, count, info_at, self._bundles[bundle],
                self._no_action if action is None else action)

    def step_arguments(self) -> tuple:
        """driver_arguments for one whole step of every row from the current one (what a run calls first)."""
        self._ensure_window()
        return self.driver_arguments(self._all_rows, stages.SENSE, stages.STAGES)

    def _input(self, s=None) -> ControlInput:
        axes = self.state.axes
        target = self.window.target[self.cursor]
        return ControlInput(step_time(self.state.rows["clock"] * self.h), axes["q_meas"].copy(), axes["qdot_meas"].copy(),
                            axes["q_d"].copy(), axes["qdot_d"].copy(), axes["qddot_d"].copy(),
                            target["position"].copy(), target["velocity"].copy(), self.ctrlrange.copy())

    def sense(self) -> Sensed:
        """Stage 1 at every row's t_k: the true and the measured state (draws the measurement noise)."""
        self.run_stages(stages.SENSE, 1)
        axes, w, c = self.state.axes, self.window, self.cursor
        return Sensed(self.k, self.state.rows["clock"] * self.h, axes["q"].copy(), axes["qdot"].copy(),
                      axes["q_meas"].copy(), axes["qdot_meas"].copy(), w.target["position"][c].copy(),
                      w.target["velocity"][c].copy(), w.obstacles[c].copy())

    def reference(self, s: Sensed = None) -> Reference:
        """Stages 2 and 3: the NSB outer layer at this step, and the step's reference (advances q_d)."""
        self.run_stages(stages.OUTER, 2)
        return self.current_reference()

    def current_reference(self) -> Reference:
        axes, robots = self.state.axes, self.state.robots
        return Reference(axes["q_d"].copy(), axes["qdot_d"].copy(), axes["qddot_d"].copy(),
                         TaskErrors(self.state.obstacle_errors.copy(), robots["ring_task"].copy(),
                                    robots["radius_task"].copy()))

    def command(self, s: Sensed = None, ref: Reference = None) -> np.ndarray:
        """Stage 4: the inner controller's commanded forces (B, n, p) (advances its state); zero for a lost robot."""
        if self.compiled_law:
            self.run_stages(stages.COMMAND_STAGE, 1)
        else:
            self.python_command()
        return self.state.axes["tau"].copy()

    def python_command(self) -> None:
        """Stage 4 for a controller in Python: its forces (zero for a lost robot) into the state, taken exactly
        as returned (command_array: a wrong shape or type raises, the run's error)."""
        tau = command_array(self.controller(read_only(self._input())), self.B, self.n, self.p, self.controller_name)
        self.state.axes["tau"] = np.where(self.state.robots["lost"][..., None] != 0, 0.0, tau)

    def check(self, s: Sensed = None, tau=None) -> np.ndarray:
        """Stage 5: mark runs whose state or command is non-finite or out of bounds; returns τ with theirs zeroed."""
        if tau is not None:
            self.state.axes["tau"] = tau
        self.run_stages(stages.CHECK, 1)
        return self.state.axes["tau"].copy()

    def actuate(self, s: Sensed = None, tau=None) -> tuple[np.ndarray, np.ndarray]:
        """Stages 6 and 7: τ for one control period of the live runs, the step recorded; returns (τ applied,
        τ^d at t_k), (B, n, p)."""
        if tau is not None:
            self.state.axes["tau"] = tau
        if self.plant.safe:
            self._actuate_safely()
            self.run_stages(stages.RECORD, 1)
        else:
            self.run_stages(stages.ACTUATE, 2)
        axes = self.state.axes
        return axes["tau_applied"].copy(), axes["disturbance"].copy()

    def _actuate_safely(self) -> None:
        """Stage 6 with the physics through the bindings (a model that may raise a MuJoCo error)."""
        self._ensure_window(1)
        ids, bundle_ = self._all_rows, self._bundles[0]
        for j in range(self.scenario.control_decimation):
            stages.safe_substep(ids, self.cursor, j, bundle_)
            live = np.flatnonzero(self.state.rows["alive"])
            self._fail(self.plant.step_safely(live), "MuJoCo error")
        stages.safe_outputs(ids, self.cursor, bundle_)

    # ------------------------------------------------------------ a whole run

    def run(self, progress=None, compiled: bool | None = None) -> Trajectory:
        """Step every run to the end; metrics are summed at every step, the log kept every ``log_every``.

        ``compiled``: None runs whole chunks of steps per call where it can (a built-in controller, a model
        that cannot raise), else stage by stage; True requires it (ValueError saying why it cannot); False
        runs one stage per call. All give the same numbers.
        """
        why_not = self.chunks_unsupported() if compiled is not False else "not asked for"
        if compiled and why_not:
            raise ValueError(f"the compiled loop cannot run this: {why_not}")
        self.reset(initial_positions=self.initial_positions)
        start = time.perf_counter()
        if why_not is None:
            self._run_chunks(progress)
        elif not self.compiled_law and not self.plant.safe and compiled is not False:
            self._run_steps(self._python_controller_step, progress)
        else:
            self._run_steps(self._one_stage_per_call, progress)
        wall = time.perf_counter() - start
        return self._trajectory(wall, compiled=why_not is None)

    def chunks_unsupported(self) -> str | None:
        """Why run() cannot step whole chunks in one call, or None."""
        if not self.compiled_law:
            return f"controller {self.controller_name!r} is Python code"
        if self.plant.safe:
            return "the scenario has contacts (MuJoCo may raise an error mid-run)"
        for name in ("control", "passive", "act_dyn", "act_gain", "act_bias", "sensor", "time"):
            if getattr(mujoco, f"get_mjcb_{name}", lambda: None)() is not None:
                return f"a MuJoCo callback (mjcb_{name}) is installed"
        return None

    def _run_chunks(self, progress) -> None:
        T, B = self.steps, self.B
        threads = min(self.nthread, B)
        pool = ThreadPoolExecutor(threads) if threads > 1 else None
        try:
            while self.k < T and self.state.rows["alive"].any():
                C = min(self.window_steps, T - self.k)
                self._ensure_window(C)
                rows = np.flatnonzero(self.state.rows["alive"]).astype(np.int64)
                if pool is None or len(rows) < 2:
                    driver(*self.driver_arguments(rows, stages.SENSE, C * stages.STAGES))
                else:
                    self._share(pool, threads, rows, C)
                self.cursor += C
                self.k += C
                if progress is not None:
                    progress(self.k, T)
        finally:
            if pool is not None:
                pool.shutdown()
        self._stop_where_the_rows_stopped()

    def _share(self, pool, threads: int, rows, steps: int) -> None:
        """One chunk of ``steps`` control steps of ``rows`` on the pool's threads: the rows in up to
        PARTS_PER_THREAD parts per thread, each part run by the first thread free, with whichever of the
        per-thread scratch sets (bundles) is free. A thread slowed by the machine then takes fewer parts instead
        of holding the others at the chunk's end; the rows are independent, so the numbers are the same."""
        free = queue.SimpleQueue()
        for t in range(threads):
            free.put(t)

        def run(part):
            t = free.get()  # never waits: at most `threads` parts run at once
            try:
                driver(*self.driver_arguments(part, stages.SENSE, steps * stages.STAGES, bundle=t))
            finally:
                free.put(t)
        jobs = [pool.submit(run, part) for part in np.array_split(rows, min(threads * PARTS_PER_THREAD, len(rows)))]
        for job in jobs:
            job.result()

    def _python_controller_step(self) -> None:
        """One control step around a controller in Python: stages 1-3, its command, stages 4-7."""
        self.run_stages(stages.SENSE, 3)
        self.python_command()
        self.run_stages(stages.COMMAND_STAGE, 4)

    def _one_stage_per_call(self) -> None:
        """One control step through the stepping API."""
        self.sense()
        self.reference()
        self.command()
        self.check()
        self.actuate()

    def _run_steps(self, step, progress) -> None:
        """run()'s loop of ``step()`` calls, one control step each, while a row runs."""
        T = self.steps
        for k in range(T):
            if not self.state.rows["alive"].any():
                break
            step()
            if progress is not None and (k % 1000 == 0 or k == T - 1):
                progress(k + 1, T)
        self._stop_where_the_rows_stopped()

    def _stop_where_the_rows_stopped(self) -> None:
        """When every row stopped early, the batch's step count is the last step any row took."""
        if not self.state.rows["alive"].any() and (self.diverged_step >= 0).any():
            self.k = int(self.state.rows["clock"].max())

    def _trajectory(self, wall: float, compiled: bool) -> Trajectory:
        rec, K = self.record, self.log_every
        L = rec.log.shape[1]
        arrays = {"t": np.arange(L) * (K * self.h)}
        for key in PER_RUN_KEYS:
            arrays[key] = rec.log[key]
        arrays["target"] = rec.target[0]
        arrays["obstacles"] = rec.obstacles if self.inputs.obstacle_shift is not None else rec.obstacles[0]
        diverged = self.diverged_step.copy()
        sc = self.scenario
        return Trajectory(arrays=arrays, diverged_step=diverged, diverged_reason=self.diverged_reason,
                          wall_time_s=wall, steps=self.steps,
                          metrics=metric_values(rec.sums, rec.robot_sums, diverged >= 0, rec.metric, self.h, self.m,
                                               self.disabled_from),
                          log_every=K,
                          meta={"scenario": sc.name, "controller": self.controller_name, "seeds": list(self.seeds),
                                "dt": self.h, "duration": self.duration, "faults": self.faults.events(),
                                "ring_changes": [self.ring_changes(b) for b in range(self.B)], "compiled": compiled,
                                "draws": self.draw_columns()})

    @property
    def keeps_metrics(self) -> bool:
        """Whether the loop sums the metrics as it steps (made with record=True)."""
        return self._record

    def metrics(self) -> list[dict]:
        """Each row's metrics and verdict from its sums so far (the benchmark's, complete once the row has run to
        its end or diverged); a loop made with ``record=True`` only."""
        if not self._record:
            raise ValueError("metrics(): this loop keeps no metric sums (made with record=False)")
        rec = self.record
        return metric_values(rec.sums, rec.robot_sums, self.diverged_step >= 0, rec.metric, self.h, self.m,
                             self.disabled_from)

    @property
    def disabled_from(self) -> np.ndarray:
        """(n,) the time (s) of the first control step at which each robot is disabled by the faults (lost, or an
        actuator axis dead: schedules.faults.disabled_starts), NaN if never."""
        starts = disabled_starts(self.faults.pieces, self.n, self.p)
        return np.array([np.nan if np.isnan(s) else first_step_after(s, self.h) * self.h for s in starts])

    def draw_columns(self) -> list[dict]:
        """Per row, what it drew from the scenario's randomize section (results.csv's draw_* columns)."""
        if self.draws is None:
            return [{} for _ in range(self.B)]
        obstacles0 = self.scenario.obstacle_positions(0.0) if self.m else np.zeros((0, self.p))
        return [draw_columns(self.scenario.randomize, self.draws, b, obstacles0) for b in range(self.B)]


def first_line(text: str) -> str:
    return text.strip().splitlines()[0] if text.strip() else "(no message)"


def warning_reason(warning, p: int) -> str:
    """'MuJoCo warning mjWARN_BADQACC: <MuJoCo's text> (robot i)' for the first warning raised (MjData.warning)."""
    w = int(np.flatnonzero(warning.number)[0])
    kind, info = mujoco.mjtWarning(w), int(warning.lastinfo[w])
    text = mujoco.mju_warningText(kind, info).rstrip(". ")
    robot = f" (robot {info // p})" if kind.name in ("mjWARN_BADQPOS", "mjWARN_BADQVEL", "mjWARN_BADQACC",
                                                     "mjWARN_BADCTRL") else ""
    effect = {"mjWARN_BADCTRL": "MuJoCo zeroed every control of the run",
              "mjWARN_INERTIA": "MuJoCo found a bad inertia"}.get(kind.name, "MuJoCo reset the simulation")
    if kind.name in ("mjWARN_CONTACTFULL", "mjWARN_CNSTRFULL"):
        effect = "MuJoCo ran out of arena memory"
    return f"MuJoCo warning {kind.name}: {text}{robot}; {effect}"


def randomize_draws(sc, seeds):
    """The randomize draws (schedules.randomize.Draws) of a scenario's rows with these seeds."""
    place = sc.randomize.obstacle
    at = 0.0 if place is None else place.at
    obstacles0 = sc.obstacle_positions(0.0) if sc.obstacles else np.zeros((0, sc.dim))
    return draw(sc.randomize, seeds, sc.initial_positions, sc.target.position(np.array(0.0)),
                sc.target.position(np.array(at)), sc.outer.R, obstacles0)


def draws_starts(sc) -> bool:
    """Whether a scenario's randomize section draws the initial positions (jitter or annulus)."""
    return sc.randomize is not None and bool(sc.randomize.jitter or sc.randomize.annulus is not None)


def with_mass(scenario, mass):
    """The scenario with robots.mass set to ``mass`` (n,): a plant of its own (ClosedLoop's plants; a drawn
    multiplier's range is checked at load against MuJoCo's smallest mass, scenario._randomize)."""
    return dataclasses.replace(scenario, mass=np.array(mass, dtype=float))


def warm_up() -> None:
    """Have this process hold the compiled loop: the driver (loaded from the disk cache, or compiled: once per
    installation) and the built-in laws' batch function, by two control steps of one short run. Call it before
    forking workers: they inherit the compiled code instead of each loading or compiling it."""
    from ..scenario import load_scenario

    sc = load_scenario("paper_case1_2d")
    ClosedLoop(sc, "irpd_smc", duration=2 * sc.control_dt).run()
    controller = make_scenario_controller("irpd_smc", {}, sc.source)
    controller.setup(1, sc.n, sc.dim, sc.control_dt)
    zeros = np.zeros((1, sc.n, sc.dim))
    controller(ControlInput(0.0, zeros, zeros, zeros, zeros, zeros))


def simulate(scenario, controller="irpd_smc", seeds=None, duration=None, progress=None, **kw) -> Trajectory:
    """Run a scenario closed-loop; B = len(seeds) runs in one batch (default: the scenario's seed).

    ``plants`` (one scenario per row, differing at most in PLANT_KEYS: robot masses, damping, ctrlrange) and
    ``initial_positions`` (B, n, p) give the rows their own physics and starts."""
    return ClosedLoop(scenario, controller, seeds=seeds, duration=duration, **kw).run(progress)
