"""Record an env's episodes to one video file, frames streamed to the encoder as the env steps.

``RecordEpisodes(env, "run.mp4", fps=30)`` wraps an env made with ``render_mode="rgb_array"``: at
``reset()`` and then at most ``fps`` times per simulated second it renders a frame and hands it to the
encoder at once, so an mp4's or a GIF's memory stays that of a frame or two however long the episodes
(render.VideoFile). The env's control period is often 1 ms: a frame per step would be a video
of 1000 frames per simulated second. Every episode goes into the one file; ``close()`` finishes it
(until then it is a hidden partial file beside it). Gymnasium's ``RecordVideo`` instead keeps every
frame of an episode in memory (about 0.9 GB for 1,000 frames of 640x480) and needs ``moviepy``.
"""

from __future__ import annotations

import gymnasium as gym

from ..errors import ScenarioError
from ..render import VIDEO_SUFFIXES, VideoFile, check_out_path


class RecordEpisodes(gym.Wrapper):
    """An env whose frames go to a video file while it steps (see the module's docstring)."""

    def __init__(self, env: gym.Env, path, fps: float = 30.0):
        super().__init__(env)
        if env.render_mode != "rgb_array":
            raise ScenarioError(f"RecordEpisodes: the env's render_mode must be 'rgb_array', got {env.render_mode!r}")
        if isinstance(fps, bool) or not isinstance(fps, (int, float)) or not 0 < fps <= 1000:
            raise ScenarioError(f"RecordEpisodes: fps: expected a number in (0, 1000], got {fps!r}")
        self.path = check_out_path(path, VIDEO_SUFFIXES)
        self.fps = float(fps)
        self.video: VideoFile | None = None
        self._next = 0.0  # the simulated time of the next frame

    @property
    def frames_written(self) -> int:
        return 0 if self.video is None else self.video.frames

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self._next = 0.0
        self._record(float(info["time"]))
        return obs, info

    def step(self, action):
        out = self.env.step(action)
        if float(out[4]["time"]) >= self._next - 1e-12:
            self._record(float(out[4]["time"]))
        return out

    def _record(self, t: float) -> None:
        if self.video is None:
            self.video = VideoFile(self.path, self.fps)
        self.video.append(self.env.render())
        self._next = t + 1.0 / self.fps

    def close(self):
        """Finish the video (if a frame was recorded), then close the env."""
        try:
            if self.video is not None:
                self.video.close()
        finally:
            super().close()
