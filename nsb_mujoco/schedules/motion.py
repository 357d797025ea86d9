"""Prescribed motion of the target and of moving obstacles.

A motion is data, evaluated at times ``t`` (seconds, any shape) to positions ``(*t.shape, p)`` and
velocities of the same shape. Two forms, one of them per motion:

* ``periodic`` (the paper's form), per axis: ``start + velocity·t + amplitude·sin(omega·t + phase)``;
* ``waypoints``: piecewise-linear through ``(t_k, pos_k)``, held at the first and last waypoint
  outside their time span.

Nothing here evaluates strings from a file: a motion is numbers only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Motion:
    start: np.ndarray
    velocity: np.ndarray
    amplitude: np.ndarray
    omega: np.ndarray
    phase: np.ndarray
    waypoint_times: np.ndarray | None = None  # (K,), strictly increasing
    waypoint_positions: np.ndarray | None = None  # (K, p)

    @classmethod
    def fixed(cls, position) -> "Motion":
        position = np.asarray(position, dtype=float)
        zero = np.zeros_like(position)
        return cls(position, zero, zero, zero, zero)

    @classmethod
    def from_waypoints(cls, times, positions) -> "Motion":
        positions = np.asarray(positions, dtype=float)
        zero = np.zeros(positions.shape[1])
        return cls(positions[0], zero, zero, zero, zero, np.asarray(times, dtype=float), positions)

    @property
    def moving(self) -> bool:
        if self.waypoint_times is not None:
            return bool(np.any(self.waypoint_positions != self.waypoint_positions[0]))
        return bool(np.any(self.velocity != 0) or np.any((self.amplitude != 0) & (self.omega != 0)))

    def reach(self, duration: float) -> float:
        """An upper bound on any coordinate's |position| over 0 ≤ t ≤ duration."""
        if self.waypoint_times is not None:
            return float(np.abs(self.waypoint_positions).max())
        return float((np.abs(self.start) + np.abs(self.velocity) * duration + np.abs(self.amplitude)).max())

    def position(self, t) -> np.ndarray:
        """Positions at times t: (p,) at a scalar time, (*t.shape, p) at an array of times."""
        t = np.asarray(t, dtype=float)
        if self.waypoint_times is not None:
            times, pos = self.waypoint_times, self.waypoint_positions
            return np.stack([np.interp(t, times, pos[:, a]) for a in range(pos.shape[1])], axis=-1)
        t = t[..., None]
        position = self.start + self.velocity * t
        if np.any(self.amplitude):  # the periodic part (a linear motion skips its sin)
            position = position + self.amplitude * np.sin(self.omega * t + self.phase)
        return position

    def velocity_at(self, t) -> np.ndarray:
        """Velocities at times t: (p,) at a scalar time, (*t.shape, p) at an array of times."""
        t = np.asarray(t, dtype=float)
        if self.waypoint_times is not None:
            times, pos = self.waypoint_times, self.waypoint_positions
            out = np.zeros(t.shape + (pos.shape[1],))
            if len(times) >= 2:
                inside = (t >= times[0]) & (t < times[-1])
                k = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 2)
                slope = (pos[k + 1] - pos[k]) / (times[k + 1] - times[k])[..., None]
                out = np.where(inside[..., None], slope, 0.0)
            return out
        t = t[..., None]
        if not np.any(self.amplitude * self.omega):  # no periodic part: the constant velocity at every time
            return self.velocity + np.zeros_like(t)
        return self.velocity + self.amplitude * self.omega * np.cos(self.omega * t + self.phase)
