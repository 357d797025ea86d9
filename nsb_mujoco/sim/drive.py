"""The driver: the stages of a batch run through their one compiled entry point, in chunks and on threads.

:func:`driver` calls ``stages.advance`` through its compiled entry point. :class:`StageDriver` owns
what those calls need besides the rows' state: the inputs of the coming steps (``window.Inputs``: the
rows' random streams, and the ``state.Window`` made from them) with the cursor of the current step in
it, the batch's step count, the per-thread scratch arrays, the env's arrays (``state.Env``), and the
bundles that hand all of them, with the rows' parts (:class:`nsb_mujoco.sim.batch.BatchRows`), to
compiled code. It runs some stages of the current step (``run_stages``), whole chunks of steps of
every row shared among threads (``run_chunks``), and the physics through the Python bindings where
MuJoCo may raise an error (``actuate_safely``).
"""

from __future__ import annotations

import queue
import threading
from concurrent.futures import ThreadPoolExecutor

import mujoco
import numba
import numpy as np

from ..core.jit import DISABLED, bundle
from ..core.outer import workspace
from . import stages
from .batch import BatchRows
from .compiles import announced
from .setup import LoopSetup
from .state import bundle_arrays, no_env
from .trajectory import window_steps
from .window import Inputs

FLOAT64 = np.dtype(np.float64)
FIRST_WINDOW = 1024  # steps of inputs at most in the first window after a reset that asks for fewer (an env's)
# ... and after a reset of some rows (a vector env's autoreset), which makes the window again for every row: where
# episodes are short (a learner's first ones end within tens of steps), a window of an episode's length made at
# every reset cost most of a training's time (BENCHMARKS.md, "Learning the follow task")
ROWS_RESET_WINDOW = 32  # measured: 32 and 64 steps best (benchmarks: the env steps of a vector env with short episodes)
PARTS_PER_THREAD = 4  # a chunk's rows are shared among the threads in this many parts per thread (see share)


_DRIVER = []  # the driver's compiled entry point, once this process has it
_DRIVER_LOCK = threading.Lock()


def driver(*args) -> None:
    """stages.advance on ``args`` (StageDriver.arguments'), through its compiled entry point: a call without
    numba's dispatch, which checks no types (the arguments always come from StageDriver.arguments: one signature
    for every controller, option and env mode). The first call in a process loads the driver from numba's disk
    cache, or compiles it there (once per installation and version of the compiled sources), which it says once,
    as a warning on the logger ``nsb_mujoco`` (sim.compiles.announced: tens of seconds pass before it returns)."""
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


