"""PD-SMC (Ouyang et al. 2014): τ = k_p e + k_d ė + k sw(s), no adaptation."""

from __future__ import annotations

from dataclasses import dataclass

from ..jit import jit
from .base import PD_SMC, SIGN, CompiledController, SlidingGains, switch


@dataclass(frozen=True)
class PDSMCGains(SlidingGains):
    k_p: float = 5.0
    k_d: float = 6.0
    k: float = 10.0


@jit
def pd_smc_axis(gains, memory, i, a, e, edot, s):
    """τ of one robot and axis; no state."""
    return gains.k_p * e + gains.k_d * edot + gains.k * switch(s, gains.switch == SIGN)


class PDSMC(CompiledController):
    name = "pd_smc"
    Gains = PDSMCGains
    law_code = PD_SMC  # core.controllers.laws: per_axis_law of pd_smc_axis
