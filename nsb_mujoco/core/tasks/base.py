"""The task contract: what every reinforcement-learning task of the escort scene shares.

A task says what an env's action commands, when an episode ends, what a step pays and what a policy sees.
It is a :class:`Task` (its Python side: the keywords and their defaults, the reward's named terms, the
observation's layout, its bounds) and one compiled row function, ``outputs(params, step, env, j)``, run after
every env step (and reset) of batch row ``step.b``: it reads the row as a :class:`RowStep` (the loop builds it
from its state; a task knows nothing of the loop's arrays) and writes the episode's flags, the reward's terms,
the info values of row j of the info block and the observation into ``env`` (the loop's ``Env`` arrays).

The pieces below are the ones the shipped tasks share: the action's mapping (:func:`take_action`), the
episode's end and the info every task gives (:func:`episode_outputs`, from :func:`begin_step` and
:func:`end_step`) and the observation's writer helpers (:func:`put` and its kin). A task of its own is a file that uses them
(``nsb_mujoco/core/tasks/tracking.py`` is the smallest) and a line in ``registry.TASKS``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..jit import jit
from ..metrics import StepErrors, obstacle_distances, step_errors
from ..outer import Ring, TaskErrors
from ..records import record_type

ACTION_MODES = ("force", "velocity", "residual")
ACTION_LIMIT = 1e150  # an env's action beyond this (or non-finite) ends its episode: its square stays finite
# what a task's outputs return: the episode goes on, it is over (the row stops), or a robot's index i >= 0: the
# task ended the episode at robot i (out of the task's bounds: the loop marks the row diverged, reason "task")
GO_ON, STOP = -2, -1

# the numbers every task takes (the task's own come from its Task.keywords: core.tasks.registry.TASK_PARAMS)
COMMON_PARAMS = {
    "task": "i8",  # the task's code: its index in registry.TASKS
    "terminate_on_collision": "i8",
    "max_episode_steps": "i8",
    "velocity_mode": "i8",  # 1: the action is the desired velocity; the observation's reference is what the NSB
    #                          layer would command from here
    "residual_mode": "i8",  # 1: the action is a force added to the inner controller's (residual learning)
    "action_scale": "f8",  # physical action = offset + scale · a (N, or m/s)
    "action_offset": "f8",
    "velocity_limit": "f8",  # desired velocities are kept in ±velocity_limit, m/s
    "force_max": "f8",  # the larger |ctrlrange| bound, N
    "lower": "f8",  # ctrlrange, N
    "upper": "f8",
    "d": "f8",  # safety distance, m
    "length_unit": "f8",  # m: the observation's lengths are in this unit (1, or R)
    "time_unit": "f8",  # s: the observation's time is in this unit (1, or the episode's length)
    "relative": "i8",  # 1: the observation's positions (robots, obstacles, reference) are relative to the target
    "reward_bound": "f8",  # 0: the reward is the cost's negative; b > 0: each robot's is −b·tanh(cost/b)
    "reward_length_unit": "f8",  # m: the reward's lengths are in this unit (1, or R with a reward_bound)
    "absorb_divergence": "i8",  # 1: a divergence does not end the episode; every later step pays the termination cost
}

# per batch row: the episode's flags
EPISODE = record_type({"terminated": "i8", "truncated": "i8", "live": "i8", "fresh": "i8", "steps": "i8"})

# a step's info values of one row that every task writes (its reward terms come from its Task.reward_terms);
# per robot; per robot and axis
COMMON_INFO = ("time", "collision", "saturation_fraction", "obstacle_clearance", "safety_violation", "diverged",
               "reward", "terminated", "truncated")
INFO_ROBOT = record_type({key: "f8" for key in (
    "tracking_error", "velocity_error", "radius_error", "spacing_error", "reward_robots")})
INFO_AXIS = record_type({key: "f8" for key in ("tau_cmd", "tau_applied", "disturbance", "q", "qdot")})


class Command(NamedTuple):
    """Where an action goes, of one batch row (n, p) each: the forces (force mode), the desired velocities
    (velocity mode), the force added to the inner controller's (residual mode)."""

    tau: np.ndarray
    qdot_given: np.ndarray
    residual: np.ndarray


