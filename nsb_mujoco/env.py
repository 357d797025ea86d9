"""Gymnasium environment: the escort task (SPEC §1) with either control layer replaceable by a policy.

``EscortEnv`` is one episode (``B = 1``) of :class:`~nsb_mujoco.simulation.ClosedLoop`;
:class:`EscortCore` holds everything that is computed per step, for ``B`` rows at once,
and is shared with the batched :class:`~nsb_mujoco.vector_env.EscortVectorEnv` and the
PettingZoo wrapper. Nothing here re-implements the plant, the NSB layer, the controllers
or the metrics: the closed loop's stepping API does the work, and the reward and the
``info`` quantities come from :mod:`nsb_mujoco.metrics` and :mod:`nsb_mujoco.tasks`. In force mode
with the rows on one clock, :mod:`nsb_mujoco.fused_env` does the whole step in one compiled call
instead, with the same results.
"""

from __future__ import annotations

import copy
import math
import os
import sys
from collections import OrderedDict
from pathlib import Path

import gymnasium as gym
import numpy as np
from gymnasium import spaces, utils

from . import fused_env
from .controllers import make_controller
from .errors import ScenarioError
from .metrics import obstacle_distances, radius_errors, spacing_errors
from .scenario import Scenario, load_scenario, validate_with_overrides
from .simulation import ClosedLoop
from .tasks import obstacle_error

ACTION_MODES = ("force", "velocity")

# the defaults of the reward weights, also shown in EscortEnv's docstring
REWARD_DEFAULTS = {
    "radius_cost_weight": 1.0,
    "spacing_cost_weight": 1.0,
    "tracking_cost_weight": 1.0,
    "ctrl_cost_weight": 0.1,
    "obstacle_cost_weight": 10.0,
    "termination_cost": 100.0,
}

# info entries that hold one value per robot (first axis n), for the PettingZoo wrapper
PER_ROBOT_INFO = ("tracking_error", "velocity_error", "radius_error", "spacing_error", "q", "qdot",
                  "tau_cmd", "tau_applied", "disturbance", "reward_robots")


def _fail(message: str):
    raise ScenarioError(message)


def _positive_int(name: str, value) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        _fail(f"{name}: expected a positive integer, got {value!r}")
    return int(value)


