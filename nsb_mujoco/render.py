"""Offscreen rendering of logged runs: frames, tiled mp4/GIF videos and still PNGs, headless.

Rendering replays logged states: it builds the scenario's MuJoCo model with
:func:`nsb_mujoco.model.build_spec` (less the floor plane, which it draws itself), writes
the logged positions into ``qpos`` and the mocap bodies, and draws; it never steps the
physics nor runs a controller.

API (also used by the Gymnasium env's ``render_mode="rgb_array"`` and by the bench):

``Renderer(scenario, width=640, height=480, camera="auto", trail_seconds=3.0)``
    ``frame(q, target, obstacles, t, caption="", trail=None, distance=None) -> (height, width, 3) uint8``
    with ``q (n, p)``, ``target (p,)``, ``obstacles (m, p)``, ``trail (K, n, p)`` past
    positions, oldest first (``None``: the positions given to the previous ``frame``
    calls over the last ``trail_seconds``; an empty array: no trail); ``close()``.
    camera: ``"auto"`` (``"top"`` for 2D, ``"follow"`` for 3D), ``"top"`` (top-down,
    framing the formation and the circle of radius R), ``"follow"`` (oblique, centred
    on the target, framing the formation), ``"free"`` (``renderer.camera``, an
    ``MjvCamera`` you may move; starts at MuJoCo's default free camera) or the name of
    a camera of the model (``"iso"``). ``fit_distance(q, target, trail)``: the top or follow camera's
    distance that fits a state; ``frame(..., distance=d)`` draws at that distance instead, so that
    frames share one scale (``metres_per_pixel``, shown by the scale bar).
``render_video(runs, out_path, fps=30, speed=1.0, ...) -> Path``
    runs: a list of ``(label, scenario, arrays)``, arrays a mapping with at least ``t (T,)``,
    ``q (T, n, p)``, ``target (T, p)``, ``obstacles (T, m, p)`` (the ``trajectory.npz`` /
    ``Trajectory.row(b)`` layout). Several runs are tiled, one tile per run, in lockstep, at one
    scale (the top and follow cameras: every tile at the largest distance any tile needs).
``render_still(runs, out_path, time_s, ...) -> Path``: one PNG of the frame at ``time_s``.

What a frame shows: the robots (``ROBOT_COLOURS``), the target (red), the circle (2D)
or translucent sphere (3D) of radius R around it, the ring edges between neighbours
in ``outer.ring_order``, each obstacle with its safety distance d as a translucent
sphere, fading trails (line geoms), a caption with the time and the label, and a scale bar (bottom
left: a round length in metres at the depth the camera looks at).

OpenGL: the backend ``MUJOCO_GL`` names, else EGL, then OSMesa; if neither works, :class:`RenderError`
names what to install. Importing this module changes nothing: when the first frame's context works and
``MUJOCO_GL`` is unset, it is set to that backend, so that MuJoCo's own GL code later in the process uses
the same one.
"""

from __future__ import annotations

import collections
import itertools
import math
import os
import sys
from dataclasses import replace
from pathlib import Path

import mujoco
import numpy as np

from .checks import number
from .errors import OutputError, ScenarioError
from .sim.model import build_spec

CAMERA_MODES = ("auto", "top", "follow", "free")
VIDEO_SUFFIXES = (".mp4", ".gif")
MAX_SIZE = 4096  # pixels per side of one tile
MAX_TRAIL_POINTS = 48  # per robot and frame; longer trails are subsampled
MAX_GRID_LINES = 25  # per direction

_TARGET_RGBA = np.array([0.85, 0.1, 0.1, 0.45], np.float32)
_SPHERE_R_RGBA = np.array([0.85, 0.1, 0.1, 0.07], np.float32)
_RING_RGBA = np.array([0.15, 0.15, 0.15, 0.75], np.float32)
_SAFETY_RGBA = np.array([0.45, 0.45, 0.45, 0.22], np.float32)
_SAFETY_LINE_RGBA = np.array([0.3, 0.3, 0.3, 0.6], np.float32)
_TRAIL_ALPHA = 1.0
_EYE9 = np.eye(3).reshape(-1)
_ZERO3 = np.zeros(3)
_CIRCLE_SEGMENTS = 72
_TRAIL_SHADES = 8  # a trail fades in at least this many steps
_TRAIL_TURN = math.cos(math.radians(4.0))  # a trail point where the path turns less is dropped
_FLOOR_RGBA = np.array([0.93, 0.93, 0.93, 1.0], np.float32)
_GRID_RGBA = np.array([0.78, 0.78, 0.78, 1.0], np.float32)
_CAPTION_BOX = (0.1, 0.1, 0.1, 0.8)


class RenderError(RuntimeError):
    """Rendering cannot run here (no working OpenGL backend, no video encoder)."""


