"""Compiled per-step kernels (numba) for the outer layer and the built-in controllers.

The numpy functions in :mod:`nsb_mujoco.tasks`, :mod:`nsb_mujoco.nsb` and
:mod:`nsb_mujoco.controllers` are the reference; these kernels compute the same
numbers with loops compiled once, so that a control step costs a few microseconds
instead of ~100 numpy calls. They are used when numba is installed and
``NSB_MUJOCO_KERNELS`` is not ``0``; ``tests/test_kernels.py`` checks them against the
reference.

Each kernel has a row form (``*_row``: one batch row, arrays (n, p), no allocation, the
caller passes the workspace) used by the compiled closed loop (:mod:`nsb_mujoco.fused`),
and a batch form over (B, n, p) used step by step. The rare cases a plain solve does not
cover (a robot inside several obstacles' safety distances at once, a singular ring Gram
matrix: robots collinear or coincident) use a symmetric pseudoinverse by Jacobi
rotations, as the reference uses ``np.linalg.pinv``: equal to round-off away from
rank deficiency, and each a valid regularisation at it.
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
GRAM_RCOND = 1e-10  # the reference's rcond for a singular ring Gram matrix


def key_caches_to_sources(namespace: dict, sources) -> None:
    """Key the on-disk cache of every compiled function in ``namespace`` to the text of ``sources``.

    numba keys a cached function to its own file's timestamp only, so a kernel that inlines row
    functions of another module would load stale code after that module changes; with the
    sources' digest added to the key, it is compiled again instead.
    """
    import hashlib

    digest = hashlib.sha256(b"".join(open(path, "rb").read() for path in sources)).hexdigest()
    for value in list(namespace.values()):
        if getattr(getattr(value, "py_func", None), "__module__", None) != namespace["__name__"]:
            continue  # imported from another module: keyed there
        cache_file = getattr(getattr(value, "_cache", None), "_cache_file", None)
        if cache_file is not None and hasattr(cache_file, "_source_stamp"):
            cache_file._source_stamp = (cache_file._source_stamp, digest)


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
def symmetric_pinv_solve(A, y, V, z, rcond):
    """y ← A⁺ y for a symmetric A (k × k), by cyclic Jacobi rotations A = V diag(w) Vᵀ; eigenvalues
    with |w| ≤ rcond·max|w| count as zero. A is destroyed; V (k × k) and z (k,) are workspace."""
    k = A.shape[0]
    for i in range(k):
        for j in range(k):
            V[i, j] = 1.0 if i == j else 0.0
    for _ in range(100):
        off = 0.0
        total = 0.0
        for i in range(k):
            total += A[i, i] * A[i, i]
            for j in range(i + 1, k):
                off += A[i, j] * A[i, j]
        if off <= 1e-32 * total or off == 0.0:
            break
        for p in range(k - 1):
            for q in range(p + 1, k):
                apq = A[p, q]
                if apq == 0.0:
                    continue
                theta = (A[q, q] - A[p, p]) / (2.0 * apq)
                t = (1.0 if theta >= 0.0 else -1.0) / (abs(theta) + np.sqrt(theta * theta + 1.0))
                c = 1.0 / np.sqrt(t * t + 1.0)
                s = t * c
                for r in range(k):  # columns p, q
                    arp, arq = A[r, p], A[r, q]
                    A[r, p] = c * arp - s * arq
                    A[r, q] = s * arp + c * arq
                for r in range(k):  # rows p, q
                    apr, aqr = A[p, r], A[q, r]
                    A[p, r] = c * apr - s * aqr
                    A[q, r] = s * apr + c * aqr
                for r in range(k):
                    vrp, vrq = V[r, p], V[r, q]
                    V[r, p] = c * vrp - s * vrq
                    V[r, q] = s * vrp + c * vrq
    wmax = 0.0
    for i in range(k):
        wmax = max(wmax, abs(A[i, i]))
    cut = rcond * wmax
    for i in range(k):
        acc = 0.0
        for r in range(k):
            acc += V[r, i] * y[r]
        z[i] = acc / A[i, i] if abs(A[i, i]) > cut and A[i, i] != 0.0 else 0.0
    for r in range(k):
        acc = 0.0
        for i in range(k):
            acc += V[r, i] * z[i]
        y[r] = acc


@_jit
def nsb_work_size(n, p, m):
    """Length of the float workspace nsb_velocity_row needs for n robots, p axes and m obstacles."""
    return n * p + n * p + 4 * n + 3 * n * n + m * p + 2 * m * m + 3 * m


@_jit
def _ring_gram_solve(delta, nr, y, G, Gc, V, yc, z):
    """y ← (J₂J₂ᵀ)⁺ y for the ring edges delta (nr, p): a plain solve unless it fails or looks
    ill-conditioned (as RingJacobian._gram_solve judges it), then the pseudoinverse with GRAM_RCOND."""
    p = delta.shape[1]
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
    scale = 0.0
    ymax = 0.0
    for i in range(nr):
        yc[i] = y[i]
        ymax = max(ymax, abs(y[i]))
        for k in range(nr):
            Gc[i, k] = G[i, k]
            scale = max(scale, abs(G[i, k]))
    ok = _solve_in_place(G, y)
    if ok:  # the reference's test: a solution far larger than the data is a near-singular matrix's
        zmax = 0.0
        for i in range(nr):
            zmax = max(zmax, abs(y[i]))
        ok = zmax == zmax and zmax * scale <= 1e8 * (ymax + 1e-300)
    if not ok:
        for i in range(nr):
            y[i] = yc[i]
        symmetric_pinv_solve(Gc, y, V, z, GRAM_RCOND)


@_jit
def _adaptive_chi(f1, en, qn, chi_rho, chi_r, chi_gamma, chi_min, chi_max):
    """χ = χ* + ϱ (eq. 26), χ_min where undefined, kept in [χ_min, χ_max]."""
    aa = f1 * f1
    bb = 2.0 * f1 * (qn - 2.0 * chi_r * en)
    cc = chi_gamma * chi_gamma * en * en + 2.0 * chi_r * en * qn - qn * qn
    disc = bb * bb + 4.0 * aa * cc
    if aa > 1e-12 and disc >= 0.0:
        chi = (bb + np.sqrt(disc)) / (2.0 * aa) + chi_rho
    else:
        chi = chi_min
    return min(max(chi, chi_min), chi_max)


@_jit
def nsb_velocity_row(q, target, target_vel, obstacles, order, R, d, l, ring_gain, radius_gain, feedforward,
                     paper_ring, chi_adaptive, chi_value, chi_rho, chi_r, chi_gamma, chi_min, chi_max,
                     e_norm, qdot_norm, out, err1, err2, err3, work):
    """q̇_d of eq. (2) for one batch row: q (n, p), target and target_vel (p,), obstacles (m, p),
    e_norm and qdot_norm (n,) → out (n, p), task errors err1 (n, m), err2 (n,), err3 (n,).

    The ring ``order`` may cover a subset of the robots (others lost): those outside it get
    zero desired velocity and zero task errors, and ring rows past ``len(order)`` are zero.
    ``work`` has at least nsb_work_size(n, p, m) floats.
    """
    n, p = q.shape
    m = obstacles.shape[0]
    nr = order.shape[0]  # robots in the ring
    at = 0
    qdot3 = work[at:at + n * p].reshape((n, p))
    at += n * p
    delta = work[at:at + nr * p].reshape((nr, p))
    at += n * p
    y = work[at:at + nr]
    at += n
    yc = work[at:at + nr]
    at += n
    z = work[at:at + nr]
    at += n
    member = work[at:at + n]
    at += n
    G = work[at:at + nr * nr].reshape((nr, nr))
    at += n * n
    Gc = work[at:at + nr * nr].reshape((nr, nr))
    at += n * n
    V = work[at:at + nr * nr].reshape((nr, nr))
    at += n * n
    rows = work[at:at + m * p].reshape((m, p))
    at += m * p
    H = work[at:at + m * m]
    at += m * m
    HV = work[at:at + m * m]
    at += m * m
    rhs = work[at:at + m]
    at += m
    hz = work[at:at + m]
    at += m
    active = work[at:at + m]
    for i in range(n):
        member[i] = 0.0
    for j in range(nr):
        member[order[j]] = 1.0
    for j in range(nr, n):
        err2[j] = 0.0
    # task 3: distance R to the target
    for i in range(n):
        if member[i] == 0.0:
            err3[i] = 0.0
            for a in range(p):
                qdot3[i, a] = 0.0
            continue
        sq = 0.0
        for a in range(p):
            u = q[i, a] - target[a]
            sq += u * u
        err3[i] = 0.5 * R * R - 0.5 * sq
        inv = 1.0 / max(sq, _EPS)
        coef = radius_gain[i] * err3[i] * inv
        if feedforward == 1:
            proj = 0.0
            for a in range(p):
                proj += (q[i, a] - target[a]) * target_vel[a]
            coef += proj * inv
        for a in range(p):
            qdot3[i, a] = (q[i, a] - target[a]) * coef
            if feedforward == 2:
                qdot3[i, a] += target_vel[a]
    # task 2: ring spacing; v = q̇_3 + J_2⁺(Λ_2 f̃_2 − J_2 q̇_3)
    for j in range(nr):
        prev = order[j - 1] if j > 0 else order[nr - 1]
        sq = 0.0
        jx = 0.0
        for a in range(p):
            dl = q[order[j], a] - q[prev, a]
            delta[j, a] = dl
            sq += dl * dl
            if paper_ring:
                jx += dl * qdot3[order[j], a]
            else:
                jx += dl * (qdot3[order[j], a] - qdot3[prev, a])
        err2[j] = 0.5 * l * l - 0.5 * sq
        y[j] = ring_gain[j] * err2[j] - jx
    for i in range(n):
        for a in range(p):
            out[i, a] = qdot3[i, a]
    if paper_ring:
        for j in range(nr):
            sq = 0.0
            for a in range(p):
                sq += delta[j, a] * delta[j, a]
            coef = y[j] / max(sq, _EPS)
            for a in range(p):
                out[order[j], a] += delta[j, a] * coef
    else:
        _ring_gram_solve(delta, nr, y, G, Gc, V, yc, z)
        for j in range(nr):
            prev = order[j - 1] if j > 0 else order[nr - 1]
            for a in range(p):
                w = delta[j, a] * y[j]
                out[order[j], a] += w
                out[prev, a] -= w
    # task 1: obstacle avoidance, highest priority
    for i in range(n):
        if member[i] == 0.0:
            for o in range(m):
                err1[i, o] = 0.0
            continue
        count = 0
        for o in range(m):
            sq = 0.0
            for a in range(p):
                r = q[i, a] - obstacles[o, a]
                sq += r * r
            e1 = d - np.sqrt(sq)
            err1[i, o] = e1 if e1 > 0.0 else 0.0
            if e1 > 0.0:
                active[count] = o
                count += 1
        if count == 0:
            continue
        en, qn = e_norm[i], qdot_norm[i]
        # q̇_d,i = v_i + J⁺(χ f̃ − J v_i), J's rows the unit vectors r̂_o of the active obstacles; with one,
        # J⁺ = r̂ (q̇_d,i = χ f̃ r̂ + (I − r̂ r̂ᵀ) v_i), with several J⁺ = Jᵀ(JJᵀ)⁺
        for c in range(count):
            o = int(active[c])
            f1 = err1[i, o]
            inv = 1.0 / max(d - f1, _EPS)
            chi = _adaptive_chi(f1, en, qn, chi_rho, chi_r, chi_gamma, chi_min, chi_max) if chi_adaptive \
                else chi_value
            proj = 0.0
            for a in range(p):
                rows[c, a] = (q[i, a] - obstacles[o, a]) * inv
                proj += rows[c, a] * out[i, a]
            rhs[c] = chi * f1 - proj
        if count > 1:
            Hk = H[:count * count].reshape((count, count))
            for c in range(count):
                for c2 in range(count):
                    acc = 0.0
                    for a in range(p):
                        acc += rows[c, a] * rows[c2, a]
                    Hk[c, c2] = acc
            symmetric_pinv_solve(Hk, rhs[:count], HV[:count * count].reshape((count, count)), hz[:count], 1e-12)
        for c in range(count):
            for a in range(p):
                out[i, a] += rows[c, a] * rhs[c]


@_jit
def nsb_velocity_kernel(q, target, target_vel, obstacles, order, R, d, l, ring_gain, radius_gain,
                        feedforward, paper_ring, chi_adaptive, chi_value, chi_rho, chi_r, chi_gamma,
                        chi_min, chi_max, e_norm, qdot_norm, out, err1, err2, err3):
    """nsb_velocity_row for every batch row: q (B, n, p), target, target_vel (B, p), obstacles (B, m, p)."""
    B, n, p = q.shape
    work = np.empty(nsb_work_size(n, p, obstacles.shape[1]))
    for b in range(B):
        nsb_velocity_row(q[b], target[b], target_vel[b], obstacles[b], order, R, d, l, ring_gain, radius_gain,
                         feedforward, paper_ring, chi_adaptive, chi_value, chi_rho, chi_r, chi_gamma, chi_min,
                         chi_max, e_norm[b], qdot_norm[b], out[b], err1[b], err2[b], err3[b], work)


@_jit
def rbf_controller_row(e, edot, q_d, qdot_d, qddot_d, W, centres, sigma, mu, dt, r, law, g0, g1, g2,
                       k, use_sign, tau, phi):
    """RBF network + robust terms of one batch row (arrays (n, p), W (n, v, p), workspace phi (v,)) for
    IRPD-SMC (law 0: g0 = k_a λ, g1 = k_b λ, g2 = κ) or RPD-SMC (law 1: g0 = k_p, g1 = k_d); then
    Ŵ += dt μ Φ sᵀ. Writes τ."""
    n, p = e.shape
    v = centres.shape[0]
    s2 = sigma * sigma
    width = 5 * p  # the input's length
    for i in range(n):
        # ‖X − c_j 1‖² = ‖X‖² − 2 c_j ΣX + 5p c_j², as rbf_features computes it
        sq = 0.0
        total = 0.0
        for a in range(p):
            for x in (e[i, a], edot[i, a], q_d[i, a], qdot_d[i, a], qddot_d[i, a]):
                sq += x * x
                total += x
        for j in range(v):
            c = centres[j]
            phi[j] = np.exp(-max(sq - 2.0 * total * c + width * c * c, 0.0) / s2)
        for a in range(p):
            ea, ed = e[i, a], edot[i, a]
            s = ed + r * ea
            net = 0.0
            for j in range(v):
                net += W[i, j, a] * phi[j]
            if law == 0:
                pd = g0 * np.arctan(g2 * ea) + g1 * np.arctan(g2 * ed)
            else:
                pd = g0 * ea + g1 * ed
            sw = np.sign(s) if use_sign else np.tanh(s)
            tau[i, a] = net + pd + k * sw
        for a in range(p):
            s = edot[i, a] + r * e[i, a]
            for j in range(v):
                W[i, j, a] += dt * mu * phi[j] * s


@_jit
def rbf_controller_kernel(e, edot, q_d, qdot_d, qddot_d, W, centres, sigma, mu, dt, r, law, g0, g1, g2, g3,
                          k, use_sign, tau):
    """rbf_controller_row for every batch row (arrays (B, n, p), W (B, n, v, p))."""
    phi = np.empty(centres.shape[0])
    for b in range(e.shape[0]):
        rbf_controller_row(e[b], edot[b], q_d[b], qdot_d[b], qddot_d[b], W[b], centres, sigma, mu, dt, r, law,
                           g0, g1, g2, k, use_sign, tau[b], phi)


@_jit
def switching_controller_row(e, edot, rho, r, law, k_p, k_d, k, mu, dt, use_sign, adaptive, tau):
    """One batch row (arrays (n, p)) of PD-SMC (law 0, adaptive False), APD-SMC (law 0, adaptive: gain
    k + ρ̂) or ASMC (law 1: k s + ρ̂ sw(s)); then ρ̂ += dt μ |s| where adaptive. Writes τ."""
    n, p = e.shape
    for i in range(n):
        for a in range(p):
            ea, ed = e[i, a], edot[i, a]
            s = ed + r * ea
            sw = np.sign(s) if use_sign else np.tanh(s)
            if law == 0:
                gain = k + rho[i, a] if adaptive else k
                tau[i, a] = k_p * ea + k_d * ed + gain * sw
            else:
                tau[i, a] = k * s + rho[i, a] * sw
            if adaptive:
                rho[i, a] += dt * mu * abs(s)


@_jit
def switching_controller_kernel(e, edot, rho, r, law, k_p, k_d, k, mu, dt, use_sign, adaptive, tau):
    """switching_controller_row for every batch row (arrays (B, n, p))."""
    for b in range(e.shape[0]):
        switching_controller_row(e[b], edot[b], rho[b], r, law, k_p, k_d, k, mu, dt, use_sign, adaptive, tau[b])
