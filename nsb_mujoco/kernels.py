"""Compiled per-step kernels (numba) for the outer layer and the built-in controllers.

The numpy functions in :mod:`nsb_mujoco.tasks`, :mod:`nsb_mujoco.nsb` and
:mod:`nsb_mujoco.controllers` are the reference; these kernels compute the same
numbers with loops over (B, n, p) compiled once, so that a control step costs a few
microseconds instead of ~100 numpy calls. They are used when numba is installed and
``NSB_MUJOCO_KERNELS`` is not ``0``; ``tests/test_kernels.py`` checks them against the
reference. A case the kernel does not handle (a robot inside two obstacles' safety
distances at once, or a singular ring Gram matrix) is reported by the kernel and
recomputed by the reference for that batch row.
"""

from __future__ import annotations

import os

import numpy as np

try:
    if os.environ.get("NSB_MUJOCO_KERNELS", "1") == "0":
        raise ImportError("disabled by NSB_MUJOCO_KERNELS=0")
    from numba import njit
except ImportError:  # numpy reference only
    njit = None

AVAILABLE = njit is not None

FEEDFORWARD_CODES = {"none": 0, "radial": 1, "translation": 2}
_EPS = 1e-12


def _jit(fn):
    return njit(cache=True, fastmath=False, nogil=True)(fn) if AVAILABLE else fn


@_jit
def _solve_in_place(G, y):
    """Gaussian elimination with partial pivoting: y ← G⁻¹ y (G destroyed). False if singular."""
    n = G.shape[0]
    scale = 0.0
    for i in range(n):
        for j in range(n):
            scale = max(scale, abs(G[i, j]))
    tol = 1e-12 * max(scale, 1e-300)
    for c in range(n):
        piv = c
        for r in range(c + 1, n):
            if abs(G[r, c]) > abs(G[piv, c]):
                piv = r
        if abs(G[piv, c]) <= tol:
            return False
        if piv != c:
            for j in range(n):
                G[c, j], G[piv, j] = G[piv, j], G[c, j]
            y[c], y[piv] = y[piv], y[c]
        for r in range(c + 1, n):
            f = G[r, c] / G[c, c]
            if f != 0.0:
                for j in range(c, n):
                    G[r, j] -= f * G[c, j]
                y[r] -= f * y[c]
    for c in range(n - 1, -1, -1):
        acc = y[c]
        for j in range(c + 1, n):
            acc -= G[c, j] * y[j]
        y[c] = acc / G[c, c]
    return True


@_jit
def nsb_velocity_kernel(q, target, target_vel, obstacles, order, R, d, l, ring_gain, radius_gain,
                        feedforward, paper_ring, chi_adaptive, chi_value, chi_rho, chi_r, chi_gamma,
                        chi_min, chi_max, e_norm, qdot_norm, out, err1, err2, err3, fallback):
    """q̇_d of eq. (2) for every batch row into ``out``; task errors into err1/2/3.

    target, target_vel (B, p) and obstacles (B, m, p) are per batch row.

    The ring ``order`` may cover a subset of the robots (others lost): those outside it get
    zero desired velocity and zero task errors, and ring rows past ``len(order)`` are zero.
    ``fallback[b]`` is set where the row needs the reference implementation.
    """
    B, n, p = q.shape
    m = obstacles.shape[1]
    nr = order.shape[0]  # robots in the ring
    qdot3 = np.empty((n, p))
    delta = np.empty((nr, p))
    y = np.empty(nr)
    G = np.empty((nr, nr))
    prev = np.empty(nr, dtype=np.int64)
    member = np.zeros(n, dtype=np.bool_)
    for j in range(nr):
        prev[j] = order[j - 1] if j > 0 else order[nr - 1]
        member[order[j]] = True
    for b in range(B):
        fallback[b] = False
        for j in range(nr, n):
            err2[b, j] = 0.0
        # task 3: distance R to the target
        for i in range(n):
            if not member[i]:
                err3[b, i] = 0.0
                for a in range(p):
                    qdot3[i, a] = 0.0
                continue
            sq = 0.0
            for a in range(p):
                u = q[b, i, a] - target[b, a]
                sq += u * u
            err3[b, i] = 0.5 * R * R - 0.5 * sq
            inv = 1.0 / max(sq, _EPS)
            coef = radius_gain[i] * err3[b, i] * inv
            if feedforward == 1:
                proj = 0.0
                for a in range(p):
                    proj += (q[b, i, a] - target[b, a]) * target_vel[b, a]
                coef += proj * inv
            for a in range(p):
                qdot3[i, a] = (q[b, i, a] - target[b, a]) * coef
                if feedforward == 2:
                    qdot3[i, a] += target_vel[b, a]
        # task 2: ring spacing; v = q̇_3 + J_2⁺(Λ_2 f̃_2 − J_2 q̇_3)
        for j in range(nr):
            sq = 0.0
            jx = 0.0
            for a in range(p):
                dl = q[b, order[j], a] - q[b, prev[j], a]
                delta[j, a] = dl
                sq += dl * dl
                if paper_ring:
                    jx += dl * qdot3[order[j], a]
                else:
                    jx += dl * (qdot3[order[j], a] - qdot3[prev[j], a])
            err2[b, j] = 0.5 * l * l - 0.5 * sq
            y[j] = ring_gain[j] * err2[b, j] - jx
        for i in range(n):
            for a in range(p):
                out[b, i, a] = qdot3[i, a]
        if paper_ring:
            for j in range(nr):
                sq = 0.0
                for a in range(p):
                    sq += delta[j, a] * delta[j, a]
                coef = y[j] / max(sq, _EPS)
                for a in range(p):
                    out[b, order[j], a] += delta[j, a] * coef
        else:
            for i in range(nr):
                for k in range(nr):
                    G[i, k] = 0.0
            for j in range(nr):
                nxt = (j + 1) % nr
                sq = 0.0
                dot = 0.0
                for a in range(p):
                    sq += delta[j, a] * delta[j, a]
                    dot += delta[j, a] * delta[nxt, a]
                G[j, j] = 2.0 * sq
                G[j, nxt] += -dot
                G[nxt, j] += -dot
            if not _solve_in_place(G, y):
                fallback[b] = True
                continue
            for j in range(nr):
                for a in range(p):
                    w = delta[j, a] * y[j]
                    out[b, order[j], a] += w
                    out[b, prev[j], a] -= w
        # task 1: obstacle avoidance, highest priority
        for i in range(n):
            if not member[i]:
                for o in range(m):
                    err1[b, i, o] = 0.0
                continue
            active = -1
            count = 0
            for o in range(m):
                sq = 0.0
                for a in range(p):
                    r = q[b, i, a] - obstacles[b, o, a]
                    sq += r * r
                dist = np.sqrt(sq)
                e1 = d - dist
                err1[b, i, o] = e1 if e1 > 0.0 else 0.0
                if e1 > 0.0:
                    active = o
                    count += 1
            if count == 0:
                continue
            if count > 1:
                fallback[b] = True
                break
            o = active
            f1 = err1[b, i, o]
            dist = d - f1
            inv = 1.0 / max(dist, _EPS)
            if chi_adaptive:
                en, qn = e_norm[b, i], qdot_norm[b, i]
                aa = f1 * f1
                bb = 2.0 * f1 * (qn - 2.0 * chi_r * en)
                cc = chi_gamma * chi_gamma * en * en + 2.0 * chi_r * en * qn - qn * qn
                disc = bb * bb + 4.0 * aa * cc
                if aa > 1e-12 and disc >= 0.0:
                    chi = (bb + np.sqrt(disc)) / (2.0 * aa) + chi_rho
                else:
                    chi = chi_min
                chi = min(max(chi, chi_min), chi_max)
            else:
                chi = chi_value
            # q̇_d,i = χ f̃ r̂ + (I − r̂ r̂ᵀ) v_i
            proj = 0.0
            for a in range(p):
                proj += (q[b, i, a] - obstacles[b, o, a]) * inv * out[b, i, a]
            for a in range(p):
                rh = (q[b, i, a] - obstacles[b, o, a]) * inv
                out[b, i, a] += (chi * f1 - proj) * rh


