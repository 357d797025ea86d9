"""The NSB outer layer: composition of the three tasks (eq. 2) and the reference q_d.

``nsb_velocity`` is the pure composition; :class:`OuterLayer` keeps the reference
state (q_d, the previous q̇_d) and chooses where the tasks are evaluated
(``reference``: on q_d, SPEC's default; ``measured``: on the measured positions).
"""

from __future__ import annotations

from dataclasses import replace
from typing import NamedTuple

import numpy as np

from . import kernels
from .tasks import obstacle_task, radius_task, ring_task


class TaskErrors(NamedTuple):
    obstacle: np.ndarray  # (B, n, m) f̃_1, zero where inactive
    ring: np.ndarray  # (B, n) f̃_2
    radius: np.ndarray  # (B, n) f̃_3


class Reference(NamedTuple):
    q_d: np.ndarray  # (B, n, p)
    qdot_d: np.ndarray
    qddot_d: np.ndarray
    errors: TaskErrors


def adaptive_chi(err1, e_norm, qdot_norm, chi):
    """χ_{i,1} = χ* + ϱ (eq. 26), γ and the fallbacks as SPEC §3; shapes broadcast.

    χ* = (b + √(b² + 4ac)) / (2a), a = f̃², b = 2f̃(‖q̇‖ − 2r‖e‖), c = γ²‖e‖² + 2r‖e‖‖q̇‖ − ‖q̇‖².
    Where a ≈ 0 or the discriminant is negative, χ = χ_min; the result is kept in
    [χ_min, χ_max] (a negative χ would push the robot towards the obstacle).
    """
    r, gamma = chi.r, chi.gamma
    a = err1 * err1
    b = 2.0 * err1 * (qdot_norm - 2.0 * r * e_norm)
    c = gamma * gamma * e_norm * e_norm + 2.0 * r * e_norm * qdot_norm - qdot_norm * qdot_norm
    disc = b * b + 4.0 * a * c
    ok = (a > 1e-12) & (disc >= 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        chi_star = (b + np.sqrt(np.where(ok, disc, 0.0))) / np.where(ok, 2.0 * a, 1.0)
    value = np.where(ok, chi_star + chi.rho, chi.min)
    return np.clip(value, chi.min, chi.max)


def obstacle_gain(err1, e_norm, qdot_norm, chi):
    """χ for every (robot, obstacle): constant or adaptive, (B, n, m)."""
    if chi.mode == "constant":
        return np.full_like(err1, chi.value)
    return adaptive_chi(err1, e_norm[..., None], qdot_norm[..., None], chi)


def nsb_velocity(q, q_target, qdot_target, q_obs, cfg, e_norm, qdot_norm, use_kernel: bool | None = None):
    """q̇_d = q̇_1 + N_1 [q̇_2 + N_2 q̇_3] (eq. 2), evaluated at positions q (B, n, p).

    e_norm, qdot_norm (B, n) feed the adaptive obstacle gain. Returns (q̇_d, TaskErrors).
    Uses the compiled kernel where available (``use_kernel`` None), the numpy reference otherwise.
    """
    q_target, qdot_target = np.asarray(q_target, dtype=float), np.asarray(qdot_target, dtype=float)
    if use_kernel is None:
        use_kernel = kernels.AVAILABLE
    if not use_kernel:
        return nsb_velocity_reference(q, q_target, qdot_target, q_obs, cfg, e_norm, qdot_norm)
    B, n, p = q.shape
    obstacles = np.zeros((B, 0, p)) if q_obs is None else np.asarray(q_obs, dtype=float)
    m = obstacles.shape[-2]
    # the kernel takes one target, target velocity and set of obstacles per batch row
    q_target, qdot_target = _per_row(q_target, (B, p)), _per_row(qdot_target, (B, p))
    obstacles = _per_row(obstacles, (B, m, p))
    out = np.empty((B, n, p))
    err1, err2, err3 = np.empty((B, n, m)), np.empty((B, n)), np.empty((B, n))
    chi = cfg.chi
    kernels.nsb_velocity_kernel(
        np.ascontiguousarray(q, dtype=float), q_target, qdot_target, obstacles, cfg.ring_order, cfg.R, cfg.d, cfg.l,
        cfg.ring_gain, cfg.radius_gain, kernels.FEEDFORWARD_CODES[cfg.target_feedforward],
        cfg.ring_jacobian == "paper", chi.mode == "adaptive", chi.value, chi.rho, chi.r, chi.gamma, chi.min, chi.max,
        np.ascontiguousarray(e_norm, dtype=float), np.ascontiguousarray(qdot_norm, dtype=float),
        out, err1, err2, err3)
    return out, TaskErrors(err1, err2, err3)


def _per_row(x: np.ndarray, shape) -> np.ndarray:
    """x as a C-contiguous float array of shape (B, ...), repeated over the rows if shared."""
    if x.shape == shape and x.flags.c_contiguous:
        return x
    out = np.empty(shape)
    out[...] = x
    return out


def nsb_velocity_reference(q, q_target, qdot_target, q_obs, cfg, e_norm, qdot_norm):
    """nsb_velocity in plain numpy: the reference for the compiled kernel."""
    if len(cfg.ring_order) < q.shape[1]:
        return _ring_subset_reference(q, q_target, qdot_target, q_obs, cfg, e_norm, qdot_norm)
    err3, _, J3 = radius_task(q, q_target, cfg.R)
    qdot_target = np.asarray(qdot_target)
    if qdot_target.ndim == 2:  # one target velocity per batch row
        qdot_target = qdot_target[:, None]
    qdot3 = J3.pinv_apply(cfg.radius_gain * err3)
    if cfg.target_feedforward == "radial":  # SPEC §3: J_3⁺ J_3 (1 ⊗ q̇_t)
        qdot3 = qdot3 + J3.pinv_apply(J3.apply(np.broadcast_to(qdot_target, q.shape)))  # noqa: E501
    elif cfg.target_feedforward == "translation":  # 1 ⊗ q̇_t, in the null space of J_2
        qdot3 = qdot3 + qdot_target

    err2, _, J2 = ring_task(q, cfg.ring_order, cfg.l, cfg.ring_jacobian)
    # q̇_2 + N_2 q̇_3 = q̇_3 + J_2⁺(Λ_2 f̃_2 − J_2 q̇_3): one solve with J_2 J_2ᵀ
    v = qdot3 + J2.pinv_apply(cfg.ring_gain * err2 - J2.apply(qdot3))

    if q_obs is not None and len(q_obs):
        err1, _, _, J1 = obstacle_task(q, q_obs, cfg.d)
        if J1.any_active:
            chi = obstacle_gain(err1, e_norm, qdot_norm, cfg.chi)
            v = J1.pinv_apply(chi * err1) + J1.null_project(v)
    else:
        err1 = np.zeros(q.shape[:2] + (0,))
    return v, TaskErrors(err1, err2, err3)


def _ring_subset_reference(q, q_target, qdot_target, q_obs, cfg, e_norm, qdot_norm):
    """A ring over the robots in ``cfg.ring_order`` only (the others lost): the tasks of those robots,
    the others with zero desired velocity and task errors; ring rows past the ring's length are zero."""
    B, n, p = q.shape
    members = np.sort(np.asarray(cfg.ring_order))
    local = replace(cfg, ring_order=np.searchsorted(members, cfg.ring_order),
                    radius_gain=np.asarray(cfg.radius_gain)[members])
    v_m, errs = nsb_velocity_reference(q[:, members], q_target, qdot_target, q_obs, local,
                                       e_norm[:, members], qdot_norm[:, members])
    v = np.zeros((B, n, p))
    v[:, members] = v_m
    err1 = np.zeros((B, n, errs.obstacle.shape[-1]))
    err1[:, members] = errs.obstacle
    err2, err3 = np.zeros((B, n)), np.zeros((B, n))
    err2[:, :len(members)] = errs.ring
    err3[:, members] = errs.radius
    return v, TaskErrors(err1, err2, err3)


class OuterLayer:
    """Stateful outer layer for a batch: call ``reset`` with q(0), then ``step`` every control step.

    Reference mode (SPEC §3): q_d(0) = q(0) measured, q_d(k+1) = q_d(k) + h q̇_d(k),
    q̈_d(k) = (q̇_d(k) − q̇_d(k−1))/h with q̈_d(0) = 0.
    """

    def __init__(self, cfg, h: float):
        self.cfg = cfg
        self.h = float(h)
        self.q_d = None
        self._qdot_prev = None

    def reset(self, q0: np.ndarray) -> None:
        self.q_d = np.array(q0, dtype=float, copy=True)
        self._qdot_prev = None
        self._fresh = None

    def set_state(self, q_d, qdot_prev) -> None:
        """Take the reference's state from outside (the compiled loop's, nsb_mujoco.fused): q_d for the
        next step and the last q̇_d (None before the first step)."""
        self.q_d = q_d
        self._qdot_prev = qdot_prev
        self._fresh = None

    def set_config(self, cfg) -> None:
        """Swap the task configuration mid-run, keeping q_d (a robot lost: ``cfg.ring_order`` then
        covers the remaining robots only, and the others get zero desired velocity)."""
        self.cfg = cfg

    def reset_rows(self, ids, q0_rows: np.ndarray) -> None:
        """Restart the reference of batch rows ids at q0_rows: q_d = q̂(0), q̈_d = 0 at their next step."""
        self.q_d[ids] = q0_rows
        if self._qdot_prev is not None:
            if self._fresh is None:
                self._fresh = np.zeros(len(self.q_d), dtype=bool)
            self._fresh[ids] = True

    def step(self, q_meas, qdot_meas, q_target, qdot_target, q_obs) -> Reference:
        q_d = self.q_d
        if self.cfg.chi.mode == "adaptive" and q_obs is not None and np.shape(q_obs)[-2]:
            e = q_d - q_meas  # ‖e_i‖ and ‖q̂̇_i‖ feed the adaptive obstacle gain (eq. 26) only
            e_norm = np.sqrt((e * e).sum(axis=-1))  # summed in axis order, as the compiled loop does
            qdot_norm = np.sqrt((qdot_meas * qdot_meas).sum(axis=-1))
        else:
            e_norm = qdot_norm = np.zeros(q_d.shape[:2])
        at = q_d if self.cfg.evaluate_on == "reference" else q_meas
        qdot_d, errors = nsb_velocity(at, q_target, qdot_target, q_obs, self.cfg, e_norm, qdot_norm)
        return self._advance(qdot_d, errors)

    def follow(self, qdot_d, errors: TaskErrors | None = None) -> Reference:
        """The reference for a desired velocity given from outside (a policy replacing the NSB layer)."""
        return self._advance(np.asarray(qdot_d, dtype=float), errors)

    def _advance(self, qdot_d, errors) -> Reference:
        q_d = self.q_d
        qddot_d = (np.zeros_like(qdot_d) if self._qdot_prev is None
                   else (qdot_d - self._qdot_prev) / self.h)
        if self._fresh is not None:  # rows restarted by reset_rows
            qddot_d[self._fresh] = 0.0
            self._fresh = None
        self._qdot_prev = qdot_d
        self.q_d = q_d + self.h * qdot_d
        return Reference(q_d, qdot_d, qddot_d, errors)
