"""The scenario as the package uses it: the frozen dataclasses that :func:`~nsb_mujoco.scenario.validate` builds.

:class:`Scenario` holds the robots, the target and obstacles, the NSB layer's settings (:class:`OuterConfig`, its
χ in :class:`ChiConfig`), the success tolerances, and the schedules (disturbance, faults, randomize) as
``nsb_mujoco.schedules`` records; each default is the schema's (``scenario_schema.SCHEMA``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..schedules.disturbance import DisturbancePiece
from ..schedules.faults import FaultPiece
from ..schedules.motion import Motion
from ..schedules.randomize import RandomizeConfig
from ..scenario_schema import default_of
from .formation import auto_ring_order

_chi = lambda name: default_of(f"outer.chi.{name}")  # noqa: E731


@dataclass(frozen=True)
class ChiConfig:
    """Section ``outer.chi`` (defaults: the schema's)."""

    mode: str = _chi("mode")  # adaptive (eq. 26) | constant
    value: float = _chi("value")  # used in constant mode
    rho: float = _chi("rho")  # ϱ
    r: float = _chi("r")  # sliding constant in eq. (26)
    gamma: float = _chi("r")  # γ in eq. 26 (the paper leaves it undefined: γ = r unless set)
    min: float = _chi("min")
    max: float = _chi("max")


@dataclass(frozen=True)
class OuterConfig:
    R: float
    d: float
    l: float
    ring_order: np.ndarray  # (n,) permutation: the ring of the scenario's own starts (see ring_auto)
    ring_jacobian: str  # gradient (the true Jacobian of f_2) | paper
    ring_gain: np.ndarray  # (n,) diagonal of Λ_2
    radius_gain: np.ndarray  # (n,) diagonal of Λ_3
    chi: ChiConfig
    evaluate_on: str  # reference | measured
    target_feedforward: str  # none | radial | translation
    centroid_gain: float = 0.0  # Λ_4 of the centroid task (outer.centroid_task.gain); 0: no centroid task
    robot_distance: float = 0.0  # d_r of inter-robot avoidance (outer.robot_avoidance.distance); 0: none
    # m/s: a robot's composed q̇_d is scaled down to this (a singular task)
    max_reference_speed: float = default_of("outer.max_reference_speed")
    ring_auto: bool = False  # ring_order: auto — each run's ring is sorted from its own starts (Scenario.rings)


@dataclass(frozen=True)
class SuccessTolerances:
    """When a run has done its task (section ``success:``): final-window means within these, m."""

    tracking: float  # default 0.02 R
    radius: float  # default 0.05 R
    spacing: float  # default 0.05 l
    clearance_margin: float  # closest obstacle approach may fall this far below d; default 0.25 d
    # with robot avoidance: two robots closer than this fail the task (d_r − success.separation_margin, default
    # 0.25 d_r); 0 without it
    minimum_separation: float = 0.0
    # two robots closer than this at some step of the final window fail the task (success.final_separation, m);
    # 0 (the default): not judged
    final_separation: float = default_of("success.final_separation")
    # forbid (the default): two working robots' bodies that overlap, or a robot's and an obstacle's, fail the task;
    # allow: robots are points to the verdict (success.collisions)
    collisions: str = default_of("success.collisions")


@dataclass(frozen=True)
class Obstacle:
    motion: Motion
    radius: float


@dataclass(frozen=True)
class Scenario:
    name: str
    source: str
    description: str
    dim: int
    duration: float
    timestep: float
    control_decimation: int
    seed: int
    initial_positions: np.ndarray  # (n, p)
    mass: np.ndarray  # (n,)
    damping: np.ndarray  # (n,)
    robot_radius: float
    ctrlrange: np.ndarray  # (2,) lower, upper bound of every actuator (N)
    contacts: bool
    gravity: bool
    target: Motion
    obstacles: tuple[Obstacle, ...]
    outer: OuterConfig
    success: SuccessTolerances
    controller: dict = field(default_factory=dict)  # gain overrides, checked by the controller
    disturbance: tuple[DisturbancePiece, ...] = ()
    position_noise_std: float = default_of("noise.position_std")
    velocity_noise_std: float = default_of("noise.velocity_std")
    divergence_distance: float = default_of("divergence.distance")  # m from the target
    velocity_bound: float = default_of("divergence.velocity")
    faults: tuple[FaultPiece, ...] = ()
    randomize: RandomizeConfig | None = None  # per-seed draws (schedules.randomize); None: every seed alike
    raw: dict = field(default_factory=dict, repr=False)  # the validated mapping, overrides applied
    # the key=value overrides applied to the file (Override: with the flags they came from), for messages that
    # blame them (a controller's options are checked when it is built)
    overrides: tuple = field(default=(), repr=False, compare=False)
    # by path, the validated value (or default) of every plain key of the schema that no field above holds: a key
    # added to scenario_schema.SCHEMA alone (every shipped key has its field: {} today)
    settings: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def draws_per_seed(self) -> bool:
        """Whether a run depends on its seed: measurement noise, a gaussian disturbance or a randomize
        section. Without them every seed of a built-in controller gives the same run, bit for bit."""
        return bool(self.position_noise_std > 0 or self.velocity_noise_std > 0 or self.randomize is not None
                    or any(piece.kind == "gaussian" for piece in self.disturbance))

    def rings(self, starts: np.ndarray) -> list[tuple[np.ndarray, np.ndarray, float]]:
        """The rings of runs that start at ``starts`` (B, n, p): the scenario's, then one per robot_lost piece in
        the order listed, each as (order (B, c) int64, Λ_2 (B, c) by ring position, l). With ``ring_order: auto``
        each run's order is taken from its own starts (2D: by angle around the target at t = 0; 3D: index order);
        an explicit order stays as given; a robot_lost ring keeps the order without the robots lost by then, and
        the gains of the positions kept."""
        starts = np.asarray(starts, dtype=float)
        B = starts.shape[0]
        if self.outer.ring_auto:
            order = auto_ring_order(starts, self.target.position(0.0))
        else:
            order = np.repeat(np.asarray(self.outer.ring_order, dtype=np.int64)[None], B, axis=0)
        gain = np.asarray(self.outer.ring_gain, dtype=float)
        out = [(order, np.repeat(gain[None], B, axis=0), self.outer.l)]
        for piece in self.faults:
            if piece.kind == "robot_lost":
                kept = np.isin(order, piece.outer.ring_order)  # (B, n): the same count in every row
                positions = np.nonzero(kept)[1].reshape(B, -1)
                out.append((order[kept].reshape(B, -1), gain[positions], piece.outer.l))
        return out

    @property
    def contact_distances(self) -> np.ndarray:
        """(m,) each obstacle's radius plus the robots': centres closer than this are bodies that overlap, m."""
        return np.array([o.radius for o in self.obstacles], dtype=float) + self.robot_radius

    @property
    def n(self) -> int:
        return self.initial_positions.shape[0]

    @property
    def control_dt(self) -> float:
        return self.timestep * self.control_decimation

    @property
    def control_steps(self) -> int:
        return int(round(self.duration / self.control_dt))

    def obstacle_positions(self, t) -> np.ndarray:
        """(m, p) obstacle centres at time t; (B, m, p) at one time per batch row t (B,)."""
        if not self.obstacles:
            return np.zeros(np.shape(t) + (0, self.dim))
        return np.stack([o.motion.position(t) for o in self.obstacles], axis=-2)
