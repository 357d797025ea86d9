"""Gymnasium environment: the escort task with either control layer replaceable by a policy.

``EscortEnv`` is one episode (``B = 1``) of :class:`~nsb_mujoco.sim.loop.ClosedLoop`; :class:`EscortCore`
is B episodes stepped together, shared with the batched :class:`~nsb_mujoco.envs.vector.EscortVectorEnv`
and the PettingZoo wrapper. Nothing here re-implements the plant, the NSB layer, the controllers, the
errors, the reward or the observation: an env step is one call of the loop's compiled stages
(:mod:`nsb_mujoco.sim.stages`), ending in its env stage (the reward and observation of
:mod:`nsb_mujoco.core.escort`), which writes each step's info values into a fresh row of a block.
"""

from __future__ import annotations

import copy
import math
from collections import OrderedDict
from pathlib import Path
from typing import NamedTuple

import gymnasium as gym
import numpy as np
from gymnasium import spaces, utils

from ..checks import number
from ..core.controllers import make_controller
from ..core.escort import ENV, EPISODE, INFO, INFO_AXIS, INFO_ROBOT, OBSERVATION, part_shape
from ..core.records import records
from ..errors import ScenarioError
from ..scenario import Scenario, load_scenario, same_start, validate_with_overrides
from ..sim import stages
from ..sim.loop import FLOAT64, ClosedLoop, action_vector
from ..sim.state import Env
from .frames import FrameSource, positive_int, render_modes

ACTION_MODES = ("force", "velocity", "residual")
DTYPES = ("float64", "float32")  # of the spaces (v0, v1)

# the defaults of the reward weights, also shown in EscortEnv's docstring
REWARD_DEFAULTS = {
    "radius_cost_weight": 1.0,
    "spacing_cost_weight": 1.0,
    "tracking_cost_weight": 1.0,
    "ctrl_cost_weight": 0.1,
    "obstacle_cost_weight": 10.0,
    "termination_cost": 100.0,
}

