"""The NSB composition (eq. 2, core.outer.task_velocity), the adaptive obstacle gain (eq. 26) and the
loop's integrated reference (sim.stages), checked against dense numpy forms (tests/oracle) on batched arrays."""

import dataclasses
import math

import numpy as np
import pytest

from oracle.nsb import obstacle_gain
from oracle.tasks import obstacle_task, radius_task, ring_task
from rows import ReferenceStages as OuterLayer
from rows import adaptive_chi, nsb_velocity

from nsb_mujoco.scenario import ChiConfig, OuterConfig

B = 3
N = 5
R, D_SAFE = 5.0, 2.0
RING_ORDER = np.array([3, 0, 4, 2, 1])
RING_GAIN = np.array([2.0, 1.5, 2.5, 1.0, 3.0])  # Λ_2 = diag over ring rows j
RADIUS_GAIN = np.array([2.0, 1.0, 3.0, 1.5, 2.5])  # Λ_3 = diag over robots i

dims = pytest.mark.parametrize("p", [2, 3])


# ---------------------------------------------------------------- helpers

def unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def make_cfg(n=N, **kw):
    base = dict(
        R=R, d=D_SAFE, l=2 * R * math.sin(math.pi / n),
        ring_order=RING_ORDER if n == N else np.arange(n),
        ring_jacobian="gradient",
        ring_gain=RING_GAIN if n == N else np.full(n, 2.0),
        radius_gain=RADIUS_GAIN if n == N else np.full(n, 2.0),
        chi=ChiConfig(mode="constant", value=1.7),
        evaluate_on="reference", target_feedforward="none",
    )
    base.update(kw)
    return OuterConfig(**base)


def target(p):
    return np.array([0.4, -0.3, 0.2][:p]), np.array([0.1, 0.25, -0.05][:p])


def generic_q(p, seed=0):
    rng = np.random.default_rng(seed + 31 * p)
    qt, _ = target(p)
    return qt + rng.normal(size=(B, N, p)) * 4.0


def no_obstacle(p):
    return np.zeros((0, p))


def scene_with_obstacles(p, seed=0):
    """Generic positions plus 2 obstacles per batch row: robot 1 inside obstacle 0 only,
    robot 3 inside both, the others far from both (distances ≥ 0.2 away from d)."""
    rng = np.random.default_rng(50 + seed + p)
    q = generic_q(p, seed)
    obs = np.zeros((B, 2, p))
    for b in range(B):
        w = unit(rng.normal(size=p))
        v = rng.normal(size=p)
        v = unit(v - (v @ w) * w)
        o0 = q[b, 3] - 0.75 * w - 0.8 * v + 0.1 * rng.normal(size=p)
        o1 = o0 + 1.5 * w
        obs[b] = [o0, o1]
        q[b, 1] = o0 + 1.0 * unit(-w + 0.3 * v)
        for i in (0, 2, 4):  # push the other robots clear of both obstacles
            rel = q[b, i] - o0
            if np.linalg.norm(rel) < 6.0:
                q[b, i] = o0 + 6.0 * unit(rel)
    err, _, dist, _ = obstacle_task(q, obs, D_SAFE)
    active = err > 0
    expected = np.zeros((N, 2), bool)
    expected[1, 0] = expected[3] = True
    np.testing.assert_array_equal(active, np.broadcast_to(expected, active.shape))
    assert np.all(np.abs(dist - D_SAFE) > 0.2)
    return q, obs


def flat(x):
    return x.reshape(x.shape[0], -1)


