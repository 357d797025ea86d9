"""IRPD-SMC, the paper's controller (eq. 15 with Remark 4.1's switching function).

τ = Ŵᵀ Φ(X) + k_a λ atan(κ e) + k_b λ atan(κ ė) + k sw(s), sw = tanh by default.
SPEC Decision: eq. (20) drops κ inside atan; eq. (15)'s atan(κ ·) is kept.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .base import GainsController, switch
from .rbf import NetworkController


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


def irpd_smc_terms(e, edot, s, g: IRPDSMCGains) -> np.ndarray:
    """The bounded PD and sliding terms of eq. (15), without the network output."""
    return (g.k_a * g.lam * np.arctan(g.kappa * e) + g.k_b * g.lam * np.arctan(g.kappa * edot)
            + g.k * switch(s, g.switch))


def irpd_smc_bound(g: IRPDSMCGains, network_output) -> np.ndarray:
    """|τ| ≤ |Ŵᵀ Φ| + (k_a + k_b) λ π/2 + k per axis (SPEC §4)."""
    return np.abs(network_output) + (g.k_a + g.k_b) * g.lam * np.pi / 2 + g.k


class IRPDSMC(NetworkController, GainsController):
    name = "irpd_smc"
    Gains = IRPDSMCGains

    def pd_terms(self, e, edot, s):
        return irpd_smc_terms(e, edot, s, self.gains)

    def kernel_law(self):
        g = self.gains
        return 0, g.k_a * g.lam, g.k_b * g.lam, g.kappa