# info entries that hold one value per robot (first axis n): the per-robot records' fields
PER_ROBOT_INFO = INFO_ROBOT.names + INFO_AXIS.names
# the info's scalars: the INFO record's fields but the step's reward and flags (step returns those itself)
SCALAR_INFO = tuple(key for key in INFO.names if key not in ("reward", "terminated", "truncated"))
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
                 max_episode_steps=None, **weights):
        unknown = set(weights) - set(REWARD_DEFAULTS)
        if unknown:
            _fail(f"{sorted(unknown)[0]}: unknown keyword (reward weights: {', '.join(REWARD_DEFAULTS)})")
        self.weights = {key: number(key, weights.get(key, default)) for key, default in REWARD_DEFAULTS.items()}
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
        # track_metrics: the loop sums the benchmark's metrics as it steps (its log reduced to one row)
        self.loop = ClosedLoop(sc, inner_controller if inner else _PolicyForces(), seeds=[sc.seed] * self.B,
                               velocity_given=velocity, record=bool(track_metrics),
                               log_every=sc.control_steps if track_metrics else None)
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
        lo, hi = {"force": tuple(sc.ctrlrange), "velocity": (-self.velocity_limit, self.velocity_limit),
                  "residual": (-self.residual_scale * float(np.abs(sc.ctrlrange).max()),
                               self.residual_scale * float(np.abs(sc.ctrlrange).max()))}[self.action_mode]
        lo, hi = np.full(n * p, float(lo)), np.full(n * p, float(hi))
        # physical action = offset + scale · a (a in [-1, 1] when normalised, else the physical value)
        if self.normalize_action:
            self.action_scale, self.action_offset = (hi - lo) / 2.0, (hi + lo) / 2.0
            self.action_space = spaces.Box(-1.0, 1.0, (n * p,), dtype=self.dtype)
        else:
            self.action_scale, self.action_offset = np.ones(n * p), np.zeros(n * p)
            self.action_space = spaces.Box(lo.astype(self.dtype), hi.astype(self.dtype), dtype=self.dtype)
        self._act_lo, self._act_hi = lo.reshape(n, p), hi.reshape(n, p)

        bounds = self._normalized_bounds() if self.normalize_observation else self._physical_bounds()
        self.observation_structure = OrderedDict()
        self.observation_shapes = OrderedDict()
        low, high, start = [], [], 0
        for name, shape in self._parts():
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

    def _parts(self) -> list:
        """(name, shape) of each observation part, in order (core.escort.OBSERVATION, which observe writes)."""
        return [(part.name, part_shape(part, self.n, self.p, self.m)) for part in OBSERVATION]

    @staticmethod
    def _bounds(time, pos, vel, acc, target, err_lo, radius_hi, ring_hi, obstacle_hi) -> dict:
        """Each part's (low, high) from the bounds of its kind (OBSERVATION's kinds)."""
        kinds = {"time": (0.0, time), "position": (-pos, pos), "velocity": (-vel, vel), "acceleration": (-acc, acc),
                 "target": (-target, target), "radius_error": (err_lo, radius_hi), "ring_error": (err_lo, ring_hi),
                 "obstacle_error": (0.0, obstacle_hi)}
        return {part.name: kinds[part.kind] for part in OBSERVATION}

    def _physical_bounds(self) -> dict:
        """Each part's bounds in physical units: finite, far beyond the divergence bounds (values only reach them
        in a diverging last step, and are clipped there)."""
        sc, p = self.scenario, self.p
        pos = 10.0 * sc.divergence_distance + sc.target.reach(sc.duration)
        vel = 10.0 * sc.velocity_bound
        return self._bounds(time=self.max_episode_steps * self.dt, pos=pos, vel=vel, acc=2.0 * vel / self.dt,
                            target=pos, err_lo=-2.0 * p * pos * pos, radius_hi=0.5 * max(sc.outer.R, sc.outer.l) ** 2,
                            ring_hi=0.5 * sc.outer.l ** 2, obstacle_hi=sc.outer.d)

    def _normalized_bounds(self) -> dict:
        """The parts' bounds in the normalised units (``normalize_observation``): lengths in R, positions but
        the target's relative to the target, time in episodes. Tight: a robot's relative position is bounded by
        P = 2 + 2·(the farthest start from the target, randomized starts included)/R, velocities by
        V = 2·max(outer.max_reference_speed, velocity_limit)/R (R/s: the reference never reaches it); values
        beyond are clipped."""
        sc, p = self.scenario, self.p
        R = sc.outer.R
        start = np.asarray(sc.initial_positions, dtype=float) - sc.target.position(np.array(0.0))
        farthest = float(np.linalg.norm(start, axis=1).max())
        if sc.randomize is not None:
            farthest = max(farthest + sc.randomize.jitter * math.sqrt(p),
                           sc.randomize.annulus[1] if sc.randomize.annulus is not None else 0.0)
        pos = 2.0 + 2.0 * farthest / R
        vel = 2.0 * min(max(sc.outer.max_reference_speed, self.velocity_limit), sc.velocity_bound) / R
        return self._bounds(time=1.0, pos=pos, vel=vel, acc=2.0 * vel / self.dt,
                            target=sc.target.reach(sc.duration) / R + 1.0, err_lo=-2.0 * p * pos * pos,
                            radius_hi=0.5, ring_hi=0.5 * (sc.outer.l / R) ** 2, obstacle_hi=sc.outer.d / R)

    def _allocate(self) -> None:
        """The loop's Env arrays: the env's numbers, the episodes' flags, the observation and the info block."""
        sc, B, n = self.scenario, self.B, self.n
        params = records(ENV, **self.weights, terminate_on_collision=int(self.terminate_on_collision),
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
                        *self._info_block(), np.zeros(n), np.zeros(n))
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
        views = [(key, env.info[key]) for key in SCALAR_INFO]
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
        SCALAR_INFO's order, then ``diverged_reason``)."""
        info = dict(zip(INFO.names, self._scalar_values[j, 0].tolist()))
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


RELATIVE_PARTS = ("q", "obstacles", "q_d")  # positions given relative to the target when units.relative
SQUARED_PARTS = ("radius_error", "ring_error")  # m²


def physical_parts(parts: dict, units: ObservationUnits) -> dict:
    """Named observation parts (``split_observation``) in physical units (s, m, m/s, m/s², m²): the inverse of
    the normalisation, so that a classical policy reads the same numbers in every version."""
    if units == ObservationUnits():
        return parts
    L = units.length
    out = {key: value * (L * L if key in SQUARED_PARTS else L) for key, value in parts.items()}
    out["time"] = parts["time"] * units.time
    if units.relative:
        target = out["target"]
        for key in RELATIVE_PARTS:
            out[key] = out[key] + target[..., None, :]
    return out


