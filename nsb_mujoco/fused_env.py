"""The env's force-mode step compiled: EscortCore.step for rows on one clock, in one call.

What :mod:`nsb_mujoco.fused` does for a whole run, this does for one ``env.step()``: the
policy's forces → divergence check → MuJoCo steps (``mj_step`` by its C address on the row's
own MjData, the state moving in and out of the ``mujoco.batch.Batch`` rows) → sense at the
new time → NSB reference → reward terms, observation and ``info`` quantities, for every row,
with the same kernels and the same random streams (read ahead a window at a time with
``peek``, taken as the steps go) as the step-by-step ``EscortCore.step``, which it matches
(``tests/test_fused.py``). EscortCore uses it in force mode while the rows share one clock;
a row restart (the vector env's autoreset), velocity mode, faults or contacts take the
step-by-step path, and ``sync()`` hands the state back to it first.
"""

from __future__ import annotations

import numpy as np

from . import fused, kernels
from .nsb import Reference, TaskErrors

# per-row info values, by index into the kernel's (B, F) output after the per-robot blocks
(R_TIME, R_COLLISION, R_SATURATION, R_CLEARANCE, R_SAFETY, R_DIVERGED, R_TERMINATION, R_REWARD,
 R_TERMS) = range(9)  # R_TERMS: the 5 weighted cost terms follow
ROW_SCALARS = 14
# per-robot info blocks (B, 5, n): tracking, velocity, radius, spacing (per ring edge), reward_robots
INFO_ROBOT_KEYS = ("tracking_error", "velocity_error", "radius_error", "spacing_error", "reward_robots")
# then per robot and axis (n, p): the step's forces and the new true state
FORCE_KEYS = ("tau_cmd", "tau_applied", "disturbance", "q", "qdot")
WINDOW = 256  # steps of exogenous inputs (motion, noise, disturbance) computed at once
INFO_BLOCK = 256  # steps whose info values share one array (each step's info holds views of its row)


def unsupported(core) -> str | None:
    """Why the compiled step cannot run ``core`` (an env.EscortCore), or None if it can."""
    if core.action_mode != "force":
        return "velocity mode"
    return fused.scene_unsupported(core.loop)


