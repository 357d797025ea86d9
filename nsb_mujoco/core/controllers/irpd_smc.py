"""IRPD-SMC, the paper's controller (eq. 15 with Remark 4.1's switching function).

τ = Ŵᵀ Φ(X) + k_a λ atan(κ e) + k_b λ atan(κ ė) + k sw(s), sw = tanh by default.
Decision: eq. (20) drops κ inside atan; eq. (15)'s atan(κ ·) is kept.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..jit import jit
from .base import CompiledController, sliding_surface, switch
from .rbf import rbf_features, rbf_output, rbf_update


@dataclass(frozen=True)
class IRPDSMCGains:
    k_a: float = 5.0  # position-error gain
    k_b: float = 6.0  # velocity-error gain
    lam: float = 5.5  # λ, the approximate proportional gain
    kappa: float = 0.2  # κ, slope of atan at zero
    k: float = 1.0  # robust term
    r: float = 4.0  # sliding constant
    mu: float = 2.0  # RBF learning rate μ
    sigma: float = 25.0  # RBF width σ
    centres: tuple = (-3.0, -2.0, -1.0, 0.0, 1.0, 2.0, 3.0)
    switch: str = "tanh"


@jit
def irpd_smc_law(gains, centres, weights, x, tau, phi):
    """eq. (15) for one batch row, then the weight update; weights (n, v, p) Ŵ per robot."""
    n, p = x.e.shape
    use_sign = gains.switch == 1
    for i in range(n):
        rbf_features(x, i, centres, gains.sigma, phi)
        for a in range(p):
            ea, ed = x.e[i, a], x.edot[i, a]
            s = sliding_surface(ea, ed, gains.r)
            bounded = (gains.k_a * gains.lam * np.arctan(gains.kappa * ea)
                       + gains.k_b * gains.lam * np.arctan(gains.kappa * ed))
            tau[i, a] = rbf_output(weights[i], phi, a) + bounded + gains.k * switch(s, use_sign)
        for a in range(p):
            rbf_update(weights[i], phi, sliding_surface(x.e[i, a], x.edot[i, a], gains.r), a, gains.dt * gains.mu)


def irpd_smc_bound(g: IRPDSMCGains, network_output) -> np.ndarray:
    """|τ| ≤ |Ŵᵀ Φ| + (k_a + k_b) λ π/2 + k per axis: the arctan and switching parts are bounded."""
    return np.abs(network_output) + (g.k_a + g.k_b) * g.lam * np.pi / 2 + g.k


class IRPDSMC(CompiledController):
    name = "irpd_smc"
    Gains = IRPDSMCGains
    law = irpd_smc_law

    def memory_slots(self, p: int) -> int:
        return len(self.gains.centres)  # Ŵ (v, p) per robot, Ŵ(0) = 0
