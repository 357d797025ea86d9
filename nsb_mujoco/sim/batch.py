"""The batch rows' state, and the one reset that puts it back.

:class:`BatchRows` owns what a run changes and a reset puts back, per batch row: its seed and
randomize draws, its physics (the plant: MjModel and MjData), the ``state.Setup`` and
``state.Control`` in force (a row's ring order comes from its starts), the ``state.State`` arrays,
the ``state.Record`` (metric sums, log) and MuJoCo's error texts. ``reset(rows=None, seeds=None,
initial_positions=None)`` is the one way back to t = 0, for every row or for some (a vector env's
autoreset), a row given a new seed drawing the scenario's ``randomize:`` section again. What is
fixed comes from its :class:`nsb_mujoco.sim.setup.LoopSetup`; the random streams of the inputs and
the window are the driver's (:mod:`nsb_mujoco.sim.drive`).
"""

from __future__ import annotations

import mujoco
import numpy as np

from ..core.controllers.base import resets_single_rows
from ..core.metrics import RECENT, metric_values, settling_steps, start_sums
from ..core.records import as_records
from ..schedules.randomize import draw_columns
from .model import build_model
from .setup import LoopSetup, draws_starts, randomize_draws, with_mass
from .state import (ACTION, ACTION_LIMIT, COMMAND, ERROR, LOG, POSITION, REASONS, TASK_END, UNSENT, VELOCITY,
                    WARNING, Record, allocate_state, empty_record)


