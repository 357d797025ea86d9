"""The closed loop's state and settings as record arrays, and the tuples compiled code takes them in.

One owner: :class:`nsb_mujoco.sim.batch.BatchRows` allocates these (``allocate_state``) and hands
them to the compiled stages (:mod:`nsb_mujoco.sim.stages`) as the namedtuples below; the
controller owns its own memory (``CompiledController.memory``), the plant its MjData.

Per robot and axis, :data:`AXIS` (B, n, p); per robot, :data:`ROBOT` (B, n); per batch row,
:data:`ROW` (B,); the task-1 errors (B, n, m) as a plain array. Time-dependent inputs of the next
W control steps of every row are a :class:`Window`; the log a :class:`Log`.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..core.records import record_type, records
from ..core.tasks.base import ACTION_LIMIT  # noqa: F401  (an env's action beyond it ends its episode)

AXIS = record_type({
    "q": "f8",  # true position at t_k, m
    "qdot": "f8",  # true velocity, m/s
    "q_meas": "f8",  # measured position (noise, held under sensor dropout)
    "qdot_meas": "f8",
    "held_q": "f8",  # the last measurement, for sensor dropout
    "held_qdot": "f8",
    "q_d": "f8",  # reference position at t_k
    "qdot_d": "f8",  # reference velocity
    "qddot_d": "f8",  # reference acceleration (q̇_d(k) − q̇_d(k−1))/h, 0 at the start
    "q_d_next": "f8",  # q_d(k+1) = q_d(k) + h q̇_d(k)
    "qdot_nsb": "f8",  # the NSB layer's q̇_d (eq. 2) at this step
    "qddot_nsb": "f8",  # its difference quotient against the last step's q̇_d (0 at the start)
    "qdot_given": "f8",  # a desired velocity given from outside (velocity mode)
    "e": "f8",  # q_d − q̂
    "edot": "f8",  # q̇_d − q̂̇
    "tau": "f8",  # commanded force, N
    "tau_last": "f8",  # the previous step's commanded force (control_variation)
    "tau_applied": "f8",  # what MuJoCo applied (clipped, times a fault's gain)
    "disturbance": "f8",  # τ^d at t_k
    "gain": "f8",  # actuator gain (1 healthy, 0 dead)
    "bias": "f8",  # force added to the command by a fault
    "residual": "f8",  # a force an env's policy adds to the controller's command (residual mode), N
})

ROBOT = record_type({
    "tracking_error": "f8",  # ‖q_d − q‖ (true state)
    "velocity_error": "f8",  # ‖q̇_d − q̇‖
    "radius_error": "f8",  # |‖q − q_t‖ − R|
    "spacing_error": "f8",  # |ring edge − l| by ring position
    "radius_task": "f8",  # f̃_3
    "ring_task": "f8",  # f̃_2 by ring position
    "tracking_norm": "f8",  # ‖q_d − q̂‖, for the adaptive obstacle gain
    "reference_capped": "f8",  # this step's speed of q̇_d if it was scaled to outer.max_reference_speed, else 0
    "speed": "f8",  # ‖q̂̇‖
    "frozen": "f8",  # 1: measurement held (sensor dropout)
    "lost": "f8",  # 1: removed from the formation (robot_lost)
    "disabled": "f8",  # 1: lost, or an actuator failed (gain 0 on some axis): outside the divergence bounds
    "reward": "f8",  # the env's per-robot reward
})

ROW = record_type({
    "alive": "i8",  # 1 while the row is stepped
    "clock": "i8",  # the row's control steps since its start
    "diverged_step": "i8",  # −1, or the step at which it diverged
    "reason": "i8",  # REASONS index, 0: none
    "reason_robot": "i8",
    "nonfinite": "i8",  # 1: the bad value was non-finite, 0: beyond its bound
    "ring": "i8",  # the ring in effect (0: the scenario's; robots lost: a later one)
    "lower": "f8",  # the row's actuator range (its plant's ctrlrange, N): MuJoCo clips to it
    "upper": "f8",
})
REASONS = ("", "command", "distance from the target", "speed", "warning", "unsent", "error", "action", "task")
COMMAND, POSITION, VELOCITY, WARNING, UNSENT, ERROR, ACTION, TASK_END = range(1, 9)

# the loop's settings
LOOP = record_type({
    "h": "f8",  # control period, s
    "timestep": "f8",  # physics step, s
    "decimation": "i8",  # physics steps per control step
    "divergence_distance": "f8",  # divergence bounds: distance from the target, m; speed, m/s
    "velocity_bound": "f8",
    "position_noise": "f8",  # standard deviations of the measurement noise
    "velocity_noise": "f8",
    "given_velocity": "i8",  # 1: the reference follows qdot_given (velocity mode), 0: the NSB layer
    "given_forces": "i8",  # 1: tau is written from outside (a Python controller, a policy)
    "record": "i8",  # 1: metric sums and log at every step
    "log_every": "i8",
    "faults": "i8",  # number of fault pieces
    "gain_faults": "i8",  # 1: fault gains go to the models' actuator_gainprm
    "safe": "i8",  # 1: the physics is stepped outside (Plant.step_safely)
    "mj_step": "i8",  # address
    "nwarning": "i8",  # MuJoCo's warning kinds
})

# a fault piece's kind code: its index in schedules.faults.FAULT_KINDS (a test checks that they agree)
ACTUATOR_FAILURE, ACTUATOR_BIAS, SENSOR_DROPOUT, ROBOT_LOST = range(4)
FAULT = record_type({
    "kind": "i8",  # FAULT_KINDS index
    "start": "f8",
    "until": "f8",
    "scale0": "f8", "scale1": "f8", "scale2": "f8",  # actuator_failure: factor per axis
    "value0": "f8", "value1": "f8", "value2": "f8",  # actuator_bias: force per axis, N
    "ring": "i8",  # robot_lost: the ring from then on
})

RING = record_type({"robots": "i8", "spacing": "f8"})  # robots in the ring, its spacing l

TARGET = record_type({"position": "f8", "velocity": "f8"})
NOISE = record_type({"position": "f8", "velocity": "f8"})

LOG = record_type({key: "f8" for key in ("q", "qdot", "q_meas", "q_d", "qdot_d", "qddot_d", "tau_cmd", "tau_applied",
                                          "disturbance")})


class Setup(NamedTuple):
    """The settings of a run, fixed while it runs: loop, outer layer, rings, faults."""

    loop: np.ndarray  # (1,) LOOP
    outer: np.ndarray  # (1,) core.outer.OUTER
    radius_gain: np.ndarray  # (n,) Λ_3
    ring_order: np.ndarray  # (B, K, n) int64: each row's rings' robots in ring order, padded with −1
    ring_gain: np.ndarray  # (B, K, n) Λ_2 by ring position
    rings: np.ndarray  # (K,) RING
    faults: np.ndarray  # (P,) FAULT
    fault_robots: np.ndarray  # (P, n) 1 for the robots a piece acts on


class Control(NamedTuple):
    """The inner controller as its law takes it."""

    gains: np.ndarray  # (1,) the controller's gains record (core.controllers.laws.LAW_GAINS)
    table: np.ndarray  # (v,) the controller's option vectors
    memory: np.ndarray  # (B, n, k, p) the controller's state, advanced in place


class State(NamedTuple):
    axes: np.ndarray  # (B, n, p) AXIS
    robots: np.ndarray  # (B, n) ROBOT
    rows: np.ndarray  # (B,) ROW
    obstacle_errors: np.ndarray  # (B, n, m) f̃_1


class Window(NamedTuple):
    """The time-dependent inputs of the next W control steps of every row (entry c: the row's c-th step)."""

    target: np.ndarray  # (W, B, p) TARGET
    obstacles: np.ndarray  # (W, B, m, p)
    mocap: np.ndarray  # (W, dec, B, nmocap, 3): mocap_pos at each physics step
    disturbance: np.ndarray  # (W, dec, B, n, p): τ^d at each physics step
    noise: np.ndarray  # (W, B, n, p) NOISE standard normal draws


class Record(NamedTuple):
    """What a run keeps: the metric sums (every step) and the log (every log_every-th step)."""

    metric: np.ndarray  # (1,) core.metrics.METRIC_PARAMS
    sums: np.ndarray  # (B,) SUMS
    robot_sums: np.ndarray  # (B, n) ROBOT_SUMS
    recent: np.ndarray  # (B, S, n, RECENT) the last S steps' errors, for the moving means of settling_time
    log: np.ndarray  # (B, L, n, p) LOG
    target: np.ndarray  # (B, L, p)
    obstacles: np.ndarray  # (B, L, m, p)


class Env(NamedTuple):
    """What the Gymnasium env adds to the loop: its task's numbers, the episodes' flags, the observation and each
    step's info values (a block of J steps, a fresh row per step, so that a step's info stays valid). The loop
    only holds them: the env's task (core.tasks) writes them."""

    params: np.ndarray  # (1,) core.tasks.TASK_PARAMS
    collide_at: np.ndarray  # (m,) obstacle radius + robot radius, m (the loop's metrics use it too)
    low: np.ndarray  # (D,) observation bounds
    high: np.ndarray  # (D,)
    obs: np.ndarray  # (B, D)
    episodes: np.ndarray  # (B,) core.tasks.base.EPISODE
    info: np.ndarray  # (J, B) core.tasks.INFO
    info_robots: np.ndarray  # (J, B, n) core.tasks.base.INFO_ROBOT
    info_axes: np.ndarray  # (J, B, n, p) core.tasks.base.INFO_AXIS
    info_target: np.ndarray  # (J, B, p)
    info_obstacles: np.ndarray  # (J, B, m, p)
    depth: np.ndarray  # (n,) scratch
    spacing: np.ndarray  # (n,) scratch
    memory: np.ndarray  # (B, n, k, p) the task's per-row memory (core.tasks.Task.memory_slots)


def no_env(n: int, p: int, collide_at: np.ndarray) -> Env:
    """The Env of a loop that is not an env (nothing to compute but the bodies' contact distances, collide_at (m,),
    which the metrics take)."""
    from ..core.tasks.base import EPISODE, INFO_AXIS, INFO_ROBOT
    from ..core.tasks.registry import INFO, TASK_PARAMS

    m = collide_at.shape[0]
    return Env(records(TASK_PARAMS), np.ascontiguousarray(collide_at, dtype=float), np.zeros(0), np.zeros(0), np.zeros((0, 0)), records(EPISODE, 0),
               records(INFO, (0, 0)), records(INFO_ROBOT, (0, 0, n)), records(INFO_AXIS, (0, 0, n, p)),
               np.zeros((0, 0, p)), np.zeros((0, 0, m, p)), np.zeros(n), np.zeros(n), np.zeros((0, n, 0, p)))


def loop_parts() -> tuple:
    """The loop's bundle (core.jit.bundle_type) as its parts, in order: (name, the NamedTuple whose fields are
    the part's arrays, or None for one array). Setup, Control, State, Window, the plant's rows, Record,
    core.outer.Workspace, the law's scratch, Env. The bundle's layout (loop_spec), the compiled unpacking (sim.stages.unpack) and the arrays a loop hands
    over (bundle_arrays) all follow from this one list."""
    from ..core.outer import Workspace

    return (("setup", Setup), ("control", Control), ("state", State), ("window", Window),
            ("plant", None), ("record", Record), ("work", Workspace), ("scratch", None), ("env", Env))


def _array_kinds() -> dict:
    """(dtype, ndim) of each array of the bundle, by the name loop_spec gives it (part_field, or the part's)."""
    from ..core.controllers.laws import LAW_GAINS
    from ..core.metrics import METRIC_PARAMS, ROBOT_SUMS, SUMS
    from ..core.outer import OUTER
    from ..core.tasks.base import EPISODE, INFO_AXIS, INFO_ROBOT
    from ..core.tasks.registry import INFO, TASK_PARAMS
    from .plant import ROW as PLANT_ROW

    f8, i8 = np.dtype("f8"), np.dtype("i8")
    kinds = {
        "setup_loop": (LOOP, 1), "setup_outer": (OUTER, 1), "setup_radius_gain": (f8, 1),
        "setup_ring_order": (i8, 3), "setup_ring_gain": (f8, 3), "setup_rings": (RING, 1), "setup_faults": (FAULT, 1),
        "setup_fault_robots": (f8, 2),
        "control_gains": (LAW_GAINS, 1), "control_table": (f8, 1), "control_memory": (f8, 4),
        "state_axes": (AXIS, 3), "state_robots": (ROBOT, 2), "state_rows": (ROW, 1), "state_obstacle_errors": (f8, 3),
        "window_target": (TARGET, 3), "window_obstacles": (f8, 4), "window_mocap": (f8, 5),
        "window_disturbance": (f8, 5), "window_noise": (NOISE, 4),
        "plant": (PLANT_ROW, 1),
        "record_metric": (METRIC_PARAMS, 1), "record_sums": (SUMS, 1), "record_robot_sums": (ROBOT_SUMS, 2),
        "record_recent": (f8, 4), "record_log": (LOG, 4), "record_target": (f8, 3), "record_obstacles": (f8, 4),
        "scratch": (f8, 1),
        "env_params": (TASK_PARAMS, 1), "env_collide_at": (f8, 1), "env_low": (f8, 1), "env_high": (f8, 1),
        "env_obs": (f8, 2), "env_episodes": (EPISODE, 1), "env_info": (INFO, 2), "env_info_robots": (INFO_ROBOT, 3),
        "env_info_axes": (INFO_AXIS, 4), "env_info_target": (f8, 3), "env_info_obstacles": (f8, 4),
        "env_depth": (f8, 1), "env_spacing": (f8, 1), "env_memory": (f8, 4),
    }
    kinds.update({f"work_{name}": (i8 if name == "active" else f8, 1 if name in _VECTORS else 2)
                  for name in _workspace_fields()})
    return kinds


_VECTORS = {"rhs", "rhs_copy", "tmp", "member", "obstacle_rhs", "obstacle_tmp", "active"}  # Workspace's 1-d arrays


def _workspace_fields() -> tuple:
    from ..core.outer import Workspace

    return Workspace._fields


def array_names() -> list[str]:
    """The bundle's arrays in order: ``part_field`` for each field of a part's NamedTuple, the part's name for a
    lone array."""
    return [f"{name}_{field}" if part is not None else name
            for name, part in loop_parts() for field in (part._fields if part is not None else (None,))]


def loop_spec():
    """The arrays of the loop's bundle (core.jit.bundle_type), in order (loop_parts): (name, dtype, ndim) each."""
    kinds = _array_kinds()
    return [(name, *kinds[name]) for name in array_names()]


def part_bounds() -> dict:
    """{part name: (first, past the last)} of each part's arrays in the bundle (loop_parts' order)."""
    out, at = {}, 0
    for name, part in loop_parts():
        size = len(part._fields) if part is not None else 1
        out[name] = (at, at + size)
        at += size
    return out


def bundle_arrays(parts: dict) -> tuple:
    """The bundle's arrays in order from ``parts`` {part name: its NamedTuple (or any sequence of its arrays in
    field order), or the lone array}."""
    out = []
    for name, part in loop_parts():
        value = parts[name]
        out += list(value) if part is not None else [value]
    return tuple(out)


def allocate_state(batch: int, n: int, p: int, m: int) -> State:
    return State(records(AXIS, (batch, n, p), gain=1.0), records(ROBOT, (batch, n)),
                 records(ROW, batch, diverged_step=-1), np.zeros((batch, n, m)))


def empty_record(n: int, p: int, m: int, metric) -> Record:
    """A Record that keeps nothing (the env's loop)."""
    from ..core.metrics import RECENT, start_sums

    sums, robot_sums = start_sums(0, n)
    return Record(metric, sums, robot_sums, np.zeros((0, 1, n, RECENT)), records(LOG, (0, 0, n, p)),
                  np.zeros((0, 0, p)), np.zeros((0, 0, m, p)))
