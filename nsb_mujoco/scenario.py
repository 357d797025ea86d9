"""Scenarios: YAML files validated into a :class:`Scenario`.

The schema, with every key, unit and default, is documented in
``docs/scenarios.md``. Every error is a :class:`ScenarioError` whose message is
one line naming the file, the key path and what was expected.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from .schedules.disturbance import DISTURBANCE_KINDS, DisturbancePiece
from .schedules.randomize import ObstaclePlacement, RandomizeConfig
from .errors import ScenarioError
from .schedules.faults import FAULT_KINDS, RING_MINIMUM, FaultPiece, disabling
from .schedules.motion import Motion
from . import scenario_schema as schema
from .scenario_schema import MAX_MAGNITUDE, REQUIRED, Relative, default_of, keys_of, required_of

__all__ = ["Scenario", "ScenarioError", "load_scenario", "validate", "shipped_scenarios"]

_chi = lambda name: default_of(f"outer.chi.{name}")  # noqa: E731


def scenario_dir() -> Path:
    return Path(str(resources.files("nsb_mujoco.scenarios")))


def shipped_scenarios() -> list[str]:
    return sorted(p.stem for p in scenario_dir().glob("*.yaml"))


# ---------------------------------------------------------------- dataclasses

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


# ---------------------------------------------------------------- validation

MIN_MASS = 1e-15  # MuJoCo's mjMINVAL: a lighter moving body does not compile


class _Checker:
    """Small typed accessors that raise ScenarioError naming the file and key path."""

    def __init__(self, source: str):
        self.source = source
        self.values: dict[str, Any] = {}  # the plain keys read so far, by path

    def keep(self, path: str, value):
        """Record the value of plain key ``path`` that its own code checked; return it."""
        self.values[path] = value
        return value

    def section(self, value, path: str, where: str | None = None) -> dict:
        """Section ``path`` of the schema (``obstacles[k]``; at ``where``, ``obstacles[2]``): a mapping of its
        keys, the required ones given."""
        return self.mapping(path if where is None else where, value, keys_of(path), required_of(path))

    def setting(self, section: dict, path: str, *, where: str | None = None, n: int | None = None,
                relative: dict | None = None):
        """The value of plain key ``path`` in ``section`` (its mapping), checked as the schema says, its default
        where absent (a :class:`Relative` default from ``relative`` or a key read before); kept by path."""
        key = schema.key(path)
        where = path if where is None else where
        value = section.get(key.name, REQUIRED)
        if value is REQUIRED or (value is None and key.nullable):
            value = key.default
            if isinstance(value, Relative):
                base = (relative or {}).get(value.of, self.values.get(value.of))
                value = base if value.factor == 1.0 else value.factor * base
        if value is REQUIRED:
            self.fail(where, "missing required key")
        if key.kind is bool:
            value = self.boolean(where, value)
        elif key.choices:
            value = self.choice(where, value, key.choices)
        elif key.kind == "per_robot":
            value = self.per_robot(where, value, n, positive=key.positive, nonnegative=key.nonnegative,
                                   limit=key.limit)
        elif key.kind in (float, int):
            value = self.number(where, value, **key.number_bounds())
        elif key.kind is str and not isinstance(value, str):
            self.fail(where, f"expected a string, got {_describe(value)}")
        if "[" not in path:
            self.values[path] = value
        return value

    def fail(self, path: str, message: str) -> None:
        raise ScenarioError(f"{self.source}: {path}: {message}")

    def mapping(self, path: str, value, allowed: set[str], required: set[str] = frozenset()) -> dict:
        if value is None:
            value = {}
        if not isinstance(value, dict):
            self.fail(path, f"expected a mapping, got {_describe(value)}")
        for key in value:
            if not isinstance(key, str):
                self.fail(path or "(top level)", f"keys must be strings, got {key!r}")
            if key not in allowed:
                self.fail(_join(path, key), "unknown key (allowed: " + ", ".join(sorted(allowed)) + ")")
        for key in sorted(required):
            if key not in value:
                self.fail(_join(path, key), "missing required key")
        return value

    def number(self, path: str, value, *, positive=False, nonnegative=False, integer=False,
               limit: float | None = MAX_MAGNITUDE) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            self.fail(path, f"expected a number, got {_describe(value)}")
        if isinstance(value, int) and abs(value) > 1e300:
            self.fail(path, f"expected a number of sensible size, got an integer of {len(str(abs(value)))} digits")
        if not math.isfinite(value):
            self.fail(path, f"expected a finite number, got {value}")
        if limit is not None and abs(value) > limit:
            self.fail(path, f"expected a number of magnitude at most {limit:g} (MuJoCo treats larger values as "
                      f"bad), got {value:g}")
        if integer and int(value) != value:
            self.fail(path, f"expected a whole number, got {value}")
        if positive and value <= 0:
            self.fail(path, f"expected a positive number, got {value}")
        if nonnegative and value < 0:
            self.fail(path, f"expected a non-negative number, got {value}")
        return int(value) if integer else float(value)

    def boolean(self, path: str, value) -> bool:
        if not isinstance(value, bool):
            self.fail(path, f"expected true or false, got {_describe(value)}")
        return value

    def choice(self, path: str, value, options) -> str:
        if value not in options:
            self.fail(path, "expected one of " + ", ".join(map(str, options)) + f", got {value!r}")
        return value

    def vector(self, path: str, value, length: int, **number_kw) -> np.ndarray:
        if not isinstance(value, (list, tuple)):
            self.fail(path, f"expected a list of {length} numbers, got {_describe(value)}")
        if len(value) != length:
            self.fail(path, f"expected a list of {length} numbers, got {len(value)}")
        return np.array([self.number(f"{path}[{i}]", v, **number_kw) for i, v in enumerate(value)])

    def per_robot(self, path: str, value, n: int, **number_kw) -> np.ndarray:
        """A scalar for all robots or a list of n numbers."""
        if isinstance(value, (list, tuple)):
            return self.vector(path, value, n, **number_kw)
        return np.full(n, self.number(path, value, **number_kw))

    def axis_vector(self, path: str, value, p: int, **number_kw) -> np.ndarray:
        """A scalar for every axis or a list of p numbers."""
        if isinstance(value, (list, tuple)):
            return self.vector(path, value, p, **number_kw)
        return np.full(p, self.number(path, value, **number_kw))


def _describe(value) -> str:
    if value is None:
        return "nothing (null)"
    if isinstance(value, bool):
        return f"a boolean ({value})"
    if isinstance(value, (list, tuple)):
        return f"a list of {len(value)}"
    if isinstance(value, dict):
        return "a mapping"
    return f"{type(value).__name__} {value!r}"


def _join(path: str, key) -> str:
    return f"{path}.{key}" if path else str(key)


_TOP_KEYS = keys_of("")  # the schema's (scenario_schema.SCHEMA); the sets below: the structures' own keys
_MOTION_KEYS = {"start", "velocity", "amplitude", "omega", "phase", "waypoints"}
_PIECE_KEYS = {"kind", "robots", "start", "until", "amplitude", "omega", "phase", "value", "at",
               "mean", "std"}
_PIECE_PARAMS = {"sine": {"amplitude", "omega", "phase"}, "constant": {"value"},
                 "step": {"value", "at"}, "gaussian": {"mean", "std"}}
# fault kind -> its keys besides kind, robots, start
_FAULT_PARAMS = {"actuator_failure": {"scale"}, "actuator_bias": {"value", "until"},
                 "sensor_dropout": {"until"}, "robot_lost": set()}

MAX_ROBOTS = 256
MAX_OBSTACLES = 256  # thousands of bodies overflow MuJoCo's collision stack
MAX_CONTROL_STEPS = 10 ** 9  # a longer run cannot finish on a laptop (hours at ~10⁵ steps/s)


def _motion(ck: _Checker, path: str, raw, p: int) -> Motion:
    raw = ck.mapping(path, raw, _MOTION_KEYS)
    if "waypoints" in raw:
        extra = set(raw) - {"waypoints"}
        if extra:
            ck.fail(_join(path, sorted(extra)[0]), "cannot be combined with waypoints")
        wps = raw["waypoints"]
        if not isinstance(wps, list) or not wps:
            ck.fail(_join(path, "waypoints"), f"expected a non-empty list of {{t, pos}}, got {_describe(wps)}")
        times, positions = [], []
        for k, wp in enumerate(wps):
            wpath = f"{path}.waypoints[{k}]"
            wp = ck.mapping(wpath, wp, {"t", "pos"}, {"t", "pos"})
            times.append(ck.number(_join(wpath, "t"), wp["t"], nonnegative=True))
            positions.append(ck.vector(_join(wpath, "pos"), wp["pos"], p))
        if any(b <= a for a, b in zip(times, times[1:])):
            ck.fail(_join(path, "waypoints"), "times must be strictly increasing")
        return Motion.from_waypoints(times, positions)
    if "start" not in raw:
        ck.fail(_join(path, "start"), "missing required key (or give waypoints)")
    start = ck.vector(_join(path, "start"), raw["start"], p)
    get = lambda key: ck.axis_vector(_join(path, key), raw.get(key, 0.0), p)  # noqa: E731
    return Motion(start, get("velocity"), get("amplitude"), get("omega"), get("phase"))


def _pieces(ck: _Checker, raw, section: str, what: str, keys, required, kinds):
    """(path, item, kind) of each piece of a list section (disturbance, faults), each a mapping of ``keys``."""
    if raw is None:
        return
    if not isinstance(raw, list):
        ck.fail(section, f"expected a list of {what}, got {_describe(raw)}")
    for k, item in enumerate(raw):
        path = f"{section}[{k}]"
        item = ck.mapping(path, item, keys, required)
        yield path, item, ck.choice(_join(path, "kind"), item["kind"], kinds)


def _window(ck: _Checker, path: str, item) -> tuple[float, float]:
    """A piece's (start, until): start < t ≤ until, −∞ and +∞ where not given."""
    start = ck.number(_join(path, "start"), item["start"]) if "start" in item else -np.inf
    until = ck.number(_join(path, "until"), item["until"]) if "until" in item else np.inf
    if until <= start:
        ck.fail(_join(path, "until"), f"must be after start ({start}), got {until}")
    return start, until