# ---------------------------------------------------------------- OpenGL backend

def _purge_opengl() -> None:
    """Forget PyOpenGL (its platform is fixed at import) so that another backend can load it."""
    for name in [m for m in sys.modules if m == "OpenGL" or m.startswith("OpenGL.")
                 or m.startswith("mujoco.egl") or m.startswith("mujoco.osmesa")]:
        del sys.modules[name]


def _context_class(backend: str):
    if backend == "glfw":
        from mujoco.glfw import GLContext
        return GLContext
    platform = os.environ.get("PYOPENGL_PLATFORM", "")
    if platform and platform.lower() != backend:
        _purge_opengl()  # an earlier backend failed in this process; let PyOpenGL load the other one
        os.environ["PYOPENGL_PLATFORM"] = backend
    if backend == "egl":
        from mujoco.egl import GLContext
    else:
        from mujoco.osmesa import GLContext
    return GLContext


_WORKING_BACKEND = None  # the backend that worked in this process; PyOpenGL stays bound to it


def _gl_context(width: int, height: int):
    """A current OpenGL context: MUJOCO_GL's backend, else EGL, else OSMesa."""
    global _WORKING_BACKEND
    wanted = os.environ.get("MUJOCO_GL", "").lower().strip()
    if _WORKING_BACKEND is not None:
        order = [_WORKING_BACKEND]
    else:
        order = [wanted] if wanted in ("egl", "osmesa", "glfw") else []
        order += [b for b in ("egl", "osmesa") if b not in order]
    failures = []
    for backend in order:
        try:
            ctx = _context_class(backend)(width, height)
            ctx.make_current()
        except Exception as err:  # noqa: BLE001 (each backend fails in its own way)
            failures.append(f"{backend}: {str(err).splitlines()[0] if str(err) else type(err).__name__}")
            continue
        _WORKING_BACKEND = backend
        os.environ.setdefault("MUJOCO_GL", backend)  # rendering has started: MuJoCo's GL code uses this one too
        return ctx, backend
    raise RenderError(
        "no OpenGL backend for offscreen rendering works (" + "; ".join(failures) + "); "
        "install EGL (Debian/Ubuntu: apt-get install libegl1 libgl1, Mesa or a GPU driver) "
        "or OSMesa (apt-get install libosmesa6), or set MUJOCO_GL=glfw on a machine with a display")


def _font_scale(height: int) -> int:
    for limit, scale in ((200, mujoco.mjtFontScale.mjFONTSCALE_50), (420, mujoco.mjtFontScale.mjFONTSCALE_100),
                         (800, mujoco.mjtFontScale.mjFONTSCALE_150)):
        if height <= limit:
            return int(scale)
    return int(mujoco.mjtFontScale.mjFONTSCALE_200)


def _nice(x: float) -> float:
    """The smallest of 1, 2, 2.5, 5 × 10^k that is ≥ x."""
    k = 10.0 ** math.floor(math.log10(x))
    return next(k * f for f in (1.0, 2.0, 2.5, 5.0, 10.0) if k * f >= x * (1 - 1e-12))


def _xyz(a: np.ndarray) -> np.ndarray:
    """Positions (..., p) as (..., 3), z = 0 in 2D."""
    a = np.asarray(a, dtype=float)
    if a.shape[-1] == 3:
        return a
    return np.concatenate([a, np.zeros(a.shape[:-1] + (3 - a.shape[-1],))], axis=-1)


