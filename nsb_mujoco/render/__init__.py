"""Offscreen rendering of logged runs: frames, tiled mp4/GIF videos and still PNGs, headless.

Rendering replays logged states: it builds the scenario's MuJoCo model with
:func:`nsb_mujoco.sim.model.build_spec` (less the floor plane, which it draws itself), writes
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

Modules: ``scene`` (:class:`Renderer`: one scenario's model at given states, framed by its camera), ``drawing`` (the
geoms and overlays a frame adds: floor grid, trails, caption, scale bar), ``opengl`` (the context and its
backend), ``tiles`` (runs checked, frame times, one renderer per run tiled at one scale) and ``video`` (mp4,
GIF and PNG files).
"""

from .drawing import MAX_GRID_LINES
from .opengl import RenderError
from .scene import CAMERA_MODES, MAX_SIZE, MAX_TRAIL_POINTS, Renderer, probe
from .tiles import frame_times, iter_frames, tiled_size
from .video import VIDEO_SUFFIXES, VideoFile, check_out_path, ffmpeg_available, render_still, render_video

__all__ = ["CAMERA_MODES", "MAX_GRID_LINES", "MAX_SIZE", "MAX_TRAIL_POINTS", "VIDEO_SUFFIXES", "RenderError",
           "Renderer", "VideoFile", "check_out_path", "ffmpeg_available", "frame_times", "iter_frames", "probe",
           "render_still", "render_video", "tiled_size"]
