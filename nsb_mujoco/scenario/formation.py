"""The formation's geometry that a scenario derives from its starts: the ring order and spacing of ``auto``, and
robots that start at one point."""

from __future__ import annotations

import math

import numpy as np


def auto_ring_order(q0: np.ndarray, target0: np.ndarray) -> np.ndarray:
    """``ring_order: auto`` of starts q0 (..., n, p) around the target's start (p,): in 2D the robots sorted by
    their angle around the target, in 3D index order; int64 (..., n)."""
    q0 = np.asarray(q0, dtype=float)
    if q0.shape[-1] == 2:
        rel = q0 - target0
        return np.argsort(np.arctan2(rel[..., 1], rel[..., 0]), axis=-1, kind="stable").astype(np.int64)
    return np.broadcast_to(np.arange(q0.shape[-2], dtype=np.int64), q0.shape[:-1]).copy()


def auto_spacing(R: float, n: int, p: int) -> float | None:
    """``outer.l: auto``, the spacing of n robots evenly on the circle (2D: the regular n-gon's side) or sphere
    (3D: the octahedron's edge for 6, the tetrahedron's for 4) of radius R; None for another count in 3D."""
    if p == 2:
        return 2.0 * R * math.sin(math.pi / n)
    if n == 6:
        return math.sqrt(2.0) * R  # octahedron
    if n == 4:
        return math.sqrt(8.0 / 3.0) * R  # tetrahedron
    return None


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
