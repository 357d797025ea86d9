"""What a frame draws beyond the model's own geoms: line and shape geoms appended to an ``MjvScene`` (the floor
slab and its grid, the trails' segments) and the 2D overlays drawn on the rendered image (the caption, the
scale bar), with MuJoCo's own font.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

MAX_GRID_LINES = 25  # per direction

_EYE9 = np.eye(3).reshape(-1)
_ZERO3 = np.zeros(3)
_TRAIL_SHADES = 8  # a trail fades in at least this many steps
_TRAIL_TURN = math.cos(math.radians(4.0))  # a trail point where the path turns less is dropped
_FLOOR_RGBA = np.array([0.93, 0.93, 0.93, 1.0], np.float32)
_GRID_RGBA = np.array([0.78, 0.78, 0.78, 1.0], np.float32)
_CAPTION_BOX = (0.1, 0.1, 0.1, 0.8)


def nice(x: float) -> float:
    """The smallest of 1, 2, 2.5, 5 × 10^k that is ≥ x."""
    k = 10.0 ** math.floor(math.log10(x))
    return next(k * f for f in (1.0, 2.0, 2.5, 5.0, 10.0) if k * f >= x * (1 - 1e-12))


def xyz(a: np.ndarray) -> np.ndarray:
    """Positions (..., p) as (..., 3), z = 0 in 2D."""
    a = np.asarray(a, dtype=float)
    if a.shape[-1] == 3:
        return a
    return np.concatenate([a, np.zeros(a.shape[:-1] + (3 - a.shape[-1],))], axis=-1)


def font_scale(height: int) -> int:
    """MuJoCo's font scale for frames ``height`` pixels high."""
    for limit, scale in ((200, mujoco.mjtFontScale.mjFONTSCALE_50), (420, mujoco.mjtFontScale.mjFONTSCALE_100),
                         (800, mujoco.mjtFontScale.mjFONTSCALE_150)):
        if height <= limit:
            return int(scale)
    return int(mujoco.mjtFontScale.mjFONTSCALE_200)


