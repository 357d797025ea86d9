"""The stages of a control step, each a row function, and the one driver that runs them.

A control step k of batch row b (t_k = k·h, its own clock) is, in order:

1. :func:`sense` — the faults in effect at t_k (:func:`fault_state`), the scene's mocap bodies at t_k, the
   true state, the measured one (noise, sensor dropout);
2. :func:`outer_layer` — the NSB layer's q̇_d (eq. 2, :func:`nsb_mujoco.core.outer.task_velocity`) at q_d
   (or q̂), with q_d(0) = q̂(0);
3. :func:`advance_reference` — the reference of the step: q_d(k), q̇_d(k) (the NSB layer's, or one given
   from outside), q̈_d(k) = (q̇_d(k) − q̇_d(k−1))/h (0 at the start), q_d(k+1) = q_d(k) + h q̇_d(k), e, ė;
4. :func:`command` — the controller's law (:func:`nsb_mujoco.core.controllers.laws.control_law`), zero for a
   lost robot; forces given from outside pass through;
5. :func:`check` — divergence: a non-finite command, a state beyond the bounds;
6. :func:`actuate` — ctrl (MuJoCo clips it to ctrlrange), then per physics step qfrc_applied = −τ^d and the
   mocap bodies, and mj_step (:func:`apply_inputs`, :func:`nsb_mujoco.sim.plant.step_physics`,
   :func:`read_outputs`: the applied force, MuJoCo's warnings);
7. :func:`record` — the metric sums and the log; the row's clock moves on.

:func:`run_stages` runs ``count`` stages from stage ``begin`` for each of the given rows, wrapping into the
next step (window entry c + 1) after the last stage: a whole run is ``begin = SENSE`` and 7 stages per
step; where Python sits between two stages (a controller in Python, a policy), each side is one call.
:func:`advance` is its entry point from Python, taking the tuples of :mod:`nsb_mujoco.sim.state` flat.
"""

from __future__ import annotations

import numpy as np

from ..core.controllers.base import TrackingRow
from ..core.controllers.laws import control_law
from ..core.jit import bundle_type, jit, unbundle
from ..core.metrics import Step, StepErrors, accumulate
from ..core.tasks.base import GO_ON, Command, RowStep, take_action
from ..core.tasks.registry import task_outputs
from ..core.outer import (ADAPTIVE_CHI, ON_REFERENCE, Ring, Scene, TaskErrors, Workspace, bound_reference_speed,
                          task_velocity)
from .plant import GAINPRM_WIDTH, counters, matrix, step_physics
from .state import (ACTION, TASK_END, ACTUATOR_BIAS, ACTUATOR_FAILURE, COMMAND, ROBOT_LOST, SENSOR_DROPOUT, POSITION, UNSENT, VELOCITY, WARNING, Control, Env, Record, Setup,
                    State, Window, loop_spec, part_bounds)

LOOP_SPEC = loop_spec()
LOOP_BUNDLE = bundle_type(LOOP_SPEC)  # the loop's arrays as one argument (see advance)
# where each part's arrays lie in the bundle (state.loop_parts): constants, so that unpack's slices are static
# (numba folds a global integer into a static slice, not an item of a global tuple: hence one name per bound)
_AT = part_bounds()
SETUP_FROM, SETUP_TO = _AT["setup"]
STATE_FROM, STATE_TO = _AT["state"]
WINDOW_FROM, WINDOW_TO = _AT["window"]
RECORD_FROM, RECORD_TO = _AT["record"]
WORK_FROM, WORK_TO = _AT["work"]
ENV_FROM, ENV_TO = _AT["env"]
CONTROL_FROM, CONTROL_TO = _AT["control"]
PLANT_AT, SCRATCH_AT = (_AT[k][0] for k in ("plant", "scratch"))

SENSE, OUTER, ADVANCE, COMMAND_STAGE, CHECK, ACTUATE, RECORD = range(7)
STAGES = 7
STAGE_NAMES = ("sense", "outer_layer", "advance_reference", "command", "check", "actuate", "record")


