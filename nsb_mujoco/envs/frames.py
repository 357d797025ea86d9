"""Frames of a scenario for the envs: the offscreen renderer, a trail of recent positions, a window for ``human``."""

from __future__ import annotations

import os
import sys

import numpy as np

from ..errors import ScenarioError


def _fail(message: str):
    raise ScenarioError(message)


def positive_int(name: str, value) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        _fail(f"{name}: expected a positive integer, got {value!r}")
    return int(value)


def display_available() -> bool:
    """Whether a window can be opened (an X11 or Wayland display on Linux; always on macOS and Windows)."""
    if sys.platform.startswith("linux") or "bsd" in sys.platform:
        return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    return True


def render_modes() -> list:
    return ["rgb_array", "human"] if display_available() else ["rgb_array"]


class FrameSource:
    """Frames of the scenario for an env: :class:`nsb_mujoco.render.Renderer` (made at the first
    frame), a trail of recent true positions, and a matplotlib window for ``human`` mode.

    Camera: ``camera_name`` is the renderer's camera (``"auto"``, ``"top"``, ``"follow"``,
    ``"free"`` or a camera of the model, ``"iso"``); ``camera_id`` a model camera by index
    (−1: the free camera); ``default_camera_config`` sets attributes of the free camera
    (``distance``, ``azimuth``, ``elevation``, ``lookat``), which it implies when no camera is named.
    """

    def __init__(self, scenario, model, render_mode, width, height, camera_name, camera_id,
                 default_camera_config, trail_seconds: float = 3.0):
        if render_mode is not None and render_mode not in ("rgb_array", "human"):
            _fail(f"render_mode: expected None, 'rgb_array' or 'human', got {render_mode!r}")
        if render_mode == "human" and not display_available():
            _fail("render_mode='human': no display found (DISPLAY and WAYLAND_DISPLAY are unset); "
                  "use render_mode='rgb_array'")
        self.width = positive_int("width", width)
        self.height = positive_int("height", height)
        cameras = [model.camera(i).name for i in range(model.ncam)]
        if camera_name is not None and camera_id is not None:
            _fail("camera_name and camera_id: give at most one of them")
        if camera_id is not None:
            if isinstance(camera_id, bool) or not isinstance(camera_id, (int, np.integer)) \
                    or not -1 <= camera_id < len(cameras):
                _fail(f"camera_id: expected -1 (free camera) or a camera index below {len(cameras)}, got {camera_id!r}")
            camera_name = "free" if camera_id == -1 else cameras[camera_id]
        modes = ("auto", "top", "follow", "free")
        if camera_name is not None and (not isinstance(camera_name, str) or camera_name not in modes + tuple(cameras)):
            _fail(f"camera_name: expected one of {', '.join(modes + tuple(cameras))}, got {camera_name!r}")
        config = {} if default_camera_config is None else default_camera_config
        if not isinstance(config, dict):
            _fail(f"default_camera_config: expected a mapping of camera attributes, got {config!r}")
        if config:
            if camera_name not in (None, "free"):
                _fail(f"default_camera_config: applies to the free camera, but camera_name is {camera_name!r} "
                      "(the renderer aims its other cameras itself)")
            camera_name = "free"
            allowed = ("distance", "azimuth", "elevation", "lookat")
            for key in config:
                if key not in allowed:
                    _fail(f"default_camera_config: unknown key {key!r} (keys: {', '.join(allowed)})")
        self.scenario = scenario
        self.render_mode = render_mode
        self.camera = camera_name or "auto"
        self.default_camera_config = dict(config)
        self.trail_seconds = float(trail_seconds)
        self.caption = scenario.name
        self._renderer = None
        self._window = None
        self._trail = None
        self._last_shown = -np.inf

    def start(self, q, dt: float) -> None:
        """A new episode: clear the trail; q (n, p) true positions."""
        if self.render_mode is None:
            return
        K = max(2, int(round(self.trail_seconds / dt)))
        self._trail = np.empty((K,) + np.shape(q))
        self._count = 0
        self._last_shown = -np.inf
        self.record(q)

    def record(self, q) -> None:
        """Append the true positions (n, p) of a new step to the trail (a ring buffer)."""
        if self._trail is None:
            return
        self._trail[self._count % len(self._trail)] = q
        self._count += 1

    def trail(self):
        """The last trail_seconds of positions, oldest first: (K, n, p)."""
        if self._trail is None:
            return None
        K, c = len(self._trail), self._count
        return self._trail[:c].copy() if c <= K else np.roll(self._trail, -(c % K), axis=0)

    def renderer(self):
        if self._renderer is None:
            from ..render import Renderer

            self._renderer = Renderer(self.scenario, width=self.width, height=self.height, camera=self.camera,
                                      trail_seconds=self.trail_seconds)
            camera = self._renderer.camera
            for key, value in self.default_camera_config.items():
                if key == "lookat":
                    camera.lookat[:] = value
                else:
                    setattr(camera, key, float(value))
        return self._renderer

    def frame(self, q, target, obstacles, t: float, ring_order=None) -> np.ndarray:
        """The (height, width, 3) uint8 frame of true positions q (n, p), target (p,), obstacles (m, p), with the
        edges of ``ring_order`` (the episode's ring; default the scenario's)."""
        trail = self.trail()
        renderer = self.renderer()
        if ring_order is not None:
            renderer.set_ring_order(ring_order)
        return renderer.frame(np.asarray(q), np.asarray(target), np.asarray(obstacles), float(t),
                                     caption=self.caption, trail=np.zeros((0,) + np.shape(q)) if trail is None
                                     else trail)

    def show(self, q, target, obstacles, t: float, force: bool = False, ring_order=None) -> None:
        """``human`` mode: draw the frame in a matplotlib window, at most 30 frames per simulated second."""
        if not force and t - self._last_shown < 1.0 / 30.0:
            return
        self._last_shown = t
        import matplotlib.pyplot as plt

        image = self.frame(q, target, obstacles, t, ring_order)
        if self._window is None:
            if not can_open_window():
                raise ScenarioError(f"render_mode='human': matplotlib's backend {plt.get_backend()!r} cannot open "
                                    "a window (set MPLBACKEND=TkAgg or QtAgg, or use render_mode='rgb_array')")
            fig, ax = plt.subplots(figsize=(self.width / 100, self.height / 100), dpi=100)
            ax.set_axis_off()
            fig.subplots_adjust(0, 0, 1, 1)
            self._window = (fig, ax.imshow(image))
            plt.show(block=False)
        else:
            self._window[1].set_data(image)
        self._window[0].canvas.draw_idle()
        plt.pause(1e-3)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if self._window is not None:
            import matplotlib.pyplot as plt

            plt.close(self._window[0])
            self._window = None


def can_open_window() -> bool:
    """Whether matplotlib's backend can open a window (``human`` render mode)."""
    import matplotlib

    return matplotlib.get_backend().lower().startswith(("qt", "tk", "gtk", "wx", "macosx"))