def _disturbance(ck: _Checker, raw, n: int, p: int) -> tuple[DisturbancePiece, ...]:
    pieces = []
    for path, item, kind in _pieces(ck, raw, "disturbance", "pieces", _PIECE_KEYS, {"kind"}, DISTURBANCE_KINDS):
        for key in set(item) & (_PIECE_KEYS - {"kind", "robots", "start", "until"}):
            if key not in _PIECE_PARAMS[kind]:
                ck.fail(_join(path, key), f"not a parameter of a {kind} piece "
                        f"(parameters: {', '.join(sorted(_PIECE_PARAMS[kind]))})")
        robots = item.get("robots", "all")
        robots = None if robots == "all" else _robot_indices(ck, _join(path, "robots"), robots, n, allow_all=True)
        start, until = _window(ck, path, item)
        params = {key: ck.axis_vector(_join(path, key), item[key], p)
                  for key in _PIECE_PARAMS[kind] - {"at"} if key in item}
        if kind == "gaussian" and "std" in params and np.any(params["std"] < 0):
            ck.fail(_join(path, "std"), "must be non-negative")
        if kind == "step":
            params["at"] = ck.number(_join(path, "at"), item.get("at", 0.0))
        pieces.append(DisturbancePiece(kind=kind, robots=robots, start=start, until=until, **params))
    return tuple(pieces)