@jit
def ring_of(setup, b, k):
    """Row b's ring k of the setup's ring table (0: the one it starts with; later ones: robots lost)."""
    count = setup.rings[k].robots
    return Ring(setup.ring_order[b, k, :count], setup.ring_gain[b, k, :count], setup.rings[k].spacing)


@jit
def fault_state(b, t, setup, state, plant):
    """The faults acting on row b at time t (start < t ≤ until): actuator gains (into the model's
    actuator_gainprm too, where the faults have gains), biases, frozen measurements, lost robots and
    the ring of the latest robot_lost piece in effect."""
    axes, robots = state.axes[b], state.robots[b]
    n, p = axes.shape
    for i in range(n):
        robots[i].frozen = 0.0
        robots[i].lost = 0.0
        for a in range(p):
            axes[i, a].gain = 1.0
            axes[i, a].bias = 0.0
    ring = 0
    latest = -np.inf
    for f in range(setup.faults.shape[0]):
        piece = setup.faults[f]
        if not (piece.start < t and t <= piece.until):
            continue
        for i in range(n):
            if setup.fault_robots[f, i] == 0.0:
                continue
            if piece.kind == SENSOR_DROPOUT:
                robots[i].frozen = 1.0
            elif piece.kind == ROBOT_LOST:
                robots[i].lost = 1.0
            for a in range(p):
                if piece.kind == ACTUATOR_FAILURE:
                    axes[i, a].gain *= piece.scale0 if a == 0 else (piece.scale1 if a == 1 else piece.scale2)
                elif piece.kind == ACTUATOR_BIAS:
                    axes[i, a].bias += piece.value0 if a == 0 else (piece.value1 if a == 1 else piece.value2)
        if piece.kind == ROBOT_LOST and (ring == 0 or piece.start >= latest):
            ring, latest = piece.ring, piece.start
    state.rows[b].ring = ring
    for i in range(n):
        if robots[i].lost != 0.0:
            for a in range(p):
                axes[i, a].gain = 0.0
                axes[i, a].bias = 0.0
        failed = False  # an axis without force: the robot cannot be held to the task (docs/metrics.md)
        for a in range(p):
            failed = failed or axes[i, a].gain == 0.0
        robots[i].disabled = 1.0 if failed else 0.0
    if setup.loop[0].gain_faults:
        gainprm = matrix(plant[b].actuator_gainprm, n * p, GAINPRM_WIDTH)
        for i in range(n):
            for a in range(p):
                gainprm[i * p + a, 0] = axes[i, a].gain


@jit
def sense(b, c, setup, state, window, plant):
    """Stage 1 at the row's t_k: faults, the scene's mocap bodies, the true and the measured state."""
    loop = setup.loop[0]
    row = state.rows[b]
    axes, robots = state.axes[b], state.robots[b]
    n, p = axes.shape
    if loop.faults:
        fault_state(b, row.clock * loop.h, setup, state, plant)
    mocap = window.mocap[c, 0, b]
    mocap_pos = matrix(plant[b].mocap_pos, mocap.shape[0], 3)
    for j in range(mocap.shape[0]):
        for y in range(3):
            mocap_pos[j, y] = mocap[j, y]
    qpos, qvel = matrix(plant[b].qpos, n, p), matrix(plant[b].qvel, n, p)
    noise = window.noise[c, b]
    for i in range(n):
        hold = robots[i].frozen != 0.0 and row.clock > 0
        for a in range(p):
            x = axes[i, a]
            x.q, x.qdot = qpos[i, a], qvel[i, a]
            x.q_meas = x.q + loop.position_noise * noise[i, a].position if loop.position_noise > 0 else x.q
            x.qdot_meas = x.qdot + loop.velocity_noise * noise[i, a].velocity if loop.velocity_noise > 0 else x.qdot
            if hold:
                x.q_meas, x.qdot_meas = x.held_q, x.held_qdot
            x.held_q, x.held_qdot = x.q_meas, x.qdot_meas


