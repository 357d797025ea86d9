"""The three NSB tasks (the oracle's numpy forms): Jacobians against finite differences of the task
functions, pseudoinverse identities, null-space projectors and the sign of each
task's own velocity. Everything on batched arrays (B, n, p), p = 2 and 3."""

import numpy as np
import pytest

from oracle.tasks import (
    ObstacleJacobian,
    PaperRingJacobian,
    RingJacobian,
    obstacle_task,
    radius_task,
    ring_task,
)

B = 3
D_SAFE = 2.0
RING_ORDER = np.array([2, 0, 4, 1, 3])  # non-identity permutation of 5 robots
FD_EPS = 1e-6

dims = pytest.mark.parametrize("p", [2, 3])


# ---------------------------------------------------------------- helpers

def unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def generic_positions(p, n=5, seed=0, scale=4.0):
    rng = np.random.default_rng(seed + 17 * p)
    return rng.normal(size=(B, n, p)) * scale


def obstacle_scene(p, seed=0):
    """4 robots, 2 obstacles per batch row ((B, 2, p)), with a known active pattern:

    robot 0: inside obstacle 0 only; robot 1: far from both; robot 2: inside both;
    robot 3: inside obstacle 1 only. Every distance is ≥ 0.2 away from d.
    """
    rng = np.random.default_rng(100 + seed + p)
    q_obs = np.zeros((B, 2, p))
    q = np.zeros((B, 4, p))
    for b in range(B):
        o0 = rng.normal(size=p) * 3.0
        w = unit(rng.normal(size=p))
        o1 = o0 + 1.5 * w
        v = rng.normal(size=p)
        v = unit(v - (v @ w) * w)  # ⟂ w
        q_obs[b] = [o0, o1]
        q[b, 0] = o0 + 1.0 * unit(-w + 0.3 * v)  # dist to o1 ≈ 2.4
        q[b, 1] = o0 + 10.0 * unit(rng.normal(size=p))
        q[b, 2] = 0.5 * (o0 + o1) + 0.8 * v + 0.1 * w  # ≈ 1.1 from both
        q[b, 3] = o1 + 1.5 * unit(w + 0.2 * v)  # dist to o0 ≈ 3
    return q, q_obs


EXPECTED_ACTIVE = np.array([[True, False], [False, False], [True, True], [False, True]])


def fd_jacobian(fun, q, eps=FD_EPS):
    """Central differences of fun: (B, n, p) -> (B, ...) as (B, rows, n·p)."""
    Bq, n, p = q.shape
    cols = []
    for k in range(n * p):
        dq = np.zeros(n * p)
        dq[k] = eps
        dq = dq.reshape(1, n, p)
        cols.append((fun(q + dq) - fun(q - dq)).reshape(Bq, -1) / (2 * eps))
    return np.stack(cols, axis=-1)


def dense_pinv_from_apply(J, row_shape):
    """J⁺ as (B, n·p, rows), built by applying pinv_apply to unit vectors of the row space."""
    rows = int(np.prod(row_shape))
    cols = []
    for r in range(rows):
        y = np.zeros((B, rows))
        y[:, r] = 1.0
        cols.append(J.pinv_apply(y.reshape((B,) + tuple(row_shape))).reshape(B, -1))
    return np.stack(cols, axis=-1)


def dense_null_from_project(J, n, p):
    cols = []
    for k in range(n * p):
        x = np.zeros((B, n * p))
        x[:, k] = 1.0
        cols.append(J.null_project(x.reshape(B, n, p)).reshape(B, -1))
    return np.stack(cols, axis=-1)


def my_ring_f(q, order):
    """f_j = ‖q_{k_j} − q_{k_{j−1}}‖²/2 with k_0 ≡ k_n, written independently."""
    n = len(order)
    out = np.zeros(q.shape[:1] + (n,))
    for j in range(n):
        diff = q[:, order[j]] - q[:, order[(j - 1) % n]]
        out[:, j] = 0.5 * np.sum(diff * diff, axis=-1)
    return out


