"""ASMC (Zhou & Xia 2015): τ = k s + ρ̂ sw(s), ρ̂̇ = μ |s|."""

from __future__ import annotations

from dataclasses import dataclass

from .adaptive import AdaptiveSwitchingController
from .base import GainsController, switch


@dataclass(frozen=True)
class ASMCGains:
    k: float = 5.0
    r: float = 4.0
    mu: float = 2.0
    rho0: float = 0.1  # ρ̂(0)
    switch: str = "tanh"


class ASMC(AdaptiveSwitchingController, GainsController):
    name = "asmc"
    Gains = ASMCGains

    def law(self, e, edot, s, rho):
        g = self.gains
        return g.k * s + rho * switch(s, g.switch)

    def kernel_law(self):
        return 1, 0.0, 0.0