@jit
def outer_layer(b, c, setup, state, window, work):
    """Stage 2: the NSB layer's q̇_d into qdot_nsb and the task errors, at q_d (or q̂); q_d(0) = q̂(0)."""
    row = state.rows[b]
    axes, robots = state.axes[b], state.robots[b]
    n, p = axes.shape
    outer = setup.outer[0]
    obstacles = window.obstacles[c, b]
    if row.clock == 0:
        for i in range(n):
            for a in range(p):
                axes[i, a].q_d_next = axes[i, a].q_meas
    if outer.chi_mode == ADAPTIVE_CHI and (obstacles.shape[0] > 0 or outer.robot_distance > 0.0):
        # ‖e_i‖ and ‖q̂̇_i‖ feed the adaptive gain of task 1 (eq. 26)
        for i in range(n):
            se, sv = 0.0, 0.0
            for a in range(p):
                u = axes[i, a].q_d_next - axes[i, a].q_meas
                se += u * u
                sv += axes[i, a].qdot_meas * axes[i, a].qdot_meas
            robots[i].tracking_norm, robots[i].speed = np.sqrt(se), np.sqrt(sv)
    target = window.target[c, b]
    at = axes.q_d_next if outer.evaluate_on == ON_REFERENCE else axes.q_meas
    task_velocity(at, Scene(target.position, target.velocity, obstacles), outer, ring_of(setup, b, row.ring),
                  setup.radius_gain, robots.tracking_norm, robots.speed,
                  TaskErrors(state.obstacle_errors[b], robots.ring_task, robots.radius_task), axes.qdot_nsb, work)
    bound_reference_speed(axes.qdot_nsb, outer.max_reference_speed, robots.reference_capped)
    h = setup.loop[0].h
    for i in range(n):
        for a in range(p):
            x = axes[i, a]
            x.qddot_nsb = 0.0 if row.clock == 0 else (x.qdot_nsb - x.qdot_d) / h


@jit
def advance_reference(b, setup, state):
    """Stage 3: the step's reference from q̇_d (the NSB layer's, or qdot_given), and the errors e, ė."""
    loop = setup.loop[0]
    start = state.rows[b].clock == 0
    axes = state.axes[b]
    n, p = axes.shape
    for i in range(n):
        for a in range(p):
            x = axes[i, a]
            v = x.qdot_given if loop.given_velocity else x.qdot_nsb
            x.qddot_d = 0.0 if start else (v - x.qdot_d) / loop.h
            x.qdot_d = v
            x.q_d = x.q_d_next
            x.q_d_next = x.q_d + loop.h * v
            x.e = x.q_d - x.q_meas
            x.edot = v - x.qdot_meas


@jit
def command(b, c, control, state, window, scratch):
    """Stage 4: τ from the controller's law (advancing its memory), plus an env's residual force (0 unless
    residual mode); zero for a lost robot."""
    axes, robots, row = state.axes[b], state.robots[b], state.rows[b]
    target = window.target[c, b]
    control_law(control.gains[0], control.table, control.memory[b],
                TrackingRow(axes.e, axes.edot, axes.q_d, axes.qdot_d, axes.qddot_d, target.position, target.velocity,
                            row.lower, row.upper),
                axes.tau, scratch)
    n, p = axes.shape
    for i in range(n):
        for a in range(p):
            axes[i, a].tau = 0.0 if robots[i].lost != 0.0 else axes[i, a].tau + axes[i, a].residual


@jit
def diverge(row, reason, robot, nonfinite):
    row.alive = 0
    row.diverged_step = row.clock
    row.reason, row.reason_robot, row.nonfinite = reason, robot, nonfinite


@jit
def bad_robot(values, centre, relative, skip, bound):
    """(first robot whose values are non-finite or, as a vector, longer than bound — measured from centre (p,)
    if relative, else from 0 — and whether one of its values is non-finite), or (−1, 0); robots with
    skip[i] ≠ 0 are not looked at."""
    n, p = values.shape
    for i in range(n):
        if skip[i] != 0.0:
            continue
        sq = 0.0
        for a in range(p):
            u = values[i, a] - centre[a] if relative else values[i, a]
            sq += u * u
        nonfinite = 0
        for a in range(p):
            if not np.isfinite(values[i, a]):
                nonfinite = 1
        if nonfinite or np.sqrt(sq) > bound:
            return i, nonfinite
    return -1, 0


