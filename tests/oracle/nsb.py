"""Oracle: the NSB composition (eq. 2) with dense Jacobians and numpy's pseudoinverse, the adaptive gain
(eq. 26) and the integrated reference q_d, in plain numpy on batched arrays."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .tasks import obstacle_task, radius_task, ring_task


class TaskErrors(NamedTuple):
    obstacle: np.ndarray  # (B, n, m)
    ring: np.ndarray  # (B, n) by ring position
    radius: np.ndarray  # (B, n)


def eq26(err1, e_norm, qdot_norm, chi):
    """eq. 26's a = f̃², its discriminant b² + 4ac, and χ* + ϱ where it is defined (a > 1e-12, discriminant ≥ 0;
    elsewhere 0); shapes broadcast."""
    r, gamma = chi.r, chi.gamma
    a = err1 * err1
    b = 2.0 * err1 * (qdot_norm - 2.0 * r * e_norm)
    c = gamma * gamma * e_norm * e_norm + 2.0 * r * e_norm * qdot_norm - qdot_norm * qdot_norm
    disc = b * b + 4.0 * a * c
    ok = (a > 1e-12) & (disc >= 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        chi_star = (b + np.sqrt(np.where(ok, disc, 0.0))) / np.where(ok, 2.0 * a, 1.0)
    return a, disc, np.where(ok, chi_star + chi.rho, 0.0)


def adaptive_chi(err1, e_norm, qdot_norm, chi):
    """χ = χ* + ϱ (eq. 26) with χ_min where undefined, kept in [χ_min, χ_max]; shapes broadcast."""
    a, disc, raw = eq26(err1, e_norm, qdot_norm, chi)
    return np.clip(np.where((a > 1e-12) & (disc >= 0.0), raw, chi.min), chi.min, chi.max)


def obstacle_gain(err1, e_norm, qdot_norm, chi):
    """χ for every (robot, obstacle): constant or adaptive, (B, n, m)."""
    if chi.mode == "constant":
        return np.full_like(err1, chi.value)
    return adaptive_chi(err1, e_norm[..., None], qdot_norm[..., None], chi)


def nsb_velocity(q, q_target, qdot_target, q_obs, cfg, e_norm, qdot_norm):
    """q̇_d = q̇_1 + N_1 [q̇_2 + N_2 (q̇_3 + N_3 q̇_4)] with dense J_k, J_k⁺ = pinv(J_k), N_k = I − J_k⁺ J_k, for
    robots in ``cfg.ring_order`` (the others: zero velocity and errors); task 4 (centroid) and task 1's pair rows
    (robot avoidance) where cfg turns them on. q_target, qdot_target (p,) or (B, p)."""
    B, n, p = q.shape
    members = np.sort(np.asarray(cfg.ring_order))
    local_order = np.searchsorted(members, cfg.ring_order)
    qm = q[:, members]
    nm = len(members)
    qt = np.broadcast_to(q_target, (B, p))
    vt = np.broadcast_to(qdot_target, (B, p))
    I = np.eye(nm * p)
    err3, _, J3o = radius_task(qm, qt, cfg.R)
    err2, _, J2o = ring_task(qm, local_order, cfg.l, cfg.ring_jacobian)
    obstacles = np.zeros((0, p)) if q_obs is None else np.asarray(q_obs)
    m = obstacles.shape[-2]
    out = np.zeros((B, n, p))
    errors = TaskErrors(np.zeros((B, n, m)), np.zeros((B, n)), np.zeros((B, n)))
    radius_gain = np.asarray(cfg.radius_gain)[members]
    for b in range(B):
        J3 = J3o.dense()[b]
        P3 = np.linalg.pinv(J3)
        qd3 = P3 @ (radius_gain * err3[b])
        tile = np.tile(vt[b], nm)
        if cfg.target_feedforward == "radial":
            qd3 = qd3 + P3 @ J3 @ tile
        elif cfg.target_feedforward == "translation":
            qd3 = qd3 + tile
        centroid_gain = getattr(cfg, "centroid_gain", 0.0)
        if centroid_gain:  # task 4 under task 3: J_4 = (1/n)[I … I], q̇_4 = J_4⁺ Λ_4 f̃_4
            J4 = np.tile(np.eye(p), nm) / nm
            qd4 = np.linalg.pinv(J4) @ (centroid_gain * (qt[b] - qm[b].mean(axis=0)))
            qd3 = qd3 + (I - P3 @ J3) @ qd4
        J2 = J2o.dense()[b]
        P2 = np.linalg.pinv(J2, rcond=1e-10)
        v = P2 @ (np.asarray(cfg.ring_gain) * err2[b]) + (I - P2 @ J2) @ qd3
        rows, gains = [], []
        if m:
            obs_b = obstacles if obstacles.ndim == 2 else obstacles[b]
            err1, _, _, J1o = obstacle_task(qm[b:b + 1], obs_b, cfg.d)
            if J1o.any_active:
                chi = obstacle_gain(err1, e_norm[b:b + 1, members], qdot_norm[b:b + 1, members], cfg.chi)
                rows.append(J1o.dense()[0])
                gains.append((chi * err1)[0].reshape(-1))
            errors.obstacle[b, members] = err1[0]
        distance = getattr(cfg, "robot_distance", 0.0)
        if distance:  # a row per pair closer than d_r: r̂ᵀ in block i, −r̂ᵀ in block j
            en, vn = e_norm[b, members], qdot_norm[b, members]
            for i in range(nm):
                for j in range(i + 1, nm):
                    delta = qm[b, i] - qm[b, j]
                    depth = distance - np.linalg.norm(delta)
                    if depth > 0:
                        row = np.zeros(nm * p)
                        unit = delta / np.linalg.norm(delta)
                        row[i * p:(i + 1) * p], row[j * p:(j + 1) * p] = unit, -unit
                        chi = obstacle_gain(np.array([[depth]]), np.array([max(en[i], en[j])]),
                                            np.array([max(vn[i], vn[j])]), cfg.chi)[0, 0]
                        rows.append(row[None])
                        gains.append(np.array([chi * depth]))
        if rows:
            J1 = np.vstack(rows)
            P1 = np.linalg.pinv(J1, rcond=1e-12)
            v = P1 @ np.concatenate(gains) + (I - P1 @ J1) @ v
        out[b, members] = v.reshape(nm, p)
        errors.ring[b, :nm] = err2[b]
        errors.radius[b, members] = err3[b]
    return out, errors


class Reference(NamedTuple):
    q_d: np.ndarray
    qdot_d: np.ndarray
    qddot_d: np.ndarray
    errors: TaskErrors


class OuterLayer:
    """The integrated reference: q_d(0) = q̂(0), q_d(k+1) = q_d(k) + h q̇_d(k), q̈_d(k) = (q̇_d(k) − q̇_d(k−1))/h,
    q̈_d(0) = 0; the tasks at q_d (``reference``) or at q̂ (``measured``)."""

    def __init__(self, cfg, h: float):
        self.cfg, self.h = cfg, float(h)
        self.q_d = self.qdot_prev = None

    def reset(self, q0) -> None:
        self.q_d = np.array(q0, dtype=float, copy=True)
        self.qdot_prev = None

    def step(self, q_meas, qdot_meas, q_target, qdot_target, q_obs) -> Reference:
        e_norm = np.linalg.norm(self.q_d - q_meas, axis=-1)
        qdot_norm = np.linalg.norm(qdot_meas, axis=-1)
        at = self.q_d if self.cfg.evaluate_on == "reference" else q_meas
        qdot_d, errors = nsb_velocity(at, q_target, qdot_target, q_obs, self.cfg, e_norm, qdot_norm)
        qddot_d = np.zeros_like(qdot_d) if self.qdot_prev is None else (qdot_d - self.qdot_prev) / self.h
        q_d = self.q_d
        self.qdot_prev, self.q_d = qdot_d, q_d + self.h * qdot_d
        return Reference(q_d, qdot_d, qddot_d, errors)
