"""What a closed loop is made of, fixed for its life: made once from the scenario and ClosedLoop's arguments.

:class:`LoopSetup` holds the batch's sizes and clock (B, n, p, m, h, steps, the log's decimation), the
controller, the scenario's MuJoCo model, the rows' plants
(scenarios that differ from this one at most in PLANT_KEYS) and actuator ranges, the fault schedule and
its table, the first step of each ring and the metric parameters. From these it makes what the
compiled stages take: the fault table, a batch's ring tables from its starts, and the ``state.Setup``
and ``state.Control`` tuples. It changes nothing after it is made; the rows' state is
:class:`nsb_mujoco.sim.batch.BatchRows`'.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..core.controllers import CompiledController
from ..core.controllers.laws import given_forces
from ..core.metrics import metric_params
from ..core.outer import outer_params
from ..core.records import records
from ..schedules.faults import FAULT_KINDS, FaultSchedule, disabled_starts
from ..schedules.randomize import draw
from .model import build_model
from .plant import Plant
from .state import FAULT, LOOP, RING, Control, Setup
from .trajectory import PLANT_KEYS, check_size, without_plant_keys


class LoopSetup:
    """A batch of B closed-loop runs of one scenario and one controller, as made once (see the module)."""

    def __init__(self, scenario, controller, controller_name: str, batch: int, duration=None, nthread: int = 0,
                 log_every: int | None = None, plants=None, initial_positions=None, velocity_given: bool = False,
                 record: bool = True):
        """``controller``: of the protocol (ClosedLoop makes it from a name, or takes one given), ``controller_name``
        its name."""
        self.scenario = sc = scenario
        self.B = B = batch
        self.n, self.p, self.m = n, p, m = sc.n, sc.dim, len(sc.obstacles)
        self.duration = float(sc.duration if duration is None else duration)
        self.h = sc.control_dt
        self.steps, self.log_every = check_size(sc, B, self.duration, log_every)
        self.controller, self.controller_name = controller, controller_name
        # a built-in law runs inside the compiled driver; any other controller (a plug-in's compiled law too) is
        # called from Python once per step
        self.compiled_law = isinstance(controller, CompiledController) and controller.built_in()
        self.sm = build_model(sc)
        self.own_plants = plants is not None
        self.plants = list(plants or [sc] * B)  # the rows' plants before a randomized mass multiplier
        if self.own_plants:
            self._check_plants()
        # each row's actuator range [lower, upper] (B, 2), N: its plant's, as MuJoCo clips (state rows' lower, upper)
        self.ctrlrange = np.array([plant.ctrlrange for plant in self.plants], dtype=float).reshape(B, 2)
        self.nthread = max(1, min(nthread or 2, B))
        self.faults = FaultSchedule(sc.faults)
        self.fault_table, self.fault_robots = fault_tables(self.faults, n)
        # the first control step of each ring of the ring table: 0, then each robot_lost piece's in the order listed
        self.ring_steps = [0] + [first_step_after(pc.start, self.h) for pc in self.faults.pieces
                                 if pc.kind == "robot_lost"]
        self.initial_positions = (None if initial_positions is None
                                  else self._row_positions(initial_positions, "initial_positions"))
        self.velocity_given = bool(velocity_given)
        self.keeps_metrics = bool(record)
        self.metric = metric_params(sc.outer.R, sc.outer.d, self.h, self.duration, self.steps, sc.success,
                                    sc.robot_radius, sc.outer.max_reference_speed)
        self.controller.setup(B, n, p, self.h)

    # ------------------------------------------------------------ plants

    def _check_plants(self) -> None:
        """Rows on their own plants: scenarios (one per row) that differ from this one at most in PLANT_KEYS."""
        if len(self.plants) != self.B:
            raise ValueError(f"plants: expected one scenario per batch row ({self.B}), got {len(self.plants)}")
        base = without_plant_keys(self.scenario.raw)
        for b, plant in enumerate(self.plants):
            if without_plant_keys(plant.raw) != base:
                raise ValueError(f"plants[{b}] ({plant.source}): differs from {self.scenario.source} in more than "
                                 f"{', '.join(PLANT_KEYS)}")

    def plant_models(self, plants=None) -> list:
        """The rows' MjModel: the scenario's for every row (``plants`` None), else each row's plant's (one model
        per distinct plant)."""
        if plants is None:
            return [self.sm.model] * self.B
        models, built = [], {}
        for plant in plants:
            key = tuple(np.asarray(getattr(plant, name.split(".", 1)[1]), dtype=float).tobytes() for name in PLANT_KEYS)
            if key not in built:
                built[key] = build_model(plant).model
            models.append(built[key])
        return models

    def make_plant(self, models) -> Plant:
        """The plant of rows on ``models``: each row a model of its own where faults change actuator gains."""
        if self.faults.has_gain:
            return Plant.own_models(models, self.B, safe=self.scenario.contacts)
        return Plant(models, self.B, safe=self.scenario.contacts)

    def _row_positions(self, positions, what: str) -> np.ndarray:
        q0 = np.asarray(positions, dtype=float)
        if q0.shape != (self.B, self.n, self.p) or not np.isfinite(q0).all():
            raise ValueError(f"{what}: expected {self.B} × {self.n} × {self.p} finite numbers (rows × robots × axes), "
                             f"got shape {q0.shape}")
        return q0

    # ------------------------------------------------------------ starts and rings

    def starts(self, seeds) -> np.ndarray:
        """(len(seeds), n, p) the initial positions rows with these seeds start from when none are given: the
        scenario's, or in a scenario whose randomize section draws starts, each seed's draw."""
        sc = self.scenario
        if draws_starts(sc):
            return randomize_draws(sc, list(seeds)).initial_positions
        return np.repeat(np.asarray(sc.initial_positions, dtype=float)[None], len(seeds), axis=0)

    def row_starts(self, initial_positions, count: int) -> np.ndarray:
        """(count, n, p) the starts of rows reset to ``initial_positions`` (None: the scenario's)."""
        if initial_positions is None:
            return np.repeat(np.asarray(self.scenario.initial_positions, dtype=float)[None], count, axis=0)
        return np.asarray(initial_positions, dtype=float).reshape(count, self.n, self.p)

    def ring_tables(self, starts: np.ndarray):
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

    # ------------------------------------------------------------ what the compiled stages take

    def tuples(self, rings, plant: Plant) -> tuple[Setup, Control]:
        """The Setup of rows with the ring tables ``rings`` (ring_tables') on ``plant``, and the controller's
        Control (a controller in Python: the forces given from outside, no memory)."""
        sc = self.scenario
        loop = records(LOOP, h=self.h, timestep=sc.timestep, decimation=sc.control_decimation,
                       divergence_distance=sc.divergence_distance, velocity_bound=sc.velocity_bound,
                       position_noise=sc.position_noise_std, velocity_noise=sc.velocity_noise_std,
                       given_velocity=int(self.velocity_given), record=int(self.keeps_metrics),
                       log_every=self.log_every, faults=len(self.faults.pieces), gain_faults=int(self.faults.has_gain),
                       safe=int(plant.safe), mj_step=plant.mj_step, nwarning=plant.nwarning)
        table, order, gain = rings
        if self.compiled_law:
            gains, options, memory = self.controller.params, self.controller.table, self.controller.memory
        else:
            gains, options = given_forces(self.h), np.zeros(0)
            memory = np.zeros((self.B, self.n, 0, self.p))
        return (Setup(loop, outer_params(sc.outer), np.asarray(sc.outer.radius_gain, dtype=float), order, gain, table,
                      self.fault_table, self.fault_robots), Control(gains, options, memory))

    @property
    def disabled_from(self) -> np.ndarray:
        """(n,) the time (s) of the first control step at which each robot is disabled by the faults (lost, or an
        actuator axis dead: schedules.faults.disabled_starts), NaN if never."""
        starts = disabled_starts(self.faults.pieces, self.n, self.p)
        return np.array([np.nan if np.isnan(s) else first_step_after(s, self.h) * self.h for s in starts])


def fault_tables(faults: FaultSchedule, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The fault pieces as the compiled stages take them: FAULT (P,) (a robot_lost piece's ring: its place among
    them, 1, 2, …) and (P, n) 1 for the robots each acts on."""
    table = records(FAULT, len(faults.pieces))
    robots = np.zeros((len(faults.pieces), n))
    lost = 0
    for f, pc in enumerate(faults.pieces):
        scale, value = np.resize(np.asarray(pc.scale, float), 3), np.resize(np.asarray(pc.value, float), 3)
        ring = 0
        if pc.kind == "robot_lost":
            lost += 1
            ring = lost
        table[f] = (FAULT_KINDS.index(pc.kind), pc.start, pc.until, *scale, *value, ring)
        robots[f, pc.robots] = 1.0
    return table, robots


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
    multiplier's range is checked at load against MuJoCo's smallest mass, scenario/schedule_sections.py: randomize_section)."""
    return dataclasses.replace(scenario, mass=np.array(mass, dtype=float))
