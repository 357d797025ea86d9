"""RPD-SMC (eq. 14): the RBF network with linear PD terms.

τ = Ŵᵀ Φ(X) + k_p e + k_d ė + k sw(s). Assumption: k_p, k_d from PD-SMC, k from IRPD-SMC (the paper lists none).
"""

from __future__ import annotations

from dataclasses import dataclass

from ..jit import jit
from .base import RPD_SMC
from .rbf import NetworkController, NetworkGains


@dataclass(frozen=True)
class RPDSMCGains(NetworkGains):
    k_p: float = 5.0
    k_d: float = 6.0


@jit
def rpd_smc_pd(gains, e, edot):
    """The linear PD terms of eq. (14): k_p e + k_d ė."""
    return gains.k_p * e + gains.k_d * edot


class RPDSMC(NetworkController):
    name = "rpd_smc"
    Gains = RPDSMCGains
    law_code = RPD_SMC  # core.controllers.laws: network_law with rpd_smc_pd