class SceneGeoms:
    """Geoms appended to a scene after ``mjv_updateScene`` (as many as its ``maxgeom`` leaves room for)."""

    def __init__(self, scene: mujoco.MjvScene):
        self.scene = scene
        self._geoms = scene.geoms

    def add(self, geom_type, size, pos, rgba) -> None:
        scn = self.scene
        if scn.ngeom >= scn.maxgeom:
            return
        mujoco.mjv_initGeom(self._geoms[scn.ngeom], geom_type, size, pos, _EYE9, rgba)
        scn.ngeom += 1

    def lines(self, start: np.ndarray, end: np.ndarray, rgba: np.ndarray, width: float) -> None:
        """Line geoms start[i] → end[i]; rgba (4,) or (N, 4). Zero-length or non-finite ones are skipped."""
        rgba = np.broadcast_to(np.asarray(rgba, np.float32), (len(start), 4))
        seg = end - start
        keep = np.isfinite(seg).all(axis=1) & (np.einsum("ij,ij->i", seg, seg) > 1e-18)
        scn, geoms, line = self.scene, self._geoms, mujoco.mjtGeom.mjGEOM_LINE
        first = scn.ngeom
        idx = np.flatnonzero(keep)[: scn.maxgeom - first]
        for j, k in enumerate(idx):
            g = geoms[first + j]
            mujoco.mjv_initGeom(g, line, _ZERO3, _ZERO3, _EYE9, rgba[k])
            mujoco.mjv_connector(g, line, width, start[k], end[k])
        scn.ngeom = first + len(idx)

    def floor(self, centre: np.ndarray, reach: float, z: float, step: float) -> None:
        """A flat slab at height z and grid lines (fixed in the world, ``step`` apart or a wider round step, at
        most MAX_GRID_LINES per direction) out to ``reach`` around ``centre`` (x, y)."""
        while 2 * reach / step > MAX_GRID_LINES - 1:
            step = nice(step * 1.01)
        centre = np.round(centre / step) * step
        self.add(mujoco.mjtGeom.mjGEOM_BOX, np.array([1e3, 1e3, 0.01]), np.array([centre[0], centre[1], z - 0.01]),
                 _FLOOR_RGBA)
        k = np.arange(-(MAX_GRID_LINES // 2), MAX_GRID_LINES // 2 + 1) * step
        half = k[-1]
        zz = np.full(len(k), z + 0.002)
        start = np.concatenate([np.stack([centre[0] + k, np.full(len(k), centre[1] - half), zz], axis=1),
                                np.stack([np.full(len(k), centre[0] - half), centre[1] + k, zz], axis=1)])
        end = np.concatenate([np.stack([centre[0] + k, np.full(len(k), centre[1] + half), zz], axis=1),
                              np.stack([np.full(len(k), centre[0] + half), centre[1] + k, zz], axis=1)])
        self.lines(start, end, _GRID_RGBA, 1.0)


def trail_segments(trail: np.ndarray, min_length: float):
    """Line segments of trails (K, n, 3), oldest point first.

    A point is dropped when the path moved less than ``min_length`` (about a pixel or
    two) since the previous one, or when the path goes straight on through it (turn
    under ``_TRAIL_TURN``), except every K / _TRAIL_SHADES points, where the shade of the
    fading changes: a settled or straight trail is a few segments, not K − 1 (each line
    geom costs a draw call). Returns start (S, 3), end (S, 3), robot (S,) and age (S,) in
    [0, 1) of each segment's newer end (0 = now).
    """
    K, n = trail.shape[:2]
    path = trail.transpose(1, 0, 2)  # (n, K, 3)
    delta = np.diff(path, axis=1)  # (n, K−1, 3)
    step = np.linalg.norm(delta, axis=2)
    step = np.where(np.isfinite(step), step, 0.0)
    cum = np.concatenate([np.zeros((n, 1)), np.cumsum(step, axis=1)], axis=1)
    bucket = np.floor(cum / max(min_length, 1e-12))
    moved = bucket[:, 1:-1] != bucket[:, :-2]  # interior points 1 … K−2
    unit = np.divide(delta, step[..., None], out=np.zeros_like(delta), where=step[..., None] > 0)
    straight = np.einsum("nkc,nkc->nk", unit[:, :-1], unit[:, 1:]) > _TRAIL_TURN
    shade = (np.arange(1, K - 1) % max(1, (K - 1) // _TRAIL_SHADES)) == 0
    keep = np.ones((n, K), dtype=bool)
    keep[:, 1:-1] = moved & (~straight | shade)
    robot, index = np.nonzero(keep)  # row-major: robot by robot, in time order
    points = path[robot, index]
    same = robot[1:] == robot[:-1]
    return (points[:-1][same], points[1:][same], robot[1:][same],
            1.0 - index[1:][same] / (K - 1))


# ---------------------------------------------------------------- 2D overlays (after mjr_render)

def _text_width(con: mujoco.MjrContext, text: str) -> int:
    widths = np.asarray(con.charWidth)
    return int(sum(int(widths[ord(c)]) for c in text))


def _padding(con: mujoco.MjrContext) -> tuple[int, int]:
    """(the font's line height, the padding around text) in pixels."""
    h = int(con.charHeight)
    return h, max(2, h // 5)


def draw_caption(con: mujoco.MjrContext, width: int, height: int, text: str) -> None:
    """White text on a dark box in the top-left corner (characters the font lacks as ``?``)."""
    widths = np.asarray(con.charWidth)
    text = "".join(c if ord(c) < len(widths) and widths[ord(c)] > 0 else "?" for c in text)
    h, pad = _padding(con)
    box = mujoco.MjrRect(0, height - h - 2 * pad, min(_text_width(con, text) + 3 * pad, width), h + 2 * pad)
    mujoco.mjr_rectangle(box, *_CAPTION_BOX)
    # mjr_text places the bottom-left of the text cell relative to the last viewport: the box
    mujoco.mjr_text(mujoco.mjtFont.mjFONT_NORMAL, text, con, pad / box.width, pad / box.height, 1.0, 1.0, 1.0)


def draw_scale_bar(con: mujoco.MjrContext, width: int, height: int, length: float, pixels: int) -> None:
    """A white bar ``pixels`` long on a dark box in the bottom-left corner, ``length`` (m) written after it."""
    label = f"{length:g} m"
    h, pad = _padding(con)
    box = mujoco.MjrRect(0, 0, min(pixels + _text_width(con, label) + 4 * pad, width), h + 2 * pad)
    mujoco.mjr_rectangle(box, *_CAPTION_BOX)
    mujoco.mjr_text(mujoco.mjtFont.mjFONT_NORMAL, label, con, (pixels + 3 * pad) / box.width, pad / box.height,
                    1.0, 1.0, 1.0)
    thickness = max(2, height // 120)
    mujoco.mjr_rectangle(mujoco.MjrRect(2 * pad, pad + (h - thickness) // 2, pixels, thickness), 1.0, 1.0, 1.0, 1.0)