def all_jacobians(p):
    """(name, jacobian object, row shape, n) for every task form."""
    q = generic_positions(p)
    qt = np.array([0.3, -0.7, 0.2][:p])
    _, _, J3 = radius_task(q, qt, 5.0)
    _, _, J2 = ring_task(q, RING_ORDER, 3.0, "gradient")
    _, _, J2p = ring_task(q, RING_ORDER, 3.0, "paper")
    qo, obs = obstacle_scene(p)
    _, _, _, J1 = obstacle_task(qo, obs, D_SAFE)
    _, _, _, J1_single = obstacle_task(qo, obs[:, :1], D_SAFE)
    return [
        ("radius", J3, (5,), 5),
        ("ring_true", J2, (5,), 5),
        ("ring_paper", J2p, (5,), 5),
        ("obstacle_2", J1, (4, 2), 4),
        ("obstacle_1", J1_single, (4, 1), 4),
    ]


TASK_NAMES = ["radius", "ring_true", "ring_paper", "obstacle_2", "obstacle_1"]


def get_task(p, name):
    for nm, J, shape, n in all_jacobians(p):
        if nm == name:
            return J, shape, n
    raise KeyError(name)


# ---------------------------------------------------------------- 1. Jacobians vs finite differences

@dims
def test_obstacle_scene_active_pattern_and_error(p):
    q, obs = obstacle_scene(p)
    err, rhat, dist, J = obstacle_task(q, obs, D_SAFE)
    true_dist = np.linalg.norm(q[:, :, None, :] - obs[:, None, :, :], axis=-1)
    np.testing.assert_allclose(dist, true_dist, rtol=1e-12)
    assert np.all(np.abs(true_dist - D_SAFE) > 0.2)
    np.testing.assert_array_equal(err > 0, np.broadcast_to(EXPECTED_ACTIVE, err.shape))
    np.testing.assert_allclose(err, np.maximum(D_SAFE - true_dist, 0.0), atol=1e-14)
    np.testing.assert_allclose(np.linalg.norm(rhat, axis=-1), 1.0, rtol=1e-12)
    assert J.any_active


@dims
def test_obstacle_jacobian_matches_finite_differences(p):
    q, obs = obstacle_scene(p)
    err, _, _, J = obstacle_task(q, obs, D_SAFE)
    Jd = J.dense()
    assert Jd.shape == (B, 4 * 2, 4 * p)
    active = (err > 0).reshape(B, -1)

    # f = ‖q_i − q_o‖ on active pairs: J = ∂f/∂q
    fd_f = fd_jacobian(lambda x: np.linalg.norm(x[:, :, None] - obs[:, None], axis=-1), q)
    np.testing.assert_allclose(Jd[active], fd_f[active], atol=1e-7)
    # inactive pairs: zero rows
    assert np.all(Jd[~active] == 0.0)
    # f̃ = max{d − ‖q − q_o‖, 0}: ∂f̃/∂q = −J on every row (inactive rows are constant 0)
    fd_err = fd_jacobian(lambda x: obstacle_task(x, obs, D_SAFE)[0], q)
    np.testing.assert_allclose(fd_err, -Jd, atol=1e-7)


@dims
def test_obstacle_single_obstacle_static_positions(p):
    """q_obs given as (m, p), shared by the batch."""
    q, obs = obstacle_scene(p)
    obs0 = obs[0, :1]  # (1, p)
    err, _, _, J = obstacle_task(q, obs0, D_SAFE)
    fd_err = fd_jacobian(lambda x: obstacle_task(x, obs0, D_SAFE)[0], q)
    np.testing.assert_allclose(fd_err, -J.dense(), atol=1e-7)


@dims
def test_ring_jacobian_matches_finite_differences(p):
    q = generic_positions(p)
    l = 3.0
    err, delta, J = ring_task(q, RING_ORDER, l, "gradient")
    assert isinstance(J, RingJacobian)
    np.testing.assert_allclose(err, 0.5 * l * l - my_ring_f(q, RING_ORDER), rtol=1e-12, atol=1e-12)
    # δ_j = q_{k_j} − q_{k_{j−1}}
    for j in range(5):
        np.testing.assert_array_equal(delta[:, j], q[:, RING_ORDER[j]] - q[:, RING_ORDER[j - 1]])
    Jd = J.dense()
    assert Jd.shape == (B, 5, 5 * p)
    np.testing.assert_allclose(Jd, fd_jacobian(lambda x: my_ring_f(x, RING_ORDER), q), atol=1e-6)
    np.testing.assert_allclose(
        fd_jacobian(lambda x: ring_task(x, RING_ORDER, l, "gradient")[0], q), -Jd, atol=1e-6)
    # the true Jacobian's rows sum to zero over robots (translation invariance)
    np.testing.assert_allclose(Jd.reshape(B, 5, 5, p).sum(axis=2), 0.0, atol=1e-12)