def _robot_indices(ck: _Checker, path: str, value, n: int, allow_all: bool) -> np.ndarray:
    """``all`` (if allowed) or a non-empty list of robot indices in 0..n−1: sorted unique indices."""
    if allow_all and value == "all":
        return np.arange(n)
    if not isinstance(value, list) or not value:
        expected = "'all' or a list of robot indices" if allow_all else "a non-empty list of robot indices"
        ck.fail(path, f"expected {expected}, got {_describe(value)}")
    idx = [ck.number(f"{path}[{i}]", r, integer=True) for i, r in enumerate(value)]
    if any(i < 0 or i >= n for i in idx):
        ck.fail(path, f"robot indices must lie in 0..{n - 1}, got {idx}")
    return np.array(sorted(set(idx)))


def _faults(ck: _Checker, raw, n: int, p: int, outer: OuterConfig, l_auto: bool) -> tuple[FaultPiece, ...]:
    pieces = []
    keys = {"kind", "robots", "start", "until", "scale", "value"}
    for path, item, kind in _pieces(ck, raw, "faults", "fault pieces", keys, {"kind", "robots"}, FAULT_KINDS):
        for key in sorted(set(item) - {"kind", "robots", "start"} - _FAULT_PARAMS[kind]):
            ck.fail(_join(path, key), f"not a key of a {kind} fault (keys: "
                    + ", ".join(["kind", "robots", "start", *sorted(_FAULT_PARAMS[kind])]) + ")")
        robots = _robot_indices(ck, _join(path, "robots"), item["robots"], n, allow_all=kind != "robot_lost")
        start, until = _window(ck, path, item)
        params = {}
        if kind == "actuator_failure":
            scale = ck.axis_vector(_join(path, "scale"), item.get("scale", 0.0), p)
            if np.any(scale < 0) or np.any(scale > 1):
                ck.fail(_join(path, "scale"), f"expected factors in [0, 1], got {scale.tolist()}")
            params["scale"] = scale
        elif kind == "actuator_bias":
            if "value" not in item:
                ck.fail(_join(path, "value"), "missing required key")
            params["value"] = ck.axis_vector(_join(path, "value"), item["value"], p)
        pieces.append(FaultPiece(kind=kind, robots=robots, start=start, until=until, **params))
    # a robot lost: the ring closes over the robots that remain once this piece and every earlier one acted
    lost_pieces = [k for k, pc in enumerate(pieces) if pc.kind == "robot_lost"]
    for k in lost_pieces:
        lost = set()
        for j in lost_pieces:
            if pieces[j].start <= pieces[k].start:
                lost |= set(pieces[j].robots.tolist())
        remaining = n - len(lost)
        when = "from the start" if np.isinf(pieces[k].start) else f"after t = {pieces[k].start:g} s"
        if remaining < 3:
            ck.fail(f"faults[{k}].robots", f"leaves {remaining} robot(s) {when}; the ring needs at least 3")
        if l_auto and p == 3 and remaining not in (4, 6):
            ck.fail(f"faults[{k}].robots", f"leaves {remaining} robots {when}, and outer.l 'auto' in 3D supports "
                    "4 or 6: give outer.l explicitly")
        keep = np.array([j for j, r in enumerate(outer.ring_order.tolist()) if r not in lost])
        l = _auto_spacing(ck, outer.R, remaining, p) if l_auto else outer.l
        ring = replace(outer, ring_order=outer.ring_order[keep], ring_gain=outer.ring_gain[keep], l=l)
        pieces[k] = replace(pieces[k], outer=ring)
    # every kind of fault is held to that rule: the robots still working (neither lost nor with a dead axis) at
    # any time must make a formation
    for k, start, disabled in disabling(pieces, n, p):
        if n - len(disabled) < RING_MINIMUM:
            when = "from the start" if np.isinf(start) else f"after t = {start:g} s"
            ck.fail(f"faults[{k}].robots", f"leaves {n - len(disabled)} working robot(s) {when} (robots "
                    f"{', '.join(map(str, sorted(disabled)))} lost or with a dead actuator); a formation needs at "
                    f"least {RING_MINIMUM}")
    return tuple(pieces)


def auto_ring_order(q0: np.ndarray, target0: np.ndarray) -> np.ndarray:
    """``ring_order: auto`` of starts q0 (..., n, p) around the target's start (p,): in 2D the robots sorted by
    their angle around the target, in 3D index order; int64 (..., n)."""
    q0 = np.asarray(q0, dtype=float)
    if q0.shape[-1] == 2:
        rel = q0 - target0
        return np.argsort(np.arctan2(rel[..., 1], rel[..., 0]), axis=-1, kind="stable").astype(np.int64)
    return np.broadcast_to(np.arange(q0.shape[-2], dtype=np.int64), q0.shape[:-1]).copy()


def _auto_spacing(ck: _Checker, R: float, n: int, p: int) -> float:
    if p == 2:
        return 2.0 * R * math.sin(math.pi / n)
    if n == 6:
        return math.sqrt(2.0) * R  # octahedron
    if n == 4:
        return math.sqrt(8.0 / 3.0) * R  # tetrahedron
    ck.fail("outer.l", f"'auto' in 3D supports 4 or 6 robots, got {n}: give l explicitly")


