"""The closed loop compiled: a chunk of control steps of every batch row in one call.

``ClosedLoop.run`` hands its runs to :class:`FusedRun` when the scenario and the
controller allow it (``unsupported(loop)`` says why not: then the step-by-step path
runs). Per chunk of C control steps, Python computes what does not depend on the
state (target and obstacle motion, measurement noise and disturbance draws, from the
same streams in the same order as the step-by-step path) and then one compiled call
runs, for each batch row (on numba's threads when B > 1): sense → NSB outer layer
(kernels.nsb_velocity_row) → controller (kernels.*_row) → divergence check → MuJoCo's
``mj_step`` on the row's own MjData, called through its C address, as often as
``control_decimation`` asks. The rows' states move in and out of the
``mujoco.batch.Batch`` state rows with ``mj_setState``/``mj_getState`` at the ends of
the chunk, so both paths share one state and give the same numbers
(``tests/test_fused.py``).

Not covered (the step-by-step path runs them): a controller of your own, faults,
contacts, and a model whose joints are not the robots' p slide joints each.
"""

from __future__ import annotations

import ctypes
import glob
import os
from concurrent.futures import ThreadPoolExecutor

import mujoco
import numpy as np

from . import kernels
from . import metrics
from .metrics import SETTLING_THRESHOLD

# the per-row MjData fields the kernel reads and writes, by their addresses
FIELDS = ("qpos", "qvel", "ctrl", "qfrc_applied", "mocap_pos", "actuator_force")
F_QPOS, F_QVEL, F_CTRL, F_QFRC, F_MOCAP, F_FORCE, F_WARNING = range(7)

# reasons a row stopped, as the kernel records them
REASON_COMMAND, REASON_POSITION, REASON_VELOCITY, REASON_WARNING = 1, 2, 3, 4

# the per-run logs, in PER_RUN_KEYS order (simulation.PER_RUN_KEYS)
L_Q, L_QDOT, L_QMEAS, L_QD, L_VD, L_QDD, L_TAU, L_APPLIED, L_DIST = range(9)
L_COUNT = 9
# a row's metric sums (MetricAccumulator's fields), by index; per robot: win_e, win_edot, win_radius,
# win_spacing, win_count
(S_STEPS, S_E2, S_WIN_STEPS, S_PEAK, S_PEAK_FINAL, S_SATURATED, S_VARIATION, S_DIFF_STEPS, S_CLEARANCE,
 S_VIOLATIONS, S_UNSETTLED) = range(11)
SETTLING = SETTLING_THRESHOLD

# integer and float parameters of the kernel, by index
(I_N, I_P, I_M, I_DEC, I_NMOCAP, I_SPEC, I_NOISE_Q, I_NOISE_V, I_FAMILY, I_LAW, I_SIGN, I_ADAPTIVE,
 I_FEEDFORWARD, I_PAPER_RING, I_CHI_ADAPTIVE, I_ON_REFERENCE, I_NWARN) = range(17)
(P_H, P_R, P_D, P_L, P_CHI_VALUE, P_CHI_RHO, P_CHI_R, P_CHI_GAMMA, P_CHI_MIN, P_CHI_MAX, P_G0, P_G1, P_G2,
 P_K, P_SR, P_MU, P_SIGMA, P_DT, P_STD_Q, P_STD_V, P_POS_BOUND, P_VEL_BOUND, P_LO, P_HI, P_WINDOW_START) = range(25)


def _libmujoco():
    """MuJoCo's shared library, the one the Python bindings loaded; None if it cannot be found."""
    folder = os.path.dirname(mujoco.__file__)
    for pattern in ("libmujoco.so*", "libmujoco*.dylib", "mujoco.dll"):
        found = sorted(glob.glob(os.path.join(folder, pattern)))
        if found:
            try:
                return ctypes.CDLL(found[0])
            except OSError:
                return None
    return None


_LIB = _libmujoco() if kernels.AVAILABLE else None


def _address(fn) -> int:
    return ctypes.cast(fn, ctypes.c_void_p).value


FUNCTIONS = (np.array([_address(_LIB.mj_step), _address(_LIB.mj_setState), _address(_LIB.mj_getState)],
                      dtype=np.int64) if _LIB is not None else None)


def unsupported(loop) -> str | None:
    """Why the compiled loop cannot run ``loop`` (a simulation.ClosedLoop), or None if it can."""
    if not hasattr(loop.controller, "kernel_spec"):
        return f"controller {loop.controller_name!r} has no compiled form"
    return scene_unsupported(loop)


