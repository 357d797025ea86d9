"""ASMC (Zhou & Xia 2015): τ = k s + ρ̂ sw(s), ρ̂̇ = μ |s| per axis, ρ̂(0) = ρ̂_0."""

from __future__ import annotations

from dataclasses import dataclass

from ..jit import jit
from .base import ASMC, SIGN, AdaptiveController, AdaptiveGains, switch


@dataclass(frozen=True)
class ASMCGains(AdaptiveGains):
    k: float = 5.0


@jit
def asmc_axis(gains, rho, i, a, e, edot, s):
    """τ of one robot and axis with the adapted gain ρ̂ (rho (n, 1, p))."""
    return gains.k * s + rho[i, 0, a] * switch(s, gains.switch == SIGN)


class ASMC(AdaptiveController):
    name = "asmc"
    Gains = ASMCGains
    law_code = ASMC  # core.controllers.laws: per_axis_law of asmc_axis and adapt_gain