@jit
def state_divergence(b, c, setup, state, window):
    """Mark row b diverged if its true state is non-finite, a robot farther than the divergence distance from
    the target (window entry c) or faster than the velocity bound (disabled robots aside)."""
    loop = setup.loop[0]
    axes, robots, row = state.axes[b], state.robots[b], state.rows[b]
    target = window.target[c, b].position
    robot, nonfinite = bad_robot(axes.q, target, True, robots.disabled, loop.divergence_distance)
    if robot >= 0:
        diverge(row, POSITION, robot, nonfinite)
        return True
    robot, nonfinite = bad_robot(axes.qdot, target, False, robots.disabled, loop.velocity_bound)
    if robot >= 0:
        diverge(row, VELOCITY, robot, nonfinite)
        return True
    return False


@jit
def check(b, c, setup, state, window):
    """Stage 5: a non-finite command or a state beyond the bounds stops the row at this step, its τ zeroed."""
    axes, robots, row = state.axes[b], state.robots[b], state.rows[b]
    robot, nonfinite = bad_robot(axes.tau, axes.tau[0], False, robots.lost, np.inf)
    if robot >= 0:
        diverge(row, COMMAND, robot, nonfinite)
    else:
        state_divergence(b, c, setup, state, window)
    if row.alive == 0:
        n, p = axes.shape
        for i in range(n):
            for a in range(p):
                axes[i, a].tau = 0.0


@jit
def apply_inputs(b, c, j, setup, state, window, plant):
    """Physics step j of control step c: ctrl = τ (+ a fault's bias) at j = 0, qfrc_applied = −τ^d, and
    the mocap bodies at j > 0 (stage 1 set them for j = 0)."""
    axes = state.axes[b]
    n, p = axes.shape
    row = plant[b]
    if j == 0:
        ctrl = matrix(row.ctrl, n, p)
        faults = setup.loop[0].faults > 0
        for i in range(n):
            for a in range(p):
                ctrl[i, a] = axes[i, a].tau + axes[i, a].bias if faults else axes[i, a].tau
    qfrc = matrix(row.qfrc_applied, n, p)
    force = window.disturbance[c, j, b]
    for i in range(n):
        for a in range(p):
            qfrc[i, a] = -force[i, a]
    if j > 0:
        mocap = window.mocap[c, j, b]
        mocap_pos = matrix(row.mocap_pos, mocap.shape[0], 3)
        for k in range(mocap.shape[0]):
            for y in range(3):
                mocap_pos[k, y] = mocap[k, y]


@jit
def read_outputs(b, c, setup, state, window, plant):
    """After the physics of control step c: τ^d at t_k, the applied force; a MuJoCo warning stops the row."""
    axes = state.axes[b]
    n, p = axes.shape
    force = matrix(plant[b].actuator_force, n, p)
    disturbance = window.disturbance[c, 0, b]
    for i in range(n):
        for a in range(p):
            axes[i, a].tau_applied = force[i, a]
            axes[i, a].disturbance = disturbance[i, a]
    stat = counters(plant[b].warning, setup.loop[0].nwarning, 2)  # mjWarningStat rows: lastinfo, number
    for w in range(stat.shape[0]):
        if stat[w, 1] > 0 and state.rows[b].alive:
            diverge(state.rows[b], WARNING, w, 0)


@jit
def actuate_start(b, c, state, window):
    """Whether row b is actuated at control step c. A non-finite command never reaches MuJoCo (it would zero
    every actuator of the row): the row stops instead. A row stopped at this step gets the step's τ^d and a
    NaN applied force (nothing was applied)."""
    axes, row = state.axes[b], state.rows[b]
    n, p = axes.shape
    if row.alive:
        robot, nonfinite = bad_robot(axes.tau, axes.tau[0], False, state.robots[b].lost, np.inf)
        if robot >= 0:
            diverge(row, UNSENT, robot, nonfinite)
    if row.alive:
        return True
    if row.diverged_step == row.clock:
        disturbance = window.disturbance[c, 0, b]
        for i in range(n):
            for a in range(p):
                axes[i, a].tau_applied = np.nan
                axes[i, a].disturbance = disturbance[i, a]
    return False


