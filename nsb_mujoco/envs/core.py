"""The escort task's episodes stepped in a batch: :class:`EscortCore`, what every env face of the package shares.

``EscortCore`` is B episodes of one scenario in one :class:`~nsb_mujoco.sim.loop.ClosedLoop` (B rows): the
spaces (from the task's observation table and bounds, ``nsb_mujoco.core.tasks``), the loop's Env arrays, reset
and step. Nothing here re-implements the plant, the NSB layer, the controllers, the errors, the reward or the
observation: an env step is one call of the loop's compiled stages (:mod:`nsb_mujoco.sim.stages`), ending in
the task's row function (reward, episode end, info, observation), which writes each step's info values into a
fresh row of a block. ``EscortEnv`` (B = 1), ``EscortVectorEnv`` and the PettingZoo face wrap it.
"""

from __future__ import annotations

import copy
import operator
from collections import OrderedDict
from pathlib import Path
from typing import NamedTuple

import numpy as np
from gymnasium import spaces

from ..checks import number
from ..core.controllers import make_controller
from ..core.tasks import INFO, TASK_PARAMS, get_task
from ..core.tasks.base import ACTION_MODES, COMMON_INFO, EPISODE, INFO_AXIS, INFO_ROBOT
from ..core.records import records
from ..errors import ScenarioError
from ..scenario import Scenario, load_scenario, same_start, validate_with_overrides
from ..sim import stages
from ..sim.loop import FLOAT64, ClosedLoop, action_vector
from ..sim.state import Env
from .frames import positive_int

DTYPES = ("float64", "float32")  # of the spaces (v0, v1)

# info entries that hold one value per robot (first axis n): the per-robot records' fields
PER_ROBOT_INFO = INFO_ROBOT.names + INFO_AXIS.names
# the step's reward and flags, which step returns itself (the other fields of a task's info are its scalars)
STEP_RESULTS = ("reward", "terminated", "truncated")
INFO_BLOCK = 256  # steps whose info values share one block of arrays (a step's info holds views of its row)
BOOL_INFO = ("collision", "safety_violation", "diverged")


def _fail(message: str):
    raise ScenarioError(message)


def load_env_scenario(scenario, overrides=(), frame_skip=None) -> Scenario:
    """The env's scenario: a shipped name, a YAML path or a Scenario, with ``key=value`` overrides.

    ``frame_skip`` (physics steps per env step) overrides the scenario's ``control_decimation``.
    """
    if isinstance(overrides, (str, bytes)) or not isinstance(overrides, (list, tuple)):
        _fail(f"overrides: expected a list of 'key=value' strings, got {overrides!r}")
    for text in overrides:
        if not isinstance(text, str):
            _fail(f"overrides: expected 'key=value' strings, got {text!r}")
    overrides = list(overrides)
    if frame_skip is not None:
        overrides.append(f"control_decimation={positive_int('frame_skip', frame_skip)}")
    if isinstance(scenario, Scenario):
        return validate_with_overrides(copy.deepcopy(scenario.raw), scenario.source, overrides)
    if not isinstance(scenario, (str, Path)):
        _fail(f"scenario: expected a shipped scenario name, a YAML path or a Scenario, got {scenario!r}")
    return load_scenario(str(scenario), overrides)


def registered_keywords(env_id: str | None, keywords: dict) -> dict:
    """A registered nsb_mujoco id's keywords, overridden by ``keywords`` (None: ``keywords`` alone)."""
    if env_id is None:
        return dict(keywords)
    import gymnasium as gym

    import nsb_mujoco  # noqa: F401  (registers the ids)

    if env_id not in gym.registry or not str(gym.registry[env_id].entry_point).startswith("nsb_mujoco."):
        raise ScenarioError(f"env_id: expected a registered nsb_mujoco id, got {env_id!r}")
    return {**gym.registry[env_id].kwargs, **keywords}


