"""PettingZoo environments of the escort task: each robot is an agent (optional extra ``pettingzoo``).

PettingZoo's entry points: ``parallel_env(**kwargs)`` (:class:`EscortParallelEnv`), ``env(**kwargs)`` (the AEC
form, order enforced) and ``raw_env(**kwargs)`` (the AEC form without that wrapper). They take
:class:`~nsb_mujoco.envs.escort.EscortEnv`'s keywords, ``shared_reward``, ``max_cycles`` (PettingZoo's
convention: the episode is truncated after that many steps; default: the scenario's duration) and ``env_id``
(a registered id whose keywords and episode length are the defaults: ``parallel_env(env_id=
"nsb_mujoco/Escort2D-v1")`` is the v1 task with its normalised float32 spaces and bounded reward). Agents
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
quantities, and the team's scalars. ``step`` needs an action for every live agent; a step before
``reset()`` or after the episode ended raises ``ScenarioError``. ``metadata["render_modes"]`` lists
``human`` only where a window can open (headless: ``rgb_array`` alone; ``render_mode="human"`` there
warns and draws nothing, so that PettingZoo's ``render_test`` runs).
"""

from __future__ import annotations

import functools

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from ..core.tasks import part_shape
from ..errors import ScenarioError
from .core import registered_keywords
from .escort import EscortEnv
from .frames import can_open_window, display_available


def human_possible() -> bool:
    """Whether render_mode='human' can show a window here."""
    return display_available() and can_open_window()


