"""RPD-SMC (eq. 14): the RBF network with linear PD terms.

τ = Ŵᵀ Φ(X) + k_p e + k_d ė + k sw(s). SPEC Assumption: k_p, k_d from PD-SMC, k from IRPD-SMC.
"""

from __future__ import annotations

from dataclasses import dataclass

from .base import GainsController, switch
from .rbf import NetworkController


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


def pd_sliding_terms(e, edot, s, k_p, k_d, k, kind):
    """k_p e + k_d ė + k sw(s), shared by RPD-SMC, PD-SMC and APD-SMC (k may be per axis)."""
    return k_p * e + k_d * edot + k * switch(s, kind)


class RPDSMC(NetworkController, GainsController):
    name = "rpd_smc"
    Gains = RPDSMCGains

    def pd_terms(self, e, edot, s):
        g = self.gains
        return pd_sliding_terms(e, edot, s, g.k_p, g.k_d, g.k, g.switch)

    def kernel_law(self):
        return 1, self.gains.k_p, self.gains.k_d, 0.0