if kernels.AVAILABLE:
    from numba import njit

    from .fused import (P_CHI_MAX, P_H, P_R, REASON_COMMAND, REASON_POSITION, REASON_VELOCITY, REASON_WARNING,
                        _call_state, actuate_row, reference_velocity_row, row_fields, sense_row,
                        task_errors_row)

    # integer and float parameters, by index
    (J_N, J_P, J_M, J_DEC, J_NMOCAP, J_SPEC, J_NOISE_Q, J_NOISE_V, J_FEEDFORWARD, J_PAPER_RING, J_CHI_ADAPTIVE,
     J_ON_REFERENCE, J_NWARN, J_D, J_COLLISION_ENDS, J_MAX_STEPS, J_C, J_K, J_NSTATE, J_F, J_NR, J_STEP,
     J_INFO_ROW) = range(23)
    J_ORDER = 23  # the ring order follows
    (G_H, G_R, G_D, G_L, G_CHI_VALUE, G_CHI_RHO, G_CHI_R, G_CHI_GAMMA, G_CHI_MIN, G_CHI_MAX, G_STD_Q, G_STD_V,
     G_POS_BOUND, G_VEL_BOUND, G_W_RADIUS, G_W_SPACING, G_W_TRACKING, G_W_CTRL, G_W_OBSTACLE,
     G_TERMINATION) = range(20)
    # the shared row kernels read fp by fused's indices: the same places here
    assert (G_H, G_R, G_CHI_MAX) == (P_H, P_R, P_CHI_MAX)

    @njit(cache=True, nogil=True)
    def _put(dst, at, src):
        """Write the 2-D array src into dst from index at, row-major; returns the index after it."""
        for i in range(src.shape[0]):
            for a in range(src.shape[1]):
                dst[at] = src[i, a]
                at += 1
        return at

    @njit(cache=True, nogil=True)
    def _check(q, qdot, tau, pos_bound, vel_bound):
        """The reason a row diverges (fused.REASON_*), 0 if it does not: as ClosedLoop.check."""
        n, p = q.shape
        for i in range(n):
            for a in range(p):
                if not np.isfinite(tau[i, a]):
                    return REASON_COMMAND
        for i in range(n):
            for a in range(p):
                if not abs(q[i, a]) <= pos_bound:
                    return REASON_POSITION
        for i in range(n):
            for a in range(p):
                if not abs(qdot[i, a]) <= vel_bound:
                    return REASON_VELOCITY
        return 0

    @njit(cache=True, nogil=True)
    def _env_step(ip, fp, consts, addr, action, window, dist, noise_q, noise_v, buf, info_block, before, reference,
                  alive, terminated, truncated, row_k, diverged_step, ints, warn):
        """One env step of every row (see the module docstring); arrays packed as CompiledEnvStep lays them.

        addr: mj_step, mj_setState, mj_getState, the model, the batch's state rows, each row's MjData,
        then each row's fields (fused.FIELDS and the warnings). window: target, target velocity and
        obstacles at the senses, mocap positions at the physics steps and the senses. buf: sensed
        (7, B, n, p): q, q̇, q̂, q̂̇ of the last sense, τ_cmd, τ_applied, τ^d (updated); errors
        (B, n, m + 2): f̃_1, f̃_2, f̃_3; bad (B, 3, n, p); obs (B, D). info_block[ip[J_INFO_ROW]]
        (B, F): this step's info values (written). before, reference (3, B, n, p): q̇_d, q̈_d and the next
        q_d of the last step (OuterLayer's state: before[2] is q_d here, before[0] the last q̇_d) and of
        this one (written); alive,
        terminated, truncated (B,): the loop's and the env's flags (updated); ints: rows stopped now,
        rows MuJoCo warned in, reason (B,), stopped (B,).
        """
        B = action.shape[0]
        fn = addr[0:3]
        model, state = addr[3], addr[4]
        data = addr[5:5 + B]
        fields = addr[5 + B:5 + B + B * 7].reshape((B, 7))
        n, p, m, dec, nmocap = ip[J_N], ip[J_P], ip[J_M], ip[J_DEC], ip[J_NMOCAP]
        nu, D, c, k, nw = n * p, ip[J_D], ip[J_C], ip[J_K], ip[J_NWARN]
        step = ip[J_STEP]  # the loop's step count (ClosedLoop.k, Sensed.k); k is the rows' clock
        order = ip[J_ORDER:J_ORDER + ip[J_NR]]
        C, nm1 = WINDOW, max(nmocap, 1)
        target = window[0:C * p].reshape((C, p))
        target_vel = window[C * p:2 * C * p].reshape((C, p))
        at = 2 * C * p
        obstacles = window[at:at + C * m * p].reshape((C, m, p))
        at += C * m * p
        mocap_physics = window[at:at + C * dec * nm1 * 3].reshape((C, dec, nm1, 3))
        at += C * dec * nm1 * 3
        mocap_sense = window[at:at + C * nm1 * 3].reshape((C, nm1, 3))
        sensed = buf[0:7 * B * nu].reshape((7, B, n, p))
        at = 7 * B * nu
        errors = buf[at:at + B * n * (m + 2)].reshape((B, n, m + 2))
        at += B * n * (m + 2)
        bad = buf[at:at + 3 * B * nu].reshape((B, 3, n, p))
        at += 3 * B * nu
        info = info_block[ip[J_INFO_ROW]]
        obs = buf[at:at + B * D].reshape((B, D))
        events, reason, stopped = ints[0:2], ints[2:2 + B], ints[2 + B:2 + 2 * B]
        q_d, qdot_prev = before[2], before[0]
        events[0] = 0
        events[1] = 0
        h = fp[G_H]
        scale, offset = consts[0:nu], consts[nu:2 * nu]
        force_max = consts[2 * nu:3 * nu].reshape((n, p))
        ctrl_lo, ctrl_hi = consts[3 * nu:4 * nu].reshape((n, p)), consts[4 * nu:5 * nu].reshape((n, p))
        collide_at = consts[5 * nu:5 * nu + m]
        low, high = consts[5 * nu + m:5 * nu + m + D], consts[5 * nu + m + D:5 * nu + m + 2 * D]
        at = 5 * nu + m + 2 * D
        ring_gain, radius_gain = consts[at:at + n], consts[at + n:at + 2 * n]
        work = np.empty(kernels.nsb_work_size(n, p, m))
        e_norm = np.zeros(n)
        qdot_norm = np.zeros(n)
        zeros = np.zeros((n, p))
        spacing_owner = np.empty(n)
        nr = order.shape[0]
        t1 = (k + 1) * h
        # ClosedLoop.check at the last sense, on the policy's forces: as its one test over the whole batch
        # decides, a finished row's forces are zeroed only when some row fails it
        any_fails = False
        was_alive = alive.copy()
        for b in range(B):
            tau = sensed[4, b]
            for i in range(n):
                for a in range(p):
                    tau[i, a] = offset[i * p + a] + scale[i * p + a] * action[b, i * p + a]
            code = _check(sensed[0, b], sensed[1, b], tau, fp[G_POS_BOUND], fp[G_VEL_BOUND])
            if code:
                any_fails = True
                if alive[b]:
                    alive[b] = False
                    diverged_step[b] = step
                    reason[b] = code
                    bad[b, 0], bad[b, 1], bad[b, 2] = sensed[0, b], sensed[1, b], tau
        for b in range(B):
            q, qdot, qm, vm = sensed[0, b], sensed[1, b], sensed[2, b], sensed[3, b]
            tau, applied, disturbance = sensed[4, b], sensed[5, b], sensed[6, b]
            vd, qdd, q_next = reference[0, b], reference[1, b], reference[2, b]
            err1, err2, err3 = errors[b, :, :m], errors[b, :, m], errors[b, :, m + 1]
            live = not (terminated[b] or truncated[b])
            bd = b if dist.shape[1] > 1 else 0
            if any_fails and not alive[b]:
                tau[:] = 0.0
            # ClosedLoop.actuate: one control period on the row's MjData
            row_state = state + b * ip[J_NSTATE] * 8
            _call_state(fn[1], model, data[b], row_state, ip[J_SPEC])
            qpos, qvel, ctrl, qfrc, force, mocap_pos, warning = row_fields(fields, b, n, p, nmocap, nw)
            for i in range(n):
                for a in range(p):
                    disturbance[i, a] = dist[c * dec, bd, i, a]
            if alive[b]:
                for w in range(nw):
                    warning[w, 1] = 0
                actuate_row(fn[0], model, data[b], ctrl, qfrc, mocap_pos[:nmocap], tau, dist, c * dec, bd,
                            mocap_physics[c, :, :nmocap])
                applied[:] = force
                for w in range(nw):
                    warn[b, w, 0], warn[b, w, 1] = warning[w, 0], warning[w, 1]
                    if warning[w, 1] > 0:
                        events[1] = 1
                    if warning[w, 1] > 0 and alive[b]:
                        alive[b] = False
                        diverged_step[b] = step
                        reason[b] = REASON_WARNING
            row_k[b] += 1
            # sense at t_{k+1}: the mocap bodies there, the state, the noise
            for mm in range(nmocap):
                for y in range(3):
                    mocap_pos[mm, y] = mocap_sense[c, mm, y]
            _call_state(fn[2], model, data[b], row_state, ip[J_SPEC])
            sense_row(qpos, qvel, noise_q, noise_v, c, b, fp[G_STD_Q], fp[G_STD_V], ip[J_NOISE_Q] != 0,
                      ip[J_NOISE_V] != 0, q, qdot, qm, vm)
            # the NSB reference (OuterLayer.step)
            reference_velocity_row(q_d[b], qm, vm, target[c], target_vel[c], obstacles[c], order, ring_gain,
                                   radius_gain, fp, ip[J_FEEDFORWARD], ip[J_PAPER_RING] != 0, ip[J_CHI_ADAPTIVE] != 0,
                                   ip[J_ON_REFERENCE] != 0, e_norm, qdot_norm, vd, err1, err2, err3, work)
            for i in range(n):
                for a in range(p):
                    qdd[i, a] = (vd[i, a] - qdot_prev[b, i, a]) / h
                    q_next[i, a] = q_d[b, i, a] + h * vd[i, a]
            # a state out of bounds ends the episode at this step
            if alive[b]:
                code = _check(q, qdot, zeros, fp[G_POS_BOUND], fp[G_VEL_BOUND])
                if code:
                    alive[b] = False
                    diverged_step[b] = step + 1
                    reason[b] = code
                    bad[b, 0], bad[b, 1], bad[b, 2] = q, qdot, zeros
            # errors of the true state (EscortCore._errors), the end of the episode, the reward
            row = info[b]
            tracking, velocity = row[ROW_SCALARS:ROW_SCALARS + n], row[ROW_SCALARS + n:ROW_SCALARS + 2 * n]
            radius, spacing = row[ROW_SCALARS + 2 * n:ROW_SCALARS + 3 * n], row[ROW_SCALARS + 3 * n:ROW_SCALARS + 4 * n]
            reward_robots = row[ROW_SCALARS + 4 * n:ROW_SCALARS + 5 * n]
            task_errors_row(q, qdot, q_d[b], vd, target[c], order, fp[G_R], fp[G_L], tracking, velocity, radius,
                            spacing)
            for j in range(nr):
                spacing_owner[order[j]] = spacing[j]
            collision = False
            clearance = np.inf
            depth_sum = np.zeros(n)
            for i in range(n):
                for o in range(m):
                    sq = 0.0
                    for a in range(p):
                        u = q[i, a] - obstacles[c, o, a]
                        sq += u * u
                    dd = np.sqrt(sq)
                    clearance = min(clearance, dd)
                    collision = collision or dd < collide_at[o]
                    depth_sum[i] += max(fp[G_D] - dd, 0.0)
            ends = live and (diverged_step[b] >= 0 or (collision and ip[J_COLLISION_ENDS] != 0))
            cut = live and not ends and row_k[b] >= ip[J_MAX_STEPS]
            terminated[b] = terminated[b] or ends
            truncated[b] = truncated[b] or cut
            if terminated[b] or truncated[b]:
                alive[b] = False
            termination = fp[G_TERMINATION] * ends
            for cc in range(5):
                row[R_TERMS + cc] = 0.0
            reward = 0.0
            saturated = 0.0
            for i in range(n):
                effort = 0.0
                for a in range(p):
                    x = tau[i, a] / force_max[i, a]
                    effort += x * x
                    if tau[i, a] < ctrl_lo[i, a] or tau[i, a] > ctrl_hi[i, a]:
                        saturated += 1.0
                costs0 = fp[G_W_RADIUS] * radius[i]
                costs1 = fp[G_W_SPACING] * spacing_owner[i]
                costs2 = fp[G_W_TRACKING] * tracking[i]
                costs3 = fp[G_W_CTRL] / p * effort
                costs4 = fp[G_W_OBSTACLE] * depth_sum[i]
                total = costs0 + costs1 + costs2 + costs3 + costs4
                reward_robots[i] = (-total - termination) * live
                row[R_TERMS] += costs0
                row[R_TERMS + 1] += costs1
                row[R_TERMS + 2] += costs2
                row[R_TERMS + 3] += costs3
                row[R_TERMS + 4] += costs4
                reward += reward_robots[i]
            for cc in range(5):
                row[R_TERMS + cc] = -(row[R_TERMS + cc] / n) * live
            row[R_TIME] = t1
            row[R_COLLISION] = collision
            row[R_SATURATION] = saturated / nu
            row[R_CLEARANCE] = clearance
            row[R_SAFETY] = clearance < fp[G_D]
            row[R_DIVERGED] = diverged_step[b] >= 0
            row[R_TERMINATION] = -termination
            row[R_REWARD] = reward / n
            at = ROW_SCALARS + 5 * n  # then τ_cmd, τ_applied, τ^d, q, q̇ (n·p each), target (p), obstacles (m·p)
            for src in (tau, applied, disturbance, q, qdot):
                at = _put(row, at, src)
            at = _put(row, at, target[c:c + 1])
            _put(row, at, obstacles[c])
            stopped[b] = was_alive[b] and not alive[b]
            if stopped[b] != 0:
                events[0] += 1
            # the observation of the rows that were running (a finished row keeps its last)
            if live:
                ob = obs[b]
                ob[0] = t1
                at = _put(ob, _put(ob, 1, qm), vm)
                at = _put(ob, _put(ob, at, target[c:c + 1]), target_vel[c:c + 1])
                at = _put(ob, _put(ob, at, obstacles[c]), q_d[b])
                at = _put(ob, _put(ob, at, vd), qdd)
                for src in (err3, err2):
                    for i in range(n):
                        ob[at] = src[i]
                        at += 1
                _put(ob, at, err1)
                for j in range(D):
                    x = ob[j]
                    if not np.isfinite(x):
                        x = 0.0 if x != x else (1.7976931348623157e308 if x > 0 else -1.7976931348623157e308)
                    ob[j] = min(max(x, low[j]), high[j])


    kernels.key_caches_to_sources(globals(), (kernels.__file__, fused.__file__, __file__))