class BatchRows:
    """The state of a LoopSetup's B rows (see the module); made at t = 0 (reset to the setup's initial
    positions, or the scenario's)."""

    def __init__(self, setup: LoopSetup, seeds):
        self.fixed = setup
        sc = setup.scenario
        self.seeds = [int(s) for s in seeds]
        self.draws = None if sc.randomize is None else randomize_draws(sc, self.seeds)
        plants = setup.plants if setup.own_plants else None
        if self.draws is not None and sc.randomize.mass is not None:  # (drawn starts are reset()'s default)
            plants = [with_mass(plant, plant.mass * scale) for plant, scale in zip(setup.plants, self.draws.mass_scale)]
        self.row_models = setup.plant_models(plants)  # each row's MjModel (a redrawn mass: a model of its own)
        self.plant = setup.make_plant(self.row_models)
        self.errors = {}  # row → MuJoCo's error message
        self.reset(initial_positions=setup.initial_positions)

    def parts(self) -> dict:
        """The parts of the loop's bundle (state.loop_parts) that the rows own, by name."""
        return {"setup": self.setup, "control": self.control, "state": self.state, "plant": self.plant.rows,
                "record": self.record}

    # ------------------------------------------------------------ the one reset

    def reset(self, rows=None, seeds=None, initial_positions=None) -> None:
        """Batch rows ``rows`` (None: every row) back to t = 0: the keyframe (or ``initial_positions``, one
        (n, p) per row reset; in a scenario whose ``randomize:`` draws starts, the rows' drawn starts), the
        seeds (``seeds``, one per row reset; None: the rows' own), the controller's state and the reference.
        Rows given a new seed draw the scenario's ``randomize:`` section again (starts, masses, disturbance
        multiplier, obstacle shift). Every row: new arrays (the run's log too). Some rows: their parts of the
        arrays, in place (the others' untouched), and their metric sums start over with their episodes."""
        if rows is None:
            self._reset_all(seeds, initial_positions)
        else:
            self._reset_rows(np.atleast_1d(np.asarray(rows, dtype=np.int64)), seeds, initial_positions)

    def _reset_all(self, seeds, initial_positions) -> None:
        fixed = self.fixed
        B, n, p = fixed.B, fixed.n, fixed.p
        if seeds is not None:
            if len(seeds) != B:
                raise ValueError(f"reset: expected {B} seeds, got {len(seeds)}")
            self._redraw(range(B), seeds)
            self.seeds = [int(s) for s in seeds]
        if initial_positions is None and draws_starts(fixed.scenario):
            initial_positions = self.draws.initial_positions
        qpos = None if initial_positions is None else np.asarray(initial_positions, dtype=float).reshape(B, n * p)
        failed = self.plant.reset(None, qpos)
        rings = fixed.ring_tables(fixed.row_starts(initial_positions, B))
        fixed.controller.reset()
        self.state = allocate_state(B, n, p, fixed.m)
        self.state.rows["alive"] = 1
        self.state.rows["lower"], self.state.rows["upper"] = fixed.ctrlrange.T
        self.errors = {}
        self.fail(failed, "MuJoCo error at reset")
        self.setup, self.control = fixed.tuples(rings, self.plant)
        self.record = self._allocate_record() if fixed.keeps_metrics else empty_record(n, p, fixed.m, fixed.metric)

    def _allocate_record(self) -> Record:
        fixed = self.fixed
        B, n, p, m = fixed.B, fixed.n, fixed.p, fixed.m
        L = -(-fixed.steps // fixed.log_every)
        log = np.empty((B, L, n, p), dtype=LOG)
        log.view(np.float64).fill(np.nan)  # every field a float64: one fill (NaN: not reached)
        log = as_records(log)
        sums, robot_sums = start_sums(B, n)
        recent = np.zeros((B, settling_steps(fixed.h), n, RECENT))
        return Record(fixed.metric, sums, robot_sums, recent, log, np.full((B, L, p), np.nan),
                      np.full((B, L, m, p), np.nan))

    def _reset_rows(self, ids, seeds, initial_positions) -> None:
        """reset() of batch rows ids while the others go on."""
        fixed = self.fixed
        if seeds is None:
            seeds = [self.seeds[b] for b in ids]
        elif len(seeds) != len(ids):
            raise ValueError(f"reset: expected {len(ids)} seeds (one per row reset), got {len(seeds)}")
        if fixed.faults.has_lost:
            raise ValueError(f"{fixed.scenario.source}: a scenario with robot_lost faults changes the ring of every "
                             "batch row at once: it cannot restart single batch rows")
        if not resets_single_rows(fixed.controller):
            raise TypeError(f"controller {fixed.controller_name!r} has no reset_rows(ids) (the controller protocol "
                            "of earlier releases): it cannot restart single batch rows")
        self._redraw(ids, seeds)
        if initial_positions is None and draws_starts(fixed.scenario):
            initial_positions = self.draws.initial_positions[ids]
        qpos = None if initial_positions is None else np.asarray(initial_positions, dtype=float).reshape(len(ids), -1)
        failed = self.plant.reset(ids, qpos)
        _, order, gain = fixed.ring_tables(fixed.row_starts(initial_positions, len(ids)))
        self.setup.ring_order[ids], self.setup.ring_gain[ids] = order, gain  # in place: the bundles hold them
        for b, s in zip(ids, seeds):
            self.seeds[b] = int(s)
        fixed.controller.reset(ids)
        fresh = allocate_state(len(ids), fixed.n, fixed.p, fixed.m)
        for part, new in zip(self.state, fresh):
            part[ids] = new
        self.state.rows["alive"][ids] = 1
        self.state.rows["lower"][ids], self.state.rows["upper"][ids] = fixed.ctrlrange[ids].T
        if fixed.keeps_metrics:  # the rows' metric sums start over with their episodes
            sums, robot_sums = start_sums(len(ids), fixed.n)
            self.record.sums[ids], self.record.robot_sums[ids], self.record.recent[ids] = sums, robot_sums, 0.0
        for b in ids:
            self.errors.pop(int(b), None)
        self.fail(failed, "MuJoCo error at reset")

    def _redraw(self, ids, seeds) -> None:
        """Rows ids whose seed changes to ``seeds`` draw the scenario's randomize section again: their starts,
        disturbance multiplier and obstacle shift (in place: the driver's inputs read these arrays), and their
        masses (a model of their own, made with with_mass)."""
        if self.draws is None:
            return
        changed = [(int(b), int(s)) for b, s in zip(ids, seeds) if self.seeds[int(b)] != int(s)]
        if not changed:
            return
        sc, plants = self.fixed.scenario, self.fixed.plants
        rows = np.array([b for b, _ in changed])
        new = randomize_draws(sc, [s for _, s in changed])
        for old, drawn in zip(self.draws, new):
            old[rows] = drawn
        if sc.randomize.mass is not None:
            models = [build_model(with_mass(plants[b], plants[b].mass * scale)).model
                      for b, scale in zip(rows, new.mass_scale)]
            for b, model in zip(rows, models):
                self.row_models[b] = model
            self.plant.replace(rows, models)

    # ------------------------------------------------------------ what the rows say

    def fail(self, failed, prefix: str) -> None:
        """Rows that MuJoCo raised an error in ((row, message) each) stop at their step, the message kept."""
        for b, message in failed:
            row = self.state.rows[b]
            if row["alive"]:
                row["alive"], row["diverged_step"], row["reason"] = 0, row["clock"], ERROR
                self.errors[b] = f"{prefix}: {first_line(message)}"

    def reason(self, b: int) -> str:
        """Why row b diverged, in words ('' if it did not)."""
        row = self.state.rows[b]
        code, robot = int(row["reason"]), int(row["reason_robot"])
        if code == 0:
            return ""
        if code == WARNING:
            return warning_reason(self.plant.datas[b].warning, self.fixed.p)
        if code == ERROR:
            return self.errors.get(b, "MuJoCo error")
        if code == UNSENT:
            return f"command of robot {robot} non-finite (not sent to MuJoCo)"
        if code == ACTION:
            return f"action of robot {robot} non-finite or beyond ±{ACTION_LIMIT:g} (zero sent)"
        if code == TASK_END:
            return f"robot {robot} out of the env task's bounds (the task ended the episode)"
        sc = self.fixed.scenario
        bound = {POSITION: sc.divergence_distance, VELOCITY: sc.velocity_bound}.get(code, np.inf)
        what = "non-finite" if row["nonfinite"] or code == COMMAND else f"beyond {bound:g}"
        return f"{REASONS[code]} of robot {robot} {what}"

    def metric_values(self) -> list[dict]:
        """Each row's metrics and verdict from its sums so far (core.metrics.metric_values)."""
        rec, fixed = self.record, self.fixed
        return metric_values(rec.sums, rec.robot_sums, self.state.rows["diverged_step"] >= 0, rec.metric, fixed.h,
                             fixed.m, fixed.disabled_from)

    def ring_order(self, b: int = 0) -> np.ndarray:
        """Row b's ring order at its start (with ring_order auto, sorted from the row's own starts)."""
        return self.setup.ring_order[b, 0, :self.setup.rings[0]["robots"]].copy()

    def ring_changes(self, b: int) -> list:
        """Row b's rings within the run, in time order: (first control step, ring order, l), the first its start's."""
        order, rings = self.setup.ring_order[b], self.setup.rings
        changes = [(k, order[r, :rings[r]["robots"]].tolist(), float(rings[r]["spacing"]))
                   for r, k in enumerate(self.fixed.ring_steps) if k < self.fixed.steps]
        return sorted(changes, key=lambda change: change[0])

    def draw_columns(self) -> list[dict]:
        """Per row, what it drew from the scenario's randomize section (results.csv's draw_* columns)."""
        fixed = self.fixed
        if self.draws is None:
            return [{} for _ in range(fixed.B)]
        obstacles0 = fixed.scenario.obstacle_positions(0.0) if fixed.m else np.zeros((0, fixed.p))
        return [draw_columns(fixed.scenario.randomize, self.draws, b, obstacles0) for b in range(fixed.B)]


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