def episode_seed(rng: np.random.Generator, seed) -> int:
    """The closed loop's seed of an episode: ``seed`` if given, else drawn from the env's generator."""
    return int(seed) if seed is not None else int(rng.integers(0, 2**31 - 1))


class _PolicyForces:
    """The closed loop's controller in force mode: the policy's forces are written into the loop."""

    name = "policy"
    state = {}  # no state of its own

    def setup(self, batch: int, n: int, p: int, dt: float) -> None:
        pass

    def reset(self, rows=None) -> None:
        pass

    def __call__(self, x):
        raise RuntimeError("force mode: the forces are the policy's action")


class EscortCore:
    """B episodes of one scenario stepped together: observation, reward, termination, info.

    Per env step, one call of the loop's compiled stages for every row (two where a Python inner
    controller or a row restart sits in between). Arrays have a leading batch axis; ``EscortEnv`` is B = 1.
    """

    def __init__(self, num_rows: int, scenario="paper_case1_2d", *, frame_skip=None, reset_noise_scale=0.0,
                 action_mode="force", inner_controller="irpd_smc", velocity_limit=5.0, normalize_action=True,
                 residual_scale=0.2, overrides=(), terminate_on_collision=True, normalize_observation=False,
                 reward_bound=None, dtype="float64", track_metrics=False, absorb_divergence=False,
                 max_episode_steps=None, task="escort", log_every=None, **task_keywords):
        self.task = get_task(task)
        unknown = set(task_keywords) - set(self.task.keywords)
        if unknown:
            _fail(f"{sorted(unknown)[0]}: unknown keyword (the {self.task.name} task's keywords: "
                  f"{', '.join(self.task.keywords)})")
        self.task_keywords = {key: number(key, task_keywords.get(key, default), positive=key in self.task.positive)
                              for key, default in self.task.keywords.items()}
        # the info's scalars: those of every task and the task's reward terms, in INFO's order (step returns the
        # reward and the flags itself)
        names = [key for key in INFO.names
                 if key in COMMON_INFO or key in self.task.reward_terms or key in self.task.info_fields]
        self._info_names = tuple(names)
        self._info_fields = operator.itemgetter(*(INFO.names.index(key) for key in names))
        self.scalar_info = tuple(key for key in names if key not in STEP_RESULTS)
        if action_mode not in ACTION_MODES:
            _fail(f"action_mode: expected one of {', '.join(ACTION_MODES)}, got {action_mode!r}")
        if not isinstance(inner_controller, str):
            _fail(f"inner_controller: expected a controller name or module:Class, got {inner_controller!r}")
        for name, value in (("normalize_action", normalize_action), ("terminate_on_collision", terminate_on_collision),
                            ("normalize_observation", normalize_observation), ("track_metrics", track_metrics),
                            ("absorb_divergence", absorb_divergence)):
            if not isinstance(value, (bool, np.bool_)):
                _fail(f"{name}: expected true or false, got {value!r}")
        try:
            self.dtype = None if dtype is None else np.dtype(dtype)
        except (TypeError, ValueError):
            self.dtype = None
        if self.dtype is None or self.dtype.name not in DTYPES:
            _fail(f"dtype: expected one of {', '.join(DTYPES)}, got {dtype!r}")
        self.normalize_observation = bool(normalize_observation)
        self.absorb_divergence = bool(absorb_divergence)
        self.reward_bound = None if reward_bound is None else number("reward_bound", reward_bound, positive=True)
        given = {"absorb_divergence": self.absorb_divergence, "reward_bound": self.reward_bound is not None}
        for option in self.task.unsupported_options:
            if given[option]:
                _fail(f"{option}: the {self.task.name} task does not take it (help(nsb_mujoco.core.tasks."
                      f"{self.task.name}))")
        self.action_mode = action_mode
        self.velocity_limit = number("velocity_limit", velocity_limit, positive=True)
        self.reset_noise_scale = number("reset_noise_scale", reset_noise_scale)
        self.normalize_action = bool(normalize_action)
        self.terminate_on_collision = bool(terminate_on_collision)
        self.scenario = sc = load_env_scenario(scenario, overrides, frame_skip)
        self.B = positive_int("num_envs", num_rows)
        velocity = action_mode == "velocity"
        inner = action_mode != "force"  # velocity and residual mode run the inner controller
        if not inner:
            make_controller(inner_controller)  # unused in force mode (the policy is the inner layer): checked only
        self.residual_scale = number("residual_scale", residual_scale, positive=True)
        # track_metrics: the loop sums the benchmark's metrics as it steps (its log reduced to one row, or a row
        # every log_every steps: a bench run of a saved policy, envs.learned)
        self.loop = ClosedLoop(sc, inner_controller if inner else _PolicyForces(), seeds=[sc.seed] * self.B,
                               velocity_given=velocity, record=bool(track_metrics),
                               log_every=(log_every or sc.control_steps) if track_metrics else None)
        if action_mode == "residual" and not self.loop.compiled_law:
            _fail(f"action_mode='residual': needs a built-in inner controller, got {inner_controller!r}")
        self.n, self.p, self.m = sc.n, sc.dim, len(sc.obstacles)
        self.dt = sc.control_dt
        self.max_episode_steps = self.loop.steps
        if max_episode_steps is not None:  # truncate earlier than the scenario's duration
            self.max_episode_steps = min(self.max_episode_steps, positive_int("max_episode_steps", max_episode_steps))
        self.observation_units = (ObservationUnits(sc.outer.R, self.max_episode_steps * self.dt, True)
                                  if self.normalize_observation else ObservationUnits())
        self.inner_controller = self.loop.controller_name
        self._row = None
        # an env step's stages: from the action's stage (velocity mode: the reference) to the next observation
        self._sensing = 2 if velocity else 3  # sense, NSB layer (and, in force mode, the reference)
        self._first_stage = stages.ADVANCE if velocity else stages.COMMAND_STAGE
        self._build_spaces()
        self._action_size = self.B * self.n * self.p
        self._allocate()

    # ------------------------------------------------------------ spaces

    def _build_spaces(self) -> None:
        sc, n, p = self.scenario, self.n, self.p
        lo, hi = self.task.action_bounds(sc, self.action_mode, self.velocity_limit, self.residual_scale,
                                         self.task_keywords)
        lo, hi = np.full(n * p, float(lo)), np.full(n * p, float(hi))
        # physical action = offset + scale · a (a in [-1, 1] when normalised, else the physical value)
        if self.normalize_action:
            self.action_scale, self.action_offset = (hi - lo) / 2.0, (hi + lo) / 2.0
            self.action_space = spaces.Box(-1.0, 1.0, (n * p,), dtype=self.dtype)
        else:
            self.action_scale, self.action_offset = np.ones(n * p), np.zeros(n * p)
            self.action_space = spaces.Box(lo.astype(self.dtype), hi.astype(self.dtype), dtype=self.dtype)
        self._act_lo, self._act_hi = lo.reshape(n, p), hi.reshape(n, p)

        bounds = self.task.observation_bounds(self.scenario, self.normalize_observation, self.max_episode_steps,
                                              self.dt, self.velocity_limit, self.task_keywords)
        self.observation_structure = OrderedDict()
        self.observation_shapes = OrderedDict()
        low, high, start = [], [], 0
        for name, shape in self.task.parts(n, p, self.m):
            lo_, hi_ = bounds[name]
            size = int(np.prod(shape))
            self.observation_structure[name] = slice(start, start + size)
            self.observation_shapes[name] = shape
            low.append(np.full(size, lo_))
            high.append(np.full(size, hi_))
            start += size
        self._obs_low, self._obs_high = np.concatenate(low), np.concatenate(high)
        self.observation_space = spaces.Box(self._obs_low.astype(self.dtype), self._obs_high.astype(self.dtype),
                                            dtype=self.dtype)

    def _allocate(self) -> None:
        """The loop's Env arrays: the env's numbers, the episodes' flags, the observation and the info block."""
        sc, B, n = self.scenario, self.B, self.n
        params = records(TASK_PARAMS, task=self.task.code, **self.task_keywords, terminate_on_collision=int(self.terminate_on_collision),
                         max_episode_steps=self.max_episode_steps, velocity_mode=int(self.action_mode == "velocity"),
                         residual_mode=int(self.action_mode == "residual"),
                         action_scale=self.action_scale[0], action_offset=self.action_offset[0],
                         velocity_limit=self.velocity_limit,
                         force_max=float(np.abs(sc.ctrlrange).max()), lower=sc.ctrlrange[0], upper=sc.ctrlrange[1],
                         d=sc.outer.d, relative=int(self.observation_units.relative),
                         length_unit=self.observation_units.length, time_unit=self.observation_units.time,
                         reward_bound=self.reward_bound or 0.0,
                         reward_length_unit=sc.outer.R if self.reward_bound else 1.0,
                         absorb_divergence=int(self.absorb_divergence))
        collide_at = sc.contact_distances
        self.episodes = records(EPISODE, B)
        self.obs = np.zeros((B, len(self._obs_low)))
        self._env = Env(params, collide_at, self._obs_low, self._obs_high, self.obs, self.episodes,
                        *self._info_block(), np.zeros(n), np.zeros(n),
                        np.zeros((B, n, self.task.memory_slots, self.p)))
        self.loop.attach_env(self._env)
        self._block_views()

    def _info_block(self) -> tuple:
        B, n, p, m = self.B, self.n, self.p, self.m
        return (records(INFO, (INFO_BLOCK, B)), records(INFO_ROBOT, (INFO_BLOCK, B, n)),
                records(INFO_AXIS, (INFO_BLOCK, B, n, p)), np.zeros((INFO_BLOCK, B, p)), np.zeros((INFO_BLOCK, B, m, p)))

    def _block_views(self) -> None:
        """The views of each info entry over the steps of the current block: a step's info is one index per
        entry, and stays valid while it is held (a used-up block is replaced by new arrays)."""
        env = self._env
        if self._row is not None:
            info, robots, axes, target, obstacles = self._info_block()
            env = self._env = env._replace(info=info, info_robots=robots, info_axes=axes, info_target=target,
                                           info_obstacles=obstacles)
            self.loop.attach_env(env)
        views = [(key, env.info[key]) for key in self.scalar_info]
        views += [(key, env.info_robots[key]) for key in INFO_ROBOT.names]
        views += [(key, env.info_axes[key]) for key in INFO_AXIS.names]
        self._views = views + [("target", env.info_target), ("obstacles", env.info_obstacles)]
        self._reward = env.info["reward"]
        self._array_views = [(key, view) for key, view in self._views if view.ndim > 2]
        # the records as plain float blocks (a record's fields are its last axis), which tolist() reads at C speed:
        # the scalars (steps, B, fields), per robot (steps, B, n, fields), per robot and axis (steps, B, n, p, fields)
        self._scalar_values, self._robot_values, self._axis_values = (
            block.view(np.ndarray).view(np.float64).reshape(*block.shape, -1)
            for block in (env.info, env.info_robots, env.info_axes))
        self._row = 0

    def split_observation(self, obs) -> dict:
        """The named parts of observation(s) (..., D), each shaped (..., *shape)."""
        return split_observation(obs, self.observation_structure, self.observation_shapes)

    # ------------------------------------------------------------ stepping

    def _next_row(self) -> int:
        if self._row == INFO_BLOCK:
            self._block_views()
        j = self._row
        self._row += 1
        return j

    def reset(self, rows=None, seeds=None, initial_positions=None):
        """Rows ``rows`` (None: every row) start an episode at t = 0 (``ClosedLoop.reset``) with the closed loop's
        ``seeds`` (one per row reset; None: the rows' own) from ``initial_positions`` (one (n, p) per row reset)
        or the scenario's (drawn) starts; returns (obs, info) of every row. Every row: a new step of the info
        block. Some rows (a vector env's autoreset, after the step in which their episodes ended): the other rows
        go on, and the rows reset give, in the step just taken, their first observation, reward 0, both flags
        false and the info of a reset; from then on the rows' clocks differ."""
        loop, episodes = self.loop, self.episodes
        same = None if initial_positions is None else same_start(np.asarray(initial_positions, dtype=float))
        if same is not None:
            row, message = same
            if rows is not None:
                row = int(np.atleast_1d(rows)[row])
            _fail(f"reset options: initial_positions{f' (env {row})' if self.B > 1 else ''}: {message}")
        seeds = None if seeds is None else list(seeds)
        ids = None if rows is None else np.atleast_1d(np.asarray(rows, dtype=np.int64))
        loop.reset(ids, seeds, initial_positions)
        j = self._next_row() if ids is None or self._row == 0 else self._row - 1  # some rows: the step just taken
        at = slice(None) if ids is None else ids
        episodes["terminated"][at] = episodes["truncated"][at] = episodes["live"][at] = 0
        episodes["steps"][at] = 0
        episodes["fresh"][at] = 1
        self._env.memory[at] = 0.0  # the task's memory starts each episode empty
        loop.run_stages(stages.SENSE, self._sensing, rows=ids, info_at=j)
        return self.obs.astype(self.dtype), self._info(j)

    def physical_action(self, action) -> np.ndarray:
        """Actions (B, n·p) in the action space's units → forces (N) or velocities (m/s), (B, n, p)."""
        a = np.asarray(action, dtype=np.float64)
        if a.size != self.B * self.n * self.p:
            rows = "" if self.B == 1 else f"{self.B} envs × "
            _fail(f"action: expected {self.B * self.n * self.p} values ({rows}{self.n} robots × {self.p} axes), "
                  f"got shape {a.shape}")
        return (self.action_offset + self.action_scale * a.reshape(self.B, -1)).reshape(self.B, self.n, self.p)

    def step(self, action):
        """One control period for every row; a row that has finished is frozen (reward 0, same flags) until
        ``reset(rows)`` starts its next episode."""
        j = self._advance(self.flat_action(action))
        return (self.obs.astype(self.dtype), self._reward[j], *self.flags(), self._info(j))

    def flags(self) -> tuple[np.ndarray, np.ndarray]:
        """(terminated, truncated) (B,) of the rows' current episodes."""
        episodes = self.episodes
        return episodes["terminated"] != 0, episodes["truncated"] != 0

    def last_reward(self) -> np.ndarray:
        """(B,) the reward of the step just taken (0 for a row reset since)."""
        return self._reward[self._row - 1]

    def step_row(self, action):
        """``step`` of a single row (B = 1) for flat_action's ``action``: obs, reward, terminated, truncated as
        Python values, info of the row."""
        j = self._advance(action)
        obs, reward, terminated, truncated, info = self._row_result(j)
        for key, view in self._array_views:
            info[key] = view[j, 0]
        return obs, reward, terminated, truncated, info

    def step_agents(self, action):
        """``step_row`` with one info per robot: obs, reward, terminated, truncated and n dicts, each the team's
        entries (the scalars, ``target``, ``obstacles``) and the robot's own per-robot values (floats, and its own
        copies of the (p,) rows): what a per-agent face needs, without building the per-robot arrays first."""
        j = self._advance(action)
        obs, reward, terminated, truncated, team = self._row_result(j)
        return obs, reward, terminated, truncated, self._per_agent(j, team)

    def agent_infos(self) -> list[dict]:
        """The info of the step just taken (or of the reset) as step_agents gives it, one dict per robot."""
        j = self._row - 1
        return self._per_agent(j, self._row_result(j)[4])

    def _per_agent(self, j: int, team: dict) -> list[dict]:
        """Step j's infos per robot: each a copy of ``team`` (its scalars) with target, obstacles and the robot's
        own values (floats, and its own copies of the (p,) rows) filled in."""
        env = self._env
        team["target"], team["obstacles"] = env.info_target[j, 0], env.info_obstacles[j, 0]
        robot_values = self._robot_values[j, 0].tolist()  # n lists, one float per INFO_ROBOT field
        fields = len(INFO_AXIS.names)
        axis_rows = list(self._axis_values[j, 0].transpose(0, 2, 1).reshape(-1, self.p))  # a copy: n·fields rows
        infos = []
        for i, values in enumerate(robot_values):
            values += axis_rows[i * fields:(i + 1) * fields]
            info = team.copy()
            info.update(zip(PER_ROBOT_INFO, values))
            infos.append(info)
        return infos

    def _row_result(self, j: int):
        """Row 0 of step j: obs, reward, the two flags and an info with the step's scalars as Python values (in
        scalar_info's order, then ``diverged_reason``)."""
        info = dict(zip(self._info_names, self._info_fields(self._scalar_values[j, 0].tolist())))
        reward, terminated, truncated = info.pop("reward"), info.pop("terminated"), info.pop("truncated")
        for key in BOOL_INFO:
            info[key] = info[key] != 0.0
        info["diverged_reason"] = self.diverged_reason(0) if info["diverged"] else ""
        return self.obs[0].astype(self.dtype), reward, terminated != 0.0, truncated != 0.0, info

    def flat_action(self, action) -> np.ndarray:
        """The action as the compiled step takes it: float64 (B·n·p,), C-contiguous (a view where it can be);
        the one-line error of an action of the wrong kind or size."""
        if type(action) is not np.ndarray or action.dtype != FLOAT64:
            action = np.asarray(action)
            if action.dtype.kind not in "fiub":
                _fail(f"action: expected real numbers, got an array of {action.dtype} (shape {action.shape})")
        if action.size != self._action_size:
            self.physical_action(action)  # raises the one-line error, with the shape as given
        return action_vector(action)

    def _advance(self, action) -> int:
        """The step's stages from the policy's action to the next observation (the compiled step maps the action
        to physical units); returns the row of the info block written."""
        loop, first = self.loop, self._first_stage
        if first == stages.ADVANCE and not loop.compiled_law:  # an inner controller in Python: its forces between
            loop.run_stages(stages.ADVANCE, 1, action=action)   # two calls
            loop.python_command()
            first, action = stages.COMMAND_STAGE, None
        j = self._next_row()
        loop.run_stages(first, stages.STAGES - first + self._sensing, info_at=j, action=action)
        return j

    def _info(self, j: int) -> dict:
        """Step j's info: each entry (B, ...) a view of its row of the block."""
        info = {key: (view[j] != 0 if key in BOOL_INFO else view[j]) for key, view in self._views}
        info["diverged_reason"] = np.array([self.diverged_reason(b) for b in range(self.B)], dtype=object)
        return info

    def diverged_reason(self, b: int) -> str:
        """Why row b's episode diverged ('' if it did not), and what became of the episode, as its flags say: it
        terminated, or (absorb_divergence, v1) it goes on frozen until its truncation."""
        reason = self.loop.reason(b)
        if not reason:
            return ""
        if self.absorb_divergence:
            return (f"{reason}; the episode goes on frozen (absorb_divergence), each step paying the termination "
                    "cost, until it is truncated")
        return f"{reason}; the episode terminated"

    def scene(self):
        """(true positions (B, n, p), target (B, p), obstacles (B, m, p), time (B,)) at the current step."""
        loop = self.loop
        c = loop.cursor
        return (loop.state.axes["q"], loop.window.target["position"][c], loop.window.obstacles[c],
                loop.state.rows["clock"] * loop.h)