# ---------------------------------------------------------------- the env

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
        return physical_parts(self.core.split_observation(np.asarray(obs, dtype=np.float64)), self.observation_units)

    @property
    def dt(self) -> float:
        """Duration of one env step (the control period), s."""
        return self.core.dt

    def split_observation(self, obs) -> dict:
        """The named parts of observation(s) (..., D), each shaped (..., *shape)."""
        return self.core.split_observation(obs)


class EscortEnv(CoreFaces, gym.Env, utils.EzPickle):
    r"""
    ## Description
    The escort (entrapment) task of Gao, Song, Zheng, Li, *Robust coordinated tracking control
    of multiple robots system under bounded inputs*: `n` point robots in 2D or 3D
    (`p` axes) must surround a moving target at distance `R`, spread evenly on a ring (spacing
    `l`), and keep clear of obstacles, while bounded actuator forces act against unknown
    disturbances and measurement noise. Each robot is a MuJoCo body with `p` slide joints and one
    motor per joint (`ctrlrange` from the scenario). The classical controller has two layers: an
    outer **NSB** layer composes obstacle avoidance, ring spacing and distance to the target into
    desired velocities `q̇_d`, integrated into the reference `q_d`; an inner layer (IRPD-SMC,
    RPD-SMC, PD-SMC, APD-SMC, ASMC) turns the tracking error into forces. A policy replaces one
    of the layers (`action_mode`):

    - `"force"` (default): the policy is the inner layer. The NSB layer still runs and its
      reference `q_d, q̇_d, q̈_d` at this step is in the observation;
      `nsb_mujoco.policies.make("irpd_smc", env)` reproduces `nsb-mujoco run`.
    - `"velocity"`: the policy is the outer layer. Its desired velocities replace the NSB
      layer's (`OuterLayer.follow`: `q_d` is their integral, `q̈_d` their difference quotient)
      and the `inner_controller` tracks them.
    - `"residual"`: residual learning over the classical layers. The NSB layer and the
      `inner_controller` run as in `nsb-mujoco run`; the policy's action, a force of at most
      `residual_scale` (default 0.2) times the larger `ctrlrange` bound, is added to the
      controller's command before MuJoCo clips it (`tau_cmd` is the sum). A zero action gives the
      classical run exactly.

    Registered ids:

    | id | scenario | control period | steps | spaces | reward |
    |---|---|---|---|---|---|
    | `nsb_mujoco/EscortPaper2D-v0` | `paper_case1_2d` (paper Case 1: 5 robots, 80 s) | 1 ms | 80 000 | physical, float64 | unbounded |
    | `nsb_mujoco/EscortPaper3D-v0` | `paper_case2_3d` (paper Case 2: 6 robots, obstacle, noise, 200 s) | 1 ms | 200 000 | physical, float64 | unbounded |
    | `nsb_mujoco/EscortPaper-v0` | `scenario=` (default `paper_case1_2d`) | the scenario's | its duration | physical, float64 | unbounded |
    | `nsb_mujoco/Escort2D-v1` | `escort_2d_v1` (Case 1, 20 s, starts and disturbance drawn per seed) | 20 ms | 1 000 | normalised, float32 | in [−10, 0] |
    | `nsb_mujoco/Escort3D-v1` | `escort_3d_v1` (Case 2, 20 s, drawn starts and disturbance, noise) | 20 ms | 1 000 | normalised, float32 | in [−10, 0] |
    | `nsb_mujoco/Escort-v1` | `scenario=` (default `escort_obstacle_v1`: Case 1 with an obstacle drawn onto robot 0's path) | the scenario's | ≤ 1 000 (`TimeLimit`) | normalised, float32 | in [−10, 0] |

    Two tasks, each under its own name (Gymnasium reads a higher version of a name as the newer form
    of the same task): `EscortPaper*` is the paper's episode, for control research; `Escort*` the
    learning task, whose v1 is the learner's (`nsb_mujoco.V1` holds its
    keywords: `normalize_observation=True, reward_bound=10, dtype="float32", terminate_on_collision=False,
    absorb_divergence=True`,
    on scenario files with `control_decimation: 20`, `duration: 20` and a `randomize:` section). One env
    step is one control period, `dt = timestep · frame_skip` (the physics stays at `timestep`, 1 ms).
    Their `vector_entry_point` is the batched `nsb_mujoco.envs.EscortVectorEnv`
    (`gym.make_vec(id, num_envs, vectorization_mode="vector_entry_point")`: all envs in one
    closed loop, per-env autoreset `NEXT_STEP`, the episodes of `vectorization_mode="sync"`).

    ## Action Space
    A `Box(-1, 1, (n·p,), dtype)` (float64 in v0, float32 in v1), robot-major (index `i·p + axis`). The physical action is
    `offset + scale · a` (`env.action_offset`, `env.action_scale`):

    | `action_mode` | physical action | unit | range mapped to [-1, 1] |
    |---|---|---|---|
    | `force` | the commanded actuator forces τ | N | each actuator's `ctrlrange` |
    | `velocity` | the desired velocities q̇_d | m/s | `±velocity_limit` |
    | `residual` | a force added to the inner controller's | N | `±residual_scale · max|ctrlrange|` |

    Forces outside `ctrlrange` are clipped by MuJoCo (the commanded value is what `info`
    reports as `tau_cmd`); velocities are clipped to `±velocity_limit`. With
    `normalize_action=False` the Box is in physical units instead (N or m/s), so that
    `scale = 1`, `offset = 0` (Gymnasium's checker then warns that the Box is not normalised).

    ## Observation Space
    A flat `Box(dtype)`; `env.observation_structure` maps each part's name to its slice,
    `env.observation_shapes` to its shape, and `env.split_observation(obs)` returns the parts
    shaped (works on a batch `(..., D)` too). In order (`m` obstacles):

    | name | shape | unit | what |
    |---|---|---|---|
    | `time` | (1,) | s | time since the start of the episode |
    | `q` | (n, p) | m | measured positions (with the scenario's position noise) |
    | `qdot` | (n, p) | m/s | measured velocities (with the scenario's velocity noise) |
    | `target` | (p,) | m | target position |
    | `target_velocity` | (p,) | m/s | target velocity |
    | `obstacles` | (m, p) | m | obstacle centres |
    | `q_d` | (n, p) | m | reference position at this step (the inner layer tracks it) |
    | `qdot_d` | (n, p) | m/s | force mode: the NSB reference velocity at this step; velocity mode: the velocity the NSB layer would command from here |
    | `qddot_d` | (n, p) | m/s² | its acceleration `(q̇_d(k) − q̇_d(k−1))/dt`, 0 at the start |
    | `radius_error` | (n,) | m² | NSB task 3 error `R²/2 − ‖q_i − q_t‖²/2` (at `q_d`) |
    | `ring_error` | (n,) | m² | NSB task 2 error `l²/2 − ‖q_{k_j} − q_{k_{j−1}}‖²/2` per ring edge |
    | `obstacle_error` | (n, m) | m | NSB task 1 error `max(d − ‖q_i − q_o‖, 0)` |

    `q, qdot, q_d, qdot_d, qddot_d` are exactly the inputs of the classical inner controllers
    (`ControlInput`). The bounds are finite and far beyond the scenario's divergence bounds
    (positions: the target's farthest coordinate over the scenario's duration plus 10×
    `divergence.distance`); only a diverging last step can reach them, and its values are
    clipped (non-finite ones set to 0).

    With `normalize_observation=True` (v1) the same parts are in the task's own units: `time` as a
    fraction of the episode; lengths in units of R (m/R; velocities R/s, accelerations R/s²; the
    two squared errors in R²); and the positions `q`, `obstacles`, `q_d` relative to the target
    (`target` itself stays absolute, in R). The bounds are tight: relative positions within
    ±(2 + 2·farthest start from the target / R), the farthest start counting the scenario's
    `randomize:` spread; velocities within ±2·max(`outer.max_reference_speed`, `velocity_limit`)/R,
    a speed the reference never reaches; beyond them values are clipped.
    `env.observation_units` gives the units and `env.physical_observation(obs)` the parts in metres
    and seconds again (what the classical policies read, so they act the same in every version as long
    as no value is clipped: the reference never is, and in the classical layers' episodes nothing is).

    ## Rewards
    Per step, from the true (noise-free) state reached by the action, averaged over robots:

    *reward* = −(w_radius·radius + w_spacing·spacing + w_tracking·tracking + w_ctrl·ctrl + w_obstacle·obstacle) − termination_cost·terminated

    - *radius*: `|‖q_i − q_t‖ − R|` (m);
    - *spacing*: `|‖q_{k_j} − q_{k_{j−1}}‖ − l|` of the ring edge ending at robot `k_j` (m);
    - *tracking*: `‖q_d,i − q_i‖`, the inner layer's position error (m);
    - *ctrl*: the control effort `mean over axes of (τ_cmd / τ_max)²`, τ_max the actuator's
      larger `|ctrlrange|` bound (in velocity mode τ_cmd is the inner controller's force);
    - *obstacle*: `Σ_o max(d − ‖q_i − q_o‖, 0)`, the depth inside the safety distance `d` (m);
    - *termination_cost*: paid once when the episode terminates (divergence, collision), so that
      ending an episode early never pays.

    With `reward_bound=b` (v1: b = 10) the lengths are measured in units of R and each robot's
    reward is bounded: `r_i = −b·tanh(c_i / b)` with `c_i` the robot's weighted sum above, termination
    included, so every reward lies in [−b, 0]; the reward is their mean. It is `−c_i` to first order near
    the formation and saturates at −b far from it; the termination cost (100 ≫ b) makes a step of a
    failed episode cost −b. One bounded step cannot make ending early cost more than going on, so v1
    ends no episode early: with `absorb_divergence=True` a diverged episode stays frozen (the loop steps
    its row no more) and every remaining step pays −b until the truncation at 1 000 steps (`info`
    says `diverged` from then on, `terminated` stays false); with `terminate_on_collision=False` a
    collision is charged by the obstacle term (the depth inside `d`) at every step and reported in
    `info["collision"]`. So a v1 return is at least −b · 1 000 and ending early never pays.

    `info` holds each weighted term (`reward_radius`, `reward_spacing`, `reward_tracking`,
    `reward_ctrl`, `reward_obstacle`, `reward_termination`) and the per-robot rewards
    `reward_robots` (n,), whose mean is the reward.

    ## Starting State
    The scenario's initial positions at rest, plus `U[−reset_noise_scale, reset_noise_scale]`
    per robot and axis drawn from the env's seeded generator (default 0: the paper's positions).
    A scenario with a `randomize:` section (every v1 scenario) draws, per episode seed, its starts
    (`jitter` or `annulus`), masses, disturbance multiplier and obstacle placement, exactly as
    `nsb-mujoco run --seed s` does: `reset(seed=s)` gives the episode of run seed `s`, and each
    reset with a new seed draws again.
    `reset(options={"initial_positions": q0})` sets them explicitly ((n, p), metres). The ring
    order (`outer.ring_order: auto`) is each episode's own, from its starts (drawn or given). The
    seed of `reset(seed=s)` is also the closed loop's seed (measurement noise, gaussian
    disturbances), as `nsb-mujoco run --seed s`; `reset()` without a seed draws a new one from
    the env's generator.

    ## Episode End
    ### Termination
    - divergence: the state or the command becomes non-finite or leaves the scenario's
      `divergence` bounds (`ClosedLoop.check`); `info["diverged_reason"]` says which, and what became
      of the episode ("…; the episode terminated", or with `absorb_divergence` (v1), where
      `terminated` stays false, "…; the episode goes on frozen … until it is truncated");
    - collision (if `terminate_on_collision`, default true): a robot's centre comes closer to an
      obstacle's centre than the obstacle's radius plus the robot's radius;
    - an action that is non-finite or beyond ±1e150 (in physical units): zero is sent instead, the
      episode ends with a finite reward (its termination cost) and `diverged_reason` names the robot
      (a divergence: with `absorb_divergence` the episode goes on frozen instead).
      An action of complex numbers, strings or the wrong size raises `ScenarioError`.
      `copy.deepcopy(env)` gives a working copy, also mid-episode: a new env with the same arguments
      replays the episode (its reset and every action since, which the env keeps: n·p float64 per
      step, 80 KB for a v1 episode, 6.4 MB for EscortPaper2D-v0's 80 000 steps) and takes on the env's
      random generator; the replay takes time in proportion to the steps taken. A vector env cannot be
      deep-copied (`TypeError`).

    ### Truncation
    At the scenario's `duration`: `duration / dt` steps (`env.max_episode_steps`), 80 000 for
    EscortPaper2D-v0 and 200 000 for EscortPaper3D-v0 with the default `frame_skip`, 1 000 for the v1 ids. The env truncates
    itself; the registered ids also carry this number as `max_episode_steps` for Gymnasium's
    `TimeLimit` (pass `max_episode_steps=` to `gym.make` when an override makes episodes longer).

    ## Info
    `reset()` and `step()` return the same keys (per robot `(n,)`, per axis `(n, p)`):
    `time`; at the new state, true positions: `tracking_error` `‖q_d − q‖`, `velocity_error`
    `‖q̇_d − q̇‖` (q̇_d of the observation), `radius_error`, `spacing_error` (per ring edge),
    `obstacle_clearance` (min centre distance, `inf` without obstacles), `safety_violation`
    (some robot inside `d`), `collision`, `diverged`, `diverged_reason`, `q`, `qdot`, `target`,
    `obstacles`; of the step's forces: `tau_cmd` (commanded), `tau_applied` (after MuJoCo's
    clipping; 0 once a diverged row is stopped: nothing is applied), `disturbance` (τ^d at the step),
    `saturation_fraction`; and the reward terms
    (zero at reset). These are the per-step quantities the benchmark's metrics sum (`nsb_mujoco.core.metrics`).

    ## Arguments
    ```python
    import gymnasium as gym, nsb_mujoco
    env = gym.make("nsb_mujoco/EscortPaper-v0", scenario="obstacle_path_2d", action_mode="velocity",
                   inner_controller="pd_smc", overrides=["duration=20"])
    ```

    | Parameter | Type | Default | Description |
    |---|---|---|---|
    | `scenario` | **str, Path, Scenario** | `"paper_case1_2d"` | shipped scenario name or YAML path |
    | `overrides` | **list[str]** | `[]` | `--set`-style `"key=value"` scenario overrides, e.g. `"duration=10"`, `"outer.R=6"` |
    | `action_mode` | **str** | `"force"` | `"force"` (policy = inner layer), `"velocity"` (policy = outer layer) or `"residual"` (policy adds to the inner layer's force) |
    | `residual_scale` | **float** | `0.2` | residual mode: the action's bound as a fraction of the larger `ctrlrange` bound |
    | `inner_controller` | **str** | `"irpd_smc"` | velocity mode's inner layer: `irpd_smc`, `rpd_smc`, `pd_smc`, `apd_smc`, `asmc` or `module:Class` (options from the scenario's `controller` section) |
    | `velocity_limit` | **float** | `5.0` | bound of the desired velocities in velocity mode (m/s); the NSB layer's own start-up velocities reach about 11 m/s in the paper cases |
    | `normalize_action` | **bool** | `True` | action Box `[-1, 1]` scaled to the physical range, or the physical range itself |
    | `frame_skip` | **int** | scenario's `control_decimation` (1) | physics steps per env step (overrides `control_decimation`) |
    | `reset_noise_scale` | **float** | `0.0` | half-width of the uniform spread of the initial positions (m) |
    | `radius_cost_weight` | **float** | `1.0` | w_radius |
    | `spacing_cost_weight` | **float** | `1.0` | w_spacing |
    | `tracking_cost_weight` | **float** | `1.0` | w_tracking |
    | `ctrl_cost_weight` | **float** | `0.1` | w_ctrl |
    | `obstacle_cost_weight` | **float** | `10.0` | w_obstacle |
    | `termination_cost` | **float** | `100.0` | paid once at termination |
    | `terminate_on_collision` | **bool** | `True` (v1: `False`) | end the episode when a robot hits an obstacle |
    | `normalize_observation` | **bool** | `False` (v1: `True`) | observation relative to the target, in units of R and of the episode |
    | `reward_bound` | **float** | `None` (v1: `10`) | each robot's reward `−b·tanh(c/b)`, lengths in R: rewards in [−b, 0] |
    | `dtype` | **str** | `"float64"` (v1: `"float32"`) | the observation's and action's dtype |
    | `absorb_divergence` | **bool** | `False` (v1: `True`) | a divergence freezes the episode, each remaining step paying the termination cost, instead of ending it |
    | `track_metrics` | **bool** | `False` | sum the benchmark's metrics as the episode runs: `env.episode_metrics()` |
    | `render_mode` | **str** | `None` | `"rgb_array"`, or `"human"` where a display exists |
    | `width`, `height` | **int** | `640`, `480` | frame size (pixels) |
    | `camera_name` / `camera_id` | **str** / **int** | `None` | the renderer's camera (default `"auto"`, framing the scene) |
    | `default_camera_config` | **dict** | `None` | attributes set on the renderer's camera (e.g. `distance`, `azimuth`, `elevation`) |

    Bad arguments raise `nsb_mujoco.ScenarioError` (one line naming what is wrong).

    ## Version History
    * v1: Defaults a learner can use (the v0 episode, 80 000 steps of 1 ms, gave a PPO learner one
      episode in 20 000 steps, returns to −5e7, observations to ±4e8 and identical evaluation episodes):
      20 ms control over the same 1 ms physics, episodes of 1 000 steps (20 s), starts and disturbance
      amplitude drawn per seed through the scenario's `randomize:` section, float32 spaces, a normalised
      observation with tight bounds, a reward in [−10, 0] with termination included, no early end (a
      divergence is absorbing, a collision is charged), `render_fps` 50. The task, the layers and the
      info are v0's.
    * Names (issue 30): the paper's episodes, `Escort2D-v0`, `Escort3D-v0` and `Escort-v0` until then,
      are `EscortPaper2D-v0`, `EscortPaper3D-v0` and `EscortPaper-v0`, the same envs: Gymnasium took each
      old id for an out-of-date version of the learning task (v1) and warned at every `make`. The old
      ids still make them, for one release, with one `DeprecationWarning` naming the replacement
      (`nsb_mujoco.RENAMED_IDS`). A later change that can move results makes the next version of the
      same name (`EscortPaper2D-v1`, `Escort2D-v2`); a new task, a new name.
    * v0: Initial version (MuJoCo ≥ 4.0, Gymnasium ≥ 1.0). Fixes applied since, in both versions: a
      non-finite or absurd action ends the episode with a finite reward (it used to give NaN or −inf
      rewards for the rest of the episode); a complex or string action raises; `copy.deepcopy` gives a
      copy in the same state (it gave an env that was never reset); a scenario with a `randomize:` section draws again
      at every reset with a new seed (it used to start every episode from the scenario's own positions).
    """

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 1000}

    def __init__(self, scenario="paper_case1_2d", render_mode=None, width: int = 640, height: int = 480,
                 camera_name=None, camera_id=None, default_camera_config=None, frame_skip=None,
                 reset_noise_scale: float = 0.0, action_mode: str = "force", inner_controller: str = "irpd_smc",
                 velocity_limit: float = 5.0, normalize_action: bool = True, overrides=(),
                 terminate_on_collision: bool = True, residual_scale: float = 0.2,
                 normalize_observation: bool = False, reward_bound=None, dtype="float64",
                 track_metrics: bool = False, absorb_divergence: bool = False, **reward_weights):
        utils.EzPickle.__init__(self, scenario, render_mode, width, height, camera_name, camera_id,
                                default_camera_config, frame_skip, reset_noise_scale, action_mode,
                                inner_controller, velocity_limit, normalize_action, overrides,
                                terminate_on_collision, residual_scale, normalize_observation, reward_bound, dtype,
                                track_metrics, absorb_divergence, **reward_weights)
        self.core = core = EscortCore(1, scenario, frame_skip=frame_skip, reset_noise_scale=reset_noise_scale,
                                      action_mode=action_mode, inner_controller=inner_controller,
                                      velocity_limit=velocity_limit, normalize_action=normalize_action,
                                      residual_scale=residual_scale, overrides=overrides,
                                      terminate_on_collision=terminate_on_collision,
                                      normalize_observation=normalize_observation, reward_bound=reward_bound,
                                      dtype=dtype, track_metrics=track_metrics,
                                      absorb_divergence=absorb_divergence, **reward_weights)
        self.frames = FrameSource(core.scenario, core.loop.sm.model, render_mode, width, height, camera_name,
                                  camera_id, default_camera_config)
        self.render_mode = render_mode
        self.action_mode = core.action_mode
        self.action_space = core.action_space
        self.observation_space = core.observation_space
        self.adopt(core)
        self.metadata = {"render_modes": render_modes(), "render_fps": int(round(1.0 / core.dt))}
        self._started = False
        self._episode = None  # (run seed, initial positions or None) of the episode, for a copy's replay
        self._actions = np.zeros((0, core.n * core.p))  # its actions so far, rows [0, _taken)
        self._taken = 0

    def __deepcopy__(self, memo):
        """A working copy, also mid-episode: a new env with the same arguments that replays this episode (its
        reset and every action since: time in proportion to the steps taken) and takes on this env's random
        generator, so that both go on alike and apart. Exact for the built-in layers, which are deterministic; a
        Python inner controller must be too."""
        new = type(self)(*self._ezpickle_args, **self._ezpickle_kwargs)
        memo[id(self)] = new
        if self._episode is not None:
            seed, q0 = self._episode
            new._start(seed, q0)
            for action in self._actions[:self._taken]:
                new.core.step_row(action)
                new._after_step(action, show=False)
        new._np_random = copy.deepcopy(self._np_random, memo)
        new._np_random_seed = self._np_random_seed
        new.action_space = copy.deepcopy(self.action_space, memo)  # with their own random generators, as drawn
        new.observation_space = copy.deepcopy(self.observation_space, memo)
        return new

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        core = self.core
        q0 = None
        options = options or {}
        if not isinstance(options, dict):
            _fail(f"reset options: expected a mapping, got {options!r}")
        if "initial_positions" in options:
            q0 = np.asarray(options["initial_positions"], dtype=float)
            if q0.shape != (core.n, core.p) or not np.isfinite(q0).all():
                _fail(f"reset options: initial_positions: expected {core.n} × {core.p} finite numbers, "
                      f"got shape {q0.shape}")
        run_seed = episode_seed(self.np_random, seed)
        if core.reset_noise_scale > 0:
            base = core.loop.starts([run_seed])[0] if q0 is None else q0
            q0 = base + self.np_random.uniform(-core.reset_noise_scale, core.reset_noise_scale, base.shape)
        obs, info = self._start(run_seed, q0)
        if self.render_mode == "human":
            self.render()
        return obs[0], _row(info, 0)

    def _start(self, run_seed: int, q0):
        """The episode of run seed ``run_seed`` from q0 (n, p) or the scenario's (drawn) starts: core.reset's
        obs and info."""
        out = self.core.reset(seeds=[run_seed], initial_positions=None if q0 is None else q0[None])
        self._episode = (run_seed, None if q0 is None else np.array(q0, dtype=float))
        self._taken = 0
        self._started = True
        self.frames.start(self.core.scene()[0][0], self.core.dt)
        return out

    def episode_metrics(self) -> dict:
        return super().episode_metrics()[0]

    def step(self, action):
        action = self.core.flat_action(action)
        out = self.core.step_row(action)
        self._after_step(action)
        return out

    def step_agents(self, action):
        """``step`` with one info per robot (``EscortCore.step_agents``): obs, reward, terminated, truncated and a
        list of n infos, each the team's entries and the robot's own; what the PettingZoo face hands its agents."""
        action = self.core.flat_action(action)
        out = self.core.step_agents(action)
        self._after_step(action)
        return out

    def _after_step(self, action, show: bool = True) -> None:
        """A step taken with ``action`` (flat_action's): kept for a copy's replay; the trail, and the window."""
        if self._taken == len(self._actions):  # room for as many steps again
            self._actions = np.concatenate([self._actions, np.zeros((max(64, self._taken), self._actions.shape[1]))])
        self._actions[self._taken] = action
        self._taken += 1
        if self.render_mode is not None:
            self.frames.record(self.core.scene()[0][0])
            if show and self.render_mode == "human":
                self.render()

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("EscortEnv.render() without a render_mode: make the env with render_mode='rgb_array'")
            return None
        if not self._started:
            _fail("render(): call reset() first")
        q, target, obstacles, t = self.core.scene()
        ring = self.core.loop.ring_order(0)  # the episode's (ring_order auto: from its starts)
        if self.render_mode == "human":
            self.frames.show(q[0], target[0], obstacles[0], float(t[0]), ring_order=ring)
            return None
        return self.frames.frame(q[0], target[0], obstacles[0], float(t[0]), ring)

    def close(self):
        self.frames.close()


def _row(info: dict, b: int) -> dict:
    """One row of a batched info dict (scalars as Python numbers)."""
    out = {}
    for key, value in info.items():
        item = value[b]
        if isinstance(item, np.ndarray):
            out[key] = item  # a view of an array made at this step
        elif isinstance(item, (np.bool_, bool)):
            out[key] = bool(item)
        elif isinstance(item, np.floating):
            out[key] = float(item)
        else:
            out[key] = item
    return out