def _feedforward(ck: _Checker, raw: dict) -> str:
    """false/none (the paper), true/radial (J_3⁺J_3(1 ⊗ q̇_t)) or translation (1 ⊗ q̇_t)."""
    if isinstance(raw.get("target_feedforward"), bool):
        return ck.keep("outer.target_feedforward", "radial" if raw["target_feedforward"] else "none")
    return ck.setting(raw, "outer.target_feedforward")


def _outer(ck: _Checker, raw, n: int, p: int, q0: np.ndarray, target0: np.ndarray) -> OuterConfig:
    raw = ck.section(raw, "outer")
    R = ck.setting(raw, "outer.R")
    d = ck.setting(raw, "outer.d")
    l_raw = raw.get("l", default_of("outer.l"))
    l = _auto_spacing(ck, R, n, p) if l_raw == "auto" else ck.number("outer.l", l_raw, positive=True)
    if l > 2.0 * R:
        ck.fail("outer.l", f"{l:g} m is longer than the circle's diameter 2R = {2.0 * R:g} m: no ring edge between "
                           "two robots at distance R from the target can reach it")
    order_raw = raw.get("ring_order", default_of("outer.ring_order"))
    if order_raw == "auto":
        order = auto_ring_order(q0, target0)
    else:
        if not isinstance(order_raw, list):
            ck.fail("outer.ring_order", f"expected 'auto' or a list of robot indices, got {_describe(order_raw)}")
        order = np.array([ck.number(f"outer.ring_order[{i}]", v, integer=True) for i, v in enumerate(order_raw)])
        if sorted(order.tolist()) != list(range(n)):
            ck.fail("outer.ring_order", f"expected a permutation of 0..{n - 1}, got {order.tolist()}")
    gains = ck.section(raw.get("gains"), "outer.gains")
    chi_raw = ck.section(raw.get("chi"), "outer.chi")
    chi = ChiConfig(**{key: ck.setting(chi_raw, f"outer.chi.{key}")  # in this order: γ defaults to r
                       for key in ("mode", "value", "r", "min", "max", "rho", "gamma")})
    if chi.min > chi.max:
        ck.fail("outer.chi.min", f"must not exceed outer.chi.max ({chi.max}), got {chi.min}")
    return OuterConfig(
        R=R, d=d, l=l, ring_order=order,
        ring_jacobian=ck.setting(raw, "outer.ring_jacobian"),
        ring_gain=ck.setting(gains, "outer.gains.ring", n=n),
        radius_gain=ck.setting(gains, "outer.gains.radius", n=n),
        chi=chi,
        evaluate_on=ck.setting(raw, "outer.evaluate_on"),
        target_feedforward=_feedforward(ck, raw),
        centroid_gain=_optional_task(ck, "outer.centroid_task", raw),
        robot_distance=_optional_task(ck, "outer.robot_avoidance", raw),
        ring_auto=order_raw == "auto",
        max_reference_speed=ck.setting(raw, "outer.max_reference_speed"),
    )


def _optional_task(ck: _Checker, path: str, raw: dict) -> float:
    """The number of an optional task's section (``{key: value}``, its one key in the schema; absent, null or
    false: off, 0.0)."""
    section = raw.get(path.split(".")[-1])
    if section is None or section is False:
        return 0.0
    (key,) = keys_of(path)
    return ck.setting(ck.section(section, path), f"{path}.{key}")