def _check_size(width, height) -> tuple[int, int]:
    for name, value in (("width", width), ("height", height)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not 16 <= value <= MAX_SIZE:
            raise ScenarioError(f"{name}: expected an integer number of pixels in 16..{MAX_SIZE}, got {value!r}")
    return int(width), int(height)


# ---------------------------------------------------------------- one frame

class Renderer:
    """Offscreen frames of one scenario's model from given states (see the module docstring)."""

    def __init__(self, scenario, width=640, height=480, camera="auto", trail_seconds=3.0):
        self.width, self.height = _check_size(width, height)
        self.trail_seconds = number("trail_seconds", trail_seconds)
        self.scenario = scenario
        self.n, self.p = scenario.n, scenario.dim
        spec, moving = build_spec(scenario)
        # the scene's plane is drawn as many small textured quads, which software GL fills slowly
        # (and its texture makes the GL context slow to create): drop it from this render-only
        # model and draw a flat slab with grid lines instead (see _floor)
        floor = spec.geom("floor")
        self._floor_z = None if floor is None else float(floor.pos[2])
        material = "" if floor is None else floor.material
        if floor is not None:
            spec.delete(floor)
        if material and spec.material(material) is not None:
            texture = spec.material(material).textures[mujoco.mjtTextureRole.mjTEXROLE_RGB]
            spec.delete(spec.material(material))
            if texture and spec.texture(texture) is not None:
                spec.delete(spec.texture(texture))
        spec.visual.global_.offwidth, spec.visual.global_.offheight = self.width, self.height  # no bigger buffer
        spec.visual.quality.offsamples = 0  # no multisampling: software GL spends most of its time there
        spec.visual.quality.shadowsize = 0
        m = self.model = spec.compile()
        self._target_mocap = int(m.body("target_body").mocapid[0])
        self._grid_step = _nice(self.scenario.outer.R / 2)
        self.mode, camera_id = self._camera_mode(camera)
        self.data = mujoco.MjData(m)
        mujoco.mj_resetDataKeyframe(m, self.data, 0)

        obstacles = scenario.obstacles
        self._moving = np.array(moving, dtype=bool).reshape(-1)
        self._obstacle_mocap = np.array([m.body(f"obstacle{k}_body").mocapid[0] for k in range(len(obstacles))
                                         if self._moving[k]], dtype=int)
        self._static_body = np.array([m.body(f"obstacle{k}_body").id for k in range(len(obstacles))
                                      if not self._moving[k]], dtype=int)
        self._R, self._d = float(scenario.outer.R), float(scenario.outer.d)
        self.set_ring_order(scenario.outer.ring_order)
        angle = np.linspace(0.0, 2 * np.pi, _CIRCLE_SEGMENTS + 1)
        self._circle = np.stack([np.cos(angle), np.sin(angle), np.zeros_like(angle)], axis=1)
        self._line_width = max(1.0, self.height / 240.0)
        self._history = collections.deque(maxlen=4096)
        self._robot_rgba = m.geom_rgba[[m.geom(f"robot{i}_sphere").id for i in range(self.n)]].copy()

        n_decor = (self.n * (MAX_TRAIL_POINTS - 1) + self.n + _CIRCLE_SEGMENTS * (1 + len(obstacles))
                   + len(obstacles) + 2 * MAX_GRID_LINES + 8)
        self._gl = self._con = None
        self._gl, self.backend = _gl_context(self.width, self.height)
        self._con = mujoco.MjrContext(m, _font_scale(self.height))
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._con)
        self.scene = mujoco.MjvScene(m, maxgeom=m.ngeom + n_decor)
        for flag in (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION,
                     mujoco.mjtRndFlag.mjRND_SKYBOX, mujoco.mjtRndFlag.mjRND_HAZE):
            self.scene.flags[flag] = 0
        self._geoms = self.scene.geoms
        self.option = mujoco.MjvOption()
        self.camera = mujoco.MjvCamera()
        if camera_id >= 0:
            self.camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
            self.camera.fixedcamid = camera_id
        else:
            self.camera.type = mujoco.mjtCamera.mjCAMERA_FREE
            mujoco.mjv_defaultFreeCamera(m, self.camera)
        self._rect = mujoco.MjrRect(0, 0, self.width, self.height)
        self._pixels = np.empty((self.height, self.width, 3), dtype=np.uint8)
        fovy = math.radians(float(m.vis.global_.fovy))
        aspect = self.width / self.height
        self._tan_v = math.tan(fovy / 2)  # vertical half-angle of the free camera
        self._tan_h = self._tan_v * aspect
        self._sin_fit = math.sin(min(fovy / 2, math.atan(self._tan_h)))

    def _camera_mode(self, camera) -> tuple[str, int]:
        if not isinstance(camera, str):
            raise ScenarioError(f"camera: expected a name, got {camera!r}")
        if camera == "auto":
            return ("top" if self.p == 2 else "follow"), -1
        if camera in CAMERA_MODES:
            return camera, -1
        cam_id = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
        if cam_id < 0:
            names = [self.model.camera(i).name for i in range(self.model.ncam)]
            names = list(CAMERA_MODES) + [c for c in names if c not in CAMERA_MODES]
            raise ScenarioError(f"camera: unknown camera {camera!r}; expected one of {', '.join(names)}")
        return "fixed", cam_id

    # ------------------------------------------------------------ state → model

    def _set_state(self, q, target, obstacles) -> None:
        m, d, n, p = self.model, self.data, self.n, self.p
        q = np.asarray(q, dtype=float)
        if q.shape != (n, p):
            raise ValueError(f"q: expected shape {(n, p)}, got {q.shape}")
        d.qpos[:] = q.reshape(-1)
        d.mocap_pos[self._target_mocap, :p] = np.asarray(target, dtype=float)[:p]
        obstacles = np.asarray(obstacles, dtype=float).reshape(-1, p)
        if len(obstacles):
            if len(self._obstacle_mocap):
                d.mocap_pos[self._obstacle_mocap, :p] = obstacles[self._moving]
            if len(self._static_body):
                m.body_pos[self._static_body, :p] = obstacles[~self._moving]
        mujoco.mj_kinematics(m, d)
        mujoco.mj_camlight(m, d)

    def _view(self, q3: np.ndarray, target3: np.ndarray, trail3: np.ndarray | None):
        """(lookat, azimuth, elevation, distance) of the top or follow camera so that the robots, the circle of
        R and the trails fit; None for a fixed or free camera.

        Top: the bounding box of all of them. Follow: centred on the target, out to the
        farthest robot, or trail point within 1.6 times that (a long trail does not shrink
        the formation to a dot).
        """
        margin = 1.12
        r_robot = float(self.scenario.robot_radius)
        q3 = q3[np.isfinite(q3).all(axis=1)]
        if not len(q3):
            q3 = target3[None]
        if trail3 is not None:
            trail3 = trail3[np.isfinite(trail3).all(axis=1)]
        if self.mode == "top":
            points = q3 if trail3 is None else np.concatenate([q3, trail3])
            lo = np.minimum(points.min(axis=0) - r_robot, target3 - self._R)
            hi = np.maximum(points.max(axis=0) + r_robot, target3 + self._R)
            centre, half = (lo + hi) / 2, (hi - lo) / 2
            lookat = np.array([centre[0], centre[1], 0.0 if self.p == 2 else centre[2]])
            top_z = hi[2] if self.p == 3 else 0.0
            distance = max(half[1] / self._tan_v, half[0] / self._tan_h) * margin + (top_z - lookat[2])
            return lookat, 90.0, -90.0, float(distance)
        if self.mode == "follow":
            reach = max(self._R, float(np.linalg.norm(q3 - target3, axis=1).max()))
            if trail3 is not None and len(trail3):
                reach = min(1.6 * reach, max(reach, float(np.linalg.norm(trail3 - target3, axis=1).max())))
            return np.array(target3, dtype=float), 135.0, -30.0, float((reach + r_robot) / self._sin_fit * margin)
        return None

    def _state3(self, q, target, trail, t):
        """q, target (as 3-vectors) and the trail to draw (Renderer._trail) of a state given to frame()."""
        q3 = _xyz(np.asarray(q, dtype=float))
        target3 = _xyz(np.asarray(target, dtype=float)[: self.p])
        return q3, target3, self._trail(trail, q, t)

    def fit_distance(self, q, target, trail) -> float | None:
        """The camera distance (m) at which :meth:`frame` would show this state (trail (K, n, p) as frame's,
        explicit; an empty array: none), or None for a fixed or free camera. Tiles that share the largest one
        share one scale (:meth:`frame`'s ``distance``)."""
        if trail is None:
            raise ValueError("fit_distance: pass the trail explicitly (an empty array for none)")
        q3, target3, trail3 = self._state3(q, target, trail, 0.0)
        view = self._view(q3, target3, None if trail3 is None else trail3.reshape(-1, 3))
        return None if view is None else view[3]

    @property
    def metres_per_pixel(self) -> float:
        """How many metres one pixel spans at the depth of what the camera looks at (the top camera's look-at
        plane, the follow camera's target; for a fixed camera, at the target)."""
        if self.mode == "fixed":
            cam_id = self.camera.fixedcamid
            dist = float(np.linalg.norm(self.data.cam_xpos[cam_id] - self.data.mocap_pos[self._target_mocap]))
            return 2 * dist * math.tan(math.radians(float(self.model.cam_fovy[cam_id])) / 2) / self.height
        return 2 * float(self.camera.distance) * self._tan_v / self.height

    # ------------------------------------------------------------ decorations

    def _add(self, geom_type, size, pos, rgba) -> None:
        scn = self.scene
        if scn.ngeom >= scn.maxgeom:
            return
        mujoco.mjv_initGeom(self._geoms[scn.ngeom], geom_type, size, pos, _EYE9, rgba)
        scn.ngeom += 1

    def _add_lines(self, start: np.ndarray, end: np.ndarray, rgba: np.ndarray, width: float) -> None:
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

    def _trail(self, trail, q, t) -> np.ndarray | None:
        """Trail (K, n, 3) to draw, at most MAX_TRAIL_POINTS points, or None."""
        if trail is None:
            if self._history and t < self._history[-1][0] - 1e-9:
                self._history.clear()  # time went back: a new episode
            self._history.append((float(t), np.array(q, dtype=float)))
            while self._history and self._history[0][0] < t - self.trail_seconds - 1e-9:
                self._history.popleft()
            if self.trail_seconds <= 0 or len(self._history) < 2:
                return None
            trail = np.stack([h[1] for h in self._history])
        else:
            trail = np.asarray(trail, dtype=float)
            if trail.size == 0:
                return None
            if trail.ndim != 3 or trail.shape[1:] != (self.n, self.p):
                raise ValueError(f"trail: expected shape (K, {self.n}, {self.p}), got {trail.shape}")
        K = len(trail)
        if K > MAX_TRAIL_POINTS:
            trail = trail[np.linspace(0, K - 1, MAX_TRAIL_POINTS).round().astype(int)]
        return _xyz(trail) if len(trail) >= 2 else None

    def _floor(self) -> None:
        """A flat slab at the floor's height and grid lines (fixed in the world) around the view."""
        cam, z = self.camera, self._floor_z
        if z is None:
            return
        if self.mode == "fixed":
            centre, reach = self.model.cam_pos[self.camera.fixedcamid, :2], 2.0 * float(self.model.stat.extent)
        else:
            centre, reach = np.array(cam.lookat[:2]), 1.5 * (float(cam.distance) + abs(cam.lookat[2] - z))
        step = self._grid_step
        while 2 * reach / step > MAX_GRID_LINES - 1:
            step = _nice(step * 1.01)
        centre = np.round(centre / step) * step
        self._add(mujoco.mjtGeom.mjGEOM_BOX, np.array([1e3, 1e3, 0.01]), np.array([centre[0], centre[1], z - 0.01]),
                  _FLOOR_RGBA)
        k = np.arange(-(MAX_GRID_LINES // 2), MAX_GRID_LINES // 2 + 1) * step
        half = k[-1]
        zz = np.full(len(k), z + 0.002)
        start = np.concatenate([np.stack([centre[0] + k, np.full(len(k), centre[1] - half), zz], axis=1),
                                np.stack([np.full(len(k), centre[0] - half), centre[1] + k, zz], axis=1)])
        end = np.concatenate([np.stack([centre[0] + k, np.full(len(k), centre[1] + half), zz], axis=1),
                              np.stack([np.full(len(k), centre[0] + half), centre[1] + k, zz], axis=1)])
        self._add_lines(start, end, _GRID_RGBA, 1.0)

    def _decorate(self, q3, target3, obstacles3, trail3) -> None:
        lw = self._line_width
        sphere = mujoco.mjtGeom.mjGEOM_SPHERE
        self._floor()
        if self.p == 2:
            ring = target3 + self._R * self._circle
            self._add_lines(ring[:-1], ring[1:], _TARGET_RGBA, lw)
        else:
            self._add(sphere, np.full(3, self._R), target3, _SPHERE_R_RGBA)
        for centre in obstacles3:
            self._add(sphere, np.full(3, self._d), centre, _SAFETY_RGBA)
            if self.p == 2:
                ring = centre + self._d * self._circle
                self._add_lines(ring[:-1], ring[1:], _SAFETY_LINE_RGBA, lw)
        self._add_lines(q3[self._ring_from], q3[self._ring_to], _RING_RGBA, 1.5 * lw)
        if trail3 is not None:
            start, end, robot, age = _trail_segments(trail3, 2.5 * self.metres_per_pixel)
            rgba = np.empty((len(start), 4), np.float32)
            rgba[:, :3] = self._robot_rgba[robot, :3]
            rgba[:, 3] = _TRAIL_ALPHA * (1.0 - age)  # the oldest part faint, the newest strong
            self._add_lines(start, end, rgba, 1.5 * lw)

    # ------------------------------------------------------------ render

    def set_ring_order(self, order) -> None:
        """The ring whose edges the frames draw (a run's own: ring_order auto is taken from its starts)."""
        order = np.asarray(order, dtype=int)
        self._ring_from, self._ring_to = np.roll(order, 1), order

    def frame(self, q, target, obstacles, t, caption="", trail=None, distance=None) -> np.ndarray:
        """The (height, width, 3) uint8 image of the given state (see the module docstring). ``distance``: the
        top or follow camera's distance (m) instead of the one that fits this state (:meth:`fit_distance`), so
        that frames share one scale; the scale bar (bottom left) gives it."""
        if self._con is None:
            raise RuntimeError("Renderer.frame called after close()")
        self._set_state(q, target, obstacles)
        q3, target3, trail3 = self._state3(q, target, trail, t)
        obstacles3 = _xyz(np.asarray(obstacles, dtype=float).reshape(-1, self.p))
        view = self._view(q3, target3, None if trail3 is None else trail3.reshape(-1, 3))
        if view is not None:
            cam = self.camera
            cam.lookat[:], cam.azimuth, cam.elevation, cam.distance = view
            if distance is not None:
                cam.distance = float(distance)
        mujoco.mjv_updateScene(self.model, self.data, self.option, None, self.camera,
                               mujoco.mjtCatBit.mjCAT_ALL, self.scene)
        self._decorate(q3, target3, obstacles3, trail3)
        self._gl.make_current()
        mujoco.mjr_render(self._rect, self.scene, self._con)
        self._caption(f"t = {float(t):.2f} s   {caption}".rstrip())
        self._scale_bar()
        mujoco.mjr_readPixels(self._pixels, None, self._rect, self._con)
        return np.flipud(self._pixels).copy()

    def scale_bar_length(self) -> tuple[float, int]:
        """The scale bar of the current view: (its length in m, a round number; its length in pixels), about
        15 to 35 % of the frame's width."""
        mpp = self.metres_per_pixel
        length = _nice(0.15 * self.width * mpp)
        return length, int(round(length / mpp))

    def _caption(self, text: str) -> None:
        """White text on a dark box in the top-left corner (MuJoCo's own font)."""
        con = self._con
        widths = np.asarray(con.charWidth)
        text = "".join(c if ord(c) < len(widths) and widths[ord(c)] > 0 else "?" for c in text)
        h = int(con.charHeight)
        pad = max(2, h // 5)
        w = int(sum(int(widths[ord(c)]) for c in text))
        box = mujoco.MjrRect(0, self.height - h - 2 * pad, min(w + 3 * pad, self.width), h + 2 * pad)
        mujoco.mjr_rectangle(box, *_CAPTION_BOX)
        # mjr_text places the bottom-left of the text cell relative to the last viewport: the box
        mujoco.mjr_text(mujoco.mjtFont.mjFONT_NORMAL, text, con, pad / box.width, pad / box.height, 1.0, 1.0, 1.0)

    def _scale_bar(self) -> None:
        """A white bar of a round length (scale_bar_length) on a dark box in the bottom-left corner, its length
        written after it (at the depth the camera looks at: metres_per_pixel)."""
        mpp = self.metres_per_pixel
        if not (math.isfinite(mpp) and mpp > 0):
            return
        length, pixels = self.scale_bar_length()
        con = self._con
        widths = np.asarray(con.charWidth)
        label = f"{length:g} m"
        h = int(con.charHeight)
        pad = max(2, h // 5)
        text_width = int(sum(int(widths[ord(c)]) for c in label))
        box = mujoco.MjrRect(0, 0, min(pixels + text_width + 4 * pad, self.width), h + 2 * pad)
        mujoco.mjr_rectangle(box, *_CAPTION_BOX)
        mujoco.mjr_text(mujoco.mjtFont.mjFONT_NORMAL, label, con, (pixels + 3 * pad) / box.width, pad / box.height,
                        1.0, 1.0, 1.0)
        thickness = max(2, self.height // 120)
        mujoco.mjr_rectangle(mujoco.MjrRect(2 * pad, pad + (h - thickness) // 2, pixels, thickness), 1.0, 1.0, 1.0, 1.0)

    def close(self) -> None:
        if self._con is not None:
            if self._gl is not None:
                with self._gl.as_current():
                    self._con.free()
            else:
                self._con.free()
            self._con = None
        if self._gl is not None:
            self._gl.free()
            self._gl = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __del__(self):
        try:
            self.close()
        except Exception:  # noqa: BLE001 (interpreter shutdown)
            pass


def _trail_segments(trail: np.ndarray, min_length: float):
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


# ---------------------------------------------------------------- runs → frames

def _check_runs(runs) -> list:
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
    checked = _check_runs(runs)
    fps, speed = number("fps", fps, positive=True), number("speed", speed, positive=True)
    t0 = min(r[2][0] for r in checked)
    t1 = max(r[2][-1] for r in checked)
    step = speed / fps
    return t0 + step * np.arange(int(math.floor((t1 - t0) / step + 1e-9)) + 1)


def _index(t: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Index of the last logged step at or before each time (the first one before the log starts)."""
    return np.clip(np.searchsorted(t, times + 1e-9, side="right") - 1, 0, len(t) - 1)


class _Tiles:
    """One Renderer per run; frames tiled in a grid (one row for up to three runs)."""

    def __init__(self, checked, width, height, camera, trail_seconds):
        self.runs = checked
        self.trail_seconds = number("trail_seconds", trail_seconds)
        self.width, self.height = _check_size(width, height)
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
            i = int(_index(t, np.array([time_s]))[0])
            trail = np.empty((0, r.n, r.p))
            if self.trail_seconds > 0:
                K = MAX_TRAIL_POINTS
                back = time_s - self.trail_seconds * (1.0 - np.arange(K) / (K - 1))
                trail = q[np.unique(np.minimum(_index(t, back), i))]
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


# ---------------------------------------------------------------- writers

class _GifWriter:
    """A GIF written frame by frame (Pillow's GIF blocks), so that it holds two frames, never the clip: the first
    frame whole, each later one only the rectangle that changed, each on a 255-colour palette of its own (fast
    octree quantization) whose 256th entry is transparent, which the pixels that did not change take (they
    compress to little); a frame equal to the one before lengthens that one. Frame k ends at k·1000/fps ms rounded
    to the GIF's centiseconds, so that the clip lasts what it should."""

    CLEAR = 255  # the palette index of "unchanged: show the frame before"

    def __init__(self, path: Path, fps: float):
        from PIL import GifImagePlugin, Image

        self._gif, self._image = GifImagePlugin, Image
        self._file = open(path, "wb")
        self._frame_ms = 1000.0 / fps
        self._count = 0  # frames appended
        self._previous = None  # the last frame appended (RGB)
        self._pending = None  # (P image, offset, first frame index, local palette): written once its duration is known

    def _palette_image(self, rgb: np.ndarray, unchanged: np.ndarray | None = None):
        """rgb on its own palette of CLEAR colours; pixels where ``unchanged`` is set take the index CLEAR."""
        image = self._image.fromarray(np.ascontiguousarray(rgb)).quantize(self.CLEAR,
                                                                          method=self._image.Quantize.FASTOCTREE)
        if unchanged is not None and unchanged.any():
            indices = np.asarray(image).copy()
            indices[unchanged] = self.CLEAR
            palette = image.getpalette()
            image = self._image.fromarray(indices, mode="P")
            image.putpalette(palette + [0, 0, 0] * (256 - len(palette) // 3))
        return image

    def append(self, image: np.ndarray) -> None:
        image = np.asarray(image, dtype=np.uint8)[..., :3]
        if self._previous is None:
            first = self._palette_image(image)
            header, _ = self._gif.getheader(first, None, {"loop": 0, "duration": self._frame_ms})
            self._file.write(b"".join(header))
            self._file.flush()
            self._pending = (first, (0, 0), 0, False)
        else:
            changed = np.any(image != self._previous, axis=2)
            if changed.any():
                rows, cols = np.flatnonzero(changed.any(axis=1)), np.flatnonzero(changed.any(axis=0))
                box = np.s_[rows[0]:rows[-1] + 1, cols[0]:cols[-1] + 1]
                self._flush()
                self._pending = (self._palette_image(image[box], ~changed[box]), (int(cols[0]), int(rows[0])),
                                 self._count, True)
        self._previous = image.copy()
        self._count += 1

    def _flush(self) -> None:
        """Write the pending frame, which lasts until the frame now appended (self._count)."""
        if self._pending is None:
            return
        image, offset, since, local = self._pending
        centiseconds = round(self._count * self._frame_ms / 10) - round(since * self._frame_ms / 10)
        params = {"duration": 10 * max(1, centiseconds)}
        if local:  # its own palette, CLEAR transparent, drawn over the frame before (disposal 1: keep it)
            params.update(include_color_table=True, transparency=self.CLEAR, disposal=1)
        self._file.write(b"".join(self._gif.getdata(image, offset, **params)))
        self._file.flush()  # on disk now: the process holds no written frame
        self._pending = None

    def close(self) -> None:
        try:
            self._flush()
            self._file.write(b";")
        finally:
            self._file.close()


class _Mp4Writer:
    def __init__(self, path: Path, fps: float):
        import imageio.v2 as iio2

        self._writer = iio2.get_writer(path, format="FFMPEG", mode="I", fps=fps, codec="libx264",
                                       pixelformat="yuv420p", quality=7, macro_block_size=1,
                                       ffmpeg_log_level="error", output_params=["-preset", "veryfast"])

    def append(self, image: np.ndarray) -> None:
        self._writer.append_data(image)

    def close(self) -> None:
        self._writer.close()


class VideoFile:
    """A video being written: frames go to the encoder as they come (an mp4 or a GIF holds none of the earlier
    ones in memory), into a hidden partial file that ``close()`` renames to ``path`` once the encoder
    has finished it. A write that fails is an OutputError naming the file, and nothing is left behind."""

    def __init__(self, path: Path, fps: float):
        self.path = Path(path)
        self.partial = self.path.with_name(f".{self.path.stem}.partial{self.path.suffix}")
        self.frames = 0
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._writer = self._guard(lambda: (_GifWriter if self.path.suffix.lower() == ".gif" else _Mp4Writer)(
            self.partial, float(fps)))

    def _guard(self, write):
        try:
            return write()
        except (OSError, RuntimeError, ValueError) as err:  # imageio and its ffmpeg pipe report write failures so
            self.abort()
            raise OutputError(f"cannot write {self.path}: writing the video failed "
                              f"({str(err).splitlines()[0] if str(err) else type(err).__name__})") from None

    def append(self, image: np.ndarray) -> None:
        self._guard(lambda: self._writer.append(image))
        self.frames += 1

    def close(self) -> Path:
        """Finish the file (the encoder writes its end here: a full disk shows now, if not before)."""
        writer, self._writer = self._writer, None
        if writer is not None:
            self._guard(writer.close)
            self._guard(lambda: os.replace(self.partial, self.path))
        return self.path

    def abort(self) -> None:
        """Drop the partial file (an error, or an interrupt)."""
        writer, self._writer = self._writer, None
        if writer is not None:
            try:
                writer.close()
            except (OSError, RuntimeError, ValueError):
                pass
        self.partial.unlink(missing_ok=True)


def ffmpeg_available() -> tuple[bool, str]:
    """Whether imageio can write mp4 (the ffmpeg of the imageio-ffmpeg wheel), and why not."""
    try:
        import imageio_ffmpeg

        imageio_ffmpeg.get_ffmpeg_exe()
    except (ImportError, RuntimeError, OSError) as err:
        return False, str(err).splitlines()[0] if str(err) else type(err).__name__
    return True, ""


def check_out_path(out_path, suffixes=VIDEO_SUFFIXES) -> Path:
    """``out_path`` as a Path if it ends in one of ``suffixes``, else ScenarioError."""
    path = Path(out_path)
    if path.suffix.lower() not in suffixes:
        raise ScenarioError(f"{out_path}: expected a file name ending in {' or '.join(suffixes)}")
    if path.is_dir():
        raise ScenarioError(f"{out_path}: is a directory; expected a file name ending in {' or '.join(suffixes)}")
    return path


def iter_frames(runs, times, width=640, height=480, camera="auto", trail_seconds=3.0):
    """Yield the (tiled) frame at each simulated time of ``times`` (e.g. :func:`frame_times`).

    Each frame is ``(rows·height, cols·width, 3)`` uint8: one tile per run, one row for up
    to three runs, a square-ish grid beyond. The trail of a tile is its logged positions
    over the last ``trail_seconds`` (at most MAX_TRAIL_POINTS samples).
    """
    tiles = _Tiles(_check_runs(runs), width, height, camera, trail_seconds)
    try:
        for time_s in np.atleast_1d(np.asarray(times, dtype=float)):
            yield tiles.frame(float(time_s))
    finally:
        tiles.close()


def tiled_size(n_runs: int, width=640, height=480) -> tuple[int, int]:
    """(width, height) in pixels of the frames of n_runs tiles."""
    cols = n_runs if n_runs <= 3 else math.ceil(math.sqrt(n_runs))
    return cols * int(width), math.ceil(n_runs / cols) * int(height)


def render_video(runs, out_path, fps=30, speed=1.0, width=640, height=480, camera="auto",
                 trail_seconds=3.0, progress=None) -> Path:
    """Write the runs as a video (tiled in lockstep for several runs); returns the path written.

    One frame every ``speed / fps`` s of simulated time (:func:`frame_times`). ``out_path``
    ends in .mp4 (H.264 through imageio and the ffmpeg of the imageio-ffmpeg wheel) or .gif;
    without ffmpeg an .mp4 request falls back to a GIF beside it (the returned path says
    which). ``progress(done, total)`` is called after each frame.
    """
    path = check_out_path(out_path, VIDEO_SUFFIXES)
    runs = list(runs)
    times = frame_times(runs, fps, speed)
    width, height = _check_size(width, height)
    if path.suffix.lower() == ".mp4":
        ok, _ = ffmpeg_available()
        if ok and (width % 2 or height % 2):
            raise ScenarioError(f"width, height: an mp4 (yuv420p) needs even sizes, got {width}x{height}")
        if not ok:
            path = path.with_suffix(".gif")
    frames = iter_frames(runs, times, width, height, camera, trail_seconds)
    first = next(frames)  # GL and camera errors before a file is opened
    video = VideoFile(path, float(fps))
    try:
        for k, image in enumerate(itertools.chain([first], frames)):
            video.append(image)
            if progress is not None:
                progress(k + 1, len(times))
        video.close()
    finally:
        frames.close()
        video.abort()  # after close(): nothing to drop
    return path




def probe(scenario, width=640, height=480, camera="auto") -> None:
    """Make and close one Renderer: RenderError without OpenGL, ScenarioError for a bad camera or size."""
    Renderer(scenario, width, height, camera).close()


def render_still(runs, out_path, time_s, width=640, height=480, camera="auto", trail_seconds=3.0) -> Path:
    """Write one PNG: the (tiled) frame at simulated time ``time_s``, as in the video; returns the path."""
    import imageio.v3 as iio

    path = check_out_path(out_path, (".png",))
    runs = list(runs)
    time_s = number("time_s", time_s)
    frames = iter_frames(runs, [time_s], width, height, camera, trail_seconds)
    try:
        image = next(frames)
    finally:
        frames.close()
    path.parent.mkdir(parents=True, exist_ok=True)
    iio.imwrite(path, image)
    return path
