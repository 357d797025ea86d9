"""RPD-SMC (eq. 14): the RBF network with linear PD terms.

τ = Ŵᵀ Φ(X) + k_p e + k_d ė + k sw(s). Assumption: k_p, k_d from PD-SMC, k from IRPD-SMC (the paper lists none).
"""

from __future__ import annotations

from dataclasses import dataclass

from ..jit import jit
from .base import CompiledController, sliding_surface, switch
from .rbf import rbf_features, rbf_output, rbf_update


@dataclass(frozen=True)
class RPDSMCGains:
    k_p: float = 5.0
    k_d: float = 6.0
    k: float = 1.0
    r: float = 4.0
    mu: float = 2.0
    sigma: float = 25.0
    centres: tuple = (-3.0, -2.0, -1.0, 0.0, 1.0, 2.0, 3.0)
    switch: str = "tanh"


@jit
def rpd_smc_law(gains, centres, weights, x, tau, phi):
    """eq. (14) for one batch row, then the weight update; weights (n, v, p) Ŵ per robot."""
    n, p = x.e.shape
    use_sign = gains.switch == 1
    for i in range(n):
        rbf_features(x, i, centres, gains.sigma, phi)
        for a in range(p):
            ea, ed = x.e[i, a], x.edot[i, a]
            s = sliding_surface(ea, ed, gains.r)
            tau[i, a] = (rbf_output(weights[i], phi, a) + (gains.k_p * ea + gains.k_d * ed)
                         + gains.k * switch(s, use_sign))
        for a in range(p):
            rbf_update(weights[i], phi, sliding_surface(x.e[i, a], x.edot[i, a], gains.r), a, gains.dt * gains.mu)


class RPDSMC(CompiledController):
    name = "rpd_smc"
    Gains = RPDSMCGains
    law = rpd_smc_law

    def memory_slots(self, p: int) -> int:
        return len(self.gains.centres)
