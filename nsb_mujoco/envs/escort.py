"""Gymnasium environment: the escort task with either control layer replaceable by a policy.

``EscortEnv`` is one episode (``B = 1``) of :class:`~nsb_mujoco.envs.core.EscortCore`, which steps B episodes
together for the batched :class:`~nsb_mujoco.envs.vector.EscortVectorEnv` and the PettingZoo wrapper too; the
task (reward, episode end, info, observation) is :mod:`nsb_mujoco.core.tasks`.
"""

from __future__ import annotations

import copy

import gymnasium as gym
import numpy as np
from gymnasium import utils

from .core import (DTYPES, INFO_BLOCK, PER_ROBOT_INFO, CoreFaces, EscortCore, ObservationUnits, _fail,
                   episode_seed, load_env_scenario, physical_parts, split_observation)
from .frames import FrameSource, render_modes

__all__ = ["DTYPES", "INFO_BLOCK", "PER_ROBOT_INFO", "CoreFaces", "EscortCore", "EscortEnv", "ObservationUnits",
           "episode_seed", "load_env_scenario", "physical_parts", "split_observation"]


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
    | `nsb_mujoco/EscortTracking2D-v0` | `escort_2d_v1`, `task="tracking"` | 20 ms | 1 000 | normalised, float32 | in [−10, 0] |
    | `nsb_mujoco/EscortFollow2D-v0` | `escort_2d_v1`, `task="follow"` (force mode ±20 N) | 20 ms | 1 000, ends when a robot leaves its arena | the follow task's (errors in R), float32 | in [0, 1.1] |

    Each task under its own name (Gymnasium reads a higher version of a name as the newer form
    of the same task): `EscortPaper*` is the paper's episode, for control research;
    `EscortTracking2D` the tracking task (`task="tracking"`, v1's episodes and units: a reward for
    following the NSB reference alone); `EscortFollow2D` the follow task (`task="follow"`: the inner layer's
    job posed so that a standard learner learns it in force mode: a positive reward with a slope at every
    distance, an episode that ends when a robot leaves its arena, an observation of errors, their integral
    and the last action, ±20 N; the module `nsb_mujoco.core.tasks.follow` documents it); `Escort*` the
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
    | `task` | **str** | `"escort"` | the task (`nsb_mujoco.core.tasks`): `"escort"`; `"tracking"` (reward: `w_tracking·tracking + w_ctrl·ctrl`, termination included; weights `tracking_cost_weight`, `ctrl_cost_weight`, `termination_cost` only); `"follow"` (the inner layer's job for a learner: its own reward, arena, observation and keywords, `help(nsb_mujoco.core.tasks.follow)`) |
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
                 track_metrics: bool = False, absorb_divergence: bool = False, task: str = "escort",
                 **task_keywords):
        utils.EzPickle.__init__(self, scenario, render_mode, width, height, camera_name, camera_id,
                                default_camera_config, frame_skip, reset_noise_scale, action_mode,
                                inner_controller, velocity_limit, normalize_action, overrides,
                                terminate_on_collision, residual_scale, normalize_observation, reward_bound, dtype,
                                track_metrics, absorb_divergence, task, **task_keywords)
        self.core = core = EscortCore(1, scenario, frame_skip=frame_skip, reset_noise_scale=reset_noise_scale,
                                      action_mode=action_mode, inner_controller=inner_controller,
                                      velocity_limit=velocity_limit, normalize_action=normalize_action,
                                      residual_scale=residual_scale, overrides=overrides,
                                      terminate_on_collision=terminate_on_collision,
                                      normalize_observation=normalize_observation, reward_bound=reward_bound,
                                      dtype=dtype, track_metrics=track_metrics,
                                      absorb_divergence=absorb_divergence, task=task, **task_keywords)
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