def dense_reference(q, qt, qdot_t, obs, cfg, chi):
    """q̇_d = q̇_1 + N_1(q̇_2 + N_2 q̇_3) with numpy.linalg.pinv; chi (B, n, m) or None."""
    Bq, n, p = q.shape
    I = np.eye(n * p)
    err3, _, J3o = radius_task(q, qt, cfg.R)
    J3 = J3o.dense()
    P3 = np.linalg.pinv(J3)
    qd3 = P3 @ (cfg.radius_gain * err3)[..., None]
    if cfg.target_feedforward == "radial":  # J_3⁺ J_3 (1 ⊗ q̇_t)
        qd3 = qd3 + P3 @ J3 @ np.tile(qdot_t, n)[:, None]
    elif cfg.target_feedforward == "translation":  # 1 ⊗ q̇_t
        qd3 = qd3 + np.tile(qdot_t, n)[:, None]
    else:
        assert cfg.target_feedforward == "none"
    err2, _, J2o = ring_task(q, cfg.ring_order, cfg.l, cfg.ring_jacobian)
    J2 = J2o.dense()
    P2 = np.linalg.pinv(J2)
    qd2 = P2 @ (cfg.ring_gain * err2)[..., None]
    v = qd2 + (I - P2 @ J2) @ qd3
    if obs is not None and len(obs) and chi is not None:
        err1, _, _, J1o = obstacle_task(q, obs, cfg.d)
        J1 = J1o.dense()
        P1 = np.linalg.pinv(J1)
        qd1 = P1 @ flat(chi * err1)[..., None]
        v = qd1 + (I - P1 @ J1) @ v
    return v[..., 0].reshape(Bq, n, p)


def norms(p, seed=1):
    rng = np.random.default_rng(seed)
    return rng.uniform(0.05, 0.5, size=(B, N)), rng.uniform(0.1, 2.0, size=(B, N))


# ---------------------------------------------------------------- 4. composition (eq. 2)

@dims
@pytest.mark.parametrize("form", ["gradient", "paper"])
def test_composition_without_obstacles_matches_dense(p, form):
    q = generic_q(p)
    qt, qdt = target(p)
    cfg = make_cfg(ring_jacobian=form)
    e_n, v_n = norms(p)
    qdot_d, errs = nsb_velocity(q, qt, qdt, no_obstacle(p), cfg, e_n, v_n)
    assert qdot_d.shape == (B, N, p)
    np.testing.assert_allclose(qdot_d, dense_reference(q, qt, qdt, None, cfg, None), atol=1e-9)
    # q_obs None behaves the same as an empty obstacle list
    qdot_none, _ = nsb_velocity(q, qt, qdt, None, cfg, e_n, v_n)
    np.testing.assert_allclose(qdot_none, qdot_d, atol=1e-14)
    # reported errors
    np.testing.assert_allclose(errs.radius, radius_task(q, qt, R)[0])
    np.testing.assert_allclose(errs.ring, ring_task(q, RING_ORDER, cfg.l)[0])
    assert errs.obstacle.shape == (B, N, 0)


@dims
def test_ring_task_untouched_by_radius_task(p):
    """Task 1 absent, true Jacobian, generic positions: J_2 q̇_d = Λ_2 f̃_2 exactly."""
    q = generic_q(p)
    qt, qdt = target(p)
    cfg = make_cfg()
    qdot_d, errs = nsb_velocity(q, qt, qdt, no_obstacle(p), cfg, *norms(p))
    _, _, J2 = ring_task(q, RING_ORDER, cfg.l, "gradient")
    np.testing.assert_allclose(J2.apply(qdot_d), RING_GAIN * errs.ring, atol=1e-9)
    # and task 3 is not satisfied (it only acts in N_2's range), so the check is not vacuous
    _, _, J3 = radius_task(q, qt, R)
    assert not np.allclose(J3.apply(qdot_d), RADIUS_GAIN * errs.radius, atol=1e-3)


@dims
@pytest.mark.parametrize("chi_mode", ["constant", "adaptive"])
def test_composition_with_obstacles(p, chi_mode):
    """Task 1 active (robot 1: one obstacle, robot 3: two): J_1 q̇_d = χ f̃_1 and eq. 2 = dense."""
    q, obs = scene_with_obstacles(p)
    qt, qdt = target(p)
    chi_cfg = ChiConfig(mode=chi_mode, value=1.7, rho=0.1, r=4.0, gamma=4.0, min=1.0, max=50.0)
    cfg = make_cfg(chi=chi_cfg)
    e_n, v_n = norms(p)
    qdot_d, errs = nsb_velocity(q, qt, qdt, obs, cfg, e_n, v_n)
    err1, rhat, _, J1 = obstacle_task(q, obs, D_SAFE)
    np.testing.assert_allclose(errs.obstacle, err1)
    if chi_mode == "constant":
        chi = np.full_like(err1, 1.7)
    else:
        chi = adaptive_chi(err1, e_n[..., None], v_n[..., None], chi_cfg)
    # higher-priority task velocity untouched
    np.testing.assert_allclose(J1.apply(qdot_d), chi * err1, atol=1e-9)
    np.testing.assert_allclose(qdot_d, dense_reference(q, qt, qdt, obs, cfg, chi), atol=1e-9)
    # p = 2 and two independent active rows: robot 3's velocity is fixed by task 1 alone
    if p == 2:
        np.testing.assert_allclose(qdot_d[:, 3], np.einsum("bpm,bm->bp", np.linalg.pinv(rhat[:, 3]),
                                                           chi[:, 3] * err1[:, 3]), atol=1e-9)
    # robots without an active pair get exactly the task-1-free velocity
    free, _ = nsb_velocity(q, qt, qdt, no_obstacle(p), cfg, e_n, v_n)
    np.testing.assert_allclose(qdot_d[:, [0, 2, 4]], free[:, [0, 2, 4]], atol=1e-12)


