"""Oracle: the three NSB tasks in plain numpy on batched positions (B, n, p), written for clarity.

Each task gives its error f̃ = f_d − f and a Jacobian object that applies J, J⁺ and N = I − J⁺J, and
builds the dense matrix (B, rows, n·p) with ``dense()``. The package's row functions
(nsb_mujoco.core.outer) are tested against these; these are tested against finite differences.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

_EPS = 1e-12


def _safe(x: np.ndarray) -> np.ndarray:
    return np.maximum(x, _EPS)


# ---------------------------------------------------------------- task 1: obstacle avoidance

def obstacle_offsets(q: np.ndarray, q_obs: np.ndarray) -> np.ndarray:
    """q_i − q_o for every robot and obstacle: (B, n, m, p); q_obs is (m, p) or (B, m, p)."""
    q_obs = np.asarray(q_obs)
    if q_obs.ndim == 2:
        q_obs = q_obs[None]
    return q[:, :, None, :] - q_obs[:, None, :, :]


def obstacle_error(dist: np.ndarray, d: float) -> np.ndarray:
    """f̃_{i,1} = max{d − ‖q_i − q_o‖, 0} (the paper's eq. 3 writes d − max{‖q − q_o‖, d}, never positive)."""
    return np.maximum(d - dist, 0.0)


class ObstacleJacobian:
    """J_1: row r̂_{i,o}ᵀ in robot i's block for each active (robot, obstacle) pair.

    Inactive rows are zero, which leaves ``J⁺`` and ``N`` as they would be with the
    row removed. With one obstacle a robot's pseudoinverse is its unit row itself;
    with several, a small per-robot pseudoinverse (m × p).
    """

    def __init__(self, rhat: np.ndarray, active: np.ndarray):
        self.rows = rhat * active[..., None]  # (B, n, m, p)
        self.any_active = bool(active.any())
        m = rhat.shape[2]
        if m > 1 and self.any_active:
            self.pinv_rows = np.linalg.pinv(self.rows)  # (B, n, p, m)
        else:
            self.pinv_rows = np.swapaxes(self.rows, -1, -2)

    def apply(self, x: np.ndarray) -> np.ndarray:
        """J x: (B, n, m)."""
        return np.einsum("bnmp,bnp->bnm", self.rows, x)

    def pinv_apply(self, y: np.ndarray) -> np.ndarray:
        """J⁺ y: (B, n, p) from (B, n, m)."""
        return np.einsum("bnpm,bnm->bnp", self.pinv_rows, y)

    def null_project(self, x: np.ndarray) -> np.ndarray:
        """N_1 x = x − J⁺(J x); the identity while no pair is active."""
        if not self.any_active:
            return x
        return x - self.pinv_apply(self.apply(x))

    def dense(self) -> np.ndarray:
        B, n, m, p = self.rows.shape
        J = np.zeros((B, n, m, n, p))
        idx = np.arange(n)
        J[:, idx, :, idx, :] = np.moveaxis(self.rows, 1, 0)
        return J.reshape(B, n * m, n * p)


def obstacle_task(q: np.ndarray, q_obs: np.ndarray, d: float):
    """Task 1: error (B, n, m), unit vectors r̂ (B, n, m, p), distances (B, n, m), Jacobian."""
    rel = obstacle_offsets(q, q_obs)
    dist = np.linalg.norm(rel, axis=-1)
    rhat = rel / _safe(dist)[..., None]
    err = obstacle_error(dist, d)
    return err, rhat, dist, ObstacleJacobian(rhat, err > 0)


# ---------------------------------------------------------------- task 2: ring spacing

def ring_predecessors(order: np.ndarray) -> np.ndarray:
    """k_{j−1} for each ring position j (k_0 ≡ k_n)."""
    order = np.asarray(order)
    return order[np.arange(len(order)) - 1]


def ring_edges(q: np.ndarray, order: np.ndarray) -> np.ndarray:
    """δ_j = q_{k_j} − q_{k_{j−1}} for j = 1..n (k_0 ≡ k_n): (B, n, p)."""
    return q[:, order] - q[:, ring_predecessors(order)]


def ring_error(delta: np.ndarray, l: float) -> np.ndarray:
    """f̃_{2,j} = l²/2 − ‖δ_j‖²/2 (eq. 4): (B, n)."""
    return 0.5 * l * l - 0.5 * np.einsum("bnp,bnp->bn", delta, delta)


@lru_cache(maxsize=None)
def _cyclic_tridiagonal_index(n: int):
    """Flat indices of the diagonal, (j, j+1) and (j+1, j) entries of an n × n cyclic matrix (n ≥ 3)."""
    j = np.arange(n)
    nxt = (j + 1) % n
    return j * n + j, j * n + nxt, nxt * n + j, nxt


class RingJacobian:
    """True gradient of f_2: row j has δ_jᵀ in block k_j and −δ_jᵀ in block k_{j−1}.

    ``J⁺ = Jᵀ (J Jᵀ)⁻¹`` with the cyclic tridiagonal Gram matrix ``J Jᵀ`` (n × n),
    solved per batch row; a row whose Gram matrix is singular (robots collinear
    with a closed ring, or coincident) falls back to the Moore–Penrose pseudoinverse.
    """

    def __init__(self, delta: np.ndarray, order: np.ndarray):
        self.delta = delta
        self.order = np.asarray(order)
        self.prev = ring_predecessors(self.order)
        B, n, _ = delta.shape
        diag, upper, lower, nxt = _cyclic_tridiagonal_index(n)
        off = -np.einsum("bnp,bnp->bn", delta, delta[:, nxt])  # G_{j, j+1} = −δ_j·δ_{j+1}
        gram = np.zeros((B, n * n))
        gram[:, diag] = 2.0 * np.einsum("bnp,bnp->bn", delta, delta)  # G_jj = 2‖δ_j‖²
        gram[:, upper] = off
        gram[:, lower] = off
        self.gram = gram.reshape(B, n, n)

    def apply(self, x: np.ndarray) -> np.ndarray:
        """J x: (B, n)."""
        return np.einsum("bnp,bnp->bn", self.delta, x[:, self.order] - x[:, self.prev])

    def transpose_apply(self, y: np.ndarray) -> np.ndarray:
        """Jᵀ y: (B, n, p) from (B, n)."""
        w = self.delta * y[..., None]
        out = np.zeros_like(w)
        out[:, self.order] = w
        out[:, self.prev] -= w
        return out

    def _gram_solve(self, y: np.ndarray) -> np.ndarray:
        """(J Jᵀ)⁺ y; a plain solve unless the result looks ill-conditioned (checked per row then)."""
        try:
            z = np.linalg.solve(self.gram, y[..., None])[..., 0]
        except np.linalg.LinAlgError:
            z = None
        # fast path: one scalar test for the whole batch (NaN fails it too)
        if z is not None and np.abs(z).max() * np.abs(self.gram).max() <= 1e8 * (np.abs(y).max() + 1e-300):
            return z
        if z is None:
            z = np.full_like(y, np.nan)
        scale = np.abs(self.gram).max(axis=(-1, -2))
        resid = np.abs(np.einsum("bij,bj->bi", self.gram, z) - y).max(axis=-1)
        bad = ~np.all(np.isfinite(z), axis=-1) | (resid > 1e-8 * (1.0 + scale * np.abs(z).max(axis=-1)))
        bad |= np.abs(z).max(axis=-1) * scale > 1e8 * (np.abs(y).max(axis=-1) + 1e-300)
        if bad.any():
            z[bad] = np.einsum("bij,bj->bi", np.linalg.pinv(self.gram[bad], rcond=1e-10, hermitian=True), y[bad])
        return z

    def pinv_apply(self, y: np.ndarray) -> np.ndarray:
        """J⁺ y = Jᵀ (J Jᵀ)⁺ y: (B, n, p)."""
        return self.transpose_apply(self._gram_solve(y))

    def null_project(self, x: np.ndarray) -> np.ndarray:
        return x - self.pinv_apply(self.apply(x))

    def dense(self) -> np.ndarray:
        B, n, p = self.delta.shape
        J = np.zeros((B, n, n, p))
        j = np.arange(n)
        J[:, j, self.order] = self.delta
        J[:, j, self.prev] -= self.delta
        return J.reshape(B, n, n * p)


class PaperRingJacobian:
    """The paper's printed block-diagonal J_2 (option ``ring_jacobian: paper``).

    Row j has δ_jᵀ in block k_j only, and the printed pseudoinverse has δ_j/‖δ_j‖²
    there; this is not the gradient of f_2 (ḟ_2 ≠ J_2 q̇).
    """

    def __init__(self, delta: np.ndarray, order: np.ndarray):
        self.delta = delta
        self.order = np.asarray(order)
        self.inv_sq = 1.0 / _safe(np.einsum("bnp,bnp->bn", delta, delta))

    def apply(self, x: np.ndarray) -> np.ndarray:
        return np.einsum("bnp,bnp->bn", self.delta, x[:, self.order])

    def pinv_apply(self, y: np.ndarray) -> np.ndarray:
        out = np.empty_like(self.delta)
        out[:, self.order] = self.delta * (y * self.inv_sq)[..., None]
        return out

    def null_project(self, x: np.ndarray) -> np.ndarray:
        return x - self.pinv_apply(self.apply(x))

    def dense(self) -> np.ndarray:
        B, n, p = self.delta.shape
        J = np.zeros((B, n, n, p))
        J[:, np.arange(n), self.order] = self.delta
        return J.reshape(B, n, n * p)


def ring_task(q: np.ndarray, order: np.ndarray, l: float, jacobian: str = "gradient"):
    """Task 2: error (B, n), edges δ (B, n, p), Jacobian (true gradient or the paper's form)."""
    delta = ring_edges(q, order)
    cls = RingJacobian if jacobian == "gradient" else PaperRingJacobian
    return ring_error(delta, l), delta, cls(delta, order)


# ---------------------------------------------------------------- task 3: distance to the target

def radius_error(offset: np.ndarray, R: float) -> np.ndarray:
    """f̃_{3,i} = R²/2 − ‖q_i − q_t‖²/2 (eq. 5): (B, n)."""
    return 0.5 * R * R - 0.5 * np.einsum("bnp,bnp->bn", offset, offset)


class RadiusJacobian:
    """J_3 = blockdiag((q_i − q_t)ᵀ), J_3⁺ = blockdiag((q_i − q_t)/‖q_i − q_t‖²)."""

    def __init__(self, offset: np.ndarray):
        self.offset = offset
        self.inv_sq = 1.0 / _safe(np.einsum("bnp,bnp->bn", offset, offset))

    def apply(self, x: np.ndarray) -> np.ndarray:
        return np.einsum("bnp,bnp->bn", self.offset, x)

    def pinv_apply(self, y: np.ndarray) -> np.ndarray:
        return self.offset * (y * self.inv_sq)[..., None]

    def null_project(self, x: np.ndarray) -> np.ndarray:
        return x - self.pinv_apply(self.apply(x))

    def dense(self) -> np.ndarray:
        B, n, p = self.offset.shape
        J = np.zeros((B, n, n, p))
        J[:, np.arange(n), np.arange(n)] = self.offset
        return J.reshape(B, n, n * p)


def radius_task(q: np.ndarray, q_target: np.ndarray, R: float):
    """Task 3: error (B, n), offsets q_i − q_t (B, n, p), Jacobian. q_target is (p,) or (B, p)."""
    q_target = np.asarray(q_target)
    offset = q - (q_target[None, None] if q_target.ndim == 1 else q_target[:, None])
    return radius_error(offset, R), offset, RadiusJacobian(offset)