class StageDriver:
    """The compiled calls of a batch's stages (see the module), on the rows of ``batch``."""

    def __init__(self, setup: LoopSetup, batch: BatchRows):
        self.fixed, self.batch = setup, batch
        sc, B, n, p, m = setup.scenario, setup.B, setup.n, setup.p, setup.m
        self.inputs = Inputs(sc, setup.sm, B, batch.seeds, batch.draws)  # the draws' arrays: redrawn in place
        self.window_steps = window_steps(B, n, p)
        self.all_rows = np.arange(B, dtype=np.int64)
        self._no_action = np.zeros(0)
        self.env = no_env(n, p, sc.contact_distances)  # an env (nsb_mujoco.envs) sets its own
        # scratch arrays of the compiled stages, one set per thread
        table = max(len(getattr(setup.controller, "table", ())), 1)
        self.work = [(*workspace(n, p, m, sc.outer.robot_distance > 0.0), np.empty(table))
                     for _ in range(setup.nthread)]
        self.window = None  # the state.Window in use, and the entry of the current step in it
        self.cursor = 0
        self.first_window = FIRST_WINDOW  # steps at most of the next window made after a reset
        self.k = 0  # control steps taken by the batch (the rows' clocks agree unless rows restarted)
        self._bundles = None

    def restart(self, rows, seeds) -> None:
        """After the batch's reset of ``rows`` (None: every row; else int64 ids) to ``seeds`` (the batch's, one per
        row): their random streams start again, and the window is made again from the rows' clocks (every row:
        the batch's step count back to 0)."""
        if rows is None:
            self.inputs.reset(seeds=seeds)
            self.window, self.cursor, self.k = None, 0, 0
            self.first_window = FIRST_WINDOW
            self._bind()
        else:
            self.inputs.take(self.cursor)  # the window's steps so far are used; it is made again from the new clocks
            self.window, self.cursor = None, 0
            self.first_window = ROWS_RESET_WINDOW
            self.inputs.reset(rows, seeds=[seeds[b] for b in rows])

    def _bind(self) -> None:
        """The bundles of the loop's arrays (one per thread: each its own workspace), made again whenever one of
        the arrays is replaced (a reset, a new window of inputs, a run's log, the env's info block)."""
        if self.window is None:
            self._bundles = None
            return
        parts = {**self.batch.parts(), "window": self.window, "env": self.env}
        self._bundles = [bundle(stages.LOOP_BUNDLE, stages.LOOP_SPEC,
                                bundle_arrays({**parts, "work": work[:-1], "scratch": work[-1]})) for work in self.work]

    def attach_env(self, env) -> None:
        """The env's arrays (state.Env) for the env stage (nsb_mujoco.envs)."""
        self.env = env
        self._bind()

    def ensure_window(self, steps: int = 1) -> None:
        """A window that holds the current step and the next ``steps − 1``: window_steps of them (the first
        after a reset at most FIRST_WINDOW, after a reset of some rows ROWS_RESET_WINDOW, unless ``steps`` asks for
        more: a reset stays cheap), or as many as the run has left (the least advanced row's; at least 16), if that
        is fewer."""
        if self.window is not None and self.cursor + steps <= len(self.window.target):
            return
        size = self.window_steps
        if self.window is not None:
            self.inputs.take(self.cursor)
        else:
            size = min(size, self.first_window)
        clocks = self.batch.state.rows["clock"]
        left = max(self.fixed.steps - int(clocks.min()), 16)
        self.window = self.inputs.window(clocks, max(min(size, left), steps))
        self.cursor = 0
        self._bind()

    def run_stages(self, begin: int, count: int, rows=None, info_at: int = -1, action=None) -> None:
        """``count`` stages from stage ``begin`` (stages.SENSE …) of the current step for ``rows`` (default
        all), in one compiled call, after an env's ``action`` (B·n·p,) and then (``info_at`` ≥ 0) the env's
        stage into that row of its info block; the window's cursor moves past the steps completed."""
        ids = self.all_rows if rows is None else np.ascontiguousarray(rows, dtype=np.int64)
        ahead = (begin + count - 1) // stages.STAGES
        if self.window is None or self.cursor + ahead >= len(self.window.target):
            self.ensure_window(ahead + 1)
        if action is not None:
            action = action_vector(action)
        driver(*self.arguments(ids, begin, count, info_at, action))
        done = (begin + count) // stages.STAGES
        self.cursor += done
        self.k += done

    def arguments(self, rows, begin: int, count: int, info_at: int = -1, action=None, bundle: int = 0) -> tuple:
        """stages.advance's arguments for ``count`` stages from ``begin`` of the window's current entry for
        ``rows`` (int64), then (``info_at`` ≥ 0) the env's stage into that row of its info block, after an env's
        ``action`` (float64 (B·n·p,), or None: none); ``bundle`` the thread's."""
        return (rows, self.cursor, begin, count, info_at, self._bundles[bundle],
                self._no_action if action is None else action)

    def step_arguments(self) -> tuple:
        """arguments for one whole step of every row from the current one (what a run calls first)."""
        self.ensure_window()
        return self.arguments(self.all_rows, stages.SENSE, stages.STAGES)

    def chunks_unsupported(self) -> str | None:
        """Why whole chunks of steps cannot run in one call each, or None."""
        if not self.fixed.compiled_law:
            return f"controller {self.fixed.controller_name!r} is Python code"
        if self.batch.plant.safe:
            return "the scenario has contacts (MuJoCo may raise an error mid-run)"
        for name in ("control", "passive", "act_dyn", "act_gain", "act_bias", "sensor", "time"):
            if getattr(mujoco, f"get_mjcb_{name}", lambda: None)() is not None:
                return f"a MuJoCo callback (mjcb_{name}) is installed"
        return None

    def run_chunks(self, progress) -> None:
        """Every row to the run's end (or its divergence), window_steps steps of the live rows per chunk, a chunk
        in one call or shared among the threads (share); ``progress(k, steps)`` after each."""
        T, B, alive = self.fixed.steps, self.fixed.B, self.batch.state.rows["alive"]
        threads = min(self.fixed.nthread, B)
        pool = ThreadPoolExecutor(threads) if threads > 1 else None
        try:
            while self.k < T and alive.any():
                C = min(self.window_steps, T - self.k)
                self.ensure_window(C)
                rows = np.flatnonzero(alive).astype(np.int64)
                if pool is None or len(rows) < 2:
                    driver(*self.arguments(rows, stages.SENSE, C * stages.STAGES))
                else:
                    self.share(pool, threads, rows, C)
                self.cursor += C
                self.k += C
                if progress is not None:
                    progress(self.k, T)
        finally:
            if pool is not None:
                pool.shutdown()
        self.stop_where_the_rows_stopped()

    def share(self, pool, threads: int, rows, steps: int) -> None:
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
                driver(*self.arguments(part, stages.SENSE, steps * stages.STAGES, bundle=t))
            finally:
                free.put(t)
        jobs = [pool.submit(run, part) for part in np.array_split(rows, min(threads * PARTS_PER_THREAD, len(rows)))]
        for job in jobs:
            job.result()

    def actuate_safely(self) -> None:
        """Stage 6 with the physics through the bindings (a model that may raise a MuJoCo error: the row stops)."""
        self.ensure_window(1)
        ids, bundle_, batch = self.all_rows, self._bundles[0], self.batch
        for j in range(self.fixed.scenario.control_decimation):
            stages.safe_substep(ids, self.cursor, j, bundle_)
            live = np.flatnonzero(batch.state.rows["alive"])
            batch.fail(batch.plant.step_safely(live), "MuJoCo error")
        stages.safe_outputs(ids, self.cursor, bundle_)

    def stop_where_the_rows_stopped(self) -> None:
        """When every row stopped early, the batch's step count is the last step any row took."""
        rows = self.batch.state.rows
        if not rows["alive"].any() and (rows["diverged_step"] >= 0).any():
            self.k = int(rows["clock"].max())