class RowStep(NamedTuple):
    """One batch row as a task sees it after a step (or a reset): built by the loop from its state."""

    b: int  # the batch row
    t: float  # its time, s
    h: float  # the control period, s
    q: np.ndarray  # (n, p) true positions
    qdot: np.ndarray  # (n, p) true velocities
    q_meas: np.ndarray  # (n, p) measured positions
    qdot_meas: np.ndarray  # (n, p) measured velocities
    q_d: np.ndarray  # (n, p) the step's reference q_d, q̇_d, q̈_d
    qdot_d: np.ndarray
    qddot_d: np.ndarray
    q_next: np.ndarray  # (n, p) q_d(k+1), and the NSB layer's q̇_d and its difference quotient at this state: the
    qdot_nsb: np.ndarray  # reference the NSB layer would command from here (velocity mode's)
    qddot_nsb: np.ndarray
    tau: np.ndarray  # (n, p) the step's commanded force, N (the inner controller's plus a residual)
    command: Command  # where the step's action went (the forces, desired velocities or residual forces)
    tau_applied: np.ndarray  # (n, p) what MuJoCo applied (NaN: nothing, the row stopped)
    disturbance: np.ndarray  # (n, p) τ^d at the step
    lost: np.ndarray  # (n,) 1 for a robot removed from the formation
    target: np.ndarray  # (p,) target position
    target_velocity: np.ndarray  # (p,)
    obstacles: np.ndarray  # (m, p) obstacle centres
    ring: Ring  # the ring in effect
    R: float  # the ring's radius, m
    task_errors: TaskErrors  # the NSB tasks' errors at this step
    diverged: bool  # the row has diverged (now or before)


class EpisodeStep(NamedTuple):
    """What :func:`begin_step` found: the episode was running (live), the step pays the termination cost
    (charged: it terminated, or an absorbed divergence), a robot hit an obstacle (collision), the row stops."""

    live: bool
    charged: bool
    collision: bool
    stop: bool


class ObservationPart(NamedTuple):
    """One part of the flat observation: its name (``observation_structure``'s key), its axes (``n`` robots, ``p``
    axes, ``m`` obstacles; ``"1"`` one value), its kind (which bounds it takes: a key of the bounds the task's
    ``observation_bounds`` gives), whether it is a position given relative to the target under the params'
    ``relative``, and its physical unit (before the params' length and time units)."""

    name: str
    axes: str
    kind: str
    relative: bool
    unit: str


def part_shape(part: ObservationPart, n: int, p: int, m: int) -> tuple:
    """The shape of an observation part for n robots, p axes and m obstacles."""
    sizes = {"1": 1, "n": n, "p": p, "m": m}
    return tuple(sizes[axis] for axis in part.axes.split())


class Task:
    """A task's Python side (one subclass per task file; the registry gives it its code).

    ``name`` the registry's key; ``keywords`` the numbers the env takes for it as keywords and their defaults
    (weights, scales; each also a float field of the params record); ``reward_terms`` the info keys of the
    reward's weighted terms (fields of the info record), whose sum is the reward; ``observation`` the layout (in the order the
    compiled writer writes it); ``outputs`` the compiled row function. ``observation_bounds`` gives each part's
    (low, high)."""

    name = ""
    keywords: dict = {}
    reward_terms: tuple = ()
    info_fields: tuple = ()  # the task's other info scalars (fields of the info record)
    observation: tuple = ()
    memory_slots = 0  # k of the task's per-row memory (B, n, k, p), zeroed by EscortCore.reset for the rows reset
    positive = frozenset()  # the keywords that must be above zero (the others: non-negative)
    unsupported_options: tuple = ()  # the env's options this task refuses when set (e.g. absorb_divergence)
    outputs = None
    kind_bounds = None  # (scenario, normalized, max_episode_steps, dt, velocity_limit, keywords) -> {kind: (lo, hi)}

    def __init__(self, code: int):
        self.code = code

    def parts(self, n: int, p: int, m: int) -> list:
        """(name, shape) of each observation part, in order."""
        return [(part.name, part_shape(part, n, p, m)) for part in self.observation]

    def observation_bounds(self, scenario, normalized: bool, max_episode_steps: int, dt: float,
                           velocity_limit: float, keywords: dict) -> dict:
        """{part name: (low, high)} of an env on ``scenario`` (physical units, or normalised ones: lengths in R,
        time in episodes), ``max_episode_steps`` steps of ``dt`` s, velocity mode's ``velocity_limit`` (m/s), the
        task's ``keywords``: each part takes the bounds of its kind (``kind_bounds``)."""
        kinds = type(self).kind_bounds(scenario, normalized, max_episode_steps, dt, velocity_limit, keywords)
        return {part.name: kinds[part.kind] for part in self.observation}

    def action_bounds(self, scenario, action_mode: str, velocity_limit: float, residual_scale: float,
                      keywords: dict) -> tuple[float, float]:
        """The physical range that the action space's [−1, 1] maps to: the actuators' ``ctrlrange`` (force mode,
        N), ±velocity_limit (velocity mode, m/s), ±residual_scale·max|ctrlrange| (residual mode, N)."""
        if action_mode == "force":
            return float(scenario.ctrlrange[0]), float(scenario.ctrlrange[1])
        if action_mode == "velocity":
            return -velocity_limit, velocity_limit
        bound = residual_scale * float(np.abs(scenario.ctrlrange).max())
        return -bound, bound

    def __repr__(self) -> str:
        return f"<task {self.name!r}>"