@_jit
def rbf_controller_kernel(e, edot, q_d, qdot_d, qddot_d, W, centres, sigma, mu, dt, r, law, g0, g1, g2, g3,
                          k, use_sign, tau):
    """RBF network + robust terms for IRPD-SMC (law 0: g0 = k_a λ, g1 = k_b λ, g2 = κ) or
    RPD-SMC (law 1: g0 = k_p, g1 = k_d); then Ŵ += dt μ Φ sᵀ. Writes τ."""
    B, n, p = e.shape
    v = centres.shape[0]
    phi = np.empty(v)
    s = np.empty(p)
    inv_s2 = 1.0 / (sigma * sigma)
    for b in range(B):
        for i in range(n):
            for j in range(v):
                c = centres[j]
                acc = 0.0
                for a in range(p):
                    acc += (e[b, i, a] - c) ** 2 + (edot[b, i, a] - c) ** 2 + (q_d[b, i, a] - c) ** 2 \
                        + (qdot_d[b, i, a] - c) ** 2 + (qddot_d[b, i, a] - c) ** 2
                phi[j] = np.exp(-acc * inv_s2)
            for a in range(p):
                ea, ed = e[b, i, a], edot[b, i, a]
                s[a] = ed + r * ea
                net = 0.0
                for j in range(v):
                    net += W[b, i, j, a] * phi[j]
                if law == 0:
                    pd = g0 * np.arctan(g2 * ea) + g1 * np.arctan(g2 * ed)
                else:
                    pd = g0 * ea + g1 * ed
                sw = np.sign(s[a]) if use_sign else np.tanh(s[a])
                tau[b, i, a] = net + pd + k * sw
            for j in range(v):
                for a in range(p):
                    W[b, i, j, a] += dt * mu * phi[j] * s[a]


@_jit
def switching_controller_kernel(e, edot, rho, r, law, k_p, k_d, k, mu, dt, use_sign, adaptive, tau):
    """PD-SMC (law 0, adaptive False), APD-SMC (law 0, adaptive: gain k + ρ̂) or ASMC (law 1: k s + ρ̂ sw(s));
    then ρ̂ += dt μ |s| where adaptive. Writes τ."""
    B, n, p = e.shape
    for b in range(B):
        for i in range(n):
            for a in range(p):
                ea, ed = e[b, i, a], edot[b, i, a]
                s = ed + r * ea
                sw = np.sign(s) if use_sign else np.tanh(s)
                if law == 0:
                    gain = k + rho[b, i, a] if adaptive else k
                    tau[b, i, a] = k_p * ea + k_d * ed + gain * sw
                else:
                    tau[b, i, a] = k * s + rho[b, i, a] * sw
                if adaptive:
                    rho[b, i, a] += dt * mu * abs(s)