@dims
def test_paper_ring_jacobian_is_block_diagonal_form(p):
    q = generic_positions(p)
    _, delta, J = ring_task(q, RING_ORDER, 3.0, "paper")
    assert isinstance(J, PaperRingJacobian)
    Jd = J.dense().reshape(B, 5, 5, p)
    for j in range(5):
        for i in range(5):
            expect = delta[:, j] if i == RING_ORDER[j] else np.zeros((B, p))
            np.testing.assert_array_equal(Jd[:, j, i], expect)


@dims
def test_radius_jacobian_matches_finite_differences(p):
    q = generic_positions(p)
    qt = np.array([0.3, -0.7, 0.2][:p])
    R = 5.0
    err, offset, J = radius_task(q, qt, R)
    my_f = lambda x: 0.5 * np.sum((x - qt) ** 2, axis=-1)
    np.testing.assert_allclose(err, 0.5 * R * R - my_f(q), rtol=1e-12)
    np.testing.assert_allclose(offset, q - qt)
    Jd = J.dense()
    assert Jd.shape == (B, 5, 5 * p)
    np.testing.assert_allclose(Jd, fd_jacobian(my_f, q), atol=1e-6)
    np.testing.assert_allclose(fd_jacobian(lambda x: radius_task(x, qt, R)[0], q), -Jd, atol=1e-6)


@dims
def test_radius_task_batched_target(p):
    """q_target of shape (B, p): each batch row uses its own target."""
    q = generic_positions(p)
    qt = np.random.default_rng(5).normal(size=(B, p))
    err, offset, J = radius_task(q, qt, 5.0)
    for b in range(B):
        e_b, o_b, _ = radius_task(q[b:b + 1], qt[b], 5.0)
        np.testing.assert_allclose(err[b], e_b[0])
        np.testing.assert_allclose(offset[b], o_b[0])


@dims
@pytest.mark.parametrize("name", TASK_NAMES)
def test_apply_matches_dense(p, name):
    J, row_shape, n = get_task(p, name)
    x = np.random.default_rng(1).normal(size=(B, n, p))
    y = J.apply(x)
    assert y.shape == (B,) + tuple(row_shape)
    np.testing.assert_allclose(y.reshape(B, -1), np.einsum("brk,bk->br", J.dense(), x.reshape(B, -1)),
                               rtol=1e-12, atol=1e-12)


@dims
def test_ring_transpose_apply_matches_dense(p):
    _, _, J = ring_task(generic_positions(p), RING_ORDER, 3.0, "gradient")
    y = np.random.default_rng(2).normal(size=(B, 5))
    np.testing.assert_allclose(J.transpose_apply(y).reshape(B, -1),
                               np.einsum("brk,br->bk", J.dense(), y), atol=1e-12)


# ---------------------------------------------------------------- 2. pseudoinverses

@dims
@pytest.mark.parametrize("name", TASK_NAMES)
def test_pinv_identities(p, name):
    """J J⁺ J = J and J⁺ J J⁺ = J⁺, with J⁺ built column by column from pinv_apply."""
    J, row_shape, n = get_task(p, name)
    Jd = J.dense()
    P = dense_pinv_from_apply(J, row_shape)
    assert P.shape == (B, n * p, Jd.shape[1])
    np.testing.assert_allclose(Jd @ P @ Jd, Jd, atol=1e-9)
    np.testing.assert_allclose(P @ Jd @ P, P, atol=1e-9)
    # J J⁺ and J⁺ J symmetric (Moore–Penrose)
    np.testing.assert_allclose(Jd @ P, np.swapaxes(Jd @ P, -1, -2), atol=1e-9)
    np.testing.assert_allclose(P @ Jd, np.swapaxes(P @ Jd, -1, -2), atol=1e-9)