@dims
def test_composition_with_inactive_obstacle_is_task1_free(p):
    q = generic_q(p)
    qt, qdt = target(p)
    far = np.full((1, p), 500.0)
    cfg = make_cfg()
    a, errs = nsb_velocity(q, qt, qdt, far, cfg, *norms(p))
    b, _ = nsb_velocity(q, qt, qdt, no_obstacle(p), cfg, *norms(p))
    np.testing.assert_allclose(a, b, atol=1e-14)
    assert errs.obstacle.shape == (B, N, 1) and np.all(errs.obstacle == 0.0)


# ---------------------------------------------------------------- 5. target feed-forward

@dims
@pytest.mark.parametrize("with_obstacles", [False, True])
def test_target_feedforward_term(p, with_obstacles):
    """The radial option: on − off = N_1 N_2 J_3⁺ J_3 (1 ⊗ q̇_t) (task 2 and task 1 project it too)."""
    if with_obstacles:
        q, obs = scene_with_obstacles(p)
    else:
        q, obs = generic_q(p), no_obstacle(p)
    qt, qdt = target(p)
    cfg_off = make_cfg()
    cfg_on = dataclasses.replace(cfg_off, target_feedforward="radial")
    e_n, v_n = norms(p)
    off, _ = nsb_velocity(q, qt, qdt, obs, cfg_off, e_n, v_n)
    on, _ = nsb_velocity(q, qt, qdt, obs, cfg_on, e_n, v_n)
    # expected difference: N_1 N_2 J_3⁺ J_3 (1 ⊗ q̇_t), dense
    I = np.eye(N * p)
    J3 = radius_task(q, qt, R)[2].dense()
    J2 = ring_task(q, RING_ORDER, cfg_off.l)[2].dense()
    ff = np.linalg.pinv(J3) @ J3 @ np.tile(qdt, N)
    diff = (I - np.linalg.pinv(J2) @ J2) @ ff[..., None]
    if with_obstacles:
        J1 = obstacle_task(q, obs, D_SAFE)[3].dense()
        diff = (I - np.linalg.pinv(J1) @ J1) @ diff
    np.testing.assert_allclose(on - off, diff[..., 0].reshape(B, N, p), atol=1e-9)
    assert np.abs(on - off).max() > 1e-3  # the term is not trivially zero here
    np.testing.assert_allclose(on, dense_reference(q, qt, qdt, obs, cfg_on, np.full((B, N, 2), 1.7)
                                                   if with_obstacles else None), atol=1e-9)


def test_target_feedforward_on_formation_is_radial_part_of_target_velocity():
    """Robots in place (f̃_2 = f̃_3 = 0): q̇_d is N_2 of the radial part of q̇_t alone."""
    p = 2
    cfg = make_cfg(n=3, target_feedforward="radial", l=2 * R * math.sin(math.pi / 3))
    qt, qdt = np.zeros(2), np.array([1.0, 0.0])
    ang = 2 * np.pi * np.arange(3) / 3 + 0.3
    q = np.stack([R * np.cos(ang), R * np.sin(ang)], axis=-1)[None].repeat(B, 0)  # on target: f̃ = 0
    on, errs = nsb_velocity(q, qt, qdt, no_obstacle(p), cfg, np.zeros((B, 3)), np.zeros((B, 3)))
    np.testing.assert_allclose(errs.radius, 0.0, atol=1e-12)
    np.testing.assert_allclose(errs.ring, 0.0, atol=1e-12)
    J2 = ring_task(q, np.arange(3), cfg.l)[2].dense()
    r = unit(q)
    ff = (r @ qdt)[..., None] * r
    expect = ff.reshape(B, -1) - np.einsum("bij,bj->bi", np.linalg.pinv(J2) @ J2, ff.reshape(B, -1))
    np.testing.assert_allclose(on.reshape(B, -1), expect, atol=1e-10)



