"""APD-SMC (Gao et al. 2019): τ = k_p e + k_d ė + (k + ρ̂) sw(s), ρ̂̇ = μ |s|."""

from __future__ import annotations

from dataclasses import dataclass

from .adaptive import AdaptiveSwitchingController
from .base import GainsController
from .rpd_smc import pd_sliding_terms


@dataclass(frozen=True)
class APDSMCGains:
    k_p: float = 5.0
    k_d: float = 6.0
    k: float = 1.0
    r: float = 4.0
    mu: float = 2.0
    rho0: float = 0.1  # ρ̂(0)
    switch: str = "tanh"


class APDSMC(AdaptiveSwitchingController, GainsController):
    name = "apd_smc"
    Gains = APDSMCGains

    def law(self, e, edot, s, rho):
        g = self.gains
        return pd_sliding_terms(e, edot, s, g.k_p, g.k_d, g.k + rho, g.switch)

    def kernel_law(self):
        return 0, self.gains.k_p, self.gains.k_d