class EscortParallelEnv(ParallelEnv):
    metadata = {"name": "nsb_mujoco_escort_v0", "render_modes": ["rgb_array", "human"], "render_fps": 1000,
                "is_parallelizable": True}

    def __init__(self, shared_reward: bool = True, max_cycles: int | None = None, env_id: str | None = None,
                 **kwargs):
        if not isinstance(shared_reward, bool):
            raise ScenarioError(f"shared_reward: expected true or false, got {shared_reward!r}")
        registered_steps = None
        if env_id is not None:  # a registered version's keywords (and its episode length), overridden by kwargs
            from gymnasium.envs.registration import registry

            from .. import RENAMED_IDS

            kwargs = registered_keywords(env_id, kwargs)
            if env_id in RENAMED_IDS:
                from .renamed import warn_renamed

                warn_renamed(env_id)
            registered_steps = registry[env_id].max_episode_steps
        self._draws_nothing = kwargs.get("render_mode") == "human" and not human_possible()
        if self._draws_nothing:  # PettingZoo's render_test asks for human first, display or not
            from gymnasium import logger

            logger.warn("render_mode='human' without a display (or a windowing matplotlib backend): render() "
                        "draws nothing and returns None; use render_mode='rgb_array' for frames")
            kwargs = {**kwargs, "render_mode": None}
        self.env = EscortEnv(**kwargs)
        if max_cycles is None and registered_steps is not None and registered_steps < self.env.max_episode_steps:
            max_cycles = registered_steps
        if max_cycles is not None:  # the same env with a duration of max_cycles control periods
            if isinstance(max_cycles, bool) or not isinstance(max_cycles, (int, np.integer)) or max_cycles < 1:
                raise ScenarioError(f"max_cycles: expected a positive number of steps, got {max_cycles!r}")
            dt = self.env.dt
            self.env.close()
            self.env = EscortEnv(**{**kwargs, "overrides": [*kwargs.get("overrides", ()),
                                                            f"duration={int(max_cycles) * dt!r}"]})
        self.max_cycles = self.env.max_episode_steps
        core = self.core
        self.shared_reward = shared_reward
        self.render_mode = "human" if self._draws_nothing else self.env.render_mode
        modes = [m for m in self.env.metadata["render_modes"] if m != "human" or human_possible()]
        self.metadata = {**self.metadata, **self.env.metadata, "render_modes": modes}
        n, p, m = core.n, core.p, core.m
        if not {"time", "q", "qdot", "ring_error"} <= set(core.observation_structure):
            raise ScenarioError(f"task: the per-agent split reads the escort task's observation (time, q, qdot, "
                                f"ring_error: tasks escort and tracking), not the {core.task.name} task's")
        self.possible_agents = [f"robot_{i}" for i in range(n)]
        self.agents = []
        self._index = {agent: i for i, agent in enumerate(self.possible_agents)}

        # per-agent observation: one gather of the global observation, index table (n, D_agent)
        st = core.observation_structure
        span = lambda key: np.arange(st[key].start, st[key].stop)  # noqa: E731
        own_edge = self._own_edges()
        rows, self.observation_structure = [], {}
        # from the global layout (the task's observation table): time, then each part with a row per robot, the
        # agent's row (ring_error: the edge that ends at the agent), then the shared parts, then the others' q and q̇
        own = [part for part in core.task.observation if part.axes.split()[0] == "n"]
        shared = [part.name for part in core.task.observation if part.axes.split()[0] != "n" and part.name != "time"]
        for i in range(n):
            others = [j for j in range(n) if j != i]
            parts = [
                ("time", span("time")),
                *[(part.name, span(part.name)[[own_edge[i]]] if part.name == "ring_error"
                   else span(part.name).reshape(n, int(np.prod(part_shape(part, n, p, m)[1:])))[i]) for part in own],
                *[(key, span(key)) for key in shared],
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
        self._ring_error_columns = span("ring_error")  # the global observation's ring_error, by ring position
        low, high = core.observation_space.low[self._gather], core.observation_space.high[self._gather]
        self._observation_spaces = {agent: spaces.Box(low[i], high[i], dtype=core.dtype)
                                    for i, agent in enumerate(self.possible_agents)}
        act = core.action_space
        self._action_spaces = {agent: spaces.Box(act.low[i * p:(i + 1) * p], act.high[i * p:(i + 1) * p],
                                                 dtype=core.dtype)
                               for i, agent in enumerate(self.possible_agents)}
        self.state_space = core.observation_space
        self._state = None

    def _own_edges(self) -> np.ndarray:
        """(n,) the ring position of the edge ending at each robot, in the ring of the episode's starts."""
        order = self.core.loop.ring_order(0)
        own_edge = np.empty(len(order), dtype=int)
        own_edge[order] = np.arange(len(order))
        return own_edge

    @property
    def core(self):
        """The env's EscortCore (the env owns it)."""
        return self.env.core

    @functools.lru_cache(maxsize=None)
    def observation_space(self, agent):
        return self._observation_spaces[agent]

    @functools.lru_cache(maxsize=None)
    def action_space(self, agent):
        return self._action_spaces[agent]

    def state(self) -> np.ndarray:
        return self._state.copy()

    def reset(self, seed=None, options=None):
        known = {k: v for k, v in (options or {}).items() if k == "initial_positions"}
        obs, _ = self.env.reset(seed=seed, options=known)
        # each agent sees the ring edge ending at it: the ring is taken from each episode's own starts
        self._gather[:, self.observation_structure["ring_error"].start] = self._ring_error_columns[self._own_edges()]
        self.agents = list(self.possible_agents)
        self._state = obs
        return dict(zip(self.agents, obs[self._gather])), dict(zip(self.agents, self.core.agent_infos()))

    def step(self, actions):
        core = self.core
        if not self.agents:
            raise ScenarioError("step(): the episode has ended (or never began): call reset() first")
        try:  # the episode is the team's: every agent lives, in index order
            action = np.asarray([actions[agent] for agent in self.agents])
        except (KeyError, ValueError):
            action = None
        if (action is None or len(actions) != len(self.agents) or action.dtype.kind not in "fiub"
                or action.size != core.n * core.p):
            self._refuse(actions)
        obs, reward, terminated, truncated, own_infos = self.env.step_agents(action)
        self._state = obs
        agents = self.agents
        observations, infos = dict(zip(agents, obs[self._gather])), dict(zip(agents, own_infos))
        rewards = (dict.fromkeys(agents, reward) if self.shared_reward
                   else {agent: info["reward_robots"] for agent, info in zip(agents, own_infos)})
        terminations = dict.fromkeys(agents, terminated)
        truncations = dict.fromkeys(agents, truncated)
        if terminated or truncated:
            self.agents = []
        return observations, rewards, terminations, truncations, infos

    def _refuse(self, actions) -> None:
        """The one-line error of an action dict that is not one action of p real numbers per live agent."""
        missing = [agent for agent in self.agents if agent not in actions]
        if missing:
            raise ScenarioError(f"actions: no action for {', '.join(missing)} (every live agent needs one)")
        for agent, a in actions.items():
            if agent not in self._index:
                raise ScenarioError(f"actions: unknown agent {agent!r} (agents: {', '.join(self.possible_agents)})")
            a = np.asarray(a)
            if a.size != self.core.p or a.dtype.kind not in "fiub":
                raise ScenarioError(f"actions[{agent!r}]: expected {self.core.p} real numbers, got {a.dtype} of "
                                    f"shape {a.shape}")
        raise ScenarioError("actions: expected one action per live agent")  # not reached: one of the above

    def render(self):
        return None if self._draws_nothing else self.env.render()

    def close(self):
        self.env.close()


def parallel_env(**kwargs) -> EscortParallelEnv:
    """PettingZoo's conventional constructor name: the parallel form."""
    return EscortParallelEnv(**kwargs)


def raw_env(**kwargs):
    """The AEC form (agents act in turn; the robots then step together), without order enforcement."""
    from pettingzoo.utils.conversions import parallel_to_aec_wrapper

    return parallel_to_aec_wrapper(parallel_env(**kwargs))


def env(**kwargs):
    """The AEC form as PettingZoo's own environments give it (order enforced)."""
    from pettingzoo.utils.conversions import parallel_to_aec

    return parallel_to_aec(parallel_env(**kwargs))