@dims
@pytest.mark.parametrize("name", TASK_NAMES)
def test_pinv_matches_numpy(p, name):
    J, row_shape, n = get_task(p, name)
    np.testing.assert_allclose(dense_pinv_from_apply(J, row_shape), np.linalg.pinv(J.dense()), atol=1e-9)


@dims
def test_obstacle_pinv_two_active_on_one_robot(p):
    """Robot 2 is inside both obstacles: its block of J_1 is 2 × p and J_1⁺ its pinv."""
    q, obs = obstacle_scene(p)
    err, rhat, _, J = obstacle_task(q, obs, D_SAFE)
    P = dense_pinv_from_apply(J, (4, 2)).reshape(B, 4, p, 4, 2)
    block = P[:, 2, :, 2, :]  # (B, p, 2)
    np.testing.assert_allclose(block, np.linalg.pinv(rhat[:, 2]), atol=1e-10)
    # single active row: the pseudoinverse is the unit vector itself
    np.testing.assert_allclose(P[:, 0, :, 0, 0], rhat[:, 0, 0], atol=1e-12)
    np.testing.assert_allclose(P[:, 3, :, 3, 1], rhat[:, 3, 1], atol=1e-12)
    # inactive rows map to zero; robots never couple
    assert np.all(P[:, 1] == 0.0)
    assert np.all(P[:, 0, :, 0, 1] == 0.0)
    for i in range(4):
        for k in range(4):
            if i != k:
                assert np.all(P[:, i, :, k, :] == 0.0)
    # with p = 2 and two independent rows, robot 2's block is invertible: J J⁺ = I there
    JJp = np.einsum("bmp,bpk->bmk", rhat[:, 2], block)
    np.testing.assert_allclose(JJp, np.broadcast_to(np.eye(2), (B, 2, 2)), atol=1e-10)


@dims
def test_ring_pinv_degenerate_falls_back_to_moore_penrose(p):
    """Collinear robots on a closed ring (rank-deficient J_2) and coincident robots."""
    rng = np.random.default_rng(9)
    q = generic_positions(p)
    line = unit(rng.normal(size=p))
    q[0] = rng.normal(size=(5, 1)) * 3.0 * line  # all on a line through the origin: rank n − 1
    q[1, 3] = q[1, 1]  # two coincident robots: a zero edge
    _, _, J = ring_task(q, RING_ORDER, 3.0, "gradient")
    Jd = J.dense()
    assert np.linalg.matrix_rank(Jd[0]) == 4
    P = dense_pinv_from_apply(J, (5,))
    assert np.all(np.isfinite(P))
    np.testing.assert_allclose(P, np.linalg.pinv(Jd), atol=1e-8)
    np.testing.assert_allclose(Jd @ P @ Jd, Jd, atol=1e-8)


# ---------------------------------------------------------------- 3. null-space projectors

@dims
@pytest.mark.parametrize("name", TASK_NAMES)
def test_null_projector(p, name):
    J, row_shape, n = get_task(p, name)
    x = np.random.default_rng(3).normal(size=(B, n, p))
    Nx = J.null_project(x)
    assert Nx.shape == x.shape
    np.testing.assert_allclose(J.apply(Nx), 0.0, atol=1e-10)  # J N = 0
    np.testing.assert_allclose(J.null_project(Nx), Nx, atol=1e-10)  # N² = N
    Nd = dense_null_from_project(J, n, p)
    Jd = J.dense()
    np.testing.assert_allclose(Jd @ Nd, 0.0, atol=1e-10)
    np.testing.assert_allclose(Nd @ Nd, Nd, atol=1e-10)
    np.testing.assert_allclose(Nd, np.swapaxes(Nd, -1, -2), atol=1e-10)  # orthogonal projector
    np.testing.assert_allclose(Nd, np.eye(n * p) - np.linalg.pinv(Jd) @ Jd, atol=1e-9)
    # N is not trivially zero: its rank is n·p − rank J
    for b in range(B):
        assert np.linalg.matrix_rank(Nd[b], tol=1e-8) == n * p - np.linalg.matrix_rank(Jd[b], tol=1e-8)