def scene_unsupported(loop) -> str | None:
    """Why no compiled kernel (this module's or fused_env's) can step ``loop``'s scenario, or None."""
    if not kernels.AVAILABLE:
        return "numba is not available (or NSB_MUJOCO_KERNELS=0)"
    if os.environ.get("NSB_MUJOCO_FUSED", "1") == "0":
        return "disabled by NSB_MUJOCO_FUSED=0"
    if FUNCTIONS is None:
        return "MuJoCo's shared library was not found beside the Python bindings"
    if loop.faults:
        return "the scenario has faults"
    for name in ("control", "passive", "act_dyn", "act_gain", "act_bias", "sensor", "time"):
        if getattr(mujoco, f"get_mjcb_{name}", lambda: None)() is not None:
            return f"a MuJoCo callback (mjcb_{name}) is installed"
    if loop.scenario.contacts:
        return "the scenario has contacts"
    m, size = loop.sm.model, loop.n * loop.p
    if not (m.nq == m.nv == m.nu == size and m.na == 0):
        return "the model's joints or actuators are not the robots' slide joints"
    if len(loop.scenario.outer.ring_order) != loop.n:
        return "the ring does not cover every robot"
    try:  # MuJoCo's errors (arena overflow, ...) cannot be caught inside a kernel: a model that raises in
        # its first step goes step by step; without contacts, every later step needs the same memory
        mujoco.mj_step(m, mujoco.MjData(m))
    except mujoco.FatalError as err:
        return f"MuJoCo raised in a first step ({err})"
    return None


def warm_up() -> None:
    """Compile the kernel in this process (or load it from numba's on-disk cache: ~20 s the first time
    on a machine, then well under a second), by a run of two control steps. Call it before forking
    workers, which then inherit it instead of each compiling it again."""
    if kernels.AVAILABLE and FUNCTIONS is not None:
        from .scenario import load_scenario
        from .simulation import ClosedLoop

        sc = load_scenario("paper_case1_2d")
        ClosedLoop(sc, "irpd_smc", duration=2 * sc.control_dt).run()


def chunk_steps(batch: int, n: int, p: int) -> int:
    """Control steps per compiled call: a power of two, 16 to 1024, so that a chunk's per-step arrays
    of (B, n, p) (the noise draws; the disturbance's and mocap's, control_decimation times that) stay
    near 8 MB each."""
    steps = 1024
    while steps > 16 and steps * batch * n * p > 2 ** 20:
        steps //= 2
    return steps


