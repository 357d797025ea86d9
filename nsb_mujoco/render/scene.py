"""The renderer of one scenario: offscreen frames of its MuJoCo model at given states (see :mod:`nsb_mujoco.render`).

It builds the scenario's model with :func:`nsb_mujoco.sim.model.build_spec` (less the floor plane, which it draws
itself), writes the given positions into ``qpos`` and the mocap bodies, frames them with its camera and draws;
it never steps the physics nor runs a controller.
"""

from __future__ import annotations

import collections
import math

import mujoco
import numpy as np

from ..checks import number
from ..errors import ScenarioError
from ..sim.model import build_spec
from .drawing import MAX_GRID_LINES, SceneGeoms, draw_caption, draw_scale_bar, font_scale, nice, trail_segments, xyz
from .opengl import gl_context

CAMERA_MODES = ("auto", "top", "follow", "free")
MAX_SIZE = 4096  # pixels per side of one tile
MAX_TRAIL_POINTS = 48  # per robot and frame; longer trails are subsampled

_TARGET_RGBA = np.array([0.85, 0.1, 0.1, 0.45], np.float32)
_SPHERE_R_RGBA = np.array([0.85, 0.1, 0.1, 0.07], np.float32)
_RING_RGBA = np.array([0.15, 0.15, 0.15, 0.75], np.float32)
_SAFETY_RGBA = np.array([0.45, 0.45, 0.45, 0.22], np.float32)
_SAFETY_LINE_RGBA = np.array([0.3, 0.3, 0.3, 0.6], np.float32)
_TRAIL_ALPHA = 1.0
_CIRCLE_SEGMENTS = 72


def check_size(width, height) -> tuple[int, int]:
    """(width, height) of a frame in pixels, each an integer in 16..MAX_SIZE, else ScenarioError."""
    for name, value in (("width", width), ("height", height)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not 16 <= value <= MAX_SIZE:
            raise ScenarioError(f"{name}: expected an integer number of pixels in 16..{MAX_SIZE}, got {value!r}")
    return int(width), int(height)


class Renderer:
    """Offscreen frames of one scenario's model from given states (see the module docstring)."""

    def __init__(self, scenario, width=640, height=480, camera="auto", trail_seconds=3.0):
        self.width, self.height = check_size(width, height)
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
        self._grid_step = nice(self.scenario.outer.R / 2)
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
        self._gl, self.backend = gl_context(self.width, self.height)
        self._con = mujoco.MjrContext(m, font_scale(self.height))
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._con)
        self.scene = mujoco.MjvScene(m, maxgeom=m.ngeom + n_decor)
        for flag in (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION,
                     mujoco.mjtRndFlag.mjRND_SKYBOX, mujoco.mjtRndFlag.mjRND_HAZE):
            self.scene.flags[flag] = 0
        self._decor = SceneGeoms(self.scene)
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
        q3 = xyz(np.asarray(q, dtype=float))
        target3 = xyz(np.asarray(target, dtype=float)[: self.p])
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
        return xyz(trail) if len(trail) >= 2 else None

    def _floor(self) -> None:
        """A flat slab at the floor's height and grid lines (fixed in the world) around the view."""
        cam, z = self.camera, self._floor_z
        if z is None:
            return
        if self.mode == "fixed":
            centre, reach = self.model.cam_pos[self.camera.fixedcamid, :2], 2.0 * float(self.model.stat.extent)
        else:
            centre, reach = np.array(cam.lookat[:2]), 1.5 * (float(cam.distance) + abs(cam.lookat[2] - z))
        self._decor.floor(centre, reach, z, self._grid_step)

    def _decorate(self, q3, target3, obstacles3, trail3) -> None:
        lw = self._line_width
        sphere = mujoco.mjtGeom.mjGEOM_SPHERE
        self._floor()
        if self.p == 2:
            ring = target3 + self._R * self._circle
            self._decor.lines(ring[:-1], ring[1:], _TARGET_RGBA, lw)
        else:
            self._decor.add(sphere, np.full(3, self._R), target3, _SPHERE_R_RGBA)
        for centre in obstacles3:
            self._decor.add(sphere, np.full(3, self._d), centre, _SAFETY_RGBA)
            if self.p == 2:
                ring = centre + self._d * self._circle
                self._decor.lines(ring[:-1], ring[1:], _SAFETY_LINE_RGBA, lw)
        self._decor.lines(q3[self._ring_from], q3[self._ring_to], _RING_RGBA, 1.5 * lw)
        if trail3 is not None:
            start, end, robot, age = trail_segments(trail3, 2.5 * self.metres_per_pixel)
            rgba = np.empty((len(start), 4), np.float32)
            rgba[:, :3] = self._robot_rgba[robot, :3]
            rgba[:, 3] = _TRAIL_ALPHA * (1.0 - age)  # the oldest part faint, the newest strong
            self._decor.lines(start, end, rgba, 1.5 * lw)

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
        obstacles3 = xyz(np.asarray(obstacles, dtype=float).reshape(-1, self.p))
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
        draw_caption(self._con, self.width, self.height, f"t = {float(t):.2f} s   {caption}".rstrip())
        self._scale_bar()
        mujoco.mjr_readPixels(self._pixels, None, self._rect, self._con)
        return np.flipud(self._pixels).copy()

    def scale_bar_length(self) -> tuple[float, int]:
        """The scale bar of the current view: (its length in m, a round number; its length in pixels), about
        15 to 35 % of the frame's width."""
        mpp = self.metres_per_pixel
        length = nice(0.15 * self.width * mpp)
        return length, int(round(length / mpp))

    def _scale_bar(self) -> None:
        """A white bar of a round length (scale_bar_length) on a dark box in the bottom-left corner, its length
        written after it (at the depth the camera looks at: metres_per_pixel)."""
        mpp = self.metres_per_pixel
        if not (math.isfinite(mpp) and mpp > 0):
            return
        draw_scale_bar(self._con, self.width, self.height, *self.scale_bar_length())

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


def probe(scenario, width=640, height=480, camera="auto") -> None:
    """Make and close one Renderer: RenderError without OpenGL, ScenarioError for a bad camera or size."""
    Renderer(scenario, width, height, camera).close()

