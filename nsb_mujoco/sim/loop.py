"""The closed loop: MuJoCo plant + NSB outer layer + inner controller, for a batch of runs.

B runs of one scenario and one controller (different seeds, or each on its own plant) step
together; every per-step quantity is a ``(B, n, p)`` array. :class:`ClosedLoop` is the face of three
parts, each the one owner of its own:

* :class:`~nsb_mujoco.sim.setup.LoopSetup` (``loop.fixed``): what is made once from the scenario:
  sizes and clock, the controller, the model and the rows' plants, the fault and ring tables;
* :class:`~nsb_mujoco.sim.batch.BatchRows` (``loop.batch``): the rows' state (seeds and draws,
  physics, the state arrays, the metric sums and log) and the one ``reset(rows=None, ...)``;
* :class:`~nsb_mujoco.sim.drive.StageDriver` (``loop.drive``): the window of inputs, the bundles,
  and the calls of the stages (:mod:`nsb_mujoco.sim.stages`) through their compiled entry point:

  - ``run()`` with a built-in controller: a chunk of control steps of every row per call (the rows
    shared among threads in parts);
  - with a controller in Python: per step, the stages up to the reference in one call, the
    controller, then the rest in a second call;
  - ``run(compiled=False)`` and the stepping API (``sense``, ``reference``, ``command``, ``check``,
    ``actuate``): one stage per call;
  - a scenario with contacts (MuJoCo may raise an error mid-run): the physics through the Python
    bindings, which catch it, one row at a time.

A run whose command or state becomes non-finite, or leaves the scenario's bounds, or in which
MuJoCo warned or raised an error, is marked diverged at that step and no longer stepped; its log
stops there. A non-finite command is never handed to MuJoCo.
"""

from __future__ import annotations

import time
from operator import attrgetter
from typing import NamedTuple

import numpy as np

from ..core.controllers import ControlInput, make_scenario_controller
from ..core.controllers.base import as_controller, read_only, step_time
from ..core.outer import TaskErrors
from ..errors import ScenarioError
from ..scenario import blamed
from . import stages
from .batch import BatchRows
from .drive import FLOAT64, StageDriver, action_vector  # noqa: F401  (FLOAT64, action_vector: the envs' import)
from .setup import LoopSetup
from .trajectory import PER_RUN_KEYS, Trajectory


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


class Reference(NamedTuple):
    """The outer layer's reference at a step (copies)."""

    q_d: np.ndarray  # (B, n, p)
    qdot_d: np.ndarray
    qddot_d: np.ndarray
    errors: TaskErrors  # each with the batch axis: obstacle (B, n, m), ring (B, n), radius (B, n)


