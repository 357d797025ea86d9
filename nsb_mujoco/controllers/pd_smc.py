"""PD-SMC (Ouyang et al. 2014): τ = k_p e + k_d ė + k sw(s), no adaptation."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import kernels
from .base import GainsController, KernelSpec, sliding_surface
from .rpd_smc import pd_sliding_terms


@dataclass(frozen=True)
class PDSMCGains:
    k_p: float = 5.0
    k_d: float = 6.0
    k: float = 10.0
    r: float = 4.0
    switch: str = "tanh"


class PDSMC(GainsController):
    name = "pd_smc"
    Gains = PDSMCGains

    def reset(self, batch: int, n: int, p: int, dt: float) -> None:
        self.dt = float(dt)
        self._no_rho = np.zeros((batch, n, p))

    def reset_rows(self, ids) -> None:
        """PD-SMC has no state."""

    def __call__(self, x):
        if kernels.AVAILABLE:
            g = self.gains
            tau = np.empty(x.q.shape)
            kernels.switching_controller_kernel(
                np.ascontiguousarray(x.e, dtype=float), np.ascontiguousarray(x.edot, dtype=float), self._no_rho,
                g.r, 0, g.k_p, g.k_d, g.k, 0.0, self.dt, g.switch == "sign", False, tau)
            return tau
        return self.reference_call(x)

    def kernel_spec(self) -> KernelSpec:
        g = self.gains
        B, n, p = self._no_rho.shape
        return KernelSpec(1, 0, g.k_p, g.k_d, 0.0, g.k, g.r, 0.0, 1.0, g.switch == "sign", False, self.dt,
                          np.zeros(0), np.zeros((B, n, 0, p)), self._no_rho)

    def reference_call(self, x):
        """The numpy reference of __call__."""
        g = self.gains
        e, edot = x.e, x.edot
        return pd_sliding_terms(e, edot, sliding_surface(e, edot, g.r), g.k_p, g.k_d, g.k, g.switch)
