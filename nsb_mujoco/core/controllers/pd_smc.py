"""PD-SMC (Ouyang et al. 2014): τ = k_p e + k_d ė + k sw(s), no adaptation."""

from __future__ import annotations

from dataclasses import dataclass

from ..jit import jit
from .base import CompiledController, sliding_surface, switch


@dataclass(frozen=True)
class PDSMCGains:
    k_p: float = 5.0
    k_d: float = 6.0
    k: float = 10.0
    r: float = 4.0
    switch: str = "tanh"


@jit
def pd_smc_law(gains, table, memory, x, tau, scratch):
    """The law for one batch row; no state."""
    n, p = x.e.shape
    use_sign = gains.switch == 1
    for i in range(n):
        for a in range(p):
            ea, ed = x.e[i, a], x.edot[i, a]
            s = sliding_surface(ea, ed, gains.r)
            tau[i, a] = gains.k_p * ea + gains.k_d * ed + gains.k * switch(s, use_sign)


class PDSMC(CompiledController):
    name = "pd_smc"
    Gains = PDSMCGains
    law = pd_smc_law
