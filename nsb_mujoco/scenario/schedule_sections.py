"""The sections of a scenario that become ``nsb_mujoco.schedules`` records: a motion (the target's, an
obstacle's), the disturbance pieces, the faults and the randomize section. Each is a structure whose key sets
are kept here (the schema holds it as one ``"structure"`` key, or its plain keys)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..schedules.disturbance import DISTURBANCE_KINDS, DisturbancePiece
from ..schedules.faults import FAULT_KINDS, RING_MINIMUM, FaultPiece, disabling
from ..schedules.motion import Motion
from ..schedules.randomize import ObstaclePlacement, RandomizeConfig
from .checker import MIN_MASS, Checker, describe, join_key
from .config import OuterConfig
from .formation import auto_spacing

MOTION_KEYS = {"start", "velocity", "amplitude", "omega", "phase", "waypoints"}
PIECE_KEYS = {"kind", "robots", "start", "until", "amplitude", "omega", "phase", "value", "at",
              "mean", "std"}
_PIECE_PARAMS = {"sine": {"amplitude", "omega", "phase"}, "constant": {"value"},
                 "step": {"value", "at"}, "gaussian": {"mean", "std"}}
# fault kind -> its keys besides kind, robots, start
_FAULT_PARAMS = {"actuator_failure": {"scale"}, "actuator_bias": {"value", "until"},
                 "sensor_dropout": {"until"}, "robot_lost": set()}


def motion_section(ck: Checker, path: str, raw, p: int) -> Motion:
    """A motion at ``path`` (``target.motion``, ``obstacles[k].motion``) in p dimensions: a start plus, per axis,
    a velocity and a sine (amplitude, omega, phase), or a list of waypoints {t, pos}."""
    raw = ck.mapping(path, raw, MOTION_KEYS)
    if "waypoints" in raw:
        extra = set(raw) - {"waypoints"}
        if extra:
            ck.fail(join_key(path, sorted(extra)[0]), "cannot be combined with waypoints")
        wps = raw["waypoints"]
        if not isinstance(wps, list) or not wps:
            ck.fail(join_key(path, "waypoints"), f"expected a non-empty list of {{t, pos}}, got {describe(wps)}")
        times, positions = [], []
        for k, wp in enumerate(wps):
            wpath = f"{path}.waypoints[{k}]"
            wp = ck.mapping(wpath, wp, {"t", "pos"}, {"t", "pos"})
            times.append(ck.number(join_key(wpath, "t"), wp["t"], nonnegative=True))
            positions.append(ck.vector(join_key(wpath, "pos"), wp["pos"], p))
        if any(b <= a for a, b in zip(times, times[1:])):
            ck.fail(join_key(path, "waypoints"), "times must be strictly increasing")
        return Motion.from_waypoints(times, positions)
    if "start" not in raw:
        ck.fail(join_key(path, "start"), "missing required key (or give waypoints)")
    start = ck.vector(join_key(path, "start"), raw["start"], p)
    get = lambda key: ck.axis_vector(join_key(path, key), raw.get(key, 0.0), p)  # noqa: E731
    return Motion(start, get("velocity"), get("amplitude"), get("omega"), get("phase"))


def _pieces(ck: Checker, raw, section: str, what: str, keys, required, kinds):
    """(path, item, kind) of each piece of a list section (disturbance, faults), each a mapping of ``keys``."""
    if raw is None:
        return
    if not isinstance(raw, list):
        ck.fail(section, f"expected a list of {what}, got {describe(raw)}")
    for k, item in enumerate(raw):
        path = f"{section}[{k}]"
        item = ck.mapping(path, item, keys, required)
        yield path, item, ck.choice(join_key(path, "kind"), item["kind"], kinds)


def _window(ck: Checker, path: str, item) -> tuple[float, float]:
    """A piece's (start, until): start < t ≤ until, −∞ and +∞ where not given."""
    start = ck.number(join_key(path, "start"), item["start"]) if "start" in item else -np.inf
    until = ck.number(join_key(path, "until"), item["until"]) if "until" in item else np.inf
    if until <= start:
        ck.fail(join_key(path, "until"), f"must be after start ({start}), got {until}")
    return start, until