@jit
def actuate(b, c, setup, state, window, plant):
    """Stage 6: one control period of physics for row b (apply_inputs, mj_step, per physics step; then
    read_outputs), if actuate_start lets it."""
    if not actuate_start(b, c, state, window):
        return
    loop = setup.loop[0]
    for j in range(loop.decimation):
        apply_inputs(b, c, j, setup, state, window, plant)
        step_physics(plant[b], loop.mj_step)
    read_outputs(b, c, setup, state, window, plant)


@jit
def unpack(bundle):
    """The loop's tuples from its bundle (LOOP_SPEC, state.loop_parts): Setup, Control, State, Window, the
    plant's rows, Record, Workspace, the law's scratch, Env."""
    arrays = unbundle(bundle[0])
    return (Setup(*arrays[SETUP_FROM:SETUP_TO]), Control(*arrays[CONTROL_FROM:CONTROL_TO]),
            State(*arrays[STATE_FROM:STATE_TO]), Window(*arrays[WINDOW_FROM:WINDOW_TO]), arrays[PLANT_AT],
            Record(*arrays[RECORD_FROM:RECORD_TO]), Workspace(*arrays[WORK_FROM:WORK_TO]), arrays[SCRATCH_AT],
            Env(*arrays[ENV_FROM:ENV_TO]))


@jit
def safe_substep(rows, c, j, bundle):
    """Stage 6 up to physics step j of the rows (Python then steps the physics: Plant.step_safely)."""
    setup, _, state, window, plant, _, _, _, _ = unpack(bundle)
    for r in range(rows.shape[0]):
        b = rows[r]
        if j == 0 and not actuate_start(b, c, state, window):
            continue
        if state.rows[b].alive:
            apply_inputs(b, c, j, setup, state, window, plant)


@jit
def safe_outputs(rows, c, bundle):
    """Stage 6's end for the rows the physics stepped (see safe_substep)."""
    setup, _, state, window, plant, _, _, _, _ = unpack(bundle)
    for r in range(rows.shape[0]):
        b = rows[r]
        if state.rows[b].alive:
            read_outputs(b, c, setup, state, window, plant)


@jit
def record(b, c, setup, state, window, rec, work, collide_at):
    """Stage 7: the step into the row's metric sums (collide_at (m,): each obstacle's radius + the robots') and,
    every log_every-th step, its log; the clock moves on."""
    loop = setup.loop[0]
    row = state.rows[b]
    if loop.record:
        axes, robots = state.axes[b], state.robots[b]
        k = row.clock
        target, obstacles = window.target[c, b].position, window.obstacles[c, b]
        accumulate(rec.sums[b], rec.robot_sums[b], axes.tau_last, rec.recent[b],
                   Step(k, k * loop.h, axes.q, axes.qdot, axes.q_d, axes.qdot_d, axes.tau, axes.tau_applied, target,
                        obstacles, robots.disabled, row.lower, row.upper, robots.reference_capped, collide_at),
                   ring_of(setup, b, row.ring), rec.metric[0],
                   StepErrors(robots.tracking_error, robots.velocity_error, robots.radius_error, robots.spacing_error),
                   work.tmp)
        if k % loop.log_every == 0 and k // loop.log_every < rec.log.shape[1]:
            at = k // loop.log_every
            n, p = axes.shape
            for i in range(n):
                for a in range(p):
                    x, out = axes[i, a], rec.log[b, at, i, a]
                    out.q, out.qdot, out.q_meas = x.q, x.qdot, x.q_meas
                    out.q_d, out.qdot_d, out.qddot_d = x.q_d, x.qdot_d, x.qddot_d
                    out.tau_cmd, out.tau_applied, out.disturbance = x.tau, x.tau_applied, x.disturbance
            for a in range(target.shape[0]):
                rec.target[b, at, a] = target[a]
            for o in range(obstacles.shape[0]):
                for a in range(obstacles.shape[1]):
                    rec.obstacles[b, at, o, a] = obstacles[o, a]
    row.clock += 1


