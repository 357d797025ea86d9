"""The adaptive RBF network of IRPD-SMC and RPD-SMC (eqs. 8–12), one per robot, as row pieces of a law.

Input X = [e, ė, q_d, q̇_d, q̈_d] ∈ R^{5p}; centre j is the constant vector c_j·1; Φ_j = exp(−‖X − c_j‖²/σ²);
output Ŵᵀ Φ with Ŵ ∈ R^{v×p} (a robot's rows of the controller's memory), Ŵ(0) = 0; update Ŵ̇ = μ Φ sᵀ by
explicit Euler, after the command used Ŵ(k).
"""

from __future__ import annotations

import numpy as np

from ..jit import jit


@jit
def rbf_features(x, i, centres, sigma, phi):
    """Φ (v,) of robot i into phi (eq. 9), ‖X − c_j 1‖² = ‖X‖² − 2 c_j ΣX + 5p c_j² (X never formed)."""
    p = x.e.shape[1]
    sq = 0.0
    total = 0.0
    for a in range(p):
        for value in (x.e[i, a], x.edot[i, a], x.q_d[i, a], x.qdot_d[i, a], x.qddot_d[i, a]):
            sq += value * value
            total += value
    width = 5 * p
    s2 = sigma * sigma
    for j in range(centres.shape[0]):
        c = centres[j]
        phi[j] = np.exp(-max(sq - 2.0 * total * c + width * c * c, 0.0) / s2)


@jit
def rbf_output(weights, phi, a):
    """δ̂_a = Σ_j Ŵ_ja Φ_j (eq. 11) for axis a; weights (v, p)."""
    net = 0.0
    for j in range(phi.shape[0]):
        net += weights[j, a] * phi[j]
    return net


@jit
def rbf_update(weights, phi, s, a, rate):
    """Ŵ_ja ← Ŵ_ja + rate Φ_j s for axis a (eq. 12 by explicit Euler, rate = dt μ)."""
    for j in range(phi.shape[0]):
        weights[j, a] += rate * phi[j] * s