if kernels.AVAILABLE:
    from llvmlite import ir
    from numba import carray, njit, types
    from numba.core import cgutils
    from numba.extending import intrinsic

    @intrinsic
    def _pointer(typingctx, address):
        """The int64 address as a void pointer (for numba.carray)."""
        def codegen(context, builder, signature, args):
            return builder.inttoptr(args[0], cgutils.voidptr_t)
        return types.voidptr(types.int64), codegen

    @intrinsic
    def _call_step(typingctx, fn, model, data):
        """fn(model, data) for fn the address of mj_step."""
        def codegen(context, builder, signature, args):
            void_p = ir.IntType(8).as_pointer()
            fnty = ir.FunctionType(ir.VoidType(), [void_p, void_p])
            builder.call(builder.inttoptr(args[0], fnty.as_pointer()),
                         [builder.inttoptr(args[1], void_p), builder.inttoptr(args[2], void_p)])
            return context.get_dummy_value()
        return types.void(types.int64, types.int64, types.int64), codegen

    @intrinsic
    def _call_state(typingctx, fn, model, data, state, spec):
        """fn(model, data, state, spec) for fn the address of mj_setState or mj_getState."""
        def codegen(context, builder, signature, args):
            void_p = ir.IntType(8).as_pointer()
            fnty = ir.FunctionType(ir.VoidType(), [void_p, void_p, void_p, ir.IntType(32)])
            builder.call(builder.inttoptr(args[0], fnty.as_pointer()),
                         [builder.inttoptr(args[1], void_p), builder.inttoptr(args[2], void_p),
                          builder.inttoptr(args[3], void_p), builder.trunc(args[4], ir.IntType(32))])
            return context.get_dummy_value()
        return types.void(types.int64, types.int64, types.int64, types.int64, types.int64), codegen

    @njit(cache=True, nogil=True)
    def row_fields(fields, b, n, p, nmocap, nw):
        """Views of row b's MjData fields: qpos, qvel, ctrl, qfrc_applied, actuator_force (n, p), mocap_pos
        (nmocap, 3), warning (nw, 2) (mjWarningStat: lastinfo, number)."""
        return (carray(_pointer(fields[b, F_QPOS]), (n, p), np.float64),
                carray(_pointer(fields[b, F_QVEL]), (n, p), np.float64),
                carray(_pointer(fields[b, F_CTRL]), (n, p), np.float64),
                carray(_pointer(fields[b, F_QFRC]), (n, p), np.float64),
                carray(_pointer(fields[b, F_FORCE]), (n, p), np.float64),
                carray(_pointer(fields[b, F_MOCAP]), (max(nmocap, 1), 3), np.float64),
                carray(_pointer(fields[b, F_WARNING]), (nw, 2), np.int32))

    @njit(cache=True, nogil=True)
    def actuate_row(fn, model, data, ctrl, qfrc, mocap_pos, tau, dist, first, bd, mocap):
        """ClosedLoop.actuate for one row: ctrl = τ (MuJoCo clips it to ctrlrange), then per physics step j
        qfrc_applied = −τ^d (dist[first + j, bd]) and the mocap bodies at mocap[j], and mj_step."""
        n, p = tau.shape
        for i in range(n):
            for a in range(p):
                ctrl[i, a] = tau[i, a]
        for j in range(mocap.shape[0]):
            for i in range(n):
                for a in range(p):
                    qfrc[i, a] = -dist[first + j, bd, i, a]
            for mm in range(mocap.shape[1]):
                for y in range(3):
                    mocap_pos[mm, y] = mocap[j, mm, y]
            _call_step(fn, model, data)

    @njit(cache=True, nogil=True)
    def sense_row(qpos, qvel, noise_q, noise_v, c, b, std_q, std_v, has_q, has_v, q, qdot, qm, vm):
        """ClosedLoop.sense for row b: the true state (qpos, qvel views of its MjData) and the measured one,
        with std × the draws of step c where that noise is on."""
        n, p = q.shape
        for i in range(n):
            for a in range(p):
                q[i, a], qdot[i, a] = qpos[i, a], qvel[i, a]
                qm[i, a] = q[i, a] + std_q * noise_q[c, b, i, a] if has_q else q[i, a]
                vm[i, a] = qdot[i, a] + std_v * noise_v[c, b, i, a] if has_v else qdot[i, a]

    @njit(cache=True, nogil=True)
    def reference_velocity_row(q_d, qm, vm, target, target_vel, obstacles, order, ring_gain, radius_gain, fp,
                               feedforward, paper_ring, chi_adaptive, on_reference, e_norm, qdot_norm, vd, err1,
                               err2, err3, work):
        """OuterLayer.step's q̇_d for one row: the norms the adaptive obstacle gain takes, then
        kernels.nsb_velocity_row at q_d (or at q̂); fp holds the outer layer's numbers at P_R … P_CHI_MAX."""
        n, p = qm.shape
        if chi_adaptive and obstacles.shape[0] > 0:
            for i in range(n):
                se, sv = 0.0, 0.0
                for a in range(p):
                    u = q_d[i, a] - qm[i, a]
                    se += u * u
                    sv += vm[i, a] * vm[i, a]
                e_norm[i], qdot_norm[i] = np.sqrt(se), np.sqrt(sv)
        kernels.nsb_velocity_row(q_d if on_reference else qm, target, target_vel, obstacles, order, fp[P_R],
                                 fp[P_D], fp[P_L], ring_gain, radius_gain, feedforward, paper_ring, chi_adaptive,
                                 fp[P_CHI_VALUE], fp[P_CHI_RHO], fp[P_CHI_R], fp[P_CHI_GAMMA], fp[P_CHI_MIN],
                                 fp[P_CHI_MAX], e_norm, qdot_norm, vd, err1, err2, err3, work)

    @njit(cache=True, nogil=True)
    def task_errors_row(q, qdot, q_d, qdot_d, target, order, R, l, tracking, velocity, radius, spacing):
        """SPEC §6's per-step errors of one row at the true state: ‖q_d,i − q_i‖, ‖q̇_d,i − q̇_i‖ and
        |‖q_i − q_t‖ − R| per robot (n,), |‖q_{k_j} − q_{k_{j−1}}‖ − l| per ring edge j (n,)."""
        n, p = q.shape
        for i in range(n):
            se, sv, sr = 0.0, 0.0, 0.0
            for a in range(p):
                u = q_d[i, a] - q[i, a]
                se += u * u
                u = qdot_d[i, a] - qdot[i, a]
                sv += u * u
                u = q[i, a] - target[a]
                sr += u * u
            tracking[i], velocity[i], radius[i] = np.sqrt(se), np.sqrt(sv), abs(np.sqrt(sr) - R)
        nr = order.shape[0]
        for j in range(nr):
            prev = order[j - 1] if j > 0 else order[nr - 1]
            sq = 0.0
            for a in range(p):
                u = q[order[j], a] - q[prev, a]
                sq += u * u
            spacing[j] = abs(np.sqrt(sq) - l)

    @njit(cache=True, nogil=True)
    def _accumulate(b, k, t, q, qdot, q_d, qdot_d, tau, target, obstacles, order, fp, sums, robot_sums, prev_tau,
                    errs):
        """Fold control step k of row b into its SPEC §6 sums (MetricAccumulator's, step by step); errs (4, n)
        is workspace."""
        n, p = q.shape
        m = obstacles.shape[0]
        d = fp[P_D]
        window = t >= fp[P_WINDOW_START]
        sums[b, S_STEPS] += 1.0
        tracking, velocity, radius, spacing = errs[0], errs[1], errs[2], errs[3]
        task_errors_row(q, qdot, q_d, qdot_d, target, order, fp[P_R], fp[P_L], tracking, velocity, radius, spacing)
        worst = 0.0  # max over robots of the radius and spacing errors, for settling
        for i in range(n):
            sums[b, S_E2] += tracking[i] * tracking[i]
            worst = max(worst, radius[i])
            if window:
                robot_sums[b, 0, i] += tracking[i]
                robot_sums[b, 1, i] += velocity[i]
                robot_sums[b, 2, i] += radius[i]
                robot_sums[b, 4, i] += 1.0
        for j in range(order.shape[0]):
            worst = max(worst, spacing[j])
            if window:
                robot_sums[b, 3, order[j]] += spacing[j]
        if not worst < SETTLING:
            sums[b, S_UNSETTLED] = k
        peak, saturated, change = 0.0, 0.0, 0.0
        for i in range(n):
            for a in range(p):
                x = tau[i, a]
                peak = max(peak, abs(x))
                if x < fp[P_LO] or x > fp[P_HI]:
                    saturated += 1.0
                if k > 0:
                    change += abs(x - prev_tau[b, i, a])
                prev_tau[b, i, a] = x
        sums[b, S_PEAK] = max(sums[b, S_PEAK], peak)
        sums[b, S_SATURATED] += saturated
        if k > 0:
            sums[b, S_VARIATION] += change
            sums[b, S_DIFF_STEPS] += n * p
        if window:
            sums[b, S_WIN_STEPS] += 1.0
            sums[b, S_PEAK_FINAL] = max(sums[b, S_PEAK_FINAL], peak)
        if m:
            violated = False
            for i in range(n):
                for o in range(m):
                    sq = 0.0
                    for a in range(p):
                        u = q[i, a] - obstacles[o, a]
                        sq += u * u
                    dist = np.sqrt(sq)
                    sums[b, S_CLEARANCE] = min(sums[b, S_CLEARANCE], dist)
                    violated = violated or dist < d
            if violated:
                sums[b, S_VIOLATIONS] += 1.0

    @njit(cache=True, nogil=True)
    def _row_chunk(b, C, k0, fn, models, data, fields, state, nstate, ip, fp, order, ring_gain, radius_gain,
                   centres, target, target_vel, obstacles, mocap, noise_q, noise_v, dist, q_d, qdot_prev, W, rho,
                   alive, diverged_step, reason, bad, sums, robot_sums, prev_tau, log_every, logs, warn):
        """C control steps of batch row b from step k0 (see the module docstring)."""
        n, p, m, dec, nmocap = ip[I_N], ip[I_P], ip[I_M], ip[I_DEC], ip[I_NMOCAP]
        nw = ip[I_NWARN]
        h, pos_bound, vel_bound = fp[P_H], fp[P_POS_BOUND], fp[P_VEL_BOUND]
        qpos, qvel, ctrl, qfrc, force, mocap_pos, warning = row_fields(fields, b, n, p, nmocap, nw)
        row_state = state + b * nstate * 8
        model = models[b]
        _call_state(fn[1], model, data[b], row_state, ip[I_SPEC])
        for w in range(nw):
            warning[w, 1] = 0
        work = np.empty(kernels.nsb_work_size(n, p, m))
        x = np.empty((L_COUNT, n, p))  # this step's values, in the order of LOG_KEYS
        q, qdot, qm, qd, vd, qdd, tau = x[L_Q], x[L_QDOT], x[L_QMEAS], x[L_QD], x[L_VD], x[L_QDD], x[L_TAU]
        applied, disturbance = x[L_APPLIED], x[L_DIST]
        vm = np.empty((n, p))
        e = np.empty((n, p))
        edot = np.empty((n, p))
        err1 = np.empty((n, m))
        err2 = np.empty(n)
        err3 = np.empty(n)
        e_norm = np.zeros(n)
        qdot_norm = np.zeros(n)
        phi = np.empty(max(centres.shape[0], 1))
        errs = np.empty((4, n))
        bd = b if dist.shape[1] > 1 else 0
        for c in range(C):
            if not alive[b]:
                break
            k = k0 + c
            # 1. true and measured state
            sense_row(qpos, qvel, noise_q, noise_v, c, b, fp[P_STD_Q], fp[P_STD_V], ip[I_NOISE_Q] != 0,
                      ip[I_NOISE_V] != 0, q, qdot, qm, vm)
            if k == 0:  # q_d(0) = q̂(0)
                for i in range(n):
                    for a in range(p):
                        q_d[b, i, a] = qm[i, a]
            # 2. outer layer at q_d (or q̂), then q̈_d and the next q_d
            reference_velocity_row(q_d[b], qm, vm, target[c], target_vel[c], obstacles[c], order, ring_gain,
                                   radius_gain, fp, ip[I_FEEDFORWARD], ip[I_PAPER_RING] != 0, ip[I_CHI_ADAPTIVE] != 0,
                                   ip[I_ON_REFERENCE] != 0, e_norm, qdot_norm, vd, err1, err2, err3, work)
            for i in range(n):
                for a in range(p):
                    qdd[i, a] = 0.0 if k == 0 else (vd[i, a] - qdot_prev[b, i, a]) / h
                    qdot_prev[b, i, a] = vd[i, a]
                    qd[i, a] = q_d[b, i, a]
                    q_d[b, i, a] = qd[i, a] + h * vd[i, a]
                    e[i, a] = qd[i, a] - qm[i, a]
                    edot[i, a] = vd[i, a] - vm[i, a]
            # 3. the controller
            if ip[I_FAMILY] == 0:
                kernels.rbf_controller_row(e, edot, qd, vd, qdd, W[b], centres, fp[P_SIGMA], fp[P_MU], fp[P_DT],
                                           fp[P_SR], ip[I_LAW], fp[P_G0], fp[P_G1], fp[P_G2], fp[P_K],
                                           ip[I_SIGN] != 0, tau, phi)
            else:
                kernels.switching_controller_row(e, edot, rho[b], fp[P_SR], ip[I_LAW], fp[P_G0], fp[P_G1], fp[P_K],
                                                 fp[P_MU], fp[P_DT], ip[I_SIGN] != 0, ip[I_ADAPTIVE] != 0, tau)
            # 4. divergence: a non-finite command, a state beyond the bounds (NaN fails the tests too)
            code = 0
            for i in range(n):
                for a in range(p):
                    if code == 0 and not np.isfinite(tau[i, a]):
                        code = REASON_COMMAND
            for i in range(n):
                for a in range(p):
                    if code == 0 and not abs(q[i, a]) <= pos_bound:
                        code = REASON_POSITION
            for i in range(n):
                for a in range(p):
                    if code == 0 and not abs(qdot[i, a]) <= vel_bound:
                        code = REASON_VELOCITY
            for i in range(n):
                for a in range(p):
                    disturbance[i, a] = dist[c * dec, bd, i, a]
            if code:
                alive[b] = False
                diverged_step[b] = k
                reason[b] = code
                bad[b, 0], bad[b, 1], bad[b, 2] = q, qdot, tau
                for i in range(n):
                    for a in range(p):
                        tau[i, a] = 0.0  # as the step-by-step check() zeroes it
                        applied[i, a] = force[i, a]  # not stepped: MuJoCo's output of the row's last step
            else:
                # 5. actuate: MuJoCo clips ctrl to ctrlrange; qfrc_applied = −τ^d at every physics step
                actuate_row(fn[0], model, data[b], ctrl, qfrc, mocap_pos[:nmocap], tau, dist, c * dec, bd,
                            mocap[c, :, :nmocap])
                for i in range(n):
                    for a in range(p):
                        applied[i, a] = force[i, a]
                for w in range(nw):
                    if warning[w, 1] > 0:  # MuJoCo reset or zeroed something, and only warned
                        alive[b] = False
                        diverged_step[b] = k
                        reason[b] = REASON_WARNING
            _accumulate(b, k, k * h, q, qdot, qd, vd, tau, target[c], obstacles[c], order, fp, sums, robot_sums,
                        prev_tau, errs)
            if k % log_every == 0:
                row = k // log_every
                for key in range(L_COUNT):
                    for i in range(n):
                        for a in range(p):
                            logs[key, b, row, i, a] = x[key, i, a]
        _call_state(fn[2], model, data[b], row_state, ip[I_SPEC])
        for w in range(nw):
            warn[b, w, 0], warn[b, w, 1] = warning[w, 0], warning[w, 1]

    @njit(cache=True, nogil=True)
    def _chunk(rows, *args):
        """_row_chunk for each of the rows; without the GIL, so that threads can share a batch's rows."""
        for r in range(rows.shape[0]):
            _row_chunk(rows[r], *args)


    kernels.key_caches_to_sources(globals(), (kernels.__file__, __file__, metrics.__file__))


