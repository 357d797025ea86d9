"""The MuJoCo plant: unit-mass robots are the semi-implicit double integrator; disturbance and clipping signs."""

import mujoco
import numpy as np
import pytest

from nsb_mujoco.sim.model import build_model
from nsb_mujoco.scenario import load_scenario
from nsb_mujoco.sim import simulate


@pytest.mark.parametrize("name", ["paper_case1_2d", "paper_case2_3d"])
def test_unit_mass_plant_is_the_semi_implicit_double_integrator(name):
    sc = load_scenario(name)
    sm = build_model(sc)
    m, d = sm.model, mujoco.MjData(sm.model)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    np.testing.assert_array_equal(d.qpos, sc.initial_positions.reshape(-1))  # frames add nothing to qpos
    rng = np.random.default_rng(0)
    x, v, h = d.qpos.copy(), d.qvel.copy(), m.opt.timestep
    for _ in range(500):
        u = rng.uniform(-90, 90, m.nu)
        tau_d = rng.normal(size=m.nv)
        d.ctrl[:] = u
        d.qfrc_applied[:] = -tau_d
        mujoco.mj_step(m, d)
        v = v + h * (u - tau_d)  # q̈ = τ − τ^d with M = 1
        x = x + h * v
        np.testing.assert_allclose(d.qvel, v, rtol=0, atol=1e-12)
        np.testing.assert_allclose(d.qpos, x, rtol=0, atol=1e-12)


def test_mass_from_the_scenario_scales_the_acceleration():
    sc = load_scenario("paper_case1_2d", ["robots.mass=[1, 2, 4, 1, 1]"])
    m = build_model(sc).model
    d = mujoco.MjData(m)
    d.ctrl[:] = 8.0
    mujoco.mj_forward(m, d)
    np.testing.assert_allclose(d.qacc.reshape(5, 2)[:, 0], [8, 4, 2, 8, 8])


class ZeroForce:
    name = "zero"

    def reset(self, batch, n, p, dt):
        pass

    def __call__(self, x):
        return np.zeros_like(x.q)


class ConstantForce(ZeroForce):
    name = "constant"

    def __call__(self, x):
        return np.full_like(x.q, 150.0)


def test_disturbance_enters_with_the_plant_sign():
    # M q̈ + τ^d = τ: a positive τ^d with no control accelerates the robots towards −x
    sc = load_scenario("paper_case1_2d", ["disturbance=[{kind: constant, value: [2, -1]}]"])
    traj = simulate(sc, ZeroForce(), duration=1.0)
    q, t = traj.q[0], traj.t
    shift = q[-1] - q[0]
    T = t[-1]
    np.testing.assert_allclose(shift[:, 0], -0.5 * 2 * T ** 2, rtol=2e-3)
    np.testing.assert_allclose(shift[:, 1], +0.5 * 1 * T ** 2, rtol=2e-3)
    np.testing.assert_allclose(traj.disturbance[0, 10], np.tile([2.0, -1.0], (5, 1)))


def test_commanded_and_applied_forces_are_both_logged():
    sc = load_scenario("paper_case1_2d", ["disturbance=[]"])
    traj = simulate(sc, ConstantForce(), duration=0.01)
    assert np.all(traj.tau_cmd[0] == 150.0)
    assert np.all(traj.tau_applied[0] == 100.0)  # clipped to ctrlrange by MuJoCo


def test_target_mocap_follows_the_motion():
    sc = load_scenario("paper_case2_3d")
    traj = simulate(sc, ZeroForce(), duration=0.5)
    t = traj.t
    want = np.stack([0.1 * t, 3 + 0.1 * t, np.sin(0.1 * t)], axis=1)
    np.testing.assert_allclose(traj.target, want, atol=1e-12)