def validate(raw, source: str = "<scenario>") -> Scenario:
    """Validate a scenario mapping (as read from YAML) into a Scenario."""
    ck = _Checker(source)
    raw = ck.section(raw, "")
    p = ck.setting(raw, "dim")
    if p not in (2, 3):
        ck.fail("dim", f"expected 2 or 3, got {p}")
    duration = ck.setting(raw, "duration")
    timestep = ck.setting(raw, "timestep")
    decimation = ck.setting(raw, "control_decimation")
    if duration < timestep * decimation:
        ck.fail("duration", f"must be at least one control period ({timestep * decimation} s), got {duration}")
    if duration / (timestep * decimation) > MAX_CONTROL_STEPS:
        ck.fail("duration", f"{duration:g} s is {duration / (timestep * decimation):.3g} control steps of "
                f"{timestep * decimation:g} s (limit {MAX_CONTROL_STEPS:.0e}): shorten it (--duration), or raise "
                "timestep or control_decimation")
    seed = ck.setting(raw, "seed")
    divergence_raw = raw.get("divergence")
    if isinstance(divergence_raw, dict) and "position" in divergence_raw:
        ck.fail("divergence.position", "replaced by divergence.distance (m from the target: the bound moves with "
                "the target instead of boxing the origin)")
    divergence = ck.section(divergence_raw, "divergence")
    divergence_distance = ck.setting(divergence, "divergence.distance")
    velocity_bound = ck.setting(divergence, "divergence.velocity")

    robots = ck.section(raw["robots"], "robots")
    q0_raw = robots["initial_positions"]
    if not isinstance(q0_raw, list):
        ck.fail("robots.initial_positions", f"expected a list of {p}-vectors, got {_describe(q0_raw)}")
    if not 3 <= len(q0_raw) <= MAX_ROBOTS:
        ck.fail("robots.initial_positions", f"expected 3 to {MAX_ROBOTS} robots, got {len(q0_raw)}")
    q0 = np.stack([ck.vector(f"robots.initial_positions[{i}]", v, p) for i, v in enumerate(q0_raw)])
    n = len(q0)
    same = same_start(q0[None])
    if same is not None:
        ck.fail("robots.initial_positions", same[1])
    ctrl = robots.get("ctrlrange", default_of("robots.ctrlrange"))
    ctrlrange = ck.vector("robots.ctrlrange", ctrl, 2)
    if not ctrlrange[0] < ctrlrange[1]:
        ck.fail("robots.ctrlrange", f"expected [lower, upper] with lower < upper, got {ctrlrange.tolist()}")

    target = _motion(ck, "target.motion", ck.section(raw["target"], "target")["motion"], p)
    start_distance = np.linalg.norm(q0 - target.position(0.0), axis=1)
    if start_distance.max() > divergence_distance:
        i = int(np.argmax(start_distance))
        ck.fail(f"robots.initial_positions[{i}]", f"starts {start_distance[i]:g} m from the target, beyond "
                f"divergence.distance ({divergence_distance:g} m): the run would diverge at its first step")

    obstacles_raw = raw.get("obstacles")
    obstacles_raw = [] if obstacles_raw is None else obstacles_raw
    if not isinstance(obstacles_raw, list):
        ck.fail("obstacles", f"expected a list, got {_describe(obstacles_raw)}")
    if len(obstacles_raw) > MAX_OBSTACLES:
        ck.fail("obstacles", f"expected at most {MAX_OBSTACLES} obstacles, got {len(obstacles_raw)}")
    obstacles = []
    for k, item in enumerate(obstacles_raw):
        item = ck.section(item, "obstacles[k]", f"obstacles[{k}]")
        obstacles.append(Obstacle(_motion(ck, f"obstacles[{k}].motion", item["motion"], p),
                                  ck.setting(item, "obstacles[k].radius", where=f"obstacles[{k}].radius")))

    outer = _outer(ck, raw["outer"], n, p, q0, target.position(0.0))
    robot_radius = ck.setting(robots, "robots.radius")
    for k, obstacle in enumerate(obstacles):
        if outer.d < obstacle.radius + robot_radius:
            ck.fail("outer.d", f"{outer.d:g} m is below obstacle {k}'s radius + robots.radius = "
                    f"{obstacle.radius + robot_radius:g} m: the safety distance (centre to centre) would let a robot's "
                    "body into the obstacle's")
    controller_raw = raw.get("controller")
    controller = ck.mapping("controller", controller_raw,
                            set(controller_raw) if isinstance(controller_raw, dict) else set())
    noise = ck.section(raw.get("noise"), "noise")
    physics = ck.section(raw.get("physics"), "physics")
    mass = ck.setting(robots, "robots.mass", n=n)
    if mass.min() < MIN_MASS:
        i = int(np.argmin(mass))
        ck.fail("robots.mass" + (f"[{i}]" if isinstance(robots.get("mass"), list) else ""),
                f"expected at least {MIN_MASS:g} kg (MuJoCo's smallest mass of a moving body), got {mass[i]:g}")

    name = raw.get("name", Path(source).stem)
    if not isinstance(name, str) or not name.strip() or any(c in name for c in "\n\r\x00\x0b\x0c\x85\u2028\u2029"):
        ck.fail("name", f"expected a one-line string, got {_describe(name) if not isinstance(name, str) else repr(name)}")
    ck.keep("name", name)
    description = ck.keep("description", str(raw.get("description") or default_of("description")))
    damping = ck.setting(robots, "robots.damping", n=n)
    contacts, gravity = ck.setting(physics, "physics.contacts"), ck.setting(physics, "physics.gravity")
    success = _success(ck, raw.get("success"), outer)
    disturbance = _disturbance(ck, raw.get("disturbance"), n, p)
    faults = _faults(ck, raw.get("faults"), n, p, outer,
                     isinstance(raw["outer"], dict) and raw["outer"].get("l", "auto") == "auto")
    position_noise_std = ck.setting(noise, "noise.position_std")
    velocity_noise_std = ck.setting(noise, "noise.velocity_std")
    randomize = _randomize(ck, raw.get("randomize"), n, len(obstacles), q0, target.position(0.0),
                           divergence_distance, mass)
    settings = _other_settings(ck, raw, n)
    return Scenario(
        name=name, source=source, description=description,
        dim=p, duration=duration, timestep=timestep, control_decimation=decimation, seed=seed,
        initial_positions=q0, mass=mass, damping=damping, robot_radius=robot_radius, ctrlrange=ctrlrange,
        contacts=contacts, gravity=gravity, target=target, obstacles=tuple(obstacles), outer=outer,
        success=success, controller=dict(controller), disturbance=disturbance, faults=faults,
        position_noise_std=position_noise_std, velocity_noise_std=velocity_noise_std,
        divergence_distance=divergence_distance, velocity_bound=velocity_bound, randomize=randomize,
        raw=raw, settings=settings,
    )


def _other_settings(ck: _Checker, raw: dict, n: int) -> dict:
    """Every plain key of the schema that the code above does not read (one the schema alone adds), checked and
    defaulted, by path (``Scenario.settings``), its sections checked as mappings of their keys; none inside an
    optional section (default absent: off) that is absent, null or false."""
    out = {}
    for key in schema.plain_keys():
        if key.path in ck.values:
            continue
        section, path = raw, ""
        for part in key.section.split(".") if key.section else ():
            path = _join(path, part)
            value = section.get(part)
            try:
                optional = schema.key(path).default is None
            except KeyError:
                optional = False
            if optional and (value is None or value is False):
                break
            section = ck.section(value, path)
        else:
            out[key.path] = ck.setting(section, key.path, n=n)
    return out