class RowData:
    """One MjData per batch row (of ``model``, or of each row's own in a list), and the addresses the
    kernels reach their fields and models by."""

    def __init__(self, model, batch: int):
        self.models = list(model) if isinstance(model, (list, tuple)) else [model] * batch
        self.model_addr = np.array([m._address for m in self.models], dtype=np.int64)
        self.datas = [mujoco.MjData(m) for m in self.models]
        self.data_addr = np.array([d._address for d in self.datas], dtype=np.int64)
        # d.warning is mjWarningStat[mjNWARNING], {int lastinfo; int number} each: lastinfo's view starts it
        self.fields = np.array([[getattr(d, f).ctypes.data for f in FIELDS] + [d.warning.lastinfo.ctypes.data]
                                for d in self.datas], dtype=np.int64)
        stat = self.datas[0].warning
        self.nwarn = len(stat.number)
        if stat.lastinfo.strides != (8,) or stat.number.ctypes.data - stat.lastinfo.ctypes.data != 4:
            raise RuntimeError("MjData.warning is not the {int lastinfo; int number} array the kernels read")
        self.spec = int(mujoco.mjtState.mjSTATE_INTEGRATION)


class FusedRun:
    """The compiled form of a simulation.ClosedLoop's ``run``: state, parameters and per-row MjData."""

    def __init__(self, loop):
        self.loop = loop
        sc, B = loop.scenario, loop.B
        model = loop.sm.model
        self.model = model
        self.rows = RowData(loop.row_models, B)
        self.data_addr, self.fields, self.nwarn, self.spec = (self.rows.data_addr, self.rows.fields,
                                                              self.rows.nwarn, self.rows.spec)
        if mujoco.mj_stateSize(model, self.spec) != loop.batch.nstate:
            raise RuntimeError("the batch's state rows are not mjSTATE_INTEGRATION")
        outer, chi = loop.outer.cfg, loop.outer.cfg.chi
        self.nmocap = model.nmocap
        self.m = len(sc.obstacles)
        self.order = np.ascontiguousarray(outer.ring_order, dtype=np.int64)
        self.ring_gain = np.ascontiguousarray(outer.ring_gain, dtype=float)
        self.radius_gain = np.ascontiguousarray(outer.radius_gain, dtype=float)
        self.outer = outer
        self.chi = chi

    def _parameters(self, spec, noise_q, noise_v, acc):
        loop, sc, outer, chi = self.loop, self.loop.scenario, self.outer, self.chi
        ip = np.zeros(17, dtype=np.int64)
        ip[[I_N, I_P, I_M, I_DEC, I_NMOCAP, I_SPEC, I_NWARN]] = (loop.n, loop.p, self.m, sc.control_decimation,
                                                                 self.nmocap, self.spec, self.nwarn)
        ip[I_NOISE_Q], ip[I_NOISE_V] = noise_q is not None, noise_v is not None
        ip[[I_FAMILY, I_LAW, I_SIGN, I_ADAPTIVE]] = spec.family, spec.law, spec.use_sign, spec.adaptive
        ip[I_FEEDFORWARD] = kernels.FEEDFORWARD_CODES[outer.target_feedforward]
        ip[I_PAPER_RING] = outer.ring_jacobian == "paper"
        ip[I_CHI_ADAPTIVE] = chi.mode == "adaptive"
        ip[I_ON_REFERENCE] = outer.evaluate_on == "reference"
        fp = np.zeros(25)
        fp[[P_H, P_R, P_D, P_L]] = loop.h, outer.R, outer.d, outer.l
        fp[[P_CHI_VALUE, P_CHI_RHO, P_CHI_R, P_CHI_GAMMA, P_CHI_MIN, P_CHI_MAX]] = (
            chi.value, chi.rho, chi.r, chi.gamma, chi.min, chi.max)
        fp[[P_G0, P_G1, P_G2, P_K, P_SR, P_MU, P_SIGMA, P_DT]] = (spec.g0, spec.g1, spec.g2, spec.k, spec.r,
                                                                  spec.mu, spec.sigma, spec.dt)
        fp[P_STD_Q], fp[P_STD_V] = loop.noise.position_std, loop.noise.velocity_std
        fp[P_POS_BOUND], fp[P_VEL_BOUND] = sc.position_bound, sc.velocity_bound
        fp[P_LO], fp[P_HI], fp[P_WINDOW_START] = acc.lo, acc.hi, acc.window_start
        return ip, fp

    def _exogenous(self, k0: int, C: int):
        """Target, obstacles and mocap positions, noise and disturbance draws of steps k0 … k0 + C − 1."""
        loop, sc, p = self.loop, self.loop.scenario, self.loop.p
        dec, dt = sc.control_decimation, sc.timestep
        ks = np.arange(k0, k0 + C)
        ts = ks * loop.h
        target, target_vel = sc.target.position(ts), sc.target.velocity_at(ts)
        if loop._static_obstacles is not None:
            obstacles = np.broadcast_to(loop._static_obstacles, (C, self.m, p))
        else:
            obstacles = sc.obstacle_positions(ts)
        mocap = np.empty((C, dec, max(self.nmocap, 1), 3))
        mocap[:, :, :self.nmocap] = loop._mocap_pos[0]
        physics_times = (ts[:, None] + np.arange(dec) * dt).reshape(-1)
        for j in range(dec):
            tj = ts if j == 0 else ts + j * dt
            mocap[:, j, loop.sm.target_mocap, :p] = target if j == 0 else sc.target.position(tj)
            moving = [(k, idx) for k, idx in enumerate(loop.sm.obstacle_mocap) if idx >= 0]
            if moving:
                obs_j = obstacles if j == 0 else sc.obstacle_positions(tj)
                for k, idx in moving:
                    mocap[:, j, idx, :p] = obs_j[:, k]
        noise_q, noise_v = loop.noise.draws(C)
        dist = loop.disturbance.forces(physics_times)
        return ks, target, target_vel, np.ascontiguousarray(obstacles), mocap, noise_q, noise_v, dist

    def run(self, acc, logs: np.ndarray, target_log, obstacle_log, K: int, progress=None) -> int:
        """Every control step of the loop (just reset), accumulating ``acc`` and logging every K-th step
        into ``logs`` (9, B, L, n, p), PER_RUN_KEYS in order, and ``target_log`` (L, p), ``obstacle_log``
        (L, m, p); returns the control steps run."""
        loop = self.loop
        B, n, p, T = loop.B, loop.n, loop.p, loop.steps
        spec = loop.controller.kernel_spec()
        C = chunk_steps(B, n, p)
        q_d, qdot_prev, prev_tau = np.zeros((B, n, p)), np.zeros((B, n, p)), np.zeros((B, n, p))
        bad, reason = np.zeros((B, 3, n, p)), np.zeros(B, dtype=np.int64)
        sums = np.zeros((B, 11))
        sums[:, S_CLEARANCE] = np.inf
        sums[:, S_UNSETTLED] = -1
        robot_sums = np.zeros((B, 5, n))
        warn = np.zeros((B, self.nwarn, 2), dtype=np.int32)
        W, rho = np.ascontiguousarray(spec.W), np.ascontiguousarray(spec.rho)
        centres = np.ascontiguousarray(spec.centres, dtype=float)
        threads = min(B, max(1, int(loop.nthread or 2)))
        pool = ThreadPoolExecutor(threads) if threads > 1 else None
        state = loop.batch.state
        done, ip, fp = 0, None, None
        stopped_at = {}
        no_noise = np.zeros((0, 0, 0, 0))
        while done < T and loop.alive.any():
            C_now = min(C, T - done)
            ks, target, target_vel, obstacles, mocap, noise_q, noise_v, dist = self._exogenous(done, C_now)
            if ip is None:
                ip, fp = self._parameters(spec, noise_q, noise_v, acc)
            before = loop.alive.copy()
            warn[:] = 0
            args = (C_now, done, FUNCTIONS, self.rows.model_addr, self.data_addr, self.fields, state.ctypes.data,
                    state.shape[1], ip, fp, self.order, self.ring_gain, self.radius_gain, centres, target,
                    target_vel, obstacles, mocap, no_noise if noise_q is None else noise_q,
                    no_noise if noise_v is None else noise_v, dist, q_d, qdot_prev, W, rho, loop.alive,
                    loop.diverged_step, reason, bad, sums, robot_sums, prev_tau, K, logs, warn)
            rows = np.flatnonzero(loop.alive).astype(np.int64)
            if pool is None or len(rows) < 2:
                _chunk(rows, *args)
            else:  # the rows split between threads, each its own rows' state and outputs
                for job in [pool.submit(_chunk, part, *args) for part in np.array_split(rows, threads)]:
                    job.result()
            warned = warn[:, :, 1] > 0
            loop.batch.warning[:, :, 1] += warn[:, :, 1]
            loop.batch.warning[:, :, 0] = np.where(warned, warn[:, :, 0], loop.batch.warning[:, :, 0])
            self._reasons(before & ~loop.alive, reason, bad)
            for b in np.flatnonzero(before & ~loop.alive):  # (step, after the physics) at which each row stopped
                stopped_at[b] = (int(loop.diverged_step[b]), bool(reason[b] == REASON_WARNING))
            logged = np.flatnonzero(ks % K == 0)
            if len(logged):
                loop_rows = ks[logged] // K
                target_log[loop_rows] = target[logged]
                obstacle_log[loop_rows] = obstacles[logged]
            done += C_now
            if progress is not None:
                progress(done, T)
        if pool is not None:
            pool.shutdown()
        acc.set_totals(p=p, steps=sums[:, S_STEPS], sum_e2=sums[:, S_E2], win_steps=sums[:, S_WIN_STEPS],
                       peak=sums[:, S_PEAK], peak_final=sums[:, S_PEAK_FINAL], saturated=sums[:, S_SATURATED],
                       variation=sums[:, S_VARIATION], diff_steps=sums[:, S_DIFF_STEPS],
                       clearance=sums[:, S_CLEARANCE], violations=sums[:, S_VIOLATIONS],
                       last_unsettled=sums[:, S_UNSETTLED], win_e=robot_sums[:, 0], win_edot=robot_sums[:, 1],
                       win_radius=robot_sums[:, 2], win_spacing=robot_sums[:, 3], win_count=robot_sums[:, 4],
                       has_obstacles=self.m > 0)
        loop.outer.set_state(q_d, qdot_prev)
        if not loop.alive.any() and len(stopped_at):
            # the step-by-step loop stops at the step where the last rows diverged (after the physics, for a
            # MuJoCo warning), and logs no applied force or disturbance at a step it stopped at
            last = max(stopped_at.values())
            done = last[0] + 1 if last[1] else last[0]
            if not last[1] and last[0] % K == 0:
                logs[[L_APPLIED, L_DIST], :, last[0] // K] = np.nan
        loop.k = done
        loop.row_k[:] = done
        return done

    def _reasons(self, stopped, reason, bad) -> None:
        """The text of each row that stopped in the chunk, as the step-by-step path words it."""
        from .simulation import _divergence_reason, _warning_reason
        loop, sc = self.loop, self.loop.scenario
        for b in np.flatnonzero(stopped):
            if reason[b] == REASON_WARNING:
                loop.diverged_reason[b] = _warning_reason(loop.batch.warning[b], loop.p)
            else:
                loop.diverged_reason[b] = _divergence_reason(bad[b, 0], bad[b, 1], bad[b, 2],
                                                             sc.position_bound, sc.velocity_bound)