def disturbance_section(ck: Checker, raw, n: int, p: int) -> tuple[DisturbancePiece, ...]:
    """The ``disturbance`` list: pieces of a kind (sine, constant, step, gaussian) with that kind's parameters
    per axis, on some robots (default all) over start < t ≤ until."""
    pieces = []
    for path, item, kind in _pieces(ck, raw, "disturbance", "pieces", PIECE_KEYS, {"kind"}, DISTURBANCE_KINDS):
        for key in set(item) & (PIECE_KEYS - {"kind", "robots", "start", "until"}):
            if key not in _PIECE_PARAMS[kind]:
                ck.fail(join_key(path, key), f"not a parameter of a {kind} piece "
                        f"(parameters: {', '.join(sorted(_PIECE_PARAMS[kind]))})")
        robots = item.get("robots", "all")
        robots = None if robots == "all" else _robot_indices(ck, join_key(path, "robots"), robots, n, allow_all=True)
        start, until = _window(ck, path, item)
        params = {key: ck.axis_vector(join_key(path, key), item[key], p)
                  for key in _PIECE_PARAMS[kind] - {"at"} if key in item}
        if kind == "gaussian" and "std" in params and np.any(params["std"] < 0):
            ck.fail(join_key(path, "std"), "must be non-negative")
        if kind == "step":
            params["at"] = ck.number(join_key(path, "at"), item.get("at", 0.0))
        pieces.append(DisturbancePiece(kind=kind, robots=robots, start=start, until=until, **params))
    return tuple(pieces)


def _robot_indices(ck: Checker, path: str, value, n: int, allow_all: bool) -> np.ndarray:
    """``all`` (if allowed) or a non-empty list of robot indices in 0..n−1: sorted unique indices."""
    if allow_all and value == "all":
        return np.arange(n)
    if not isinstance(value, list) or not value:
        expected = "'all' or a list of robot indices" if allow_all else "a non-empty list of robot indices"
        ck.fail(path, f"expected {expected}, got {describe(value)}")
    idx = [ck.number(f"{path}[{i}]", r, integer=True) for i, r in enumerate(value)]
    if any(i < 0 or i >= n for i in idx):
        ck.fail(path, f"robot indices must lie in 0..{n - 1}, got {idx}")
    return np.array(sorted(set(idx)))


def faults_section(ck: Checker, raw, n: int, p: int, outer: OuterConfig, l_auto: bool) -> tuple[FaultPiece, ...]:
    """The ``faults`` list; each robot_lost piece carries the ring of the robots that remain (``outer``: order,
    gains and, with ``l_auto``, the spacing of that many), and no fault may leave fewer working robots than a
    formation needs."""
    pieces = []
    keys = {"kind", "robots", "start", "until", "scale", "value"}
    for path, item, kind in _pieces(ck, raw, "faults", "fault pieces", keys, {"kind", "robots"}, FAULT_KINDS):
        for key in sorted(set(item) - {"kind", "robots", "start"} - _FAULT_PARAMS[kind]):
            ck.fail(join_key(path, key), f"not a key of a {kind} fault (keys: "
                    + ", ".join(["kind", "robots", "start", *sorted(_FAULT_PARAMS[kind])]) + ")")
        robots = _robot_indices(ck, join_key(path, "robots"), item["robots"], n, allow_all=kind != "robot_lost")
        start, until = _window(ck, path, item)
        params = {}
        if kind == "actuator_failure":
            scale = ck.axis_vector(join_key(path, "scale"), item.get("scale", 0.0), p)
            if np.any(scale < 0) or np.any(scale > 1):
                ck.fail(join_key(path, "scale"), f"expected factors in [0, 1], got {scale.tolist()}")
            params["scale"] = scale
        elif kind == "actuator_bias":
            if "value" not in item:
                ck.fail(join_key(path, "value"), "missing required key")
            params["value"] = ck.axis_vector(join_key(path, "value"), item["value"], p)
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
        l = auto_spacing(outer.R, remaining, p) if l_auto else outer.l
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


def _range(ck: Checker, path: str, value, *, positive: bool) -> tuple[float, float]:
    """[lo, hi] with lo ≤ hi (both > 0, or ≥ 0)."""
    if not isinstance(value, list) or len(value) != 2:
        ck.fail(path, f"expected [low, high], got {describe(value)}")
    lo, hi = (ck.number(f"{path}[{k}]", v, positive=positive, nonnegative=not positive) for k, v in enumerate(value))
    if lo > hi:
        ck.fail(path, f"expected low ≤ high, got {value}")
    return lo, hi


def randomize_section(ck: Checker, raw, n: int, m: int, q0=None, target0=None,
                      divergence_distance: float = np.inf, mass=None) -> RandomizeConfig | None:
    """The randomize section; the values it can draw are held to the file's own limits (a start within
    divergence.distance of the target, a mass MuJoCo can compile), refused here rather than met at step 0."""
    config = _randomize_config(ck, raw, n, m)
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


def _randomize_config(ck: Checker, raw, n: int, m: int) -> RandomizeConfig | None:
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