@jit
def take_action(params, action, at, command):
    """An env's action for one row, action[at : at + n·p] (robot-major), mapped to physical units (params) into
    ``command``: the forces (force mode), the desired velocities kept in ±velocity_limit (velocity mode) or the
    residual force (residual mode). A value non-finite or beyond ±ACTION_LIMIT sends 0; returns the first robot
    that had one (the loop ends the episode there), −1 if none."""
    n, p = command.tau.shape
    bad = -1
    for i in range(n):
        for a in range(p):
            u = params.action_offset + params.action_scale * action[at + i * p + a]
            if not abs(u) <= ACTION_LIMIT:  # NaN, ±inf or absurd: nothing non-finite flows
                u = 0.0
                if bad < 0:
                    bad = i
            if params.velocity_mode:
                command.qdot_given[i, a] = min(max(u, -params.velocity_limit), params.velocity_limit)
            elif params.residual_mode:
                command.residual[i, a] = u
            else:
                command.tau[i, a] = u
    return bad


@jit
def reference(params, step):
    """The reference a task measures and shows: the step's (force and residual mode) or, in velocity mode, what
    the NSB layer would command from here: (q_ref, q̇_ref, q̈_ref)."""
    if params.velocity_mode != 0:
        return step.q_next, step.qdot_nsb, step.qddot_nsb
    return step.q_d, step.qdot_d, step.qddot_d


@jit
def begin_step(params, step, env, j, task_ends):
    """The episode's flags after a step (or a reset) of row step.b, and the errors of the new state into row j
    of the info block: the episode ends at a divergence (including a state out of bounds at the new step), a
    collision (terminate_on_collision) or where the task says (``task_ends``: e.g. a robot out of its arena), or
    is truncated at max_episode_steps; with absorb_divergence a divergence ends nothing: the frozen row pays the
    termination cost at every step to the truncation."""
    b = step.b
    episode = env.episodes[b]
    live = episode.live != 0
    info_robots = env.info_robots[j, b]
    q_ref, v_ref, _ = reference(params, step)
    step_errors(step.q, step.qdot, q_ref, v_ref, step.target, step.ring, step.R,
                StepErrors(info_robots.tracking_error, info_robots.velocity_error, info_robots.radius_error,
                           info_robots.spacing_error))
    closest, _, contact = obstacle_distances(step.q, step.obstacles, step.lost, params.d, env.collide_at, env.depth)
    collision = contact >= 0
    if live and not episode.fresh:
        episode.steps += 1
    absorb = params.absorb_divergence != 0
    ends = live and ((step.diverged and not absorb) or (collision and params.terminate_on_collision != 0)
                     or task_ends)
    cut = live and not ends and episode.steps >= params.max_episode_steps
    if ends:
        episode.terminated = 1
    if cut:
        episode.truncated = 1
    info = env.info[j, b]
    info.time, info.collision, info.obstacle_clearance = step.t, collision, closest
    info.safety_violation, info.diverged = closest < params.d, step.diverged
    return EpisodeStep(live, ends or (live and step.diverged and absorb), collision,
                       episode.terminated != 0 or episode.truncated != 0)


