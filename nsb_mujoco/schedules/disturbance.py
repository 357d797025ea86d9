"""External disturbances τ^d and measurement noise, as schedules of pieces.

A disturbance piece acts on all robots or on listed ones, inside the time window
``start < t ≤ until`` (``start`` defaults to −∞, ``until`` to +∞, so the paper's
"for t ≤ 40, then ..." is ``until: 40`` followed by ``start: 40``). Kinds:

* ``sine``: ``amplitude · sin(omega·t + phase)`` per axis (with ``phase = π/2`` a cosine);
* ``constant``: ``value``;
* ``step``: ``0`` before ``at``, ``value`` from ``at`` on;
* ``gaussian``: ``mean + std · N(0, 1)``, drawn per step, robot and axis from the
  run's seed.

The pieces add up. The plant is ``M q̈ + τ^d = τ``, so the simulator
applies ``qfrc_applied = −τ^d``.

Random numbers come from :class:`GaussianStream`: one generator per batch row,
seeded from ``(seed, stream)``, so that one run's numbers do not depend on the
batch it is in, and drawn in chunks so that the per-step cost is a slice.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

DISTURBANCE_KINDS = ("sine", "constant", "step", "gaussian")

# independent random streams of one run
STREAM_POSITION_NOISE = 1
STREAM_VELOCITY_NOISE = 2
STREAM_DISTURBANCE = 3


@dataclass(frozen=True)
class DisturbancePiece:
    kind: str
    robots: np.ndarray | None  # robot indices, or None for all
    start: float = -np.inf
    until: float = np.inf
    amplitude: np.ndarray | float = 0.0
    omega: np.ndarray | float = 0.0
    phase: np.ndarray | float = 0.0
    value: np.ndarray | float = 0.0
    at: float = 0.0
    mean: np.ndarray | float = 0.0
    std: np.ndarray | float = 0.0

    def active(self, t):
        """Whether the window holds each of the times t (a mask of t's shape)."""
        return (self.start < t) & (t <= self.until)

    def deterministic_force(self, t: np.ndarray):
        """The piece's force at times t (any shape): (*t.shape, p), or (p,) where it does not depend on t.
        Gaussian pieces give their mean."""
        if self.kind == "sine":
            return self.amplitude * np.sin(self.omega * t[..., None] + self.phase)
        if self.kind == "constant":
            return np.asarray(self.value, dtype=float)
        if self.kind == "step":
            return np.where(t[..., None] >= self.at, self.value, 0.0)
        return np.asarray(self.mean, dtype=float)


class GaussianStream:
    """Standard normal draws of shape (B, *shape) per call, one seeded generator per row."""

    def __init__(self, seeds, stream: int, shape: tuple[int, ...], chunk: int = 1024):
        self._shape = tuple(shape)
        self._stream = stream
        self._chunk = chunk
        self.reset(seeds=seeds)

    def _generator(self, seed) -> np.random.Generator:
        return np.random.default_rng(np.random.SeedSequence([int(seed), self._stream]))

    def reset(self, rows=None, *, seeds) -> None:
        """Restart the streams of batch rows ``rows`` (None: every row, one stream per seed) from ``seeds`` (one
        per row restarted); the rows' buffered numbers are redrawn."""
        if rows is None:
            self._generators = [self._generator(s) for s in seeds]
            self._buffer = np.empty((0, len(self._generators), *self._shape))
            self._next = 0
            return
        rest = len(self._buffer) - self._next
        for b, s in zip(np.atleast_1d(rows), seeds):
            self._generators[b] = self._generator(s)
            if rest:
                self._buffer[self._next:, b] = self._generators[b].standard_normal((rest, *self._shape))

    def draw(self) -> np.ndarray:
        if self._next == len(self._buffer):
            self._refill()
        out = self._buffer[self._next]
        self._next += 1
        return out

    def draw_many(self, count: int) -> np.ndarray:
        """The next ``count`` draws at once, (count, B, *shape): the same numbers as ``count`` calls of draw()."""
        out = np.empty((count, len(self._generators), *self._shape))
        filled = 0
        while filled < count:
            if self._next == len(self._buffer):
                self._refill()
            take = min(count - filled, len(self._buffer) - self._next)
            out[filled:filled + take] = self._buffer[self._next:self._next + take]
            self._next += take
            filled += take
        return out

    def peek(self, count: int) -> np.ndarray:
        """The next ``count`` draws, (count, B, *shape), without taking them (``advance`` does): the
        numbers ``draw_many(count)`` would give."""
        rest = len(self._buffer) - self._next
        if rest < count:
            more = -(-(count - rest) // self._chunk) * self._chunk
            fresh = np.stack([g.standard_normal((more, *self._shape)) for g in self._generators], axis=1)
            self._buffer = np.concatenate([self._buffer[self._next:], fresh], axis=0)
            self._next = 0
        return self._buffer[self._next:self._next + count]

    def advance(self, count: int) -> None:
        """Take ``count`` draws that ``peek`` showed."""
        self._next += count

    def _refill(self) -> None:
        self._buffer = np.stack([g.standard_normal((self._chunk, *self._shape)) for g in self._generators], axis=1)
        self._next = 0


class Disturbance:
    """τ^d of a batch at given times: ``forces(times)`` (T, B, n, p)."""

    def __init__(self, pieces, batch: int, n: int, p: int, seeds):
        self.pieces = tuple(pieces)
        self.batch, self.n, self.p = batch, n, p
        self._masks = [self._robot_mask(piece, n) for piece in self.pieces]
        self._gauss = (GaussianStream(seeds, STREAM_DISTURBANCE, (n, p))
                       if any(pc.kind == "gaussian" for pc in self.pieces) else None)

    def reset(self, rows=None, *, seeds) -> None:
        """The gaussian draws of batch rows ``rows`` (None: all) start again from ``seeds`` (GaussianStream.reset)."""
        if self._gauss is not None:
            self._gauss.reset(rows, seeds=seeds)

    @staticmethod
    def _robot_mask(piece: DisturbancePiece, n: int) -> np.ndarray:
        mask = np.zeros((n, 1))
        mask[slice(None) if piece.robots is None else piece.robots] = 1.0
        return mask

    def forces(self, times, peek: bool = False) -> np.ndarray:
        """τ^d (T, B, n, p) at physics-step times (T,) shared by the rows or (T, B) one per row. The gaussian
        stream gives one draw per time and row, active or not, so that a run's numbers do not depend on
        the windows of its pieces; with ``peek`` the draws are not taken (``advance(T)`` takes them)."""
        times = np.asarray(times, dtype=float)
        times = times[:, None] if times.ndim == 1 else times  # (T, B) or (T, 1): evaluated once per distinct clock
        T = len(times)
        normal = None
        if self._gauss is not None:
            normal = self._gauss.peek(T) if peek else self._gauss.draw_many(T)
        out = np.zeros((T, self.batch if normal is not None else times.shape[1], self.n, self.p))
        for piece, mask in zip(self.pieces, self._masks):
            active = piece.active(times)
            if not active.any():
                continue
            # one clock (a window's ascending times) or active throughout: the piece acts on one range of the
            # times, and its force is taken there only; else on all of them, masked
            at = np.flatnonzero(active.any(axis=1)) if times.shape[1] == 1 or active.all() else None
            one_range = at is not None and at[-1] - at[0] + 1 == len(at)
            span = slice(at[0], at[-1] + 1) if one_range else slice(None)
            force = piece.deterministic_force(times[span])
            if force.ndim > 1:  # (T, B or 1, p): one value per time
                force = force[:, :, None, :]
            if piece.kind == "gaussian":
                force = force + piece.std * normal[span]
            out[span] += mask * force if one_range else np.where(active[:, :, None, None], mask * force, 0.0)
        if out.shape[1] != self.batch:
            out = np.broadcast_to(out, (T, self.batch, self.n, self.p))
        return np.ascontiguousarray(out)

    def force(self, t) -> np.ndarray:
        """τ^d (B, n, p) at one time t (a scalar, or one per row (B,)); takes one gaussian draw."""
        return self.forces(np.asarray(t, dtype=float)[None])[0]

    def advance(self, count: int) -> None:
        """Take ``count`` physics steps of gaussian draws that ``forces(..., peek=True)`` showed."""
        if self._gauss is not None:
            self._gauss.advance(count)


class MeasurementNoise:
    """Seeded zero-mean Gaussian noise on the measured positions and velocities: the standard normal draws."""

    def __init__(self, position_std: float, velocity_std: float, batch: int, n: int, p: int, seeds):
        self.position_std = float(position_std)
        self.velocity_std = float(velocity_std)
        self._pos = (GaussianStream(seeds, STREAM_POSITION_NOISE, (n, p))
                     if self.position_std > 0 else None)
        self._vel = (GaussianStream(seeds, STREAM_VELOCITY_NOISE, (n, p))
                     if self.velocity_std > 0 else None)

    def reset(self, rows=None, *, seeds) -> None:
        """The noise of batch rows ``rows`` (None: all) starts again from ``seeds`` (GaussianStream.reset)."""
        for stream in (self._pos, self._vel):
            if stream is not None:
                stream.reset(rows, seeds=seeds)

    def draws(self, count: int, peek: bool = False) -> tuple[np.ndarray | None, np.ndarray | None]:
        """The standard normal draws of the next ``count`` steps, (count, B, n, p) for positions and for
        velocities (None where that noise is off): the measurement adds std × them. With ``peek`` they are
        not taken (``advance(count)`` takes them)."""
        return tuple(None if stream is None else (stream.peek(count) if peek else stream.draw_many(count))
                     for stream in (self._pos, self._vel))

    def advance(self, count: int) -> None:
        for stream in (self._pos, self._vel):
            if stream is not None:
                stream.advance(count)
