"""The adaptive RBF network of IRPD-SMC and RPD-SMC (eqs. 8–12), one per robot.

Input X = [e, ė, q_d, q̇_d, q̈_d] ∈ R^{5p}; centre j is the constant vector c_j·1;
Φ_j = exp(−‖X − c_j‖²/σ²); output Ŵᵀ Φ with Ŵ ∈ R^{v×p}, Ŵ(0) = 0; update
Ŵ̇ = μ Φ sᵀ by explicit Euler.
"""

from __future__ import annotations

import numpy as np

from .. import kernels
from .base import KernelSpec


def rbf_input(e, edot, q_d, qdot_d, qddot_d) -> np.ndarray:
    """X = [e, ė, q_d, q̇_d, q̈_d]: (B, n, 5p)."""
    return np.concatenate([e, edot, q_d, qdot_d, qddot_d], axis=-1)


def rbf_features(X: np.ndarray, centres: np.ndarray, sigma: float) -> np.ndarray:
    """Φ (B, n, v), Φ_j = exp(−‖X − c_j 1‖²/σ²) (eq. 9), without forming X − c_j."""
    m = X.shape[-1]
    sq = np.einsum("bnk,bnk->bn", X, X)[..., None]
    total = X.sum(axis=-1)[..., None]
    dist2 = sq - 2.0 * total * centres + m * centres * centres
    return np.exp(-np.maximum(dist2, 0.0) / (sigma * sigma))


def rbf_output(W: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """δ̂ = Ŵᵀ Φ (eq. 11): W (B, n, v, p), Φ (B, n, v) → (B, n, p)."""
    return np.einsum("bnvp,bnv->bnp", W, phi)


def rbf_update(W: np.ndarray, phi: np.ndarray, s: np.ndarray, mu: float, dt: float) -> None:
    """Ŵ ← Ŵ + dt μ Φ sᵀ (eq. 12, explicit Euler), in place."""
    W += (dt * mu) * phi[..., :, None] * s[..., None, :]


class RBFNetwork:
    """Batched network state: weights (B, n, v, p)."""

    def __init__(self, centres, sigma: float, mu: float):
        self.centres = np.asarray(centres, dtype=float)
        self.sigma = float(sigma)
        self.mu = float(mu)
        self.W = None

    def reset(self, batch: int, n: int, p: int) -> None:
        self.W = np.zeros((batch, n, len(self.centres), p))

    def features(self, x) -> np.ndarray:
        return rbf_features(rbf_input(x.e, x.edot, x.q_d, x.qdot_d, x.qddot_d), self.centres, self.sigma)

    def output(self, phi: np.ndarray) -> np.ndarray:
        return rbf_output(self.W, phi)

    def update(self, phi: np.ndarray, s: np.ndarray, dt: float) -> None:
        rbf_update(self.W, phi, s, self.mu, dt)


class NetworkController:
    """Shared loop of the RBF controllers: τ = Ŵᵀ Φ(X) + robust PD terms, then the weight update.

    Subclasses (with ``GainsController``) provide ``pd_terms(e, ė, s)``.
    """

    def reset(self, batch: int, n: int, p: int, dt: float) -> None:
        g = self.gains
        self.dt = float(dt)
        self.network = RBFNetwork(g.centres, g.sigma, g.mu)
        self.network.reset(batch, n, p)

    def reset_rows(self, ids) -> None:
        """Back to Ŵ(0) = 0 for the batch rows ids (a per-env reset)."""
        self.network.W[ids] = 0.0

    def __call__(self, x) -> np.ndarray:
        if kernels.AVAILABLE:
            g = self.gains
            tau = np.empty(x.q.shape)
            law, g0, g1, g2 = self.kernel_law()
            kernels.rbf_controller_kernel(
                *(np.ascontiguousarray(a, dtype=float) for a in (x.e, x.edot, x.q_d, x.qdot_d, x.qddot_d)),
                self.network.W, self.network.centres, g.sigma, g.mu, self.dt, g.r, law, g0, g1, g2, 0.0,
                g.k, g.switch == "sign", tau)
            return tau
        return self.reference_call(x)

    def kernel_spec(self) -> KernelSpec:
        g, W = self.gains, self.network.W
        law, g0, g1, g2 = self.kernel_law()
        return KernelSpec(0, law, g0, g1, g2, g.k, g.r, g.mu, g.sigma, g.switch == "sign", True, self.dt,
                          self.network.centres, W, np.zeros(W.shape[:2] + W.shape[3:]))

    def reference_call(self, x) -> np.ndarray:
        """The numpy reference of __call__."""
        e, edot = x.e, x.edot
        s = edot + self.gains.r * e  # eq. (6)
        phi = self.network.features(x)
        tau = self.network.output(phi) + self.pd_terms(e, edot, s)
        self.network.update(phi, s, self.dt)  # eq. (12), after τ used Ŵ(k)
        return tau