@jit
def row_step(b, c, setup, state, window):
    """Row b as a task sees it after a step (or a reset) at window entry c: a core.tasks.base.RowStep. A running
    row is checked for divergence at the new state first (the loop checks a state before its actuation, so a
    step's last state is checked here)."""
    row, axes, robots = state.rows[b], state.axes[b], state.robots[b]
    if row.alive and row.clock > 0:
        state_divergence(b, c, setup, state, window)
    target = window.target[c, b]
    h = setup.loop[0].h
    return RowStep(b, row.clock * h, h, axes.q, axes.qdot, axes.q_meas, axes.qdot_meas, axes.q_d, axes.qdot_d,
                   axes.qddot_d, axes.q_d_next, axes.qdot_nsb, axes.qddot_nsb, axes.tau,
                   Command(axes.tau, axes.qdot_given, axes.residual), axes.tau_applied, axes.disturbance, robots.lost, target.position, target.velocity, window.obstacles[c, b],
                   ring_of(setup, b, row.ring), setup.outer[0].R,
                   TaskErrors(state.obstacle_errors[b], robots.ring_task, robots.radius_task), row.diverged_step >= 0)


@jit
def env_action(b, action, state, env):
    """An env's action for row b into its command (core.tasks.base.take_action); a frozen row (a diverged v1
    episode) takes none, its state staying as it stopped; a non-finite or absurd value ends the row there."""
    row = state.rows[b]
    if not row.alive:
        return
    axes = state.axes[b]
    n, p = axes.shape
    robot = take_action(env.params[0], action, b * n * p, Command(axes.tau, axes.qdot_given, axes.residual))
    if robot >= 0:
        diverge(row, ACTION, robot, 1)


@jit
def advance(rows, c0, begin, count, info_at, bundle, action):
    """``count`` stages from stage ``begin`` at window entry c0 for each row of ``rows``; a row that stopped
    (diverged, or finished) is skipped from its next step on. With ``info_at`` ≥ 0 (an env), then
    the env's task (core.tasks.registry.task_outputs) at the step reached, into row info_at of the info block. ``bundle`` is the loop's arrays
    (LOOP_BUNDLE: one argument instead of 57). A non-empty ``action`` (B·n·p,) is an env's action for each row
    first (env_action). One signature for every controller, option and env mode: the driver compiles once."""
    setup, control, state, window, plant, rec, work, scratch, env = unpack(bundle)
    if action.shape[0]:
        for r in range(rows.shape[0]):
            env_action(rows[r], action, state, env)
    for r in range(rows.shape[0]):
        b = rows[r]
        c, stage = c0, begin
        for _ in range(count):
            row = state.rows[b]
            if stage == SENSE and row.alive == 0:
                break
            if stage == RECORD:
                if row.alive or row.diverged_step == row.clock:
                    record(b, c, setup, state, window, rec, work, env.collide_at)
            elif row.alive:
                if stage == SENSE:
                    sense(b, c, setup, state, window, plant)
                elif stage == OUTER:
                    outer_layer(b, c, setup, state, window, work)
                elif stage == ADVANCE:
                    advance_reference(b, setup, state)
                elif stage == COMMAND_STAGE:
                    command(b, c, control, state, window, scratch)
                elif stage == CHECK:
                    check(b, c, setup, state, window)
                else:
                    actuate(b, c, setup, state, window, plant)
            elif stage == ACTUATE and row.diverged_step == row.clock:
                actuate(b, c, setup, state, window, plant)
            stage += 1
            if stage == STAGES:
                stage = 0
                c += 1
    if info_at >= 0:
        c = c0 + (begin + count) // STAGES
        for r in range(rows.shape[0]):
            b = rows[r]
            ended = task_outputs(env.params[0], row_step(b, c, setup, state, window), env, info_at)
            if ended >= 0 and state.rows[b].diverged_step < 0:  # the task ended the episode at robot `ended`
                diverge(state.rows[b], TASK_END, ended, 0)
            if ended != GO_ON:
                state.rows[b].alive = 0
