"""PettingZoo ParallelEnv of the escort task: each robot is an agent (optional extra ``pettingzoo``).

``EscortParallelEnv(**kwargs)`` takes :class:`~nsb_mujoco.envs.escort.EscortEnv`'s keywords. Agents
``robot_0 … robot_{n−1}``; robot i's action is its own ``p`` entries of the env's action
(forces or desired velocities, in the same units). Its observation (``observation_structure``
names the slices) holds, in order: ``time``; its own measured ``q``, ``qdot`` and reference
``q_d``, ``qdot_d``, ``qddot_d``; its own NSB task errors ``radius_error``, ``ring_error``
(the ring edge ending at it) and ``obstacle_error`` (m,); ``target``, ``target_velocity``,
``obstacles``; and the other robots' measured positions ``others_q`` and velocities
``others_qdot`` (n − 1, p), in index order. ``state()`` is the env's global observation.

Rewards: with ``shared_reward=True`` (default) every agent gets the team reward (the env's);
otherwise robot i gets its own ``info["reward_robots"][i]``. The episode is the team's: a
termination or truncation ends it for all agents. Infos: robot i's entries of the per-robot
quantities, and the team's scalars.
"""

from __future__ import annotations

import functools

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from ..errors import ScenarioError
from .escort import PER_ROBOT_INFO, EscortEnv


class EscortParallelEnv(ParallelEnv):
    metadata = {"name": "nsb_mujoco_escort_v0", "render_modes": ["rgb_array", "human"], "render_fps": 1000,
                "is_parallelizable": True}

    def __init__(self, shared_reward: bool = True, **kwargs):
        if not isinstance(shared_reward, bool):
            raise ScenarioError(f"shared_reward: expected true or false, got {shared_reward!r}")
        self.env = EscortEnv(**kwargs)
        self.core = core = self.env.core
        self.shared_reward = shared_reward
        self.render_mode = self.env.render_mode
        self.metadata = {**self.metadata, **self.env.metadata}
        n, p, m = core.n, core.p, core.m
        self.possible_agents = [f"robot_{i}" for i in range(n)]
        self.agents = []
        self._index = {agent: i for i, agent in enumerate(self.possible_agents)}

        # per-agent observation: one gather of the global observation, index table (n, D_agent)
        st = core.observation_structure
        span = lambda key: np.arange(st[key].start, st[key].stop)  # noqa: E731
        own_edge = np.empty(n, dtype=int)
        own_edge[np.asarray(core.scenario.outer.ring_order)] = np.arange(n)  # ring position ending at robot i
        rows, self.observation_structure = [], {}
        for i in range(n):
            others = [j for j in range(n) if j != i]
            parts = [
                ("time", span("time")),
                *[(key, span(key).reshape(n, p)[i]) for key in ("q", "qdot", "q_d", "qdot_d", "qddot_d")],
                ("radius_error", span("radius_error")[[i]]),
                ("ring_error", span("ring_error")[[own_edge[i]]]),
                ("obstacle_error", span("obstacle_error").reshape(n, m)[i]),
                ("target", span("target")), ("target_velocity", span("target_velocity")),
                ("obstacles", span("obstacles")),
                ("others_q", span("q").reshape(n, p)[others].reshape(-1)),
                ("others_qdot", span("qdot").reshape(n, p)[others].reshape(-1)),
            ]
            rows.append(np.concatenate([idx for _, idx in parts]))
            if i == 0:
                start = 0
                for key, idx in parts:
                    self.observation_structure[key] = slice(start, start + len(idx))
                    start += len(idx)
        self._gather = np.stack(rows)
        low, high = core.observation_space.low[self._gather], core.observation_space.high[self._gather]
        self._observation_spaces = {agent: spaces.Box(low[i], high[i], dtype=np.float64)
                                    for i, agent in enumerate(self.possible_agents)}
        act = core.action_space
        self._action_spaces = {agent: spaces.Box(act.low[i * p:(i + 1) * p], act.high[i * p:(i + 1) * p],
                                                 dtype=np.float64)
                               for i, agent in enumerate(self.possible_agents)}
        self.state_space = core.observation_space
        self._state = None

    @functools.lru_cache(maxsize=None)
    def observation_space(self, agent):
        return self._observation_spaces[agent]

    @functools.lru_cache(maxsize=None)
    def action_space(self, agent):
        return self._action_spaces[agent]

    def state(self) -> np.ndarray:
        return self._state.copy()

    def _split(self, obs, info):
        per_agent = obs[self._gather]
        observations = {agent: per_agent[i] for i, agent in enumerate(self.agents)}
        infos = {agent: {key: (value[i].copy() if key in PER_ROBOT_INFO else value) for key, value in info.items()}
                 for i, agent in enumerate(self.agents)}
        return observations, infos

    def reset(self, seed=None, options=None):
        known = {k: v for k, v in (options or {}).items() if k == "initial_positions"}
        obs, info = self.env.reset(seed=seed, options=known)
        self.agents = list(self.possible_agents)
        self._state = obs
        return self._split(obs, info)

    def step(self, actions):
        core = self.core
        action = np.zeros((core.n, core.p))
        for agent, a in actions.items():
            if agent not in self._index:
                raise ScenarioError(f"actions: unknown agent {agent!r} (agents: {', '.join(self.possible_agents)})")
            action[self._index[agent]] = np.asarray(a, dtype=np.float64).reshape(core.p)
        obs, reward, terminated, truncated, info = self.env.step(action.reshape(-1))
        self._state = obs
        observations, infos = self._split(obs, info)
        robot_rewards = info["reward_robots"]
        rewards = {agent: (reward if self.shared_reward else float(robot_rewards[i]))
                   for i, agent in enumerate(self.agents)}
        terminations = {agent: terminated for agent in self.agents}
        truncations = {agent: truncated for agent in self.agents}
        if terminated or truncated:
            self.agents = []
        return observations, rewards, terminations, truncations, infos

    def render(self):
        return self.env.render()

    def close(self):
        self.env.close()


def parallel_env(**kwargs) -> EscortParallelEnv:
    """PettingZoo's conventional constructor name."""
    return EscortParallelEnv(**kwargs)