@dims
@pytest.mark.parametrize("with_obstacles", [False, True])
def test_target_feedforward_translation_mode(p, with_obstacles):
    """Option ``translation``: on − off = N_1 N_2 (1 ⊗ q̇_t); a rigid translation is in the
    null space of the true ring Jacobian, so without task 1 it passes through unchanged."""
    if with_obstacles:
        q, obs = scene_with_obstacles(p)
    else:
        q, obs = generic_q(p), no_obstacle(p)
    qt, qdt = target(p)
    cfg_off = make_cfg()
    cfg_on = dataclasses.replace(cfg_off, target_feedforward="translation")
    e_n, v_n = norms(p)
    off, _ = nsb_velocity(q, qt, qdt, obs, cfg_off, e_n, v_n)
    on, _ = nsb_velocity(q, qt, qdt, obs, cfg_on, e_n, v_n)
    shift = np.broadcast_to(qdt, q.shape)
    if with_obstacles:
        J1 = obstacle_task(q, obs, D_SAFE)[3].dense()
        expect = shift.reshape(B, -1) - np.einsum("bij,bj->bi", np.linalg.pinv(J1) @ J1, shift.reshape(B, -1))
        np.testing.assert_allclose((on - off).reshape(B, -1), expect, atol=1e-9)
        np.testing.assert_allclose(on, dense_reference(q, qt, qdt, obs, cfg_on, np.full((B, N, 2), 1.7)),
                                   atol=1e-9)
    else:
        np.testing.assert_allclose(on - off, shift, atol=1e-9)
        np.testing.assert_allclose(on, dense_reference(q, qt, qdt, None, cfg_on, None), atol=1e-9)


# ---------------------------------------------------------------- 6. adaptive χ (eq. 26)

def test_adaptive_chi_hand_computed():
    # f̃ = 0.5, ‖e‖ = 0.2, ‖q̇‖ = 1.0, r = γ = 4, ϱ = 0.1:
    # a = 0.25, b = 2·0.5·(1 − 1.6) = −0.6, c = 16·0.04 + 2·4·0.2·1 − 1 = 1.24,
    # disc = 0.36 + 4·0.25·1.24 = 1.6, χ* = (−0.6 + √1.6)/0.5 = 1.3298221..., χ = 1.4298221...
    chi = ChiConfig(mode="adaptive", rho=0.1, r=4.0, gamma=4.0, min=1.0, max=50.0)
    a, b, c = 0.25, -0.6, 1.24
    chi_star = (b + math.sqrt(b * b + 4 * a * c)) / (2 * a)
    assert chi_star == pytest.approx(1.3298221281347035, rel=1e-12)
    out = adaptive_chi(np.array(0.5), np.array(0.2), np.array(1.0), chi)
    assert float(out) == pytest.approx(1.4298221281347035, rel=1e-12)
    # γ ≠ r: c = 9·0.04 + 1.6 − 1 = 0.96, disc = 0.36 + 0.96 = 1.32, χ* = (−0.6 + √1.32)/0.5
    chi_g = dataclasses.replace(chi, gamma=3.0)
    out_g = adaptive_chi(np.array(0.5), np.array(0.2), np.array(1.0), chi_g)
    assert float(out_g) == pytest.approx((-0.6 + math.sqrt(1.32)) / 0.5 + 0.1, rel=1e-12)
    assert float(out_g) == pytest.approx(1.1978250586152, rel=1e-10)
    # ϱ enters additively
    out_r = adaptive_chi(np.array(0.5), np.array(0.2), np.array(1.0), dataclasses.replace(chi, rho=0.35))
    assert float(out_r) == pytest.approx(float(out) + 0.25, rel=1e-12)


