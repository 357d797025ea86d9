"""IRPD-SMC, the paper's controller (eq. 15 with Remark 4.1's switching function).

τ = Ŵᵀ Φ(X) + k_a λ atan(κ e) + k_b λ atan(κ ė) + k sw(s), sw = tanh by default.
Decision: eq. (20) drops κ inside atan; eq. (15)'s atan(κ ·) is kept.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..jit import jit
from .base import IRPD_SMC, tunable
from .rbf import NetworkController, NetworkGains


@dataclass(frozen=True)
class IRPDSMCGains(NetworkGains):
    k_a: float = 5.0  # position-error gain
    k_b: float = 6.0  # velocity-error gain
    lam: float = tunable(5.5, positive=True)  # λ, the approximate proportional gain
    kappa: float = tunable(0.2, positive=True)  # κ, slope of atan at zero


@jit
def irpd_smc_pd(gains, e, edot):
    """The arctan-bounded PD terms of eq. (15): k_a λ atan(κ e) + k_b λ atan(κ ė)."""
    return gains.k_a * gains.lam * np.arctan(gains.kappa * e) + gains.k_b * gains.lam * np.arctan(gains.kappa * edot)


def irpd_smc_bound(g: IRPDSMCGains, network_output) -> np.ndarray:
    """|τ| ≤ |Ŵᵀ Φ| + (k_a + k_b) λ π/2 + k per axis: the arctan and switching parts are bounded."""
    return np.abs(network_output) + (g.k_a + g.k_b) * g.lam * np.pi / 2 + g.k


class IRPDSMC(NetworkController):
    name = "irpd_smc"
    Gains = IRPDSMCGains
    law_code = IRPD_SMC  # core.controllers.laws: network_law with irpd_smc_pd
