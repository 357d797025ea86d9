"""APD-SMC (Gao et al. 2019): τ = k_p e + k_d ė + (k + ρ̂) sw(s), ρ̂̇ = μ |s| per axis, ρ̂(0) = ρ̂_0."""

from __future__ import annotations

from dataclasses import dataclass

from ..jit import jit
from .base import APD_SMC, SIGN, AdaptiveController, AdaptiveGains, switch


@dataclass(frozen=True)
class APDSMCGains(AdaptiveGains):
    k_p: float = 5.0
    k_d: float = 6.0


@jit
def apd_smc_axis(gains, rho, i, a, e, edot, s):
    """τ of one robot and axis with the adapted gain ρ̂ (rho (n, 1, p))."""
    return gains.k_p * e + gains.k_d * edot + (gains.k + rho[i, 0, a]) * switch(s, gains.switch == SIGN)


class APDSMC(AdaptiveController):
    name = "apd_smc"
    Gains = APDSMCGains
    law_code = APD_SMC  # core.controllers.laws: per_axis_law of apd_smc_axis and adapt_gain