class CompiledEnvStep:
    """EscortCore's force-mode step through ``_env_step`` (see the module docstring)."""

    def __init__(self, core):
        self.core = core
        loop = self.loop = core.loop
        sc = loop.scenario
        B, n, p, m = loop.B, loop.n, loop.p, core.m
        self.rows = fused.RowData(loop.sm.model, B)
        self.D = len(core._obs_low)
        outer, chi = sc.outer, sc.outer.chi
        order = np.asarray(outer.ring_order, dtype=np.int64)
        self.ip = np.zeros(J_ORDER + len(order), dtype=np.int64)
        self.ip[J_ORDER:], self.ip[J_NR] = order, len(order)
        self.ip[[J_N, J_P, J_M, J_DEC, J_NMOCAP, J_SPEC, J_NWARN, J_D, J_NSTATE]] = (
            n, p, m, sc.control_decimation, loop.sm.model.nmocap, self.rows.spec, self.rows.nwarn, self.D,
            loop.batch.nstate)
        self.ip[J_FEEDFORWARD] = kernels.FEEDFORWARD_CODES[outer.target_feedforward]
        self.ip[J_PAPER_RING] = outer.ring_jacobian == "paper"
        self.ip[J_CHI_ADAPTIVE] = chi.mode == "adaptive"
        self.ip[J_ON_REFERENCE] = outer.evaluate_on == "reference"
        self.ip[J_COLLISION_ENDS] = core.terminate_on_collision
        self.ip[J_MAX_STEPS] = core.max_episode_steps
        w = core.weights
        self.fp = np.array([loop.h, outer.R, outer.d, outer.l, chi.value, chi.rho, chi.r, chi.gamma, chi.min,
                            chi.max, sc.position_noise_std, sc.velocity_noise_std, sc.position_bound,
                            sc.velocity_bound, w["radius_cost_weight"], w["spacing_cost_weight"],
                            w["tracking_cost_weight"], w["ctrl_cost_weight"], w["obstacle_cost_weight"],
                            w["termination_cost"]], dtype=float)
        self.consts = np.concatenate([core.action_scale, core.action_offset, core._force_max.reshape(-1),
                                      core._ctrl_lo.reshape(-1), core._ctrl_hi.reshape(-1), core._collide_at,
                                      core._obs_low, core._obs_high, np.asarray(outer.ring_gain, dtype=float),
                                      np.asarray(outer.radius_gain, dtype=float)]).astype(float)
        F = ROW_SCALARS + 5 * n + 5 * n * p + p + m * p
        self.ip[J_F] = F
        # the kernel's persistent arrays, in one buffer (as _env_step carves it) and one of integers
        sizes = [7 * B * n * p, B * n * (m + 2), 3 * B * n * p, B * self.D]
        self.buf = np.zeros(sum(sizes))
        parts = np.split(self.buf, np.cumsum(sizes)[:-1])
        self.sensed, self.errors = parts[0].reshape(7, B, n, p), parts[1].reshape(B, n, m + 2)
        self.bad, self.obs = parts[2].reshape(B, 3, n, p), parts[3].reshape(B, self.D)
        self.F = F
        self.info_row = INFO_BLOCK  # the next step's row of the info block: a new block first
        self.ints = np.zeros(2 + 2 * B, dtype=np.int64)
        self.events, self.reason, self.stopped = self.ints[:2], self.ints[2:2 + B], self.ints[2 + B:]
        rows = self.rows
        self.addr = np.concatenate([fused.FUNCTIONS, [loop.sm.model._address, loop.batch.state.ctypes.data],
                                    rows.data_addr, rows.fields.reshape(-1)]).astype(np.int64)
        assert rows.fields.shape[1] == 7
        # info's entries: (key, first index, last index + 1, shape of one row, kind: 0 array, 1 float, 2 bool)
        plan = [("time", R_TIME, None, (), 1), ("collision", R_COLLISION, None, (), 2),
                ("saturation_fraction", R_SATURATION, None, (), 1), ("obstacle_clearance", R_CLEARANCE, None, (), 1),
                ("safety_violation", R_SAFETY, None, (), 2), ("diverged", R_DIVERGED, None, (), 2)]
        at = ROW_SCALARS
        for key in INFO_ROBOT_KEYS:
            plan.append((key, at, at + n, (n,), 0))
            at += n
        for key in FORCE_KEYS:
            plan.append((key, at, at + n * p, (n, p), 0))
            at += n * p
        plan += [("target", at, at + p, (p,), 0), ("obstacles", at + p, at + p + m * p, (m, p), 0)]
        from .env import REWARD_TERMS  # env imports this module

        plan += [(key, R_TERMS + j, None, (), 1) for j, key in enumerate(REWARD_TERMS[:5])]
        plan.append(("reward_termination", R_TERMINATION, None, (), 1))
        self.plan = plan
        self.nu_total = B * n * p
        self.reference_shape = (3, B, n, p)
        floats = [(key, first) for key, first, last, shape, kind in plan if kind == 1]
        self.float_keys, self.float_index = [k for k, _ in floats], np.array([i for _, i in floats], dtype=np.int64)
        bools = [(key, first) for key, first, last, shape, kind in plan if kind == 2]
        self.bool_keys, self.bool_index = [k for k, _ in bools], np.array([i for _, i in bools], dtype=np.int64)
        self.warn = np.zeros((B, self.rows.nwarn, 2), dtype=np.int32)
        self.window = None  # (first step, steps taken, arrays) of the exogenous inputs read ahead
        self.synced = False  # whether the buffers hold the loop's state (after a step-by-step stage they do not)

    def _fill_window(self, k0: int) -> None:
        loop, sc, p = self.loop, self.loop.scenario, self.loop.p
        dec, dt, C = sc.control_decimation, sc.timestep, WINDOW
        ks = np.arange(k0, k0 + C)
        t0, t1 = ks * loop.h, (ks + 1) * loop.h
        target, target_vel = sc.target.position(t1), sc.target.velocity_at(t1)
        obstacles = np.ascontiguousarray(np.broadcast_to(loop._static_obstacles, (C, len(sc.obstacles), p))
                                         if loop._static_obstacles is not None else sc.obstacle_positions(t1))
        nmocap = loop.sm.model.nmocap
        base = loop._mocap_pos[0]
        mocap_physics = np.empty((C, dec, max(nmocap, 1), 3))
        mocap_physics[:, :, :nmocap] = base
        mocap_sense = np.empty((C, max(nmocap, 1), 3))
        mocap_sense[:, :nmocap] = base
        moving = [(j, idx) for j, idx in enumerate(loop.sm.obstacle_mocap) if idx >= 0]
        for j in range(dec):
            tj = t0 if j == 0 else t0 + j * dt
            mocap_physics[:, j, loop.sm.target_mocap, :p] = sc.target.position(tj)
            if moving:
                obs_j = sc.obstacle_positions(tj)
                for o, idx in moving:
                    mocap_physics[:, j, idx, :p] = obs_j[:, o]
        mocap_sense[:, loop.sm.target_mocap, :p] = target
        for o, idx in moving:
            mocap_sense[:, idx, :p] = obstacles[:, o]
        physics_times = (t0[:, None] + np.arange(dec) * dt).reshape(-1)
        dist = np.ascontiguousarray(loop.disturbance.forces(physics_times, peek=True))
        noise_q, noise_v = loop.noise.draws(C, peek=True)
        none = np.zeros((0, 0, 0, 0))
        self.ip[J_NOISE_Q], self.ip[J_NOISE_V] = noise_q is not None, noise_v is not None
        flat = np.concatenate([x.reshape(-1) for x in (target, target_vel, obstacles, mocap_physics, mocap_sense)])
        self.window = [k0, 0, (target, target_vel, obstacles),
                       (flat, dist, none if noise_q is None else np.ascontiguousarray(noise_q),
                        none if noise_v is None else np.ascontiguousarray(noise_v))]

    def sync(self) -> None:
        """Hand over to the step-by-step path: the last step's s and ref made, OuterLayer's state back,
        the random draws the steps used taken, the window forgotten."""
        core = self.core
        if core._pending is self:
            core._s, core._ref = self.materialize()
            core._pending = None
        if self.synced:
            self.loop.outer.set_state(self.block[2].copy(), self.block[0].copy())
        if self.window is not None:
            taken = self.window[1]
            self.loop.noise.advance(taken)
            self.loop.disturbance.advance(taken * self.loop.scenario.control_decimation)
            self.window = None
        self.synced = False

    def _load(self) -> None:
        """Take the loop's state after a step-by-step stage (a reset)."""
        core, loop = self.core, self.loop
        s, ref = core._s, core._ref
        self.sensed[0], self.sensed[1], self.sensed[2], self.sensed[3] = s.q, s.qdot, s.q_meas, s.qdot_meas
        self.sensed[5] = loop._force.reshape(self.sensed[5].shape)  # MuJoCo's last applied forces
        self.obs[:] = core.obs
        # OuterLayer's state moves into the blocks of the steps (and back at sync())
        self.block = np.empty(self.reference_shape)
        self.block[0], self.block[1], self.block[2] = loop.outer._qdot_prev, ref.qddot_d, loop.outer.q_d
        self.synced = True

    def step(self, action):
        """EscortCore.step(action) without a restart; the same return values."""
        return self._outputs(self._step(action))

    def _step(self, action):
        core, loop = self.core, self.loop
        if not self.synced:
            self._load()
        k = int(loop.row_k[0])  # the rows' clock (one clock: row restarts go step by step)
        if self.window is None or not self.window[0] <= k < self.window[0] + WINDOW:
            if self.window is not None:
                self.sync()
                self.synced = True
            self._fill_window(k)
        window = self.window
        self.ip[J_C], self.ip[J_K], self.ip[J_STEP] = k - window[0], k, loop.k
        a = np.asarray(action, dtype=np.float64)
        if a.size != self.nu_total:
            core.physical_action(a)  # raises the one-line error
        a = a.reshape(core.B, -1)
        if not a.flags.c_contiguous:
            a = np.ascontiguousarray(a)
        before, reference = self.block, np.empty(self.reference_shape)
        if self.info_row == INFO_BLOCK:
            self._new_info_block()
        self.ip[J_INFO_ROW] = j = self.info_row
        self.info_row += 1
        ev = self.events
        _env_step(self.ip, self.fp, self.consts, self.addr, a, *window[3], self.buf, self.info_block, before,
                  reference, loop.alive, core.terminated, core.truncated, loop.row_k, loop.diverged_step, self.ints,
                  self.warn)
        self.before, self.block = before, reference
        window[1] += 1
        loop.k += 1
        if ev[1]:
            got = self.warn[:, :, 1] > 0
            loop.batch.warning[:, :, 1] += self.warn[:, :, 1]
            loop.batch.warning[:, :, 0] = np.where(got, self.warn[:, :, 0], loop.batch.warning[:, :, 0])
            self.warn[:] = 0
        if ev[0]:
            self._reasons(self.stopped)
        core._pending = self  # core.s and core.ref are made from the buffers when asked for
        return j

    def _reasons(self, stopped) -> None:
        from .simulation import _divergence_reason, _warning_reason
        loop, sc = self.loop, self.loop.scenario
        for b in np.flatnonzero(stopped):
            if loop.diverged_step[b] < 0:
                continue  # ended (terminated by a collision, truncated), not diverged
            if self.reason[b] == REASON_WARNING:
                loop.diverged_reason[b] = _warning_reason(loop.batch.warning[b], loop.p)
            else:
                loop.diverged_reason[b] = _divergence_reason(self.bad[b, 0], self.bad[b, 1], self.bad[b, 2],
                                                             sc.position_bound, sc.velocity_bound)

    def materialize(self):
        """(Sensed, Reference) of the last step, as EscortCore's step-by-step path keeps them: copies of the
        buffers, and the reference's arrays (blocks no step writes again)."""
        from .simulation import Sensed
        loop, window = self.loop, self.window
        clock = int(loop.row_k[0])
        c = clock - 1 - window[0]
        target, target_vel, obstacles = window[2][0][c].copy(), window[2][1][c].copy(), window[2][2][c].copy()
        sensed = self.sensed.copy()
        s = Sensed(loop.k, loop.row_k[0] * loop.h, sensed[0], sensed[1], sensed[2], sensed[3], target, target_vel, obstacles)
        m = self.core.m
        errors = self.errors.copy()
        ref = Reference(self.before[2], self.block[0], self.block[1],
                        TaskErrors(errors[:, :, :m], errors[:, :, m], errors[:, :, m + 1]))
        return s, ref

    def _new_info_block(self) -> None:
        """INFO_BLOCK steps' info arrays at once, and views of each entry over the steps: a step's info is
        then one index per entry (a step's entries stay valid as long as they are held)."""
        B = self.core.B
        block = self.info_block = np.zeros((INFO_BLOCK, B, self.F))
        self.batch_views, self.row_views = [], []
        for key, first, last, shape, kind in self.plan:
            if kind == 0:
                self.batch_views.append((key, block[:, :, first:last].reshape((INFO_BLOCK, B) + shape), 0))
                self.row_views.append((key, block[:, 0, first:last].reshape((INFO_BLOCK,) + shape)))
            else:
                self.batch_views.append((key, block[:, :, first], kind))
        self.reward_view = block[:, :, R_REWARD]
        self.info_row = 0

    def _outputs(self, j: int):
        """EscortCore.step's return values: batched info arrays (B, ...)."""
        core, loop = self.core, self.loop
        info = {key: (view[j] > 0 if kind == 2 else view[j]) for key, view, kind in self.batch_views}
        info["diverged_reason"] = np.array(loop.diverged_reason, dtype=object)
        return self.obs.copy(), self.reward_view[j], core.terminated.copy(), core.truncated.copy(), info

    def step_row(self, action):
        """EscortEnv.step's return values (B = 1): obs, reward, terminated, truncated, the row's info."""
        j = self._step(action)
        f = self.info_block[j, 0]
        info = dict(zip(self.float_keys, f[self.float_index].tolist()))
        for key, value in zip(self.bool_keys, f[self.bool_index].tolist()):
            info[key] = value > 0.0
        for key, view in self.row_views:
            info[key] = view[j]
        info["diverged_reason"] = self.loop.diverged_reason[0]
        core = self.core
        return self.obs[0].copy(), float(f[R_REWARD]), bool(core.terminated[0]), bool(core.truncated[0]), info