def test_adaptive_chi_vectorised_matches_formula():
    rng = np.random.default_rng(0)
    err = rng.uniform(0.2, 1.5, size=(B, N, 2))
    e = rng.uniform(0.1, 1.0, size=(B, N, 1))
    v = rng.uniform(0.0, 0.3, size=(B, N, 1))
    chi = ChiConfig(mode="adaptive", rho=0.1, r=3.0, gamma=2.5, min=0.01, max=1e6)
    out = adaptive_chi(err, e, v, chi)
    assert out.shape == (B, N, 2)
    a = err ** 2
    b = 2 * err * (v - 2 * chi.r * e)
    c = chi.gamma ** 2 * e ** 2 + 2 * chi.r * e * v - v ** 2
    expect = (b + np.sqrt(b * b + 4 * a * c)) / (2 * a) + chi.rho
    assert np.all(expect > chi.min) and np.all(expect < chi.max)
    np.testing.assert_allclose(out, expect, rtol=1e-12)


def test_adaptive_chi_fallbacks_and_cap():
    chi = ChiConfig(mode="adaptive", rho=0.1, r=4.0, gamma=4.0, min=1.3, max=20.0)
    # negative discriminant: disc = 4f̃²[(4r² + γ²)‖e‖² − 2r‖e‖‖q̇‖] = 4·0.25·(0.8 − 8) < 0
    e, v, f = 0.1, 10.0, 0.5
    a, b = f * f, 2 * f * (v - 2 * 4 * e)
    c = 16 * e * e + 2 * 4 * e * v - v * v
    assert b * b + 4 * a * c < 0
    assert float(adaptive_chi(np.array(f), np.array(e), np.array(v), chi)) == 1.3
    # a ≈ 0 (f̃ = 0 and f̃ tiny)
    assert float(adaptive_chi(np.array(0.0), np.array(0.3), np.array(0.5), chi)) == 1.3
    assert float(adaptive_chi(np.array(1e-8), np.array(0.3), np.array(0.5), chi)) == 1.3
    # cap: f̃ = 0.001, ‖e‖ = 1, q̇ = 0 → χ* = (−0.016 + √3.2e-4)/2e-6 ≈ 944 → χ_max
    raw = (-0.016 + math.sqrt(3.2e-4)) / 2e-6
    assert raw > 900
    assert float(adaptive_chi(np.array(0.001), np.array(1.0), np.array(0.0), chi)) == 20.0
    # all at once, elementwise, and no warnings (RuntimeWarning is an error in this suite)
    out = adaptive_chi(np.array([0.5, 0.0, 0.001, 0.5]), np.array([0.1, 0.3, 1.0, 0.2]),
                       np.array([10.0, 0.5, 0.0, 1.0]), chi)
    np.testing.assert_allclose(out, [1.3, 1.3, 20.0, 1.4298221281347035], rtol=1e-12)


def test_obstacle_gain_modes():
    rng = np.random.default_rng(2)
    err = rng.uniform(0.0, 1.0, size=(B, N, 2))
    e_n, v_n = rng.uniform(0.1, 1.0, size=(B, N)), rng.uniform(0.0, 2.0, size=(B, N))
    const = ChiConfig(mode="constant", value=3.25)
    g = obstacle_gain(err, e_n, v_n, const)
    assert g.shape == (B, N, 2)
    assert np.all(g == 3.25)
    adapt = ChiConfig(mode="adaptive")
    g = obstacle_gain(err, e_n, v_n, adapt)
    for bb in range(B):
        for i in range(N):
            for o in range(2):
                assert g[bb, i, o] == pytest.approx(
                    float(adaptive_chi(err[bb, i, o], e_n[bb, i], v_n[bb, i], adapt)), rel=1e-12)


# ---------------------------------------------------------------- 7. sign checks through eq. 2

def regular_ring(p, rho, n=N, seed=0):
    """Robots on a regular n-gon of circumradius rho around the target (tilted plane in 3D)."""
    qt, _ = target(p)
    ang = 2 * np.pi * np.arange(n) / n
    poly = np.zeros((n, p))
    poly[:, 0], poly[:, 1] = rho * np.cos(ang), rho * np.sin(ang)
    if p == 3:
        Q, _ = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
        poly = poly @ Q.T
    q = np.zeros((B, n, p))
    q[:, RING_ORDER] = qt + poly  # ring position j holds robot k_j: adjacent in the polygon
    return q, qt


