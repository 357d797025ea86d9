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
  divergence bounds consider only the remaining robots.

A piece acts while ``start < t ≤ until`` (the disturbance's convention), evaluated at each
control step. This module holds the schedule only (no MuJoCo): ``FaultSchedule.at(t)``
gives the :class:`FaultState` the closed loop applies.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

FAULT_KINDS = ("actuator_failure", "actuator_bias", "sensor_dropout", "robot_lost")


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


@dataclass(frozen=True)
class FaultState:
    """The faults in effect at one control step, per batch row."""

    gain: np.ndarray  # (B, n, p) factor on each actuator's clipped command (1: healthy, 0: dead)
    bias: np.ndarray  # (B, n, p) force added to the command, N
    frozen: np.ndarray  # (B, n) bool: measurement held at its last value
    lost: np.ndarray  # (B, n) bool: robot removed from the formation
    outer: object = None  # the outer layer's config while robots are lost (every row alike), None: the scenario's

    @property
    def any_bias(self) -> bool:
        return bool(self.bias.any())

    @property
    def any_frozen(self) -> bool:
        return bool(self.frozen.any())

    @property
    def any_lost(self) -> bool:
        return bool(self.lost.any())


class FaultSchedule:
    """The fault pieces of a scenario for n robots in p dimensions.

    ``active(t, B)`` gives which pieces act in each batch row at time t (a float, or one time
    per row); ``state(active)`` the arrays to apply, computed once per distinct set of active pieces.
    """

    def __init__(self, pieces, n: int, p: int):
        self.pieces = tuple(pieces)
        self.n, self.p = n, p
        self._start = np.array([pc.start for pc in self.pieces], dtype=float)
        self._until = np.array([pc.until for pc in self.pieces], dtype=float)
        self._rows: dict = {}
        self._bounds = np.unique([b for pc in self.pieces for b in (pc.start, pc.until) if np.isfinite(b)])
        self.has_gain = any(pc.kind in ("actuator_failure", "robot_lost") for pc in self.pieces)
        self.has_dropout = any(pc.kind == "sensor_dropout" for pc in self.pieces)
        self.has_lost = any(pc.kind == "robot_lost" for pc in self.pieces)

    def __bool__(self) -> bool:
        return bool(self.pieces)

    def active(self, t, batch: int) -> np.ndarray:
        """(B, P) bool: piece j acts in row b at time t (start < t ≤ until)."""
        t = np.asarray(t, dtype=float)
        if t.ndim == 0:
            return np.broadcast_to((self._start < t) & (t <= self._until), (batch, len(self.pieces)))
        return (self._start < t[:, None]) & (t[:, None] <= self._until)

    def span(self, t: float) -> tuple[float, float]:
        """(a, b]: the times around t with the same active pieces as t (start < t ≤ until changes only
        as t passes a start or an until)."""
        i = int(np.searchsorted(self._bounds, t, side="left"))  # first bound ≥ t
        return (self._bounds[i - 1] if i else -np.inf), (self._bounds[i] if i < len(self._bounds) else np.inf)

    def state(self, active: np.ndarray) -> FaultState:
        keys, inverse = np.unique(active, axis=0, return_inverse=True)
        rows = [self._row(tuple(key.tolist())) for key in keys]  # one per distinct set of active pieces
        pick = lambda i: np.stack([r[i] for r in rows])[np.ravel(inverse)]  # noqa: E731
        outers = {id(r[4]) for r in rows}
        if len(outers) > 1:
            raise ValueError("robot_lost faults need every batch row on one clock")
        return FaultState(pick(0), pick(1), pick(2), pick(3), rows[0][4])

    def _row(self, key: tuple):
        """gain, bias, frozen, lost, outer config of one set of active pieces (cached)."""
        cached = self._rows.get(key)
        if cached is not None:
            return cached
        n, p = self.n, self.p
        gain, bias = np.ones((n, p)), np.zeros((n, p))
        frozen, lost = np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
        outer, latest = None, -np.inf
        for piece, on in zip(self.pieces, key):
            if not on:
                continue
            idx = piece.robots
            if piece.kind == "actuator_failure":
                gain[idx] *= piece.scale
            elif piece.kind == "actuator_bias":
                bias[idx] += piece.value
            elif piece.kind == "sensor_dropout":
                frozen[idx] = True
            else:  # robot_lost: the latest piece's config covers every robot lost up to then
                lost[idx] = True
                if outer is None or piece.start >= latest:
                    outer, latest = piece.outer, piece.start
        gain[lost] = 0.0
        bias[lost] = 0.0
        self._rows[key] = out = (gain, bias, frozen, lost, outer)
        return out

    def events(self) -> list[tuple[float, str]]:
        """(start time, description) of every piece, in time order (−∞: from the start)."""
        return sorted(((pc.start, pc.describe()) for pc in self.pieces), key=lambda e: e[0])