def split_observation(obs, structure, shapes) -> dict:
    """Named parts of flat observation(s) (..., D): each (..., *shape)."""
    obs = np.asarray(obs)
    lead = obs.shape[:-1]
    return {name: obs[..., sl].reshape(lead + tuple(shapes[name])) for name, sl in structure.items()}


class ObservationUnits(NamedTuple):
    """The observation's units (``normalize_observation``): lengths in ``length`` metres, time in ``time``
    seconds; with ``relative`` the robots', obstacles' and reference positions are less the target's."""

    length: float = 1.0
    time: float = 1.0
    relative: bool = False


def physical_parts(parts: dict, units: ObservationUnits, layout) -> dict:
    """Named observation parts (``split_observation``) in physical units (s, m, m/s, m/s², m²): the inverse of
    the normalisation, so that a classical policy reads the same numbers in every version. ``layout`` is the
    task's observation table (core.tasks.ObservationPart): each part's unit says how it was scaled (time in
    units.time, lengths in units.length, squared lengths in its square, ``1`` and ``N`` not at all), its
    ``relative`` whether the target's position (the part ``target``) was taken off."""
    if units == ObservationUnits():
        return parts
    L = units.length
    scale = {"s": units.time, "m": L, "m/s": L, "m/s²": L, "m²": L * L, "m·s": L, "1": 1.0, "N": 1.0}
    out = {part.name: parts[part.name] * scale[part.unit] for part in layout}
    if units.relative:
        target = out["target"]
        for part in layout:
            if part.relative:
                out[part.name] = out[part.name] + target[..., None, :]
    return out


