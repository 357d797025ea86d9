"""Oracle: the inner-layer laws in plain numpy, one robot at a time, with an explicit RBF input vector.

Each ``*_step(g, x, state, dt, bounds)`` takes the controller's gains (its Gains dataclass), a ControlInput of
(B, n, p) arrays and its state, returns τ (B, n, p) and advances the state (explicit Euler); ``bounds`` the
actuators' range, which anti_windup conditional compares commands with. The adaptation options as
written in the docs: no update where the command is outside bounds (conditional), σ-modification
(leakage), ρ̂ ≤ rho_max; rbf_input relative feeds q_d − q_t, q̇_d − q̇_t.
"""

from __future__ import annotations

import numpy as np


def rbf_input(e, edot, q_d, qdot_d, qddot_d) -> np.ndarray:
    """X = [e, ė, q_d, q̇_d, q̈_d] per robot: (..., 5p)."""
    return np.concatenate([e, edot, q_d, qdot_d, qddot_d], axis=-1)


def rbf_features(X: np.ndarray, centres, sigma: float) -> np.ndarray:
    """Φ_j = exp(−‖X − c_j 1‖²/σ²), (..., v), forming X − c_j."""
    c = np.asarray(centres, dtype=float)
    diff = X[..., None, :] - c[:, None]
    return np.exp(-(diff * diff).sum(axis=-1) / sigma ** 2)


def switch(s, kind):
    return np.tanh(s) if kind == "tanh" else np.sign(s)


def learning(g, tau, bounds):
    """Where the estimate updates: everywhere, or (anti_windup conditional) where lo ≤ τ ≤ hi."""
    if g.anti_windup == "conditional":
        return (bounds[0] <= tau) & (tau <= bounds[1])
    return np.ones(np.shape(tau), dtype=bool)


def network_step(g, x, W, dt, pd, bounds):
    """τ = Ŵᵀ Φ + pd(e, ė) + k sw(s), then Ŵ += dt μ (Φ sᵀ − σ_m Ŵ) on the learning axes; W (B, n, v, p)."""
    e, edot = x.e, x.edot
    s = edot + g.r * e
    tau = np.empty_like(e)
    B, n, p = e.shape
    q_d, qdot_d = x.q_d, x.qdot_d
    if g.rbf_input == "relative":
        q_d, qdot_d = q_d - np.asarray(x.target)[:, None], qdot_d - np.asarray(x.target_velocity)[:, None]
    for b in range(B):
        for i in range(n):
            phi = rbf_features(rbf_input(e[b, i], edot[b, i], q_d[b, i], qdot_d[b, i], x.qddot_d[b, i]),
                               g.centres, g.sigma)
            tau[b, i] = W[b, i].T @ phi + pd(e[b, i], edot[b, i]) + g.k * switch(s[b, i], g.switch)
            step = dt * g.mu * (np.outer(phi, s[b, i]) - g.leakage * W[b, i])
            W[b, i] += np.where(learning(g, tau[b, i], bounds)[None], step, 0.0)
    return tau


def adapt(g, rho, s, tau, dt, bounds):
    """ρ̂ += dt μ (|s| − σ_m (ρ̂ − ρ̂_0)), then ρ̂ ≤ rho_max, on the learning axes."""
    new = np.minimum(rho + dt * g.mu * (np.abs(s) - g.leakage * (rho - g.rho0)), g.rho_max)
    rho[...] = np.where(learning(g, tau, bounds), new, rho)


def irpd_smc_step(g, x, W, dt, bounds=(-np.inf, np.inf)):
    """eq. (15): the bounded PD terms k_a λ atan(κ e) + k_b λ atan(κ ė)."""
    return network_step(g, x, W, dt, lambda e, ed: g.k_a * g.lam * np.arctan(g.kappa * e)
                        + g.k_b * g.lam * np.arctan(g.kappa * ed), bounds)


def rpd_smc_step(g, x, W, dt, bounds=(-np.inf, np.inf)):
    """eq. (14): linear PD terms."""
    return network_step(g, x, W, dt, lambda e, ed: g.k_p * e + g.k_d * ed, bounds)


def pd_smc_step(g, x, state, dt, bounds=(-np.inf, np.inf)):
    s = x.edot + g.r * x.e
    return g.k_p * x.e + g.k_d * x.edot + g.k * switch(s, g.switch)


def apd_smc_step(g, x, rho, dt, bounds=(-np.inf, np.inf)):
    s = x.edot + g.r * x.e
    tau = g.k_p * x.e + g.k_d * x.edot + (g.k + rho) * switch(s, g.switch)
    adapt(g, rho, s, tau, dt, bounds)
    return tau


def asmc_step(g, x, rho, dt, bounds=(-np.inf, np.inf)):
    s = x.edot + g.r * x.e
    tau = g.k * s + rho * switch(s, g.switch)
    adapt(g, rho, s, tau, dt, bounds)
    return tau


def start_state(name, g, B, n, p):
    """The state a law starts from: Ŵ = 0 (B, n, v, p), ρ̂ = ρ̂_0 (B, n, p), or nothing."""
    if name in ("irpd_smc", "rpd_smc"):
        return np.zeros((B, n, len(g.centres), p))
    if name in ("apd_smc", "asmc"):
        return np.full((B, n, p), g.rho0)
    return None


STEPS = {"irpd_smc": irpd_smc_step, "rpd_smc": rpd_smc_step, "pd_smc": pd_smc_step, "apd_smc": apd_smc_step,
         "asmc": asmc_step}