@dims
def test_obstacle_projector_identity_when_inactive(p):
    q, obs = obstacle_scene(p)
    far = obs + 100.0  # nothing inside d
    err, _, _, J = obstacle_task(q, far, D_SAFE)
    assert not J.any_active and np.all(err == 0.0)
    x = np.random.default_rng(4).normal(size=q.shape)
    np.testing.assert_array_equal(J.null_project(x), x)
    assert np.all(J.dense() == 0.0)
    assert np.all(J.pinv_apply(np.ones((B, 4, 2))) == 0.0)


def test_obstacle_jacobian_direct_construction():
    """ObstacleJacobian masks inactive rows and the projector removes only the active direction."""
    rhat = np.zeros((2, 1, 1, 2))
    rhat[:, 0, 0] = [0.6, 0.8]
    active = np.array([[[True]], [[False]]])
    J = ObstacleJacobian(rhat, active)
    x = np.array([[[1.0, 0.0]], [[1.0, 0.0]]])
    Nx = J.null_project(x)
    np.testing.assert_allclose(Nx[0, 0], [1.0 - 0.36, -0.48])
    np.testing.assert_allclose(Nx[1, 0], [1.0, 0.0])


# ---------------------------------------------------------------- 7. sign of each task's own velocity

@dims
def test_radius_task_velocity_direction(p):
    """q̇_3 = J_3⁺ Λ_3 f̃_3 points outward inside R and inward outside R."""
    rng = np.random.default_rng(6)
    qt = rng.normal(size=p)
    dirs = unit(rng.normal(size=(B, 4, p)))
    radii = np.array([1.0, 3.0, 7.0, 12.0])  # R = 5: two inside, two outside
    q = qt + dirs * radii[:, None]
    err, offset, J = radius_task(q, qt, 5.0)
    v = J.pinv_apply(2.0 * err)
    radial = np.einsum("bnp,bnp->bn", v, dirs)
    assert np.all(radial[:, :2] > 0) and np.all(radial[:, 2:] < 0)
    # purely radial, and the linearised radius change is exactly Λ_3 f̃_3
    np.testing.assert_allclose(v, radial[..., None] * dirs, atol=1e-12)
    np.testing.assert_allclose(J.apply(v), 2.0 * err, atol=1e-12)


@dims
def test_obstacle_task_velocity_pushes_away(p):
    q, obs = obstacle_scene(p)
    err, rhat, _, J = obstacle_task(q, obs, D_SAFE)
    v = J.pinv_apply(1.5 * err)
    rate = np.einsum("bnmp,bnp->bnm", rhat, v)  # d/dt ‖q_i − q_o‖ for each pair
    act = np.broadcast_to(EXPECTED_ACTIVE, rate.shape)
    assert np.all(rate[act] > 0)
    assert np.all(v[:, 1] == 0.0)  # the far robot is left alone
    # one obstacle: q̇ = χ f̃ r̂ exactly
    np.testing.assert_allclose(v[:, 0], 1.5 * err[:, 0, 0, None] * rhat[:, 0, 0], atol=1e-12)


@dims
@pytest.mark.parametrize("form", ["gradient", "paper"])
def test_ring_task_velocity_separates_close_neighbours(p, form):
    """Regular ring of side l except one edge that is too short: the ring task pulls it apart."""
    n, l = 5, 3.0
    order = RING_ORDER
    rng = np.random.default_rng(7)
    ang = 2 * np.pi * np.arange(n) / n
    rad = l / (2 * np.sin(np.pi / n))
    poly = np.zeros((n, p))
    poly[:, 0], poly[:, 1] = rad * np.cos(ang), rad * np.sin(ang)
    if p == 3:  # tilt the plane
        Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        poly = poly @ Q.T
    q = np.zeros((B, n, p))
    q[:, order] = poly  # ring position j holds robot order[j]
    # move robot order[2] half way towards robot order[1]: edge j = 2 is short
    a, b = order[2], order[1]
    q[:, a] = 0.5 * (q[:, a] + q[:, b])
    err, delta, J = ring_task(q, order, l, form)
    assert err[0, 2] > 0  # too close
    v = J.pinv_apply(2.0 * err)
    sep_rate = np.einsum("bp,bp->b", v[:, a] - v[:, b], q[:, a] - q[:, b])
    assert np.all(sep_rate > 0)
    if form == "gradient":
        np.testing.assert_allclose(J.apply(v), 2.0 * err, atol=1e-10)