class CoreFaces:
    """What an env shows of its EscortCore: the scenario, the observation's layout, the action's units."""

    def __deepcopy__(self, memo):
        # the loop's compiled stages work on arrays that are views of one another (the info block, the
        # observation, the bundles): a copy of those arrays would cut those ties, and EzPickle's copy is a new
        # env that was never reset; either would step wrong numbers silently. EscortEnv copies by replay.
        raise TypeError(f"an nsb_mujoco {type(self).__name__} cannot be deep-copied: make another with the same "
                        "arguments (gym.make(...), or pickle, which rebuilds it) and reset it with the seeds you need")

    def adopt(self, core: EscortCore) -> None:
        self.core = core
        self.scenario = core.scenario
        self.observation_structure = core.observation_structure
        self.observation_shapes = core.observation_shapes
        self.action_scale, self.action_offset = core.action_scale, core.action_offset
        self.max_episode_steps = core.max_episode_steps
        self.observation_units = core.observation_units
        self.task = core.task  # core.tasks.Task: the reward's terms, the observation's layout

    def episode_metrics(self):
        """The benchmark's metrics and verdict (``success``) of the current episodes (``nsb-mujoco bench``'s keys,
        summed by the same code as it steps; complete at an episode's end), one dict per env, for an env made
        with ``track_metrics=True`` (EscortEnv gives its one dict). A vector env's row starts over at its
        autoreset: read them at the step its episode ends."""
        if not self.core.loop.keeps_metrics:
            _fail("episode_metrics(): make the env with track_metrics=True")
        return self.core.loop.metrics()

    def physical_observation(self, obs) -> dict:
        """The named parts of observation(s) (..., D) in physical units (s, m, m/s, m/s², m²), whatever the
        version's units (a v1 observation's normalisation undone): what the classical policies read."""
        return physical_parts(self.core.split_observation(np.asarray(obs, dtype=np.float64)), self.observation_units,
                              self.core.task.observation)

    @property
    def dt(self) -> float:
        """Duration of one env step (the control period), s."""
        return self.core.dt

    def split_observation(self, obs) -> dict:
        """The named parts of observation(s) (..., D), each shaped (..., *shape)."""
        return self.core.split_observation(obs)
