"""Logged runs as frames: the runs checked against their scenarios, the frames' simulated times (all runs in
lockstep), and one :class:`~nsb_mujoco.render.scene.Renderer` per run, its frames tiled in a grid at one scale.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from ..checks import number
from ..errors import ScenarioError
from .scene import MAX_TRAIL_POINTS, Renderer, check_size


def check_runs(runs) -> list:
    """The runs as (label, scenario, t, q, target, obstacles (T, m, p)), each checked against its scenario
    (ScenarioError naming the run and what is wrong); a run's own ``ring_order`` goes into its scenario."""
    runs = list(runs)
    if not runs:
        raise ScenarioError("render: no runs to render")
    checked = []
    for label, scenario, arrays in runs:
        try:
            t = np.asarray(arrays["t"], dtype=float)
            q = np.asarray(arrays["q"], dtype=float)
            target = np.asarray(arrays["target"], dtype=float)
            obstacles = np.asarray(arrays["obstacles"], dtype=float)
        except KeyError as err:
            raise ScenarioError(f"render: run {label!r}: arrays lack {err.args[0]!r}") from None
        T, n, p = len(t), scenario.n, scenario.dim
        m = len(scenario.obstacles)
        want = {"q": (T, n, p), "target": (T, p), "obstacles": (T, m, p)}
        for key, value in (("q", q), ("target", target), ("obstacles", obstacles.reshape(T, -1, p)
                                                             if obstacles.size == 0 else obstacles)):
            if value.shape != want[key]:
                raise ScenarioError(f"render: run {label!r}: {key} has shape {value.shape}, expected {want[key]} "
                                    f"for scenario {scenario.name} ({n} robots, {p}D, {m} obstacles)")
        if T == 0:
            raise ScenarioError(f"render: run {label!r}: the log is empty")
        if T > 1 and not np.all(np.diff(t) > 0):
            raise ScenarioError(f"render: run {label!r}: t is not increasing")
        if "ring_order" in arrays:  # the run's own ring (ring_order auto: from its starts)
            order = np.asarray(arrays["ring_order"], dtype=int)
            if sorted(order.tolist()) != list(range(n)):
                raise ScenarioError(f"render: run {label!r}: ring_order {order.tolist()} is not a permutation of "
                                    f"0..{n - 1}")
            scenario = replace(scenario, outer=replace(scenario.outer, ring_order=order))
        checked.append((str(label), scenario, t, q, target, obstacles.reshape(T, m, p)))
    return checked


def frame_times(runs, fps=30, speed=1.0) -> np.ndarray:
    """Simulated time of each video frame: one every speed/fps s from the first logged step to the last.

    All runs share these times (lockstep); a run whose log ends earlier shows its last state.
    """
    checked = check_runs(runs)
    fps, speed = number("fps", fps, positive=True), number("speed", speed, positive=True)
    t0 = min(r[2][0] for r in checked)
    t1 = max(r[2][-1] for r in checked)
    step = speed / fps
    return t0 + step * np.arange(int(math.floor((t1 - t0) / step + 1e-9)) + 1)


def step_index(t: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Index of the last logged step at or before each time (the first one before the log starts)."""
    return np.clip(np.searchsorted(t, times + 1e-9, side="right") - 1, 0, len(t) - 1)


class Tiles:
    """One Renderer per run; frames tiled in a grid (one row for up to three runs)."""

    def __init__(self, checked, width, height, camera, trail_seconds):
        self.runs = checked
        self.trail_seconds = number("trail_seconds", trail_seconds)
        self.width, self.height = check_size(width, height)
        W, H = tiled_size(len(checked), self.width, self.height)
        self.cols, self.rows = W // self.width, H // self.height
        self.renderers = []
        try:
            for _, scenario, *_ in checked:
                self.renderers.append(Renderer(scenario, width, height, camera, trail_seconds))
        except BaseException:
            self.close()
            raise

    def frame(self, time_s: float) -> np.ndarray:
        """The tiled frame at time_s: every tile at one scale (the largest camera distance any tile needs, so
        that one metre spans the same pixels in each), each with its scale bar."""
        W, H = self.width, self.height
        canvas = np.full((self.rows * H, self.cols * W, 3), 255, dtype=np.uint8)
        states = []
        for (label, _, t, q, target, obstacles), r in zip(self.runs, self.renderers):
            i = int(step_index(t, np.array([time_s]))[0])
            trail = np.empty((0, r.n, r.p))
            if self.trail_seconds > 0:
                K = MAX_TRAIL_POINTS
                back = time_s - self.trail_seconds * (1.0 - np.arange(K) / (K - 1))
                trail = q[np.unique(np.minimum(step_index(t, back), i))]
            ended = len(t) > 1 and time_s - t[-1] > 1.5 * (t[-1] - t[0]) / (len(t) - 1)
            caption = f"{label} (log ends at {t[-1]:.2f} s)" if ended else label
            states.append((q[i], target[i], obstacles[i], t[i], caption, trail))
        fits = [r.fit_distance(q, target, trail) for r, (q, target, _, _, _, trail) in zip(self.renderers, states)]
        shared = max(fits) if len(fits) > 1 and None not in fits else None
        for j, (state, r) in enumerate(zip(states, self.renderers)):
            row, col = divmod(j, self.cols)
            canvas[row * H:(row + 1) * H, col * W:(col + 1) * W] = r.frame(*state, distance=shared)
        return canvas

    def close(self) -> None:
        for r in self.renderers:
            r.close()
        self.renderers = []


def iter_frames(runs, times, width=640, height=480, camera="auto", trail_seconds=3.0):
    """Yield the (tiled) frame at each simulated time of ``times`` (e.g. :func:`frame_times`).

    Each frame is ``(rows·height, cols·width, 3)`` uint8: one tile per run, one row for up
    to three runs, a square-ish grid beyond. The trail of a tile is its logged positions
    over the last ``trail_seconds`` (at most MAX_TRAIL_POINTS samples).
    """
    tiles = Tiles(check_runs(runs), width, height, camera, trail_seconds)
    try:
        for time_s in np.atleast_1d(np.asarray(times, dtype=float)):
            yield tiles.frame(float(time_s))
    finally:
        tiles.close()


def tiled_size(n_runs: int, width=640, height=480) -> tuple[int, int]:
    """(width, height) in pixels of the frames of n_runs tiles."""
    cols = n_runs if n_runs <= 3 else math.ceil(math.sqrt(n_runs))
    return cols * int(width), math.ceil(n_runs / cols) * int(height)