def _range(ck: _Checker, path: str, value, *, positive: bool) -> tuple[float, float]:
    """[lo, hi] with lo ≤ hi (both > 0, or ≥ 0)."""
    if not isinstance(value, list) or len(value) != 2:
        ck.fail(path, f"expected [low, high], got {_describe(value)}")
    lo, hi = (ck.number(f"{path}[{k}]", v, positive=positive, nonnegative=not positive) for k, v in enumerate(value))
    if lo > hi:
        ck.fail(path, f"expected low ≤ high, got {value}")
    return lo, hi


def _randomize(ck: _Checker, raw, n: int, m: int, q0=None, target0=None, divergence_distance: float = np.inf,
               mass=None) -> RandomizeConfig | None:
    """The randomize section; the values it can draw are held to the file's own limits (a start within
    divergence.distance of the target, a mass MuJoCo can compile), refused here rather than met at step 0."""
    config = _randomize_section(ck, raw, n, m)
    if config is None or q0 is None:
        return config
    if config.annulus is not None and config.annulus[1] > divergence_distance:
        ck.fail("randomize.annulus", f"draws starts up to {config.annulus[1]:g} m from the target, beyond "
                f"divergence.distance ({divergence_distance:g} m): such a run would diverge at its first step")
    if config.jitter:
        farthest = np.linalg.norm(np.abs(np.asarray(q0) - np.asarray(target0)) + config.jitter, axis=1)
        i = int(np.argmax(farthest))
        if farthest[i] > divergence_distance:
            ck.fail("randomize.jitter", f"{config.jitter:g} m can start robot {i} up to {farthest[i]:g} m from the "
                    f"target, beyond divergence.distance ({divergence_distance:g} m): such a run would diverge at "
                    "its first step")
    if config.mass is not None and mass is not None and config.mass[0] * float(np.min(mass)) < MIN_MASS:
        ck.fail("randomize.mass", f"can draw a mass of {config.mass[0] * float(np.min(mass)):g} kg, below "
                f"{MIN_MASS:g} kg (MuJoCo's smallest mass of a moving body)")
    return config


def _randomize_section(ck: _Checker, raw, n: int, m: int) -> RandomizeConfig | None:
    if raw is None:
        return None
    section = ck.section(raw, "randomize")
    if "jitter" in section and "annulus" in section:
        ck.fail("randomize.annulus", "give jitter or annulus, not both")
    annulus = _range(ck, "randomize.annulus", section["annulus"], positive=False) if "annulus" in section else None
    if annulus is not None and annulus[1] <= 0:
        ck.fail("randomize.annulus", f"expected r_max > 0, got {list(annulus)}")
    obstacle = None
    if "obstacle" in section:
        place = ck.section(section["obstacle"], "randomize.obstacle")
        k = ck.setting(place, "randomize.obstacle.obstacle")
        if k >= m:
            ck.fail("randomize.obstacle.obstacle", f"expected an obstacle index below {m} (the obstacles listed), got {k}")
        robot = ck.setting(place, "randomize.obstacle.robot")
        if robot >= n:
            ck.fail("randomize.obstacle.robot", f"expected a robot index below {n}, got {robot}")
        fraction = ck.setting(place, "randomize.obstacle.fraction")
        if fraction > 1:
            ck.fail("randomize.obstacle.fraction", f"expected a number in [0, 1], got {fraction}")
        obstacle = ObstaclePlacement(int(k), int(robot), fraction, ck.setting(place, "randomize.obstacle.at"))
    return RandomizeConfig(
        jitter=ck.setting(section, "randomize.jitter"), annulus=annulus,
        mass=_range(ck, "randomize.mass", section["mass"], positive=True) if "mass" in section else None,
        disturbance=(_range(ck, "randomize.disturbance", section["disturbance"], positive=False)
                     if "disturbance" in section else None),
        obstacle=obstacle)


def _success(ck: _Checker, raw, outer: OuterConfig) -> SuccessTolerances:
    section = ck.section(raw, "success")
    relative = {"R": outer.R, "l": outer.l, "d": outer.d, "d_r": outer.robot_distance}  # what the defaults scale
    values = {key: ck.setting(section, f"success.{key}", relative=relative)
              for key in ("tracking", "radius", "spacing", "clearance_margin")}
    margin = ck.setting(section, "success.separation_margin", relative=relative)
    if "separation_margin" in section and not outer.robot_distance:
        ck.fail("success.separation_margin", "applies only with outer.robot_avoidance")
    if outer.robot_distance and margin >= outer.robot_distance:
        ck.fail("success.separation_margin", f"must be below outer.robot_avoidance.distance ({outer.robot_distance})"
                f", got {margin}")
    return SuccessTolerances(**values, minimum_separation=max(outer.robot_distance - margin, 0.0),
                             final_separation=ck.setting(section, "success.final_separation"),
                             collisions=ck.setting(section, "success.collisions"))


# ---------------------------------------------------------------- overrides and loading

