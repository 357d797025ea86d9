"""The adaptive switching gain of APD-SMC and ASMC: ρ̂̇ = μ |s| per axis, ρ̂(0) = ρ̂_0."""

from __future__ import annotations

import numpy as np

from .base import sliding_surface


class AdaptiveSwitchingController:
    """Shared loop: τ = law(e, ė, s, ρ̂(k)), then ρ̂(k+1) = ρ̂(k) + dt μ |s| (explicit Euler).

    Subclasses (with ``GainsController``) provide ``law(e, ė, s, rho)``; gains need r, mu, rho0.
    """

    def reset(self, batch: int, n: int, p: int, dt: float) -> None:
        self.dt = float(dt)
        self.rho = np.full((batch, n, p), self.gains.rho0)

    def __call__(self, x):
        g = self.gains
        e, edot = x.e, x.edot
        s = sliding_surface(e, edot, g.r)
        tau = self.law(e, edot, s, self.rho)
        self.rho += (self.dt * g.mu) * np.abs(s)
        return tau
