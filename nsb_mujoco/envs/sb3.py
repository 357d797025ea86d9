"""The batched escort env as a Stable-Baselines3 ``VecEnv`` (optional extra ``rl``): ``num_envs`` episodes in one
closed loop, stepped by one compiled call per step, where SB3's ``DummyVecEnv`` would step ``num_envs`` single
envs one after another in Python.

``EscortSB3VecEnv(num_envs, env_id=..., **keywords)`` takes a registered id's keywords (overridden by
``keywords``) or EscortEnv's keywords alone. SB3's conventions: ``reset()`` returns the observations only; an
episode that ends is reset in the same step (its ``infos[i]["terminal_observation"]`` holds its last
observation, ``"TimeLimit.truncated"`` whether it was cut by the time limit rather than terminated); episode
seeds come from ``seed(s)`` (env i's generator seeded ``s + i``, as ``DummyVecEnv``) and are drawn from each
env's generator after that, so a training is reproducible. Wrap it in SB3's ``VecMonitor`` for episode
statistics.
"""

from __future__ import annotations

import numpy as np
from gymnasium.utils import seeding

try:
    from stable_baselines3.common.vec_env.base_vec_env import VecEnv
except ImportError as err:  # pragma: no cover - the rl extra is optional
    raise ImportError('nsb_mujoco.envs.sb3 needs Stable-Baselines3, the rl extra: pip install -e ".[rl]" '
                      "(README, \"Reinforcement learning\")") from err

from ..errors import ScenarioError
from .core import EscortCore, episode_seed, registered_keywords


class EscortSB3VecEnv(VecEnv):
    """``num_envs`` escort episodes of one EscortCore behind SB3's VecEnv interface (module docstring)."""

    def __init__(self, num_envs: int = 8, env_id: str | None = None, **keywords):
        kw = registered_keywords(env_id, keywords)
        scenario = kw.pop("scenario", "paper_case1_2d")
        self.core = EscortCore(num_envs, scenario, **kw)
        super().__init__(self.core.B, self.core.observation_space, self.core.action_space)
        self._rngs = [seeding.np_random(None)[0] for _ in range(self.num_envs)]
        self._actions = None

    def reset(self):
        seeds = getattr(self, "_seeds", None) or [None] * self.num_envs
        self._rngs = [seeding.np_random(s)[0] if s is not None else rng for s, rng in zip(seeds, self._rngs)]
        if hasattr(self, "_reset_seeds"):
            self._reset_seeds()
        obs, _ = self.core.reset(seeds=[episode_seed(rng, None) for rng in self._rngs])
        return obs

    def step_async(self, actions) -> None:
        self._actions = actions

    def step_wait(self):
        obs, reward, terminated, truncated, _ = self.core.step(self._actions)
        reward = np.asarray(reward, dtype=np.float32).copy()  # a view of the info block, which a reset rewrites
        done = terminated | truncated
        infos = [{} for _ in range(self.num_envs)]
        if done.any():
            ended = np.flatnonzero(done)
            for b in ended:
                infos[b]["terminal_observation"] = obs[b].copy()
                infos[b]["TimeLimit.truncated"] = bool(truncated[b] and not terminated[b])
            obs, _ = self.core.reset(rows=ended, seeds=[episode_seed(self._rngs[b], None) for b in ended])
        return obs, reward, done.copy(), infos

    def close(self) -> None:
        pass

    def get_attr(self, attr_name, indices=None):
        value = None if attr_name == "render_mode" else getattr(self.core, attr_name)  # renders nothing
        return [value] * len(self._indices(indices))

    def set_attr(self, attr_name, value, indices=None) -> None:
        raise ScenarioError(f"set_attr({attr_name!r}): the envs of an EscortSB3VecEnv share one loop; make another")

    def env_method(self, method_name, *method_args, indices=None, **method_kwargs):
        raise ScenarioError(f"env_method({method_name!r}): the envs of an EscortSB3VecEnv share one loop")

    def env_is_wrapped(self, wrapper_class, indices=None):
        return [False] * len(self._indices(indices))

    def _indices(self, indices) -> list:
        if indices is None:
            return list(range(self.num_envs))
        return [indices] if isinstance(indices, int) else list(indices)