def _number(name: str, value, *, positive=False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        _fail(f"{name}: expected a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value) or value < 0 or (positive and value == 0):
        _fail(f"{name}: expected a {'positive' if positive else 'non-negative'} finite number, got {value}")
    return value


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
        overrides.append(f"control_decimation={_positive_int('frame_skip', frame_skip)}")
    if isinstance(scenario, Scenario):
        return validate_with_overrides(copy.deepcopy(scenario.raw), scenario.source, overrides)
    if not isinstance(scenario, (str, Path)):
        _fail(f"scenario: expected a shipped scenario name, a YAML path or a Scenario, got {scenario!r}")
    return load_scenario(str(scenario), overrides)


def episode_seed(rng: np.random.Generator, seed) -> int:
    """The closed loop's seed of an episode: ``seed`` if given, else drawn from the env's generator."""
    return int(seed) if seed is not None else int(rng.integers(0, 2**31 - 1))


class _PolicyForces:
    """The closed loop's controller in force mode: the policy's forces come from outside."""

    name = "policy"

    def reset(self, batch: int, n: int, p: int, dt: float) -> None:
        pass

    def reset_rows(self, ids) -> None:
        pass

    def __call__(self, x):
        raise RuntimeError("force mode: the forces are the policy's action")


class EscortCore:
    """B episodes of one scenario stepped together: observation, reward, termination, info.

    Per env step, one batched call of each stage of :class:`ClosedLoop`. Arrays have a
    leading batch axis; ``EscortEnv`` is ``B = 1``.
    """

    def __init__(self, num_rows: int, scenario="paper_case1_2d", *, frame_skip=None, reset_noise_scale=0.0,
                 action_mode="force", inner_controller="irpd_smc", velocity_limit=5.0, normalize_action=True,
                 overrides=(), terminate_on_collision=True, **weights):
        unknown = set(weights) - set(REWARD_DEFAULTS)
        if unknown:
            _fail(f"{sorted(unknown)[0]}: unknown keyword (reward weights: {', '.join(REWARD_DEFAULTS)})")
        self.weights = {key: _number(key, weights.get(key, default)) for key, default in REWARD_DEFAULTS.items()}
        if action_mode not in ACTION_MODES:
            _fail(f"action_mode: expected one of {', '.join(ACTION_MODES)}, got {action_mode!r}")
        if not isinstance(inner_controller, str):
            _fail(f"inner_controller: expected a controller name or module:Class, got {inner_controller!r}")
        for name, value in (("normalize_action", normalize_action), ("terminate_on_collision", terminate_on_collision)):
            if not isinstance(value, (bool, np.bool_)):
                _fail(f"{name}: expected true or false, got {value!r}")
        self.action_mode = action_mode
        self.velocity_limit = _number("velocity_limit", velocity_limit, positive=True)
        self.reset_noise_scale = _number("reset_noise_scale", reset_noise_scale)
        self.normalize_action = bool(normalize_action)
        self.terminate_on_collision = bool(terminate_on_collision)
        self.scenario = sc = load_env_scenario(scenario, overrides, frame_skip)
        self.B = _positive_int("num_envs", num_rows)
        if action_mode == "force":
            make_controller(inner_controller)  # unused in force mode (the policy is the inner layer): checked only
            controller = _PolicyForces()
        else:
            controller = inner_controller  # with the scenario's controller options
        self.loop = ClosedLoop(sc, controller, seeds=[sc.seed] * self.B)
        self.n, self.p, self.m = sc.n, sc.dim, len(sc.obstacles)
        self.dt = sc.control_dt
        self.max_episode_steps = self.loop.steps
        self.inner_controller = self.loop.controller_name
        self._build_spaces()
        self._collide_at = (np.array([o.radius for o in sc.obstacles]) + sc.robot_radius)
        self._spacing_owner = np.asarray(sc.outer.ring_order)
        ctrl = self.loop.sm.model.actuator_ctrlrange.reshape(self.n, self.p, 2)
        self._force_max = np.maximum(np.abs(ctrl[..., 0]), np.abs(ctrl[..., 1]))  # (n, p)
        self._ctrl_lo, self._ctrl_hi = ctrl[..., 0], ctrl[..., 1]
        self._s = self._ref = None
        self._pending = None  # the compiled step whose buffers hold s and ref, until they are asked for
        self._compiled = fused_env.CompiledEnvStep(self) if fused_env.unsupported(self) is None else None

    # the last sense and reference (simulation.Sensed, nsb.Reference); after a compiled step made when asked
    @property
    def s(self):
        if self._pending is not None:
            self._s, self._ref = self._pending.materialize()
            self._pending = None
        return self._s

    @s.setter
    def s(self, value):
        self.s  # noqa: B018  (keeps ref of a pending compiled step)
        self._s = value

    @property
    def ref(self):
        self.s  # noqa: B018
        return self._ref

    @ref.setter
    def ref(self, value):
        self.s  # noqa: B018
        self._ref = value

    # ------------------------------------------------------------ spaces

    def _build_spaces(self) -> None:
        sc, n, p, m = self.scenario, self.n, self.p, self.m
        if self.action_mode == "force":
            lo, hi = self.loop.sm.model.actuator_ctrlrange.T.astype(np.float64)
        else:
            lo, hi = np.full(n * p, -self.velocity_limit), np.full(n * p, self.velocity_limit)
        # physical action = offset + scale · a (a in [-1, 1] when normalised, else the physical value)
        if self.normalize_action:
            self.action_scale, self.action_offset = (hi - lo) / 2.0, (hi + lo) / 2.0
            self.action_space = spaces.Box(-1.0, 1.0, (n * p,), dtype=np.float64)
        else:
            self.action_scale, self.action_offset = np.ones(n * p), np.zeros(n * p)
            self.action_space = spaces.Box(lo, hi, dtype=np.float64)
        self._act_lo, self._act_hi = lo.reshape(n, p), hi.reshape(n, p)

        # finite bounds, far beyond the divergence bounds (values only reach them in a
        # diverging last step, and are clipped there); SPEC §2–3 quantities
        pos = 10.0 * sc.position_bound
        vel = 10.0 * sc.velocity_bound
        acc = 2.0 * vel / self.dt
        err_lo = -2.0 * p * pos * pos
        err_hi = 0.5 * max(sc.outer.R, sc.outer.l) ** 2
        layout = [
            ("time", (1,), 0.0, self.max_episode_steps * self.dt),
            ("q", (n, p), -pos, pos),
            ("qdot", (n, p), -vel, vel),
            ("target", (p,), -pos, pos),
            ("target_velocity", (p,), -vel, vel),
            ("obstacles", (m, p), -pos, pos),
            ("q_d", (n, p), -pos, pos),
            ("qdot_d", (n, p), -vel, vel),
            ("qddot_d", (n, p), -acc, acc),
            ("radius_error", (n,), err_lo, err_hi),
            ("ring_error", (n,), err_lo, 0.5 * sc.outer.l ** 2),
            ("obstacle_error", (n, m), 0.0, sc.outer.d),
        ]
        self.observation_structure = OrderedDict()
        self.observation_shapes = OrderedDict()
        low, high, start = [], [], 0
        for name, shape, lo_, hi_ in layout:
            size = int(np.prod(shape))
            self.observation_structure[name] = slice(start, start + size)
            self.observation_shapes[name] = shape
            low.append(np.full(size, lo_))
            high.append(np.full(size, hi_))
            start += size
        self._obs_low, self._obs_high = np.concatenate(low), np.concatenate(high)
        self.observation_space = spaces.Box(self._obs_low, self._obs_high, dtype=np.float64)

    def split_observation(self, obs) -> dict:
        """The named parts of observation(s) (..., D), each shaped (..., *shape)."""
        return split_observation(obs, self.observation_structure, self.observation_shapes)

    # ------------------------------------------------------------ stepping

    def reset(self, seeds, initial_positions=None):
        """Start all rows at t = 0 with the closed loop's seeds (B,); initial positions (B, n, p) or None."""
        if self._compiled is not None:
            self._compiled.sync()
        self._pending = None
        self.loop.reset(seeds=list(seeds), initial_positions=initial_positions)
        self.terminated = np.zeros(self.B, dtype=bool)
        self.truncated = np.zeros(self.B, dtype=bool)
        self._sense()
        self.obs = self._observation()
        zeros = np.zeros((self.B, self.n, self.p))
        return self.obs.copy(), self._info(self._errors(), zeros, zeros.copy(), zeros.copy())

    def _sense(self) -> None:
        loop = self.loop
        self.s = s = loop.sense()
        if self.action_mode == "force":
            self.ref = loop.reference(s)
        else:
            # what the NSB layer would command from here, without advancing the reference
            # (the policy's velocity replaces it in step(), through OuterLayer.follow)
            probe = copy.copy(loop.outer)
            probe.__dict__.update({k: v.copy() for k, v in vars(loop.outer).items() if isinstance(v, np.ndarray)})
            self.ref = probe.step(s.q_meas, s.qdot_meas, s.target, s.target_vel, s.obstacles)

    def physical_action(self, action) -> np.ndarray:
        """Actions (B, n·p) in the action space's units → forces (N) or velocities (m/s), (B, n, p)."""
        a = np.asarray(action, dtype=np.float64)
        if a.size != self.B * self.n * self.p:
            rows = "" if self.B == 1 else f"{self.B} envs × "
            _fail(f"action: expected {self.B * self.n * self.p} values ({rows}{self.n} robots × {self.p} axes), "
                  f"got shape {a.shape}")
        return (self.action_offset + self.action_scale * a.reshape(self.B, -1)).reshape(self.B, self.n, self.p)

    def step_row(self, action):
        """``step`` of a single row (B = 1): obs, reward, terminated, truncated as Python values, info of the row."""
        loop = self.loop
        if self._compiled is not None and loop._restarted is None and loop._in_step:
            return self._compiled.step_row(action)
        obs, reward, terminated, truncated, info = self.step(action)
        return obs[0], float(reward[0]), bool(terminated[0]), bool(truncated[0]), _row(info, 0)

    def step(self, action, restart=None):
        """One control period for every row; a row that has finished is frozen (reward 0, same flags).

        ``restart = (ids, seeds, initial_positions or None)``: rows ``ids`` (finished ones) start a
        new episode instead (``ClosedLoop.reset_rows``): they return their first observation,
        reward 0, both flags false, and the info of a reset. From then on the rows' clocks may
        differ (``Sensed.t`` (B,), per-row target and obstacles), which everything here accepts.
        """
        loop = self.loop
        if self._compiled is not None:
            if restart is None and loop._restarted is None and loop._in_step:
                return self._compiled.step(action)  # the rows on one clock, force mode: one compiled call
            self._compiled.sync()
        s, ref = self.s, self.ref
        u = self.physical_action(action)
        if self.action_mode == "force":
            tau = u
        else:
            ref = loop.outer.follow(np.clip(u, self._act_lo, self._act_hi), ref.errors)
            tau = loop.command(s, ref)
        live = ~(self.terminated | self.truncated)
        tau = loop.check(s, tau)
        tau_applied, disturbance = loop.actuate(s, tau)
        shown = live  # the rows whose observation is new
        if restart is not None:  # between the physics and sense(), so that their random streams start afresh
            ids, seeds, q0 = restart
            loop.reset_rows(ids, seeds, q0)
            fresh = np.zeros(self.B, dtype=bool)
            fresh[ids] = True
            live, shown = live & ~fresh, live | fresh
            self.terminated[fresh] = self.truncated[fresh] = False
            tau = np.where(fresh[:, None, None], 0.0, tau)
            tau_applied[fresh] = disturbance[fresh] = 0.0
        self._sense()
        loop.check(self.s, np.zeros_like(tau))  # a state out of bounds ends the episode at this step

        e = self._errors()
        terminated = live & ((loop.diverged_step >= 0) | (e["collision"] & self.terminate_on_collision))
        truncated = live & ~terminated & (loop.row_k >= self.max_episode_steps)
        self.terminated |= terminated
        self.truncated |= truncated
        if not live.all() or terminated.any() or truncated.any():
            loop.alive &= ~(self.terminated | self.truncated)  # a finished row is no longer stepped

        # the reward's cost terms per robot (B, n), weighted, at the true state
        w = self.weights
        spacing = np.empty_like(e["spacing_error"])
        spacing[:, self._spacing_owner] = e["spacing_error"]
        scaled = tau / self._force_max
        costs = np.stack([
            w["radius_cost_weight"] * e["radius_error"],
            w["spacing_cost_weight"] * spacing,
            w["tracking_cost_weight"] * e["tracking_error"],
            w["ctrl_cost_weight"] / self.p * (scaled * scaled).sum(axis=-1),
            w["obstacle_cost_weight"] * (obstacle_error(e["distances"], self.scenario.outer.d).sum(axis=-1)
                                         if self.m else np.zeros((self.B, self.n))),
        ])  # (5, B, n)
        termination = w["termination_cost"] * terminated
        reward_robots = (-costs.sum(axis=0) - termination[:, None]) * live[:, None]
        terms = -costs.mean(axis=2) * live  # (5, B)
        info = self._info(e, tau, tau_applied, disturbance)
        info["reward_robots"] = reward_robots
        for key, value in zip(REWARD_TERMS, terms):
            info[key] = value
        info["reward_termination"] = -termination
        obs = self._observation()
        self.obs = obs if shown.all() else np.where(shown[:, None], obs, self.obs)  # a finished row keeps its last
        return self.obs.copy(), reward_robots.mean(axis=1), self.terminated.copy(), self.truncated.copy(), info

    # ------------------------------------------------------------ observation, reward, info

    def _observation(self) -> np.ndarray:
        s, ref, B, rows = self.s, self.ref, self.B, self.per_row
        err = ref.errors
        parts = [
            rows(s.t, 0).reshape(B, 1),
            s.q_meas.reshape(B, -1), s.qdot_meas.reshape(B, -1),
            rows(s.target, 1), rows(s.target_vel, 1), rows(s.obstacles, 2).reshape(B, -1),
            ref.q_d.reshape(B, -1), ref.qdot_d.reshape(B, -1), ref.qddot_d.reshape(B, -1),
            err.radius.reshape(B, -1), err.ring.reshape(B, -1), err.obstacle.reshape(err.obstacle.shape[0], -1),
        ]
        if len(parts[-1]) != B:
            parts[-1] = np.broadcast_to(parts[-1], (B, parts[-1].shape[1]))
        obs = np.concatenate(parts, axis=1)
        if not np.isfinite(obs).all():  # only in a diverging step
            obs = np.nan_to_num(obs, nan=0.0)
        return np.clip(obs, self._obs_low, self._obs_high, out=obs)

    def per_row(self, x, ndim: int) -> np.ndarray:
        """A quantity of the scene (time, target, obstacles) per row, (B, ...): the loop gives one
        value of ``ndim`` dimensions while the rows' clocks agree, one per row after a row restart."""
        x = np.asarray(x)
        if x.ndim > ndim:
            return x
        return x[None] if self.B == 1 else np.broadcast_to(x, (self.B,) + x.shape)  # a view either way

    def _errors(self) -> dict:
        """Errors of the true state against the task (SPEC §6, per step), (B, ...)."""
        s, ref, sc = self.s, self.ref, self.scenario
        q = s.q
        dist = obstacle_distances(q, s.obstacles)  # (B, n, m)
        e = q - ref.q_d
        edot = s.qdot - ref.qdot_d
        return {
            "tracking_error": np.sqrt((e * e).sum(axis=-1)),  # sums in axis order, as the compiled step does
            "velocity_error": np.sqrt((edot * edot).sum(axis=-1)),
            "radius_error": radius_errors(q, self.per_row(s.target, 1), sc.outer.R),
            "spacing_error": spacing_errors(q, sc.outer.ring_order, sc.outer.l),
            "distances": dist,
            "collision": (dist < self._collide_at).any(axis=(1, 2)),
        }

    def _info(self, e, tau, tau_applied, disturbance) -> dict:
        """SPEC §6 quantities at the new state (true positions) and of the step's forces, (B, ...)."""
        s, sc, B = self.s, self.scenario, self.B
        dist = e.pop("distances")
        clearance = dist.min(axis=(1, 2)) if self.m else np.full(B, np.inf)
        info = {
            "time": np.array(self.per_row(s.t, 0), dtype=float),
            **e,
            "tau_cmd": np.array(tau, dtype=float),
            "tau_applied": tau_applied,
            "disturbance": disturbance,
            "saturation_fraction": ((tau < self._ctrl_lo) | (tau > self._ctrl_hi)).mean(axis=(1, 2)),
            "obstacle_clearance": clearance,
            "safety_violation": clearance < sc.outer.d,
            "diverged": self.loop.diverged_step >= 0,
            "diverged_reason": np.array(self.loop.diverged_reason, dtype=object),
            "q": s.q, "qdot": s.qdot,
            "target": np.array(self.per_row(s.target, 1), dtype=float),
            "obstacles": np.array(self.per_row(s.obstacles, 2), dtype=float),
            "reward_robots": np.zeros((B, self.n)),
        }
        for key in REWARD_TERMS:
            info[key] = np.zeros(B)
        return info


REWARD_TERMS = ("reward_radius", "reward_spacing", "reward_tracking", "reward_ctrl", "reward_obstacle",
                "reward_termination")  # the order of the cost terms in EscortCore.step


def split_observation(obs, structure, shapes) -> dict:
    """Named parts of flat observation(s) (..., D): each (..., *shape)."""
    obs = np.asarray(obs)
    lead = obs.shape[:-1]
    return {name: obs[..., sl].reshape(lead + tuple(shapes[name])) for name, sl in structure.items()}


# ---------------------------------------------------------------- rendering

def display_available() -> bool:
    """Whether a window can be opened (an X11 or Wayland display on Linux; always on macOS and Windows)."""
    if sys.platform.startswith("linux") or "bsd" in sys.platform:
        return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    return True


def render_modes() -> list:
    return ["rgb_array", "human"] if display_available() else ["rgb_array"]


class FrameSource:
    """Frames of the scenario for an env: :class:`nsb_mujoco.render.Renderer` (made at the first
    frame), a trail of recent true positions, and a matplotlib window for ``human`` mode.

    Camera: ``camera_name`` is the renderer's camera (``"auto"``, ``"top"``, ``"follow"``,
    ``"free"`` or a camera of the model, ``"iso"``); ``camera_id`` a model camera by index
    (−1: the free camera); ``default_camera_config`` sets attributes of the free camera
    (``distance``, ``azimuth``, ``elevation``, ``lookat``), which it implies when no camera is named.
    """

    def __init__(self, scenario, model, render_mode, width, height, camera_name, camera_id,
                 default_camera_config, trail_seconds: float = 3.0):
        if render_mode is not None and render_mode not in ("rgb_array", "human"):
            _fail(f"render_mode: expected None, 'rgb_array' or 'human', got {render_mode!r}")
        if render_mode == "human" and not display_available():
            _fail("render_mode='human': no display found (DISPLAY and WAYLAND_DISPLAY are unset); "
                  "use render_mode='rgb_array'")
        self.width = _positive_int("width", width)
        self.height = _positive_int("height", height)
        cameras = [model.camera(i).name for i in range(model.ncam)]
        if camera_name is not None and camera_id is not None:
            _fail("camera_name and camera_id: give at most one of them")
        if camera_id is not None:
            if isinstance(camera_id, bool) or not isinstance(camera_id, (int, np.integer)) \
                    or not -1 <= camera_id < len(cameras):
                _fail(f"camera_id: expected -1 (free camera) or a camera index below {len(cameras)}, got {camera_id!r}")
            camera_name = "free" if camera_id == -1 else cameras[camera_id]
        modes = ("auto", "top", "follow", "free")
        if camera_name is not None and (not isinstance(camera_name, str) or camera_name not in modes + tuple(cameras)):
            _fail(f"camera_name: expected one of {', '.join(modes + tuple(cameras))}, got {camera_name!r}")
        config = {} if default_camera_config is None else default_camera_config
        if not isinstance(config, dict):
            _fail(f"default_camera_config: expected a mapping of camera attributes, got {config!r}")
        if config:
            if camera_name not in (None, "free"):
                _fail(f"default_camera_config: applies to the free camera, but camera_name is {camera_name!r} "
                      "(the renderer aims its other cameras itself)")
            camera_name = "free"
            allowed = ("distance", "azimuth", "elevation", "lookat")
            for key in config:
                if key not in allowed:
                    _fail(f"default_camera_config: unknown key {key!r} (keys: {', '.join(allowed)})")
        self.scenario = scenario
        self.render_mode = render_mode
        self.camera = camera_name or "auto"
        self.default_camera_config = dict(config)
        self.trail_seconds = float(trail_seconds)
        self.caption = scenario.name
        self._renderer = None
        self._window = None
        self._trail = None
        self._last_shown = -np.inf

    def start(self, q, dt: float) -> None:
        """A new episode: clear the trail; q (n, p) true positions."""
        if self.render_mode is None:
            return
        K = max(2, int(round(self.trail_seconds / dt)))
        self._trail = np.empty((K,) + np.shape(q))
        self._count = 0
        self._last_shown = -np.inf
        self.record(q)

    def record(self, q) -> None:
        """Append the true positions (n, p) of a new step to the trail (a ring buffer)."""
        if self._trail is None:
            return
        self._trail[self._count % len(self._trail)] = q
        self._count += 1

    def trail(self):
        """The last trail_seconds of positions, oldest first: (K, n, p)."""
        if self._trail is None:
            return None
        K, c = len(self._trail), self._count
        return self._trail[:c].copy() if c <= K else np.roll(self._trail, -(c % K), axis=0)

    def renderer(self):
        if self._renderer is None:
            from .render import Renderer

            self._renderer = Renderer(self.scenario, width=self.width, height=self.height, camera=self.camera,
                                      trail_seconds=self.trail_seconds)
            camera = self._renderer.camera
            for key, value in self.default_camera_config.items():
                if key == "lookat":
                    camera.lookat[:] = value
                else:
                    setattr(camera, key, float(value))
        return self._renderer

    def frame(self, q, target, obstacles, t: float) -> np.ndarray:
        """The (height, width, 3) uint8 frame of true positions q (n, p), target (p,), obstacles (m, p)."""
        trail = self.trail()
        return self.renderer().frame(np.asarray(q), np.asarray(target), np.asarray(obstacles), float(t),
                                     caption=self.caption, trail=np.zeros((0,) + np.shape(q)) if trail is None
                                     else trail)

    def show(self, q, target, obstacles, t: float, force: bool = False) -> None:
        """``human`` mode: draw the frame in a matplotlib window, at most 30 frames per simulated second."""
        if not force and t - self._last_shown < 1.0 / 30.0:
            return
        self._last_shown = t
        import matplotlib.pyplot as plt

        image = self.frame(q, target, obstacles, t)
        if self._window is None:
            if not plt.get_backend().lower().startswith(("qt", "tk", "gtk", "wx", "macosx")):
                raise ScenarioError(f"render_mode='human': matplotlib's backend {plt.get_backend()!r} cannot open "
                                    "a window (set MPLBACKEND=TkAgg or QtAgg, or use render_mode='rgb_array')")
            fig, ax = plt.subplots(figsize=(self.width / 100, self.height / 100), dpi=100)
            ax.set_axis_off()
            fig.subplots_adjust(0, 0, 1, 1)
            self._window = (fig, ax.imshow(image))
            plt.show(block=False)
        else:
            self._window[1].set_data(image)
        self._window[0].canvas.draw_idle()
        plt.pause(1e-3)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if self._window is not None:
            import matplotlib.pyplot as plt

            plt.close(self._window[0])
            self._window = None


# ---------------------------------------------------------------- the env

class EscortEnv(gym.Env, utils.EzPickle):
    r"""
    ## Description
    The escort (entrapment) task of Gao, Song, Zheng, Li, *Robust coordinated tracking control
    of multiple robots system under bounded inputs* (SPEC §1): `n` point robots in 2D or 3D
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

    Registered ids: `nsb_mujoco/Escort2D-v0` (paper Case 1, scenario `paper_case1_2d`: 5 robots,
    80 s), `nsb_mujoco/Escort3D-v0` (paper Case 2, `paper_case2_3d`: 6 robots, obstacle, position
    noise, 200 s) and `nsb_mujoco/Escort-v0`, which takes `scenario=` (a shipped name or a YAML
    path). One env step is one control period, `dt = timestep · frame_skip` (1 ms by default).
    Their `vector_entry_point` is the batched `nsb_mujoco.vector_env.EscortVectorEnv`
    (`gym.make_vec(id, num_envs, vectorization_mode="vector_entry_point")`: all envs in one
    closed loop, per-env autoreset `NEXT_STEP`, the episodes of `vectorization_mode="sync"`).

    ## Action Space
    A `Box(-1, 1, (n·p,), float64)`, robot-major (index `i·p + axis`). The physical action is
    `offset + scale · a` (`env.action_offset`, `env.action_scale`):

    | `action_mode` | physical action | unit | range mapped to [-1, 1] |
    |---|---|---|---|
    | `force` | the commanded actuator forces τ | N | each actuator's `ctrlrange` |
    | `velocity` | the desired velocities q̇_d | m/s | `±velocity_limit` |

    Forces outside `ctrlrange` are clipped by MuJoCo (the commanded value is what `info`
    reports as `tau_cmd`); velocities are clipped to `±velocity_limit`. With
    `normalize_action=False` the Box is in physical units instead (N or m/s), so that
    `scale = 1`, `offset = 0` (Gymnasium's checker then warns that the Box is not normalised).

    ## Observation Space
    A flat `Box(float64)`; `env.observation_structure` maps each part's name to its slice,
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
    | `radius_error` | (n,) | m² | NSB task 3 error `R²/2 − ‖q_i − q_t‖²/2` (at `q_d`, SPEC §3) |
    | `ring_error` | (n,) | m² | NSB task 2 error `l²/2 − ‖q_{k_j} − q_{k_{j−1}}‖²/2` per ring edge |
    | `obstacle_error` | (n, m) | m | NSB task 1 error `max(d − ‖q_i − q_o‖, 0)` |

    `q, qdot, q_d, qdot_d, qddot_d` are exactly the inputs of the classical inner controllers
    (`ControlInput`). The bounds are finite and far beyond the scenario's divergence bounds
    (10× `divergence.position` for positions); only a diverging last step can reach them, and
    its values are clipped (non-finite ones set to 0).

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

    `info` holds each weighted term (`reward_radius`, `reward_spacing`, `reward_tracking`,
    `reward_ctrl`, `reward_obstacle`, `reward_termination`) and the per-robot rewards
    `reward_robots` (n,), whose mean is the reward.

    ## Starting State
    The scenario's initial positions at rest, plus `U[−reset_noise_scale, reset_noise_scale]`
    per robot and axis drawn from the env's seeded generator (default 0: the paper's positions).
    `reset(options={"initial_positions": q0})` sets them explicitly ((n, p), metres). The ring
    order (`outer.ring_order: auto`) is the scenario's, from its own initial positions. The
    seed of `reset(seed=s)` is also the closed loop's seed (measurement noise, gaussian
    disturbances), as `nsb-mujoco run --seed s`; `reset()` without a seed draws a new one from
    the env's generator.

    ## Episode End
    ### Termination
    - divergence: the state or the command becomes non-finite or leaves the scenario's
      `divergence` bounds (`ClosedLoop.check`); `info["diverged_reason"]` says which;
    - collision (if `terminate_on_collision`, default true): a robot's centre comes closer to an
      obstacle's centre than the obstacle's radius plus the robot's radius.

    ### Truncation
    At the scenario's `duration`: `duration / dt` steps (`env.max_episode_steps`), 80 000 for
    Escort2D-v0 and 200 000 for Escort3D-v0 with the default `frame_skip`. The env truncates
    itself; the registered ids also carry this number as `max_episode_steps` for Gymnasium's
    `TimeLimit` (pass `max_episode_steps=` to `gym.make` when an override makes episodes longer).

    ## Info
    `reset()` and `step()` return the same keys (per robot `(n,)`, per axis `(n, p)`):
    `time`; at the new state, true positions: `tracking_error` `‖q_d − q‖`, `velocity_error`
    `‖q̇_d − q̇‖` (q̇_d of the observation), `radius_error`, `spacing_error` (per ring edge),
    `obstacle_clearance` (min centre distance, `inf` without obstacles), `safety_violation`
    (some robot inside `d`), `collision`, `diverged`, `diverged_reason`, `q`, `qdot`, `target`,
    `obstacles`; of the step's forces: `tau_cmd` (commanded), `tau_applied` (after MuJoCo's
    clipping), `disturbance` (τ^d at the step), `saturation_fraction`; and the reward terms
    (zero at reset). These are the per-step quantities of SPEC §6's metrics.

    ## Arguments
    ```python
    import gymnasium as gym, nsb_mujoco
    env = gym.make("nsb_mujoco/Escort-v0", scenario="obstacle_path_2d", action_mode="velocity",
                   inner_controller="pd_smc", overrides=["duration=20"])
    ```

    | Parameter | Type | Default | Description |
    |---|---|---|---|
    | `scenario` | **str, Path, Scenario** | `"paper_case1_2d"` | shipped scenario name or YAML path |
    | `overrides` | **list[str]** | `[]` | `--set`-style `"key=value"` scenario overrides, e.g. `"duration=10"`, `"outer.R=6"` |
    | `action_mode` | **str** | `"force"` | `"force"` (policy = inner layer) or `"velocity"` (policy = outer layer) |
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
    | `terminate_on_collision` | **bool** | `True` | end the episode when a robot hits an obstacle |
    | `render_mode` | **str** | `None` | `"rgb_array"`, or `"human"` where a display exists |
    | `width`, `height` | **int** | `640`, `480` | frame size (pixels) |
    | `camera_name` / `camera_id` | **str** / **int** | `None` | the renderer's camera (default `"auto"`, framing the scene) |
    | `default_camera_config` | **dict** | `None` | attributes set on the renderer's camera (e.g. `distance`, `azimuth`, `elevation`) |

    Bad arguments raise `nsb_mujoco.ScenarioError` (one line naming what is wrong).

    ## Version History
    * v0: Initial version (MuJoCo ≥ 4.0, Gymnasium ≥ 1.0).
    """

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 1000}

    def __init__(self, scenario="paper_case1_2d", render_mode=None, width: int = 640, height: int = 480,
                 camera_name=None, camera_id=None, default_camera_config=None, frame_skip=None,
                 reset_noise_scale: float = 0.0, action_mode: str = "force", inner_controller: str = "irpd_smc",
                 velocity_limit: float = 5.0, normalize_action: bool = True, overrides=(),
                 terminate_on_collision: bool = True, **reward_weights):
        utils.EzPickle.__init__(self, scenario, render_mode, width, height, camera_name, camera_id,
                                default_camera_config, frame_skip, reset_noise_scale, action_mode,
                                inner_controller, velocity_limit, normalize_action, overrides,
                                terminate_on_collision, **reward_weights)
        self.core = core = EscortCore(1, scenario, frame_skip=frame_skip, reset_noise_scale=reset_noise_scale,
                                      action_mode=action_mode, inner_controller=inner_controller,
                                      velocity_limit=velocity_limit, normalize_action=normalize_action,
                                      overrides=overrides, terminate_on_collision=terminate_on_collision,
                                      **reward_weights)
        self.frames = FrameSource(core.scenario, core.loop.sm.model, render_mode, width, height, camera_name,
                                  camera_id, default_camera_config)
        self.render_mode = render_mode
        self.scenario = core.scenario
        self.action_mode = core.action_mode
        self.action_space = core.action_space
        self.observation_space = core.observation_space
        self.observation_structure = core.observation_structure
        self.observation_shapes = core.observation_shapes
        self.action_scale, self.action_offset = core.action_scale, core.action_offset
        self.max_episode_steps = core.max_episode_steps
        self.metadata = {"render_modes": render_modes(), "render_fps": int(round(1.0 / core.dt))}

    @property
    def dt(self) -> float:
        """Duration of one env step (the control period), s."""
        return self.core.dt

    def split_observation(self, obs) -> dict:
        return self.core.split_observation(obs)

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
            base = core.scenario.initial_positions if q0 is None else q0
            q0 = base + self.np_random.uniform(-core.reset_noise_scale, core.reset_noise_scale, base.shape)
        obs, info = core.reset([run_seed], None if q0 is None else q0[None])
        self.frames.start(core.s.q[0], core.dt)
        if self.render_mode == "human":
            self.render()
        return obs[0], _row(info, 0)

    def step(self, action):
        out = self.core.step_row(action)
        if self.render_mode is not None:
            self.frames.record(self.core.s.q[0])
            if self.render_mode == "human":
                self.render()
        return out

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("EscortEnv.render() without a render_mode: make the env with render_mode='rgb_array'")
            return None
        s = self.core.s
        if s is None:
            _fail("render(): call reset() first")
        if self.render_mode == "human":
            self.frames.show(s.q[0], s.target, s.obstacles, s.t)
            return None
        return self.frames.frame(s.q[0], s.target, s.obstacles, s.t)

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
