"""A batched vector env: ``num_envs`` escort episodes as the rows of one ClosedLoop (B = num_envs).

Every step is one batched call of each stage of the closed loop for all rows, instead of
``num_envs`` env objects (``gym.make_vec(..., vectorization_mode="sync" | "async")``).

Episodes are synchronous: ``reset()`` starts every row at t = 0, and a row that terminates
early (divergence, collision) is frozen (its last observation, reward 0, its done flag) until
the next ``reset()``; truncation at the scenario's duration ends all rows at the same step.
This is Gymnasium's ``AutoresetMode.DISABLED``. Per-row autoreset is not offered because the
closed loop has one clock for all rows: the target's and obstacles' motion and the
disturbance schedule are evaluated at one time per step, so a row cannot restart at t = 0
while the others continue.

Row ``i`` of ``reset(seed=s)`` is the episode of ``EscortEnv.reset(seed=s + i)`` (the same
seeding as ``SyncVectorEnv``), stepped with the same actions.
"""

from __future__ import annotations

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .env import FrameSource, EscortCore, episode_seed, render_modes
from .errors import ScenarioError


class EscortVectorEnv(VectorEnv):
    """``num_envs`` rows of :class:`~nsb_mujoco.env.EscortEnv` in one batch; the same keywords.

    ``max_episode_steps`` (optional) truncates earlier than the scenario's duration.
    ``render()`` returns one frame per row.
    """

    metadata = {"autoreset_mode": AutoresetMode.DISABLED, "render_modes": ["rgb_array"], "render_fps": 1000}

    def __init__(self, num_envs: int = 1, scenario="paper_case1_2d", *, max_episode_steps=None, render_mode=None,
                 width: int = 640, height: int = 480, camera_name=None, camera_id=None, default_camera_config=None,
                 **kwargs):
        self.core = core = EscortCore(num_envs, scenario, **kwargs)
        if max_episode_steps is not None:
            if isinstance(max_episode_steps, bool) or not isinstance(max_episode_steps, (int, np.integer)) \
                    or max_episode_steps < 1:
                raise ScenarioError(f"max_episode_steps: expected a positive integer, got {max_episode_steps!r}")
            core.max_episode_steps = min(core.max_episode_steps, int(max_episode_steps))
        if render_mode not in (None, "rgb_array"):
            raise ScenarioError(f"render_mode: the vector env renders 'rgb_array' frames only, got {render_mode!r}")
        self.frames = [FrameSource(core.scenario, core.loop.sm.model, render_mode, width, height, camera_name,
                                   camera_id, default_camera_config) for _ in range(core.B)]
        self.num_envs = core.B
        self.render_mode = render_mode
        self.scenario = core.scenario
        self.single_observation_space = core.observation_space
        self.single_action_space = core.action_space
        self.observation_space = batch_space(core.observation_space, self.num_envs)
        self.action_space = batch_space(core.action_space, self.num_envs)
        self.observation_structure = core.observation_structure
        self.observation_shapes = core.observation_shapes
        self.action_scale, self.action_offset = core.action_scale, core.action_offset
        self.max_episode_steps = core.max_episode_steps
        self.metadata = {**self.metadata, "render_modes": [m for m in render_modes() if m == "rgb_array"],
                         "render_fps": int(round(1.0 / core.dt))}
        self._rngs = None

    @property
    def dt(self) -> float:
        return self.core.dt

    def split_observation(self, obs) -> dict:
        return self.core.split_observation(obs)

    def reset(self, *, seed=None, options=None):
        core, B = self.core, self.num_envs
        options = options or {}
        if not isinstance(options, dict):
            raise ScenarioError(f"reset options: expected a mapping, got {options!r}")
        mask = options.get("reset_mask")
        if mask is not None and not np.all(mask):
            raise ScenarioError("reset options: reset_mask: this vector env resets all rows together "
                                "(one clock for the batch); omit reset_mask or pass all true")
        if seed is None:
            seeds = [None] * B
        elif isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            seeds = [int(seed) + i for i in range(B)]
        else:
            seeds = list(seed)
            if len(seeds) != B:
                raise ScenarioError(f"reset seed: expected an integer or {B} seeds, got {len(seeds)}")
        if self._rngs is None or seed is not None:
            old = self._rngs or [None] * B
            self._rngs = [seeding.np_random(s)[0] if (s is not None or old[i] is None) else old[i]
                          for i, s in enumerate(seeds)]
        run_seeds = [episode_seed(rng, s) for rng, s in zip(self._rngs, seeds)]
        q0 = None
        if "initial_positions" in options:
            q0 = np.broadcast_to(np.asarray(options["initial_positions"], dtype=float), (B, core.n, core.p)).copy()
        if core.reset_noise_scale > 0:
            base = np.broadcast_to(core.scenario.initial_positions, (B, core.n, core.p)) if q0 is None else q0
            scale = core.reset_noise_scale
            q0 = base + np.stack([rng.uniform(-scale, scale, base.shape[1:]) for rng in self._rngs])
        obs, info = core.reset(run_seeds, q0)
        for b, frames in enumerate(self.frames):
            frames.start(core.s.q[b], core.dt)
        return obs, _with_masks(info)

    def step(self, actions):
        obs, reward, terminated, truncated, info = self.core.step(actions)
        for b, frames in enumerate(self.frames):
            frames.record(self.core.s.q[b])
        return obs, reward, terminated, truncated, _with_masks(info)

    def render(self):
        if self.render_mode is None:
            return None
        s = self.core.s
        return tuple(frames.frame(s.q[b], s.target, s.obstacles, s.t) for b, frames in enumerate(self.frames))

    def close_extras(self, **kwargs):
        for frames in self.frames:
            frames.close()


def _with_masks(info: dict) -> dict:
    """Gymnasium's vector info layout: each key (B, ...) with a boolean mask ``_key`` (B,)."""
    out = dict(info)
    B = len(next(iter(info.values())))
    for key in info:
        out[f"_{key}"] = np.ones(B, dtype=bool)
    return out