class _Loader(yaml.SafeLoader):
    """SafeLoader that also reads 1e6 and 2.5E-3 as numbers (YAML 1.2), as users write them."""


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
                  |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
                  |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
                  |[-+]?\.(?:inf|Inf|INF)
                  |\.(?:nan|NaN|NAN))$""", re.X),
    list("-+0123456789."))


MAX_YAML_BYTES = 1 << 20  # a scenario, variants or suites file: at most 1 MiB
MAX_YAML_NODES = 100_000  # and at most this many nodes once every alias is expanded ("billion laughs")


def _expanded_nodes(node, sizes: dict, open_: set) -> int:
    """How many nodes ``node`` stands for with every alias expanded (memoized per node); ScenarioError past
    MAX_YAML_NODES or on an alias inside its own anchor."""
    key = id(node)
    if key in sizes:
        return sizes[key]
    if key in open_:
        raise ScenarioError(f"line {node.start_mark.line + 1}: an alias refers to its own anchor (a cycle)")
    open_.add(key)
    children = (node.value if isinstance(node, yaml.SequenceNode)
                else [n for pair in node.value for n in pair] if isinstance(node, yaml.MappingNode) else [])
    total = 1
    for child in children:
        total += _expanded_nodes(child, sizes, open_)
        if total > MAX_YAML_NODES:
            raise ScenarioError(f"more than {MAX_YAML_NODES:,} values once its aliases are expanded (line "
                                f"{node.start_mark.line + 1})")
    open_.discard(key)
    sizes[key] = total
    return total


def _yaml(text: str):
    """YAML text as Python values (``_UniqueKeyLoader``: a key given twice refused), bounded: at most
    MAX_YAML_BYTES characters and MAX_YAML_NODES nodes after alias expansion, checked before any value is
    built."""
    if len(text) > MAX_YAML_BYTES:
        raise ScenarioError(f"{len(text):,} characters: larger than the {MAX_YAML_BYTES:,} accepted")
    if "\0" in text:
        raise ScenarioError(f"a NUL character at line {text.count(chr(10), 0, text.index(chr(0))) + 1}: not a text file")
    loader = _UniqueKeyLoader(text)
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        _expanded_nodes(node, {}, set())
        return loader.construct_document(node)
    finally:
        loader.dispose()


def parse_override(text: str, source: str = "--set") -> tuple[list[str], Any]:
    """``'a.b.0=3'`` → (['a', 'b', '0'], 3); the value is parsed as YAML (numbers, lists, ...)."""
    if "=" not in text:
        raise ScenarioError(f"{source} {text!r}: expected key=value, e.g. controller.k_a=4")
    key, _, value = text.partition("=")
    parts = key.strip().split(".")
    if not key.strip() or any(not part for part in parts):
        raise ScenarioError(f"{source} {text!r}: expected a dotted key path before '=', e.g. outer.R=6")
    try:
        parsed = _yaml(value) if value.strip() else None
    except yaml.YAMLError as err:
        raise ScenarioError(f"{source} {text!r}: value is not valid YAML ({str(err).splitlines()[0]})") from None
    except ScenarioError as err:
        raise ScenarioError(f"{source} {text[:80]!r}: {err}") from None
    if value.strip() == "":
        raise ScenarioError(f"{source} {text!r}: missing value after '='")
    return parts, parsed


def apply_override(raw: dict, parts: list[str], value, text: str) -> None:
    """Set raw[parts...] = value in place; list items are addressed by index."""
    node = raw
    for depth, part in enumerate(parts):
        last = depth == len(parts) - 1
        if isinstance(node, list):
            if not part.isdigit() or int(part) >= len(node):
                raise ScenarioError(f"--set {text!r}: {'.'.join(parts[:depth + 1])}: "
                                    f"expected a list index below {len(node)}")
            part = int(part)
            if last:
                node[part] = value
            else:
                node = node[part]
        elif isinstance(node, dict):
            if last:
                node[part] = value
            else:
                if node.get(part) is None:
                    node[part] = {}
                node = node[part]
        else:
            raise ScenarioError(f"--set {text!r}: {'.'.join(parts[:depth])} is a value, not a mapping or list")


def same_start(q0: np.ndarray):
    """(row, message) of the first batch row of starts q0 (B, n, p) in which two robots start at one point (no
    task could ever part them: the NSB layer's tasks are symmetric in the two), or None."""
    n = q0.shape[1]
    gaps = np.linalg.norm(q0[:, :, None] - q0[:, None], axis=-1) + np.eye(n)
    close = np.argwhere(gaps < 1e-9)
    if not len(close):
        return None
    b, i, j = close[0]
    return int(b), f"robots {i} and {j} start at the same position {q0[b, i].tolist()}"


def resolve_path(name_or_path: str) -> Path:
    """A shipped scenario name (``paper_case1_2d``) or a path to a YAML file."""
    path = Path(name_or_path)
    if path.suffix in (".yaml", ".yml") or path.exists():
        if path.is_dir():
            raise ScenarioError(f"{name_or_path}: is a directory; expected a scenario file (YAML) or a shipped name")
        if path.exists() and not path.is_file():
            raise ScenarioError(f"{name_or_path}: not a regular file (a FIFO, socket or device); expected a "
                                "scenario file (YAML)")
        if not path.is_file():
            raise ScenarioError(f"{name_or_path}: no such scenario file")
        return path
    shipped = scenario_dir() / f"{name_or_path}.yaml"
    if shipped.is_file():
        return shipped
    raise ScenarioError(f"{name_or_path}: neither a file nor a shipped scenario "
                        f"(shipped: {', '.join(shipped_scenarios())})")


class _UniqueKeyLoader(_Loader):
    """_Loader that refuses a mapping key given twice (YAML keeps the last silently)."""


def _unique_mapping(loader, node, deep=False):
    seen = set()
    for key_node, _ in node.value:
        if key_node.tag == "tag:yaml.org,2002:merge":  # `<<: *anchor`: its keys may be given again here
            continue
        key = loader.construct_object(key_node, deep=deep)
        try:
            twice = key in seen
        except TypeError:  # a list or mapping as a key
            kind = "list" if isinstance(key, list) else "mapping" if isinstance(key, dict) else type(key).__name__
            raise ScenarioError(f"line {key_node.start_mark.line + 1}: a key must be a plain value, got a {kind}") from None
        if twice:
            raise ScenarioError(f"line {key_node.start_mark.line + 1}: {key!r} is defined twice")
        seen.add(key)
    return loader.construct_mapping(node, deep=deep)


_UniqueKeyLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _unique_mapping)


