"""The adaptive switching gain of APD-SMC and ASMC: ρ̂̇ = μ |s| per axis, ρ̂(0) = ρ̂_0."""

from __future__ import annotations

import numpy as np

from .. import kernels

from .base import KernelSpec, sliding_surface


class AdaptiveSwitchingController:
    """Shared loop: τ = law(e, ė, s, ρ̂(k)), then ρ̂(k+1) = ρ̂(k) + dt μ |s| (explicit Euler).

    Subclasses (with ``GainsController``) provide ``law(e, ė, s, rho)``; gains need r, mu, rho0.
    """

    def reset(self, batch: int, n: int, p: int, dt: float) -> None:
        self.dt = float(dt)
        self.rho = np.full((batch, n, p), self.gains.rho0)

    def reset_rows(self, ids) -> None:
        """Back to ρ̂(0) for the batch rows ids (a per-env reset)."""
        self.rho[ids] = self.gains.rho0

    def __call__(self, x):
        if kernels.AVAILABLE:
            g = self.gains
            law, k_p, k_d = self.kernel_law()
            tau = np.empty(x.q.shape)
            kernels.switching_controller_kernel(
                np.ascontiguousarray(x.e, dtype=float), np.ascontiguousarray(x.edot, dtype=float), self.rho,
                g.r, law, k_p, k_d, g.k, g.mu, self.dt, g.switch == "sign", True, tau)
            return tau
        return self.reference_call(x)

    def kernel_spec(self) -> KernelSpec:
        g = self.gains
        law, k_p, k_d = self.kernel_law()
        B, n, p = self.rho.shape
        return KernelSpec(1, law, k_p, k_d, 0.0, g.k, g.r, g.mu, 1.0, g.switch == "sign", True, self.dt,
                          np.zeros(0), np.zeros((B, n, 0, p)), self.rho)

    def reference_call(self, x):
        """The numpy reference of __call__."""
        g = self.gains
        e, edot = x.e, x.edot
        s = sliding_surface(e, edot, g.r)
        tau = self.law(e, edot, s, self.rho)
        self.rho += (self.dt * g.mu) * np.abs(s)
        return tau
