"""ASMC (Zhou & Xia 2015): τ = k s + ρ̂ sw(s), ρ̂̇ = μ |s| per axis, ρ̂(0) = ρ̂_0."""

from __future__ import annotations

from dataclasses import dataclass

from ..jit import jit
from .base import CompiledController, sliding_surface, switch


@dataclass(frozen=True)
class ASMCGains:
    k: float = 5.0
    r: float = 4.0
    mu: float = 2.0
    rho0: float = 0.1  # ρ̂(0)
    switch: str = "tanh"


@jit
def asmc_law(gains, table, rho, x, tau, scratch):
    """The law for one batch row with ρ̂(k) (rho (n, 1, p)), then ρ̂(k+1) = ρ̂(k) + dt μ |s|."""
    n, p = x.e.shape
    use_sign = gains.switch == 1
    for i in range(n):
        for a in range(p):
            s = sliding_surface(x.e[i, a], x.edot[i, a], gains.r)
            tau[i, a] = gains.k * s + rho[i, 0, a] * switch(s, use_sign)
            rho[i, 0, a] += gains.dt * gains.mu * abs(s)


class ASMC(CompiledController):
    name = "asmc"
    Gains = ASMCGains
    law = asmc_law

    def memory_slots(self, p: int) -> int:
        return 1

    @property
    def memory_start(self) -> float:
        return self.gains.rho0