def read_yaml(path: Path):
    """A YAML file's content (numbers as users write them: _Loader; a key given twice in a mapping refused:
    YAML would keep the last silently). A read or syntax error is a ScenarioError naming the file."""
    try:
        size = path.stat().st_size
        if size > MAX_YAML_BYTES:
            raise ScenarioError(f"{size:,} bytes: larger than the {MAX_YAML_BYTES:,} accepted")
        return _yaml(path.read_text())
    except ScenarioError as err:
        raise ScenarioError(f"{path}: {err}") from None
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        raise ScenarioError(f"{path}: not valid YAML{where} ({getattr(err, 'problem', err)})") from None
    except (OSError, UnicodeDecodeError) as err:
        raise ScenarioError(f"{path}: cannot read ({err})") from None


ENTRY_NAME = re.compile(r"^[a-z0-9_]+$")  # the names of a variants or suites file


def read_named_entries(path: Path, kind: str, keys, shape: str) -> list[tuple[str, str, dict]]:
    """A YAML file that maps names (``[a-z0-9_]+``) to mappings whose keys are among ``keys`` (a variants or a
    suites file), as (name, where, entry) with ``where`` the file and name for messages; [] for an empty file.
    A wrong name, entry or key is a ScenarioError naming them; ``kind`` names the entries (variant, suite),
    ``shape`` says what an entry holds."""
    raw = read_yaml(path)
    if raw is None:
        return []
    if not isinstance(raw, dict):
        raise ScenarioError(f"{path}: expected a mapping from {kind} names to entries")
    out = []
    for name, entry in raw.items():
        if not isinstance(name, str) or not ENTRY_NAME.match(name):
            raise ScenarioError(f"{path}: {kind} name {name!r}: expected lower-case letters, digits and _")
        where = f"{path}: {name}"
        if not isinstance(entry, dict):
            raise ScenarioError(f"{where}: expected a mapping with {shape}")
        unknown = sorted(set(map(str, entry)) - set(keys))
        if unknown:
            raise ScenarioError(f"{where}.{unknown[0]}: unknown key (allowed: {', '.join(sorted(keys))})")
        out.append((name, where, entry))
    return out


def read_raw(name_or_path: str) -> tuple[dict, str]:
    path = resolve_path(name_or_path)
    raw = read_yaml(path)
    if not isinstance(raw, dict):
        raise ScenarioError(f"{path}: expected a mapping of scenario keys at the top level")
    return raw, str(path)


class Override(str):
    """A ``key=value`` override that remembers the command-line flag it came from and what was typed there
    (``--duration 5`` sets ``duration=5.0``), for error messages; a plain string is a ``--set``."""

    def __new__(cls, text: str, flag: str = "--set", shown: str | None = None):
        self = super().__new__(cls, text)
        self.flag, self.shown = flag, text if shown is None else shown
        return self


def override_origin(text: str) -> str:
    """Where an override came from, as a message names it: ``--set outer.R=-5``, ``--duration 5``."""
    return f"{getattr(text, 'flag', '--set')} {getattr(text, 'shown', text)}"


def scenario_label(source: str) -> str:
    """A scenario as messages name it: a shipped one by its name, a file by its path as given."""
    path = Path(source)
    try:
        if path.parent.resolve() == scenario_dir().resolve() and path.suffix == ".yaml":
            return path.stem
    except OSError:
        pass
    return source


def blamed(err: ScenarioError, source: str, overrides) -> ScenarioError:
    """``err``, a message ``{source}: key: reason``, as it points at the input: when an override set that key (or
    the section holding it, or a key inside it: the last such override), the override's flag and value and the
    key, with the scenario by name (``--set outer.R=-5: outer.R: expected a positive number, got -5 (scenario
    paper_case1_2d)``); otherwise a shipped scenario by its name instead of its file's path."""
    text, prefix = str(err), f"{source}: "
    if not text.startswith(prefix):
        return err
    rest = text[len(prefix):]
    key, sep, reason = rest.partition(": ")
    path = re.sub(r"\[(\d+)\]", r".\1", key).split(".")
    for override in reversed(list(overrides) if sep else []):
        parts = override.partition("=")[0].strip().split(".")
        common = min(len(parts), len(path))
        if parts[:common] == path[:common]:
            return ScenarioError(f"{override_origin(override)}: {key}: {reason} (scenario {scenario_label(source)})")
    label = scenario_label(source)
    return err if label == source else ScenarioError(f"{label}: {rest}")


def validate_with_overrides(raw: dict, source: str, overrides=()) -> Scenario:
    """Apply ``key=value`` overrides to a raw scenario mapping (in place), then validate it. An error about a key
    an override set names the override (its flag and value: :func:`blamed`), not the scenario file."""
    for text in overrides:
        try:
            parts, value = parse_override(text, getattr(text, "flag", "--set"))
            apply_override(raw, parts, value, text)
        except ScenarioError as err:
            raise ScenarioError(f"{err} (scenario {scenario_label(source)})") from None
    try:
        scenario = validate(raw, source)
    except ScenarioError as err:
        raise blamed(err, source, overrides) from None
    return replace(scenario, overrides=tuple(overrides)) if overrides else scenario


def load_scenario(name_or_path: str, overrides=()) -> Scenario:
    """Read, override (``key=value`` strings) and validate a scenario."""
    raw, source = read_raw(name_or_path)
    return validate_with_overrides(raw, source, overrides)
