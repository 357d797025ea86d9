"""Held-out evaluation of policies on an escort env: the same episodes for every policy, their returns, and the
benchmark's metrics and verdict of each episode, so that a learned policy stands in one table with the
classical layers.

``evaluate(env_id, policy, seeds)`` rolls one episode per seed (``reset(seed=s)``: the scenario's draws of run
seed ``s``) in an env made with ``track_metrics=True``: the loop sums the metrics as it steps, with the code that
sums them in ``nsb-mujoco bench``, so an episode of a classical policy reads exactly as the bench's run of the
same seed. ``summarize`` reduces the episodes of one policy to a table row. A policy is a callable obs → action
with an optional ``reset()``; :func:`make_policy` gives ``zero``, ``random`` (seeded), the classical layers
(:func:`nsb_mujoco.envs.policies.make`) and any ``predict``-style model (Stable-Baselines3's).
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np

from ..errors import ScenarioError
from . import policies

HELD_OUT_SEEDS = tuple(range(1000, 1020))  # 20 evaluation episodes (training resets draw 31-bit seeds)
TABLE_METRICS = ("tracking_final", "radius_error_final", "spacing_error_final", "torque_peak", "control_variation")


class ZeroPolicy:
    name = "zero"

    def __init__(self, env):
        self.shape, self.dtype = env.action_space.shape, env.action_space.dtype

    def __call__(self, obs):
        return np.zeros(self.shape, dtype=self.dtype)


class RandomPolicy:
    """Uniform actions over the Box, from its own seeded generator (the same sequence at every ``reset``)."""

    name = "random"

    def __init__(self, env, seed: int = 0):
        self.space, self.seed = env.action_space, int(seed)
        self.reset()

    def reset(self) -> None:
        self.space.seed(self.seed)

    def __call__(self, obs):
        return self.space.sample()


class ModelPolicy:
    """A trained model with ``predict(obs, deterministic=True) -> (action, state)`` (Stable-Baselines3's API)."""

    def __init__(self, model, name: str = "learned"):
        self.model, self.name = model, name

    def __call__(self, obs):
        return self.model.predict(obs, deterministic=True)[0]


def make_policy(name, env, **options):
    """``zero``, ``random``, a classical policy (``irpd_smc`` … for force mode, ``nsb`` for velocity mode), or a
    model object with ``predict``."""
    if hasattr(name, "predict"):
        return ModelPolicy(name)
    if name == "zero":
        return ZeroPolicy(env)
    if name == "random":
        return RandomPolicy(env, options.get("seed", 0))
    return policies.make(name, env, **options)


def episode(env, policy, seed: int) -> dict:
    """One episode of ``policy`` from ``reset(seed=seed)``: its return, length, how it ended, and the bench's
    metrics and verdict (``env`` made with ``track_metrics=True``)."""
    if hasattr(policy, "reset"):
        policy.reset()
    obs, _ = env.reset(seed=int(seed))
    total, steps = 0.0, 0
    while True:
        obs, reward, terminated, truncated, info = env.step(policy(obs))
        total += float(reward)
        steps += 1
        if terminated or truncated:
            break
    return {"seed": int(seed), "return": total, "steps": steps, "terminated": bool(terminated),
            "diverged_reason": info["diverged_reason"], **env.unwrapped.episode_metrics()}


def evaluate(env_id: str, policy, seeds=HELD_OUT_SEEDS, **env_kwargs) -> list[dict]:
    """The episodes of ``policy`` on ``env_id`` with ``env_kwargs``, one per seed: a name or a model for
    :func:`make_policy`, or a policy itself (a callable obs → action, e.g. ``policies.make(...)`` of an env of
    the same id and keywords)."""
    env = gym.make(env_id, track_metrics=True, **env_kwargs)
    try:
        chosen = make_policy(policy, env) if isinstance(policy, str) or hasattr(policy, "predict") else policy
        return [episode(env, chosen, s) for s in seeds]
    finally:
        env.close()


def summarize(episodes: list[dict]) -> dict:
    """One table row of a policy's episodes: mean return and its standard error, success rate, the medians of
    TABLE_METRICS (over the episodes that have them; None if none has)."""
    if not episodes:
        raise ScenarioError("summarize: no episodes")
    returns = np.array([e["return"] for e in episodes])
    k = len(returns)
    row = {"episodes": k, "return_mean": float(returns.mean()),
           "return_se": float(returns.std(ddof=1) / math.sqrt(k)) if k > 1 else float("nan"),
           "success_rate": float(np.mean([bool(e.get("success")) for e in episodes])),
           "terminated": int(sum(e["terminated"] for e in episodes))}
    for key in TABLE_METRICS:
        values = [e[key] for e in episodes if e.get(key) is not None]
        row[key] = float(np.median(values)) if values else None
    return row
