"""A batched vector env: ``num_envs`` escort episodes as the rows of one ClosedLoop (B = num_envs).

Every step is one batched call of each stage of the closed loop for all rows, instead of
``num_envs`` env objects (``gym.make_vec(..., vectorization_mode="sync" | "async")``). It is the
registered ``vector_entry_point`` of the ids: ``gym.make_vec("nsb_mujoco/EscortPaper2D-v0", num_envs=64,
vectorization_mode="vector_entry_point")`` (also ``make_vec``'s default mode for these ids).

Each env resets itself when its episode ends (per-env autoreset, Gymnasium's
``AutoresetMode.NEXT_STEP``, the default of ``SyncVectorEnv``): the step that ends an episode
returns its last observation with ``terminated`` or ``truncated``; at the next ``step()`` that
env ignores its action and starts a new episode (``ClosedLoop.reset(rows)``: its physics, random
streams, controller state and reference restart while the other rows go on), returning the
new episode's first observation (``time`` 0), reward 0, both flags false and the info of a
reset. After that the rows run on their own clocks (target, obstacles, disturbances at each
row's time).

Seeding: ``reset(seed=s)`` gives env ``i`` a generator seeded ``s + i`` (Gymnasium's
``seeding.np_random``, as ``SyncVectorEnv`` seeds sub-env ``i``), and every episode of env ``i``
— the first and each autoreset one — draws its closed-loop seed and its initial spread
(``reset_noise_scale``) from that generator exactly as :meth:`EscortEnv.reset` does: the first
episode is ``EscortEnv.reset(seed=s + i)`` and episode ``k`` that of the ``k``-th following
``EscortEnv.reset()``, so the envs' episodes are those of ``SyncVectorEnv`` over ``EscortEnv``
step for step. ``reset()`` without a seed continues each env's generator.
``reset(options={"initial_positions": q0})`` ((n, p) or (num_envs, n, p)) applies to the
episodes that reset starts, not to the autoreset ones.
"""

from __future__ import annotations

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ..core.controllers.base import resets_single_rows
from ..errors import ScenarioError
from .core import CoreFaces, EscortCore, episode_seed
from .frames import FrameSource, render_modes


class EscortVectorEnv(CoreFaces, VectorEnv):
    """``num_envs`` rows of :class:`~nsb_mujoco.envs.escort.EscortEnv` in one batch; the same keywords.

    Per-env autoreset with ``AutoresetMode.NEXT_STEP`` (``metadata["autoreset_mode"]``): the step
    after env ``i``'s episode ends resets env ``i`` alone and returns its first observation, reward
    0, ``terminated`` and ``truncated`` false; env ``i``'s episodes are seeded ``s + i`` by
    ``reset(seed=s)`` and then from its own generator, as ``SyncVectorEnv`` of ``EscortEnv`` (see
    the module docstring). ``max_episode_steps`` (optional) truncates earlier than the scenario's
    duration. ``render()`` returns one frame per row.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": ["rgb_array"], "render_fps": 1000}

    def __init__(self, num_envs: int = 1, scenario="paper_case1_2d", *, max_episode_steps=None, render_mode=None,
                 width: int = 640, height: int = 480, camera_name=None, camera_id=None, default_camera_config=None,
                 **kwargs):
        self.core = core = EscortCore(num_envs, scenario, max_episode_steps=max_episode_steps, **kwargs)
        if not resets_single_rows(core.loop.controller):
            raise ScenarioError(f"inner_controller: {core.inner_controller!r} has no reset_rows(ids) (the controller "
                                "protocol of earlier releases), which the vector env's per-env autoreset needs: "
                                "write setup(batch, n, p, dt) and reset(rows=None) (see nsb_mujoco.core.controllers.base)")
        if getattr(getattr(core.loop, "faults", None), "has_lost", False):
            raise ScenarioError(f"{core.scenario.source}: robot_lost faults change the ring of every batch row at "
                                "once, so the vector env's rows cannot autoreset one by one; use "
                                "gym.make_vec(..., vectorization_mode='sync')")
        if render_mode not in (None, "rgb_array"):
            raise ScenarioError(f"render_mode: the vector env renders 'rgb_array' frames only, got {render_mode!r}")
        self.frames = [FrameSource(core.scenario, core.loop.sm.model, render_mode, width, height, camera_name,
                                   camera_id, default_camera_config) for _ in range(core.B)]
        self.num_envs = core.B
        self.render_mode = render_mode
        self.single_observation_space = core.observation_space
        self.single_action_space = core.action_space
        self.observation_space = batch_space(core.observation_space, self.num_envs)
        self.action_space = batch_space(core.action_space, self.num_envs)
        self.adopt(core)
        self.metadata = {**self.metadata, "render_modes": [m for m in render_modes() if m == "rgb_array"],
                         "render_fps": int(round(1.0 / core.dt))}
        self._rngs = None
        self._autoreset = np.zeros(self.num_envs, dtype=bool)  # envs that start a new episode at the next step

    def reset(self, *, seed=None, options=None):
        core, B = self.core, self.num_envs
        options = options or {}
        if not isinstance(options, dict):
            raise ScenarioError(f"reset options: expected a mapping, got {options!r}")
        mask = options.get("reset_mask")
        if mask is not None and not np.all(mask):
            raise ScenarioError("reset options: reset_mask: reset() starts every env (the envs reset themselves "
                                "when their episodes end, AutoresetMode.NEXT_STEP); omit reset_mask or pass all true")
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
            base = core.loop.starts(run_seeds) if q0 is None else q0
            scale = core.reset_noise_scale
            q0 = base + np.stack([rng.uniform(-scale, scale, base.shape[1:]) for rng in self._rngs])
        obs, info = core.reset(seeds=run_seeds, initial_positions=q0)
        self._autoreset[:] = False
        q = core.scene()[0]
        for b, frames in enumerate(self.frames):
            frames.start(q[b], core.dt)
        return obs, _with_masks(info)

    def _next_episodes(self, ids):
        """Closed-loop seeds and initial positions (or None) of new episodes of envs ids, drawn from
        their generators as ``EscortEnv.reset()`` (no seed) draws them."""
        core = self.core
        seeds = [episode_seed(self._rngs[b], None) for b in ids]
        if core.reset_noise_scale == 0:
            return seeds, None
        scale, base = core.reset_noise_scale, core.loop.starts(seeds)
        return seeds, np.stack([base[j] + self._rngs[b].uniform(-scale, scale, base.shape[1:])
                                for j, b in enumerate(ids)])

    def step(self, actions):
        core = self.core
        obs, reward, terminated, truncated, info = core.step(actions)
        if self._autoreset.any():  # the envs whose episodes ended at the last step start their next ones
            ids = np.flatnonzero(self._autoreset)
            seeds, q0 = self._next_episodes(ids)
            obs, info = core.reset(ids, seeds, q0)
            reward, (terminated, truncated) = core.last_reward(), core.flags()
        if self.render_mode is not None:
            q = core.scene()[0]
            for b, frames in enumerate(self.frames):
                if self._autoreset[b]:
                    frames.start(q[b], core.dt)
                else:
                    frames.record(q[b])
        self._autoreset = terminated | truncated
        return obs, reward, terminated, truncated, _with_masks(info)

    def render(self):
        if self.render_mode is None:
            return None
        q, target, obstacles, t = self.core.scene()
        loop = self.core.loop
        return tuple(frames.frame(q[b], target[b], obstacles[b], float(t[b]), loop.ring_order(b))
                     for b, frames in enumerate(self.frames))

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
