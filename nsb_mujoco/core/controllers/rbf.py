"""The adaptive RBF network of IRPD-SMC and RPD-SMC (eqs. 8–12), one per robot, and their shared law.

Input X = [e, ė, q_d, q̇_d, q̈_d] ∈ R^{5p} (option ``rbf_input: relative``: q_d − q_t and q̇_d − q̇_t); centre j is the constant vector c_j·1; Φ_j = exp(−‖X − c_j‖²/σ²);
output Ŵᵀ Φ with Ŵ ∈ R^{v×p} (a robot's rows of the controller's memory), Ŵ(0) = 0; update Ŵ̇ = μ Φ sᵀ by
explicit Euler, after the command used Ŵ(k) (options: no update on a clipped axis, σ-modification). The law τ = Ŵᵀ Φ(X) + PD(e, ė) + k sw(s) is ``network_law``;
each controller gives its PD terms (IRPD-SMC's arctan-bounded ones, RPD-SMC's linear ones).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..jit import jit
from .base import (RBF_INPUTS, RELATIVE_INPUT, SIGN, AdaptationOptions, CompiledController, SlidingGains, choice,
                   learns, sliding_surface, switch, tunable)


@dataclass(frozen=True)
class NetworkGains(AdaptationOptions, SlidingGains):
    """The network's options: learning rate μ, width σ, centres c_j (and how it learns: AdaptationOptions)."""

    mu: float = 2.0
    sigma: float = tunable(25.0, positive=True)
    rbf_input: str = choice("absolute", RBF_INPUTS)  # the network's reference input: q_d, q̇_d | relative to the target
    centres: tuple = (-3.0, -2.0, -1.0, 0.0, 1.0, 2.0, 3.0)


@jit
def rbf_features(x, i, centres, sigma, phi, relative=False):
    """Φ (v,) of robot i into phi (eq. 9), ‖X − c_j 1‖² = ‖X‖² − 2 c_j ΣX + 5p c_j² (X never formed);
    ``relative``: X = [e, ė, q_d − q_t, q̇_d − q̇_t, q̈_d] (option rbf_input)."""
    p = x.e.shape[1]
    sq = 0.0
    total = 0.0
    for a in range(p):
        q_d, qdot_d = x.q_d[i, a], x.qdot_d[i, a]
        if relative:
            q_d -= x.target[a]
            qdot_d -= x.target_velocity[a]
        for value in (x.e[i, a], x.edot[i, a], q_d, qdot_d, x.qddot_d[i, a]):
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
def rbf_update(weights, phi, s, a, rate, leakage):
    """Ŵ_ja ← Ŵ_ja + rate (Φ_j s − σ_m Ŵ_ja) for axis a (eq. 12 by explicit Euler, rate = dt μ, σ_m = leakage:
    0 as printed)."""
    for j in range(phi.shape[0]):
        weights[j, a] += rate * (phi[j] * s - leakage * weights[j, a])


@jit(inline="always")  # its callers pass their PD terms' function: inlined, that call is static
def network_law(gains, centres, weights, x, tau, phi, pd):
    """τ = Ŵᵀ Φ(X) + pd(gains, e, ė) + k sw(s) for one batch row, then the weight update; weights (n, v, p), ``pd``
    the controller's PD terms of one axis (irpd_smc_pd, rpd_smc_pd)."""
    n, p = x.e.shape
    use_sign = gains.switch == SIGN
    for i in range(n):
        rbf_features(x, i, centres, gains.sigma, phi, gains.rbf_input == RELATIVE_INPUT)
        for a in range(p):
            ea, ed = x.e[i, a], x.edot[i, a]
            s = sliding_surface(ea, ed, gains.r)
            tau[i, a] = rbf_output(weights[i], phi, a) + pd(gains, ea, ed) + gains.k * switch(s, use_sign)
        for a in range(p):
            if learns(gains, x, tau[i, a]):
                rbf_update(weights[i], phi, sliding_surface(x.e[i, a], x.edot[i, a], gains.r), a, gains.dt * gains.mu,
                           gains.leakage)


class NetworkController(CompiledController):
    """A controller of network_law (NetworkGains and its own; its PD terms chosen in core.controllers.laws)."""

    def memory_slots(self, p: int) -> int:
        return len(self.gains.centres)  # Ŵ (v, p) per robot, Ŵ(0) = 0
