"""Small dense linear algebra for the row functions: in place, no allocation.

``solve_in_place`` is Gaussian elimination with partial pivoting; ``symmetric_pinv_solve`` the
Moore–Penrose solve of a symmetric matrix by cyclic Jacobi rotations, for the rank-deficient
cases (a robot inside several obstacles' safety distances at once, a singular ring Gram matrix).
"""

from __future__ import annotations

import numpy as np

from .jit import jit


@jit
def solve_in_place(G, y):
    """y ← G⁻¹ y by Gaussian elimination with partial pivoting (G destroyed). False if G is singular."""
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


@jit
def symmetric_pinv_solve(A, y, V, z, rcond):
    """y ← A⁺ y for a symmetric A (k × k), A = V diag(w) Vᵀ by cyclic Jacobi rotations; eigenvalues with
    |w| ≤ rcond·max|w| count as zero. A is destroyed; V (k × k) and z (k,) are workspace."""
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