@dims
@pytest.mark.parametrize("rho,outward", [(3.0, True), (8.0, False)])
def test_radius_sign_through_composition(p, rho, outward):
    q, qt = regular_ring(p, rho)
    cfg = make_cfg(ring_gain=np.full(N, 2.0), radius_gain=np.full(N, 2.0))
    qdot_d, errs = nsb_velocity(q, qt, np.zeros(p), no_obstacle(p), cfg, *norms(p))
    radial = np.einsum("bnp,bnp->bn", qdot_d, unit(q - qt))
    assert np.all(radial > 0) if outward else np.all(radial < 0)
    assert np.all(errs.radius > 0) if outward else np.all(errs.radius < 0)


@dims
def test_obstacle_sign_through_composition(p):
    q, obs = scene_with_obstacles(p)
    qt, qdt = target(p)
    cfg = make_cfg()
    qdot_d, _ = nsb_velocity(q, qt, qdt, obs, cfg, *norms(p))
    err1, rhat, _, _ = obstacle_task(q, obs, D_SAFE)
    rate = np.einsum("bnmp,bnp->bnm", rhat, qdot_d)  # d/dt ‖q_i − q_o‖
    assert np.all(rate[err1 > 0] > 0)


@dims
def test_ring_sign_through_composition(p):
    """Two adjacent robots too close on an otherwise regular ring at radius R: q̇_d separates them."""
    q, qt = regular_ring(p, R)
    a, b = RING_ORDER[2], RING_ORDER[1]
    q[:, a] = q[:, b] + 0.3 * (q[:, a] - q[:, b])
    cfg = make_cfg()
    qdot_d, errs = nsb_velocity(q, qt, np.zeros(p), no_obstacle(p), cfg, *norms(p))
    assert np.all(errs.ring[:, 2] > 0)
    sep = np.einsum("bp,bp->b", qdot_d[:, a] - qdot_d[:, b], q[:, a] - q[:, b])
    assert np.all(sep > 0)


# ---------------------------------------------------------------- 8. OuterLayer

@dims
def test_outer_layer_reference_mode(p):
    q0 = generic_q(p)
    qt, qdt = target(p)
    h = 0.01
    cfg = make_cfg()
    layer = OuterLayer(cfg, h)
    q0_copy = q0.copy()
    layer.reset(q0)
    q0 += 100.0  # reset must copy
    q0 = q0_copy
    rng = np.random.default_rng(3)
    q_meas = q0.copy()
    qdot_meas = np.zeros_like(q0)
    obs = no_obstacle(p)
    expect_q_d = q0.copy()
    prev = None
    for k in range(4):
        ref = layer.step(q_meas, qdot_meas, qt + k * h * qdt, qdt, obs)
        np.testing.assert_allclose(ref.q_d, expect_q_d, atol=1e-12)
        e_n = np.linalg.norm(expect_q_d - q_meas, axis=-1)
        v_n = np.linalg.norm(qdot_meas, axis=-1)
        qdot_expect, errs = nsb_velocity(expect_q_d, qt + k * h * qdt, qdt, obs, cfg, e_n, v_n)
        np.testing.assert_allclose(ref.qdot_d, qdot_expect, atol=1e-12)
        np.testing.assert_allclose(ref.errors.radius, errs.radius, atol=1e-12)
        if k == 0:
            np.testing.assert_array_equal(ref.q_d, q0)
            assert np.all(ref.qddot_d == 0.0)
        else:
            np.testing.assert_allclose(ref.qddot_d, (ref.qdot_d - prev) / h, atol=1e-9)
        prev = ref.qdot_d.copy()
        expect_q_d = expect_q_d + h * ref.qdot_d
        # measured positions wander away from the reference; the reference does not follow them
        q_meas = q_meas + rng.normal(size=q0.shape) * 0.05
        qdot_meas = rng.normal(size=q0.shape)
    assert np.abs(layer.q_d - expect_q_d).max() < 1e-12


