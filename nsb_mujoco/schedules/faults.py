"""Faults as scenario features (the ``faults:`` list): what breaks, on which robots, when.

Kinds (``docs/scenarios.md`` has every key, unit and default):

* ``actuator_failure``: from ``start`` on, the listed robots' actuators deliver ``scale``
  times the clipped command (``scale`` 0: dead). Implemented as the actuator gain
  (``actuator_gainprm[:, 0]``, per simulation), so MuJoCo applies ``scale · clip(ctrl)``
  and ``actuator_force``, logged as ``tau_applied``, shows it;
* ``actuator_bias``: inside ``start < t ≤ until`` a constant force ``value`` is added to
  the listed robots' commands before MuJoCo clips them (the actuator's own offset);
* ``sensor_dropout``: inside the window the listed robots' measurements (position and
  velocity) are frozen at their last value;
* ``robot_lost``: from ``start`` on the listed robots leave the formation: the ring closes
  over the remaining robots (``l`` recomputed when ``auto``), the lost robots' actuators
  go dead, their commands and desired velocities are zero, and the metrics and the
  divergence bounds consider only the remaining robots (an actuator failure of every axis
  of a robot, gain 0, also takes it out of the divergence bounds).

A piece acts while ``start < t ≤ until`` (the disturbance's convention), evaluated at each
control step. This module holds the schedule only (no MuJoCo).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

FAULT_KINDS = ("actuator_failure", "actuator_bias", "sensor_dropout", "robot_lost")
RING_MINIMUM = 3  # working robots a formation (a ring) needs


def disabling(pieces, n: int, p: int):
    """The pieces that disable robots, in time order, as they act: (index of the piece, its start, the set of
    robots disabled once it and every piece that starts no later acted). A robot is disabled by a robot_lost
    piece, or once the product of its actuator_failure scales is 0 on some axis (a robot that cannot be pushed
    along an axis cannot be held to the task; stages.fault_state's rule). Both kinds last to the run's end."""
    gains = np.ones((n, p))
    lost = np.zeros(n, dtype=bool)
    order = sorted((pc.start, k) for k, pc in enumerate(pieces) if pc.kind in ("robot_lost", "actuator_failure"))
    for k, (start, index) in enumerate(order):
        pc = pieces[index]
        if pc.kind == "robot_lost":
            lost[pc.robots] = True
        else:
            gains[pc.robots] *= np.resize(np.asarray(pc.scale, dtype=float), p)
        if k + 1 < len(order) and order[k + 1][0] == start:
            continue  # pieces that start together act together
        yield index, start, set(np.flatnonzero(lost | (gains == 0.0).any(axis=1)).tolist())


def disabled_starts(pieces, n: int, p: int) -> np.ndarray:
    """(n,) the start of the piece from which each robot is disabled (−∞: from the run's start; NaN: never)."""
    starts = np.full(n, np.nan)
    for _, start, robots in disabling(pieces, n, p):
        for i in robots:
            if np.isnan(starts[i]):
                starts[i] = start
    return starts


@dataclass(frozen=True)
class FaultPiece:
    kind: str
    robots: np.ndarray  # robot indices it acts on
    start: float = -np.inf
    until: float = np.inf
    scale: np.ndarray | float = 0.0  # actuator_failure: (p,) factor on the clipped command
    value: np.ndarray | float = 0.0  # actuator_bias: (p,) force added to the command, N
    outer: object = None  # robot_lost: the outer layer's config once this piece (and earlier ones) acted

    def active(self, t: float) -> bool:
        return self.start < t <= self.until

    def describe(self) -> str:
        robots = ", ".join(map(str, self.robots.tolist()))
        what = {"actuator_failure": f"actuators of robot(s) {robots} scaled by {_fmt(self.scale)}",
                "actuator_bias": f"bias {_fmt(self.value)} N on the actuators of robot(s) {robots}",
                "sensor_dropout": f"measurements of robot(s) {robots} frozen",
                "robot_lost": f"robot(s) {robots} lost"}[self.kind]
        window = "" if np.isinf(self.start) else f" after t = {self.start:g} s"
        if np.isfinite(self.until):
            window += f" until t = {self.until:g} s"
        return what + window


def _fmt(x) -> str:
    x = np.atleast_1d(np.asarray(x, dtype=float))
    return f"{x[0]:g}" if np.all(x == x[0]) else "[" + ", ".join(f"{v:g}" for v in x) + "]"


class FaultSchedule:
    """The fault pieces of a scenario. The closed loop evaluates them at each control step of each batch
    row (:func:`nsb_mujoco.sim.stages.fault_state`, from the table of :mod:`nsb_mujoco.sim.state`)."""

    def __init__(self, pieces):
        self.pieces = tuple(pieces)
        self.has_gain = any(pc.kind in ("actuator_failure", "robot_lost") for pc in self.pieces)
        self.has_dropout = any(pc.kind == "sensor_dropout" for pc in self.pieces)
        self.has_lost = any(pc.kind == "robot_lost" for pc in self.pieces)

    def __bool__(self) -> bool:
        return bool(self.pieces)

    def events(self) -> list[tuple[float, str]]:
        """(start time, description) of every piece, in time order (−∞: from the start)."""
        return sorted(((pc.start, pc.describe()) for pc in self.pieces), key=lambda e: e[0])