@jit
def end_step(params, step, env, j, episode_step):
    """The info that every task gives (the flags, the forces, the target and obstacles into row j) and the
    episode's flags for the next step."""
    b = step.b
    episode, info = env.episodes[b], env.info[j, b]
    info.terminated, info.truncated = episode.terminated, episode.truncated
    n, p = step.q.shape
    saturated = 0.0
    for i in range(n):
        for a in range(p):
            out = env.info_axes[j, b, i, a]
            tau, applied = step.tau[i, a], step.tau_applied[i, a]
            out.tau_cmd, out.tau_applied, out.disturbance = tau, applied if applied == applied else 0.0, \
                step.disturbance[i, a]  # NaN: nothing applied (stopped)
            out.q, out.qdot = step.q[i, a], step.qdot[i, a]
            if tau < params.lower or tau > params.upper:
                saturated += 1.0
    info.saturation_fraction = saturated / (n * p)
    for a in range(p):
        env.info_target[j, b, a] = step.target[a]
    for o in range(step.obstacles.shape[0]):
        for a in range(p):
            env.info_obstacles[j, b, o, a] = step.obstacles[o, a]
    episode.live = 0 if episode.terminated or episode.truncated else 1
    episode.fresh = 0


@jit(inline="always")  # its callers pass their functions: inlined, those calls are static (and cacheable)
def episode_outputs(params, step, env, j, ends, reward, observe):
    """A task's outputs after a step (or a reset) of row step.b from its row functions: ``ends(params, step, env,
    j)`` the robot at which the task ends the running episode (out of its bounds; −1: none; ``never_ends``), the
    flags (begin_step), ``reward(params, step, env, j, episode_step)`` into row j of the info block,
    ``observe(params, step, env, fresh)`` the row's observation into env.obs while the episode runs or has just
    started (fresh), the common info (end_step). Returns the robot that ended it, or STOP if the row stops (its
    episode ended), else GO_ON."""
    ending = ends(params, step, env, j)
    episode_step = begin_step(params, step, env, j, ending >= 0)
    if ending >= 0:
        env.info[j, step.b].diverged = True  # the loop marks the row diverged, reason "task"
    reward(params, step, env, j, episode_step)
    if observes(step, env):
        observe(params, step, env, env.episodes[step.b].fresh != 0)
    end_step(params, step, env, j, episode_step)
    if ending >= 0:
        return ending
    return STOP if episode_step.stop else GO_ON


@jit
def never_ends(params, step, env, j):
    """A task that ends no episode of its own (only the loop's divergences, collisions and the time limit)."""
    return -1


@jit
def observes(step, env):
    """Whether the row's observation is written at this step: its episode runs, or it has just started (call it
    before end_step)."""
    episode = env.episodes[step.b]
    return episode.live != 0 or episode.fresh != 0


@jit
def effort(tau, i, force_max):
    """Robot i's control effort summed over axes: Σ_a (τ_ia / force_max)² (the reward's ctrl term divides by p)."""
    total = 0.0
    for a in range(tau.shape[1]):
        x = tau[i, a] / force_max
        total += x * x
    return total


@jit
def bounded(cost, bound):
    """A robot's reward from its cost: −cost, or −b·tanh(cost/b) with a reward_bound b > 0 (in [−b, 0]; a NaN
    cost pays −b)."""
    if bound > 0.0:
        cost = bound * np.tanh(cost / bound) if cost == cost else bound
    return -cost


@jit
def put(obs, at, x, low, high):
    """obs[at] ← x kept in [low[at], high[at]] (NaN as 0, ±inf at the bounds); returns at + 1."""
    if x != x:
        x = 0.0
    obs[at] = min(max(x, low[at]), high[at])
    return at + 1


@jit
def put_vector(obs, at, values, low, high, unit=1.0):
    """values (k,) divided by unit."""
    for i in range(values.shape[0]):
        at = put(obs, at, values[i] / unit, low, high)
    return at


@jit
def put_matrix(obs, at, values, low, high, unit=1.0):
    """values (k, p) divided by unit."""
    for i in range(values.shape[0]):
        for a in range(values.shape[1]):
            at = put(obs, at, values[i, a] / unit, low, high)
    return at


@jit
def put_points(obs, at, points, origin, relative, low, high, unit):
    """points (k, p), less origin (p,) if relative, divided by unit."""
    for i in range(points.shape[0]):
        for a in range(points.shape[1]):
            x = points[i, a] - origin[a] if relative else points[i, a]
            at = put(obs, at, x / unit, low, high)
    return at