@dims
def test_outer_layer_adaptive_gain_inputs(p):
    """The adaptive χ is fed ‖q_d − q̂‖ and ‖q̂̇‖ per robot (at step 1, where q_d has moved off q̂)."""
    q0, obs = scene_with_obstacles(p)
    qt, qdt = target(p)
    h = 0.01
    cfg = make_cfg(chi=ChiConfig(mode="adaptive"))
    layer = OuterLayer(cfg, h)
    layer.reset(q0)
    layer.step(q0, np.zeros_like(q0), qt, qdt, obs)  # q_d(0) = q̂(0) = q0
    q_d1 = layer.q_d
    rng = np.random.default_rng(4)
    q_meas = q0 + rng.normal(size=q0.shape) * 0.2
    qdot_meas = rng.normal(size=q0.shape)
    ref = layer.step(q_meas, qdot_meas, qt, qdt, obs)
    np.testing.assert_array_equal(ref.q_d, q_d1)
    e_n = np.linalg.norm(q_d1 - q_meas, axis=-1)
    v_n = np.linalg.norm(qdot_meas, axis=-1)
    expect, _ = nsb_velocity(q_d1, qt, qdt, obs, cfg, e_n, v_n)
    np.testing.assert_allclose(ref.qdot_d, expect, atol=1e-12)
    wrong, _ = nsb_velocity(q_d1, qt, qdt, obs, cfg, np.zeros_like(e_n), v_n)
    assert not np.allclose(ref.qdot_d, wrong)  # the gain inputs matter here


@dims
def test_outer_layer_measured_mode(p):
    q0 = generic_q(p)
    qt, qdt = target(p)
    h = 0.01
    cfg_ref = make_cfg()
    cfg_meas = dataclasses.replace(cfg_ref, evaluate_on="measured")
    ref_layer, meas_layer = OuterLayer(cfg_ref, h), OuterLayer(cfg_meas, h)
    ref_layer.reset(q0)
    meas_layer.reset(q0)
    obs = no_obstacle(p)
    qdot = np.zeros_like(q0)
    # step 0: q_d = q, both modes agree
    r0 = ref_layer.step(q0, qdot, qt, qdt, obs)
    m0 = meas_layer.step(q0, qdot, qt, qdt, obs)
    np.testing.assert_allclose(m0.qdot_d, r0.qdot_d, atol=1e-14)
    # step 1: the robots have not moved (q = q0) but q_d has: the modes differ
    r1 = ref_layer.step(q0, qdot, qt, qdt, obs)
    m1 = meas_layer.step(q0, qdot, qt, qdt, obs)
    np.testing.assert_allclose(m1.q_d, q0 + h * m0.qdot_d, atol=1e-12)  # still integrated
    e_n = np.linalg.norm(m1.q_d - q0, axis=-1)
    at_meas, errs = nsb_velocity(q0, qt, qdt, obs, cfg_meas, e_n, np.zeros_like(e_n))
    np.testing.assert_allclose(m1.qdot_d, at_meas, atol=1e-12)
    np.testing.assert_allclose(m1.errors.radius, errs.radius, atol=1e-12)
    np.testing.assert_allclose(m1.qddot_d, (m1.qdot_d - m0.qdot_d) / h, atol=1e-9)
    assert np.abs(m1.qdot_d - r1.qdot_d).max() > 1e-4
    # measured mode at the unchanged measured positions repeats step 0's velocity
    np.testing.assert_allclose(m1.qdot_d, m0.qdot_d, atol=1e-12)


# ---------------------------------------------------------------- per-batch-row targets

def _per_row_target_case(p, mode):
    """B = n = 5 batch rows, each with its own target position and velocity ((B, p))."""
    rng = np.random.default_rng(11 + p)
    Bq = N
    q = rng.normal(size=(Bq, N, p)) * 4.0
    qt = rng.normal(size=(Bq, p))
    qdt = rng.normal(size=(Bq, p))
    cfg = make_cfg(target_feedforward=mode)
    zeros = np.zeros((Bq, N))
    got, _ = nsb_velocity(q, qt, qdt, None, cfg, zeros, zeros)
    for b in range(Bq):
        one, _ = nsb_velocity(q[b:b + 1], qt[b], qdt[b], None, cfg, zeros[:1], zeros[:1])
        np.testing.assert_allclose(got[b], one[0], atol=1e-9)


@dims
def test_per_row_target_without_feedforward(p):
    """radius_task accepts a (B, p) target: each batch row uses its own."""
    _per_row_target_case(p, "none")


@dims
@pytest.mark.parametrize("mode", ["radial", "translation"])
def test_per_row_target_velocity_feedforward(p, mode):
    """A (B, p) target velocity feeds each batch row its own velocity."""
    _per_row_target_case(p, mode)
