"""The compiled kernels compute what the numpy reference computes."""

import dataclasses

import numpy as np
import pytest

from nsb_mujoco import kernels
from nsb_mujoco.controllers import ControlInput, make_controller
from nsb_mujoco.nsb import nsb_velocity, nsb_velocity_reference
from nsb_mujoco.scenario import ChiConfig, OuterConfig

pytestmark = pytest.mark.skipif(not kernels.AVAILABLE, reason="numba not installed")


def config(n, **kw):
    base = dict(R=5.0, d=2.0, l=5.9, ring_order=np.roll(np.arange(n), 2), ring_jacobian="gradient",
                ring_gain=np.linspace(1.5, 2.5, n), radius_gain=np.linspace(2.5, 1.5, n), chi=ChiConfig(),
                evaluate_on="reference", target_feedforward="none")
    base.update(kw)
    return OuterConfig(**base)


@pytest.mark.parametrize("p", [2, 3])
@pytest.mark.parametrize("ring", ["gradient", "paper"])
@pytest.mark.parametrize("feedforward", ["none", "radial", "translation"])
@pytest.mark.parametrize("chi_mode", ["adaptive", "constant"])
def test_nsb_kernel_matches_the_reference(p, ring, feedforward, chi_mode):
    rng = np.random.default_rng(hash((p, ring, feedforward, chi_mode)) % 2 ** 32)
    B, n = 4, 6
    q = rng.normal(size=(B, n, p)) * 4
    target = rng.normal(size=p)
    qdot_t = rng.normal(size=p)
    obstacles = np.stack([q[0, 1] + 0.5, q[1, 3] - 0.8, q[2, 0] + 10])  # robots 1 and 3 of rows 0, 1 inside d
    cfg = config(n, ring_jacobian=ring, target_feedforward=feedforward,
                 chi=dataclasses.replace(ChiConfig(), mode=chi_mode, value=3.0))
    e_norm, qdot_norm = rng.uniform(0, 1, (B, n)), rng.uniform(0, 2, (B, n))
    got, errs = nsb_velocity(q, target, qdot_t, obstacles, cfg, e_norm, qdot_norm, use_kernel=True)
    want, ref = nsb_velocity_reference(q, target, qdot_t, obstacles, cfg, e_norm, qdot_norm)
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-10)
    for a, b in zip(errs, ref):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)
    assert errs.obstacle[0, 1].max() > 0 and errs.obstacle[1, 3].max() > 0  # task 1 really active