class ClosedLoop:
    """A batch of closed-loop runs of one scenario and one controller.

    ``run()`` steps them to the end and returns the Trajectory. Step by step (one stage per call),
    per control step: ``s = sense()``, ``ref = reference(s)``, ``tau = command(s, ref)`` (or a
    policy's forces), ``tau = check(s, tau)``, then ``actuate(s, tau)``; ``reset()`` starts over.
    ``velocity_given=True``: the reference follows velocities given from outside (an env's action,
    ``run_stages(..., action=)``) instead of the NSB layer's (the env's velocity mode). What it is made
    of is ``fixed``, ``batch`` and ``drive`` (see the module); their attributes that callers read are
    read through under their names (READ_THROUGH: ``loop.h``, ``loop.state``, ``loop.window``, …).
    """

    def __init__(self, scenario, controller="irpd_smc", seeds=None, controller_options=None,
                 duration=None, nthread: int = 0, log_every: int | None = None, plants=None, initial_positions=None,
                 velocity_given: bool = False, record: bool = True):
        seeds = [scenario.seed] if seeds is None else [int(s) for s in seeds]
        try:  # here, not in a function: a DeprecationWarning of as_controller's names the caller of ClosedLoop
            made = as_controller(controller) if not isinstance(controller, str) else (
                make_scenario_controller(controller, scenario.controller, scenario.source, controller_options))
        except ScenarioError as err:  # a bad option that a --set gave: the message names the --set
            raise blamed(err, scenario.source, scenario.overrides) from None
        self.fixed = fixed = LoopSetup(scenario, made, getattr(made, "name", str(controller)), len(seeds), duration,
                                       nthread, log_every, plants, initial_positions, velocity_given, record)
        self.batch = BatchRows(fixed, seeds)
        self.drive = StageDriver(fixed, self.batch)
        # the driver's, called without a step between (an env step calls it once or twice)
        self.run_stages, self.attach_env = self.drive.run_stages, self.drive.attach_env
        self.driver_arguments, self.step_arguments = self.drive.arguments, self.drive.step_arguments

    # ------------------------------------------------------------ what the rows say (the parts' attributes that
    # callers read, scenario … window, are read through: READ_THROUGH, below the class)

    @property
    def rows(self) -> np.ndarray:
        return self.batch.state.rows

    @property
    def alive(self) -> np.ndarray:
        """(B,) bool: the rows still stepped (a copy)."""
        return self.batch.state.rows["alive"] != 0

    @property
    def row_k(self) -> np.ndarray:
        """(B,) each row's control steps since its start."""
        return self.batch.state.rows["clock"]

    @property
    def diverged_step(self) -> np.ndarray:
        return self.batch.state.rows["diverged_step"]

    @property
    def diverged_reason(self) -> list[str]:
        """The reason each row diverged ('' if it did not)."""
        return [self.batch.reason(b) for b in range(self.B)]

    def reason(self, b: int) -> str:
        """Why row b diverged, in words ('' if it did not)."""
        return self.batch.reason(b)

    def mujoco_warnings(self) -> np.ndarray:
        """(B, W) MuJoCo warning counters of each run since its reset, W = mjNWARNING, in
        ``mujoco.mjtWarning`` order; any non-zero entry has marked that run diverged."""
        return self.batch.plant.warning_counts()

    def ring_order(self, b: int = 0) -> np.ndarray:
        """Row b's ring order at its start (with ring_order auto, sorted from the row's own starts)."""
        return self.batch.ring_order(b)

    def ring_changes(self, b: int) -> list:
        """Row b's rings within the run, in time order: (first control step, ring order, l), the first its start's."""
        return self.batch.ring_changes(b)

    def starts(self, seeds) -> np.ndarray:
        """(len(seeds), n, p) the initial positions rows with these seeds start from when none are given: the
        scenario's, or in a scenario whose randomize section draws starts, each seed's draw."""
        return self.fixed.starts(seeds)

    def draw_columns(self) -> list[dict]:
        """Per row, what it drew from the scenario's randomize section (results.csv's draw_* columns)."""
        return self.batch.draw_columns()

    def reset(self, rows=None, seeds=None, initial_positions=None) -> None:
        """Batch rows ``rows`` (None: every row) back to t = 0: the keyframe (or ``initial_positions``, one
        (n, p) per row reset; in a scenario whose ``randomize:`` draws starts, the rows' drawn starts), fresh
        random streams (from ``seeds``, one per row reset; None: the rows' own), the controller's state and the
        reference. Rows given a new seed draw the scenario's ``randomize:`` section again (starts, masses,
        disturbance multiplier, obstacle shift). Every row (``rows=None``): the run starts over, its log and
        the batch's clock too. Some rows (a vector env's autoreset): the others go on, each row keeps its own
        clock from then on, and the rows' metric sums start over with their episodes."""
        ids = None if rows is None else np.atleast_1d(np.asarray(rows, dtype=np.int64))
        self.batch.reset(ids, seeds, initial_positions)
        self.drive.restart(ids, self.batch.seeds)

    # ------------------------------------------------------------ stages, one per call

    def _input(self) -> ControlInput:
        axes = self.batch.state.axes
        target = self.drive.window.target[self.drive.cursor]
        return ControlInput(step_time(self.batch.state.rows["clock"] * self.h), axes["q_meas"].copy(),
                            axes["qdot_meas"].copy(), axes["q_d"].copy(), axes["qdot_d"].copy(),
                            axes["qddot_d"].copy(), target["position"].copy(), target["velocity"].copy(),
                            self.ctrlrange.copy())

    def sense(self) -> Sensed:
        """Stage 1 at every row's t_k: the true and the measured state (draws the measurement noise)."""
        self.run_stages(stages.SENSE, 1)
        state, w, c = self.batch.state, self.drive.window, self.drive.cursor
        axes = state.axes
        return Sensed(self.k, state.rows["clock"] * self.h, axes["q"].copy(), axes["qdot"].copy(),
                      axes["q_meas"].copy(), axes["qdot_meas"].copy(), w.target["position"][c].copy(),
                      w.target["velocity"][c].copy(), w.obstacles[c].copy())

    def reference(self, s: Sensed = None) -> Reference:
        """Stages 2 and 3: the NSB outer layer at this step, and the step's reference (advances q_d)."""
        self.run_stages(stages.OUTER, 2)
        return self.current_reference()

    def current_reference(self) -> Reference:
        state = self.batch.state
        axes, robots = state.axes, state.robots
        return Reference(axes["q_d"].copy(), axes["qdot_d"].copy(), axes["qddot_d"].copy(),
                         TaskErrors(state.obstacle_errors.copy(), robots["ring_task"].copy(),
                                    robots["radius_task"].copy()))

    def command(self, s: Sensed = None, ref: Reference = None) -> np.ndarray:
        """Stage 4: the inner controller's commanded forces (B, n, p) (advances its state); zero for a lost robot."""
        if self.compiled_law:
            self.run_stages(stages.COMMAND_STAGE, 1)
        else:
            self.python_command()
        return self.batch.state.axes["tau"].copy()

    def python_command(self) -> None:
        """Stage 4 for a controller in Python: its forces (zero for a lost robot) into the state, taken exactly
        as returned (command_array: a wrong shape or type raises, the run's error)."""
        tau = command_array(self.controller(read_only(self._input())), self.B, self.n, self.p, self.controller_name)
        state = self.batch.state
        state.axes["tau"] = np.where(state.robots["lost"][..., None] != 0, 0.0, tau)

    def check(self, s: Sensed = None, tau=None) -> np.ndarray:
        """Stage 5: mark runs whose state or command is non-finite or out of bounds; returns τ with theirs zeroed."""
        axes = self.batch.state.axes
        if tau is not None:
            axes["tau"] = tau
        self.run_stages(stages.CHECK, 1)
        return axes["tau"].copy()

    def actuate(self, s: Sensed = None, tau=None) -> tuple[np.ndarray, np.ndarray]:
        """Stages 6 and 7: τ for one control period of the live runs, the step recorded; returns (τ applied,
        τ^d at t_k), (B, n, p)."""
        axes = self.batch.state.axes
        if tau is not None:
            axes["tau"] = tau
        if self.batch.plant.safe:
            self.drive.actuate_safely()
            self.run_stages(stages.RECORD, 1)
        else:
            self.run_stages(stages.ACTUATE, 2)
        return axes["tau_applied"].copy(), axes["disturbance"].copy()

    # ------------------------------------------------------------ a whole run

    def run(self, progress=None, compiled: bool | None = None) -> Trajectory:
        """Step every run to the end; metrics are summed at every step, the log kept every ``log_every``.

        ``compiled``: None runs whole chunks of steps per call where it can (a built-in controller, a model
        that cannot raise), else stage by stage; True requires it (ValueError saying why it cannot); False
        runs one stage per call. All give the same numbers.
        """
        if not self.keeps_metrics:
            raise ValueError("run(): this loop keeps no log and no metric sums (made with record=False); step it "
                             "with run_stages or the stepping API")
        why_not = self.chunks_unsupported() if compiled is not False else "not asked for"
        if compiled and why_not:
            raise ValueError(f"the compiled loop cannot run this: {why_not}")
        self.reset(initial_positions=self.initial_positions)
        start = time.perf_counter()
        if why_not is None:
            self.drive.run_chunks(progress)
        elif not self.compiled_law and not self.batch.plant.safe and compiled is not False:
            self._run_steps(self._python_controller_step, progress)
        else:
            self._run_steps(self._one_stage_per_call, progress)
        wall = time.perf_counter() - start
        return self.trajectory(wall, compiled=why_not is None)

    def chunks_unsupported(self) -> str | None:
        """Why run() cannot step whole chunks in one call, or None."""
        return self.drive.chunks_unsupported()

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
        T, alive = self.steps, self.batch.state.rows["alive"]
        for k in range(T):
            if not alive.any():
                break
            step()
            if progress is not None and (k % 1000 == 0 or k == T - 1):
                progress(k + 1, T)
        self.drive.stop_where_the_rows_stopped()

    def trajectory(self, wall_time_s: float, compiled: bool = False, controller: str | None = None) -> Trajectory:
        """The rows' Trajectory so far, as run() returns it: the log, each row's metrics from its sums, the meta
        (``controller``: the name it gives, default the loop's controller's; ``compiled``: whether whole chunks
        ran per call); ``wall_time_s`` the seconds the steps took. A loop made with ``record=True`` only."""
        if not self.keeps_metrics:
            raise ValueError("trajectory(): this loop keeps no log and no metric sums (made with record=False)")
        rec, K, sc = self.batch.record, self.log_every, self.scenario
        L = rec.log.shape[1]
        arrays = {"t": np.arange(L) * (K * self.h)}
        for key in PER_RUN_KEYS:
            arrays[key] = rec.log[key]
        arrays["target"] = rec.target[0]
        obstacles_per_row = sc.randomize is not None and sc.randomize.obstacle is not None  # each row's own shift
        arrays["obstacles"] = rec.obstacles if obstacles_per_row else rec.obstacles[0]
        return Trajectory(arrays=arrays, diverged_step=self.diverged_step.copy(), diverged_reason=self.diverged_reason,
                          wall_time_s=wall_time_s, steps=self.steps, metrics=self.batch.metric_values(), log_every=K,
                          meta={"scenario": sc.name, "controller": controller or self.controller_name,
                                "seeds": list(self.seeds),
                                "dt": self.h, "duration": self.duration, "faults": self.faults.events(),
                                "ring_changes": [self.ring_changes(b) for b in range(self.B)], "compiled": compiled,
                                "draws": self.draw_columns()})

    def metrics(self) -> list[dict]:
        """Each row's metrics and verdict from its sums so far (the benchmark's, complete once the row has run to
        its end or diverged); a loop made with ``record=True`` only."""
        if not self.keeps_metrics:
            raise ValueError("metrics(): this loop keeps no metric sums (made with record=False)")
        return self.batch.metric_values()


# what ClosedLoop reads through from its parts (each the owner of its own), under the names callers know
READ_THROUGH = {
    "fixed": ("scenario", "controller", "controller_name", "B", "n", "p", "m", "duration", "h", "steps", "log_every",
              "compiled_law", "sm", "faults", "nthread", "ctrlrange", "initial_positions", "velocity_given",
              "keeps_metrics", "metric", "disabled_from"),
    "batch": ("seeds", "draws", "plant", "row_models", "state", "setup", "control", "record", "errors"),
    "drive": ("inputs", "window", "cursor", "k", "env", "work", "window_steps"),
}
for _part, _names in READ_THROUGH.items():
    for _name in _names:
        setattr(ClosedLoop, _name, property(attrgetter(f"{_part}.{_name}"), doc=f"loop.{_part}.{_name} (read only)"))
del _part, _names, _name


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
