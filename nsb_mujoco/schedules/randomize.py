"""Per-seed draws of a scenario's ``randomize:`` section (Monte Carlo over seeds).

Each seed draws, from its own generator (stream STREAM_RANDOMIZE, so noise and disturbances keep theirs):

- the initial positions: ``jitter`` J adds a uniform offset in [−J, J] per robot and axis to the scenario's,
  or ``annulus`` [r_min, r_max] puts each robot at a uniform distance in that range from the target's
  start, in a uniform direction (on the circle in 2D, the sphere in 3D);
- ``mass`` [lo, hi]: a uniform multiplier of each robot's mass (model uncertainty: the laws never see it);
- ``disturbance`` [lo, hi]: one uniform multiplier of every disturbance piece;
- ``obstacle`` {obstacle, robot, fraction, at}: that obstacle moved (its whole motion shifted) onto robot's
  straight path from its drawn start to its place on the ring, ``fraction`` of the way; the place is the
  point at distance R from the target at time ``at`` in the direction of the start from the target's start.

The same seed gives the same draws for every controller. Pure numpy: no MuJoCo.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

STREAM_RANDOMIZE = 4  # beside the noise and disturbance streams (schedules.disturbance)


@dataclass(frozen=True)
class ObstaclePlacement:
    obstacle: int = 0  # which obstacle moves
    robot: int = 0  # onto whose path
    fraction: float = 0.5  # of the way from the start to the ring
    at: float = 0.0  # s: the target's time that fixes the robot's place on the ring


@dataclass(frozen=True)
class RandomizeConfig:
    jitter: float = 0.0  # m
    annulus: tuple | None = None  # (r_min, r_max), m
    mass: tuple | None = None  # (lo, hi) multipliers
    disturbance: tuple | None = None  # (lo, hi) multiplier
    obstacle: ObstaclePlacement | None = None


class Draws(NamedTuple):
    """The draws of B seeds."""

    initial_positions: np.ndarray  # (B, n, p)
    mass_scale: np.ndarray  # (B, n)
    disturbance_scale: np.ndarray  # (B,)
    obstacle_shift: np.ndarray  # (B, m, p): added to each obstacle's centre at every time


def draw(cfg: RandomizeConfig, seeds, q0: np.ndarray, target_start: np.ndarray, target_at: np.ndarray, R: float,
         obstacles0: np.ndarray) -> Draws:
    """The draws of ``seeds`` for the scenario's starts q0 (n, p), the target's start and its position at the
    placement's time (p,), R, and the obstacles' centres at t = 0 (m, p)."""
    q0 = np.asarray(q0, dtype=float)
    n, p = q0.shape
    m = len(obstacles0)
    B = len(seeds)
    starts, masses = np.repeat(q0[None], B, axis=0), np.ones((B, n))
    disturbance, shift = np.ones(B), np.zeros((B, m, p))
    for b, seed in enumerate(seeds):
        rng = np.random.default_rng(np.random.SeedSequence([int(seed), STREAM_RANDOMIZE]))
        if cfg.annulus is not None:
            direction = rng.normal(size=(n, p))
            direction /= np.linalg.norm(direction, axis=1, keepdims=True)
            starts[b] = target_start + direction * rng.uniform(*cfg.annulus, size=(n, 1))
        elif cfg.jitter:
            starts[b] = q0 + rng.uniform(-cfg.jitter, cfg.jitter, size=(n, p))
        if cfg.mass is not None:
            masses[b] = rng.uniform(*cfg.mass, size=n)
        if cfg.disturbance is not None:
            disturbance[b] = rng.uniform(*cfg.disturbance)
        if cfg.obstacle is not None:
            place = cfg.obstacle
            start = starts[b, place.robot]
            out = start - target_start
            slot = target_at + R * out / max(np.linalg.norm(out), 1e-12)
            shift[b, place.obstacle] = start + place.fraction * (slot - start) - obstacles0[place.obstacle]
    return Draws(starts, masses, disturbance, shift)


def draw_columns(cfg: RandomizeConfig, draws: Draws, b: int, obstacles0: np.ndarray) -> dict:
    """What row b drew, as results.csv columns (``draw_*``; lists as JSON-like text)."""
    def text(values):
        return "[" + ", ".join(f"{v:.6g}" for v in np.ravel(values)) + "]"

    out = {}
    if cfg.annulus is not None or cfg.jitter:
        out["draw_start"] = text(draws.initial_positions[b])
    if cfg.mass is not None:
        out["draw_mass_scale"] = text(draws.mass_scale[b])
    if cfg.disturbance is not None:
        out["draw_disturbance_scale"] = f"{draws.disturbance_scale[b]:.6g}"
    if cfg.obstacle is not None:
        k = cfg.obstacle.obstacle
        out["draw_obstacle"] = text(obstacles0[k] + draws.obstacle_shift[b, k])
    return out