@pytest.mark.parametrize("p", [2, 3])
@pytest.mark.parametrize("ring", ["gradient", "paper"])
@pytest.mark.parametrize("feedforward", ["none", "radial"])
def test_nsb_kernel_matches_the_reference_on_a_ring_over_a_subset(p, ring, feedforward):
    """Robots lost: the ring covers 5 of 7 robots; the others get zero desired velocity and task errors."""
    rng = np.random.default_rng(hash((p, ring, feedforward, "subset")) % 2 ** 32)
    B, n = 3, 7
    q = rng.normal(size=(B, n, p)) * 4
    order = np.array([5, 0, 3, 6, 1])  # robots 2 and 4 lost
    cfg = config(n, ring_order=order, ring_gain=np.linspace(1.5, 2.5, 5), ring_jacobian=ring,
                 target_feedforward=feedforward)
    obstacles = np.stack([q[0, 0] + 0.5, q[1, 2] - 0.8, q[2, 3] + 0.3])  # near a ring robot and a lost one
    e_norm, qdot_norm = rng.uniform(0, 1, (B, n)), rng.uniform(0, 2, (B, n))
    target, qdot_t = rng.normal(size=p), rng.normal(size=p)
    got, errs = nsb_velocity(q, target, qdot_t, obstacles, cfg, e_norm, qdot_norm, use_kernel=True)
    want, ref = nsb_velocity_reference(q, target, qdot_t, obstacles, cfg, e_norm, qdot_norm)
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-10)
    for a, b in zip(errs, ref):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)
    assert np.all(got[:, [2, 4]] == 0) and np.all(errs.radius[:, [2, 4]] == 0)
    assert np.all(errs.obstacle[1, 2] == 0) and errs.obstacle[0, 0].max() > 0  # a lost robot avoids nothing
    assert np.all(errs.ring[:, 5:] == 0) and np.all(errs.ring[:, :5] != 0)
    # the ring's robots move as the same 5 robots would on their own
    members = np.sort(order)
    alone = config(5, ring_order=np.searchsorted(members, order), ring_gain=cfg.ring_gain,
                   radius_gain=cfg.radius_gain[members], ring_jacobian=ring, target_feedforward=feedforward)
    solo, _ = nsb_velocity(q[:, members], target, qdot_t, obstacles, alone, e_norm[:, members], qdot_norm[:, members],
                           use_kernel=True)
    np.testing.assert_allclose(got[:, members], solo, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("p", [2, 3])
def test_nsb_kernel_handles_the_rank_deficient_cases(p):
    """A singular ring Gram matrix (robots collinear) and robots inside two or three obstacles' safety
    distances (three in 2D: more rows than axes) take the pseudoinverse, as the reference does."""
    n, B = 5, 3
    rng = np.random.default_rng(5)
    q = rng.normal(size=(B, n, p)) * 4
    q[2] = 0.0
    q[2, :, 0] = np.arange(n)  # row 2 collinear: singular ring Gram matrix
    offsets = np.zeros((3, p))
    offsets[0, 0], offsets[1, :2], offsets[2, 1] = 0.5, [-0.5, -0.3], 0.6
    obstacles = q[0, 2] + offsets  # row 0, robot 2 inside all three
    obstacles = np.concatenate([obstacles, q[1, 4] + offsets[:2]])  # row 1, robot 4 inside two
    cfg = config(n)
    z = np.zeros((B, n))
    got, errs = nsb_velocity(q, np.zeros(p), np.zeros(p), obstacles, cfg, z, z, use_kernel=True)
    want, _ = nsb_velocity_reference(q, np.zeros(p), np.zeros(p), obstacles, cfg, z, z)
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-10)
    assert (errs.obstacle[0, 2] > 0).sum() == 3 and (errs.obstacle[1, 4] > 0).sum() == 2


@pytest.mark.parametrize("rank", [1, 2, 4, 5])
def test_symmetric_pinv_solve_matches_numpy(rank):
    rng = np.random.default_rng(rank)
    k = 5
    X = rng.normal(size=(k, rank)) * rng.uniform(0.1, 10, rank)
    A = X @ X.T
    y = rng.normal(size=k)
    got = y.copy()
    kernels.symmetric_pinv_solve(A.copy(), got, np.empty((k, k)), np.empty(k), 1e-10)
    np.testing.assert_allclose(got, np.linalg.pinv(A, rcond=1e-10, hermitian=True) @ y, rtol=1e-8, atol=1e-10)


def random_inputs(rng, B, n, p, steps):
    for k in range(steps):
        q_d = rng.normal(size=(B, n, p)) * 3
        yield ControlInput(k * 1e-3, q_d - rng.normal(size=(B, n, p)), rng.normal(size=(B, n, p)), q_d,
                           rng.normal(size=(B, n, p)), rng.normal(size=(B, n, p)) * 10)


@pytest.mark.parametrize("name", ["irpd_smc", "rpd_smc", "pd_smc", "apd_smc", "asmc"])
@pytest.mark.parametrize("switch", ["tanh", "sign"])
def test_controller_kernels_match_the_reference(name, switch):
    fast, ref = make_controller(name, {"switch": switch}), make_controller(name, {"switch": switch})
    B, n, p = 3, 4, 3
    fast.reset(B, n, p, 1e-3)
    ref.reset(B, n, p, 1e-3)
    for x in random_inputs(np.random.default_rng(1), B, n, p, 20):
        np.testing.assert_allclose(fast(x), ref.reference_call(x), rtol=1e-10, atol=1e-12)
    if hasattr(fast, "network"):
        np.testing.assert_allclose(fast.network.W, ref.network.W, rtol=1e-10, atol=1e-14)
        assert np.abs(fast.network.W).max() > 0
    if hasattr(fast, "rho"):
        np.testing.assert_allclose(fast.rho, ref.rho, rtol=1e-12)
