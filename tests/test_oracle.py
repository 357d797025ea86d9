"""The package's row functions against the oracle (tests/oracle: dense numpy, written independently):
each controller's law over several steps, the NSB composition with every option, the loop's integrated
reference, the per-step errors of a logged run."""

import math

import numpy as np
import pytest
from oracle import controllers as oracle_laws
from oracle.metrics import obstacle_distances, radius_errors, spacing_errors
from oracle.nsb import OuterLayer
from oracle.nsb import nsb_velocity as oracle_nsb
from rows import ReferenceStages
from rows import nsb_velocity as package_nsb

from nsb_mujoco.core.controllers import CONTROLLERS, ControlInput, make_controller
from nsb_mujoco.core.metrics import error_series
from nsb_mujoco.scenario import ChiConfig, OuterConfig, load_scenario
from nsb_mujoco.sim import simulate


@pytest.mark.parametrize("p", [2, 3])
@pytest.mark.parametrize("name", list(CONTROLLERS))
@pytest.mark.parametrize("switch", ["tanh", "sign"])
def test_each_law_matches_the_oracle_over_steps(name, p, switch):
    B, n, dt = 3, 4, 0.002
    controller = make_controller(name, {"switch": switch})
    controller.setup(B, n, p, dt)
    g = controller.gains
    state = oracle_laws.start_state(name, g, B, n, p)
    rng = np.random.default_rng(7 + p)
    for _ in range(12):
        arrays = [rng.normal(size=(B, n, p)) * scale for scale in (1.0, 2.0, 4.0, 1.0, 0.5)]
        x = ControlInput(0.0, *arrays)
        ours, theirs = controller(x), oracle_laws.STEPS[name](g, x, state, dt)
        np.testing.assert_allclose(ours, theirs, rtol=1e-11, atol=1e-12)
    if state is not None:  # the adapted weights or gains too
        np.testing.assert_allclose(controller.memory.reshape(state.shape), state, rtol=1e-11, atol=1e-13)


OPTIONS = {
    "irpd_smc": {"anti_windup": "conditional", "leakage": 0.3, "rbf_input": "relative"},
    "rpd_smc": {"anti_windup": "conditional", "leakage": 0.3, "rbf_input": "relative"},
    "apd_smc": {"anti_windup": "conditional", "leakage": 0.3, "rho_max": 0.12},
    "asmc": {"anti_windup": "conditional", "leakage": 0.3, "rho_max": 0.12},
}


@pytest.mark.parametrize("p", [2, 3])
@pytest.mark.parametrize("name", list(OPTIONS))
def test_each_law_with_its_adaptation_options_matches_the_oracle(name, p):
    """anti_windup against a ±6 N range some commands exceed, leakage, rho_max or the relative RBF input."""
    B, n, dt, bounds = 3, 4, 0.002, (-6.0, 6.0)
    controller = make_controller(name, OPTIONS[name])
    controller.set_actuator_range(bounds)
    controller.setup(B, n, p, dt)
    g = controller.gains
    state = oracle_laws.start_state(name, g, B, n, p)
    rng = np.random.default_rng(11 + p)
    clipped = 0
    for _ in range(12):
        arrays = [rng.normal(size=(B, n, p)) * scale for scale in (1.0, 2.0, 4.0, 1.0, 0.5)]
        target, velocity = rng.normal(size=(B, p)) * 3.0, rng.normal(size=(B, p))
        x = ControlInput(0.0, *arrays, target, velocity)
        ours, theirs = controller(x), oracle_laws.STEPS[name](g, x, state, dt, bounds)
        np.testing.assert_allclose(ours, theirs, rtol=1e-11, atol=1e-12)
        clipped += (np.abs(theirs) > 6.0).sum()
    assert 0 < clipped < 12 * B * n * p  # some axes learn, some do not
    np.testing.assert_allclose(controller.memory.reshape(state.shape), state, rtol=1e-11, atol=1e-13)


def test_the_relative_rbf_input_needs_the_target():
    controller = make_controller("irpd_smc", {"rbf_input": "relative"})
    controller.setup(1, 2, 2, 0.01)
    zeros = np.zeros((1, 2, 2))
    with pytest.raises(ValueError, match="rbf_input relative needs the target"):
        controller(ControlInput(0.0, zeros, zeros, zeros, zeros, zeros))


def _outer(n, p, **kw):
    rng = np.random.default_rng(n + p)
    base = dict(R=5.0, d=2.0, l=2 * 5.0 * math.sin(math.pi / n), ring_order=rng.permutation(n),
                ring_jacobian="gradient", ring_gain=rng.uniform(1, 3, n), radius_gain=rng.uniform(1, 3, n),
                chi=ChiConfig(mode="adaptive"), evaluate_on="reference", target_feedforward="none")
    base.update(kw)
    return OuterConfig(**base)


def _scene(B, n, p, m, seed):
    """Robots around a target, obstacles at the robots' sides so that some robots are inside d of one or two."""
    rng = np.random.default_rng(seed)
    target, velocity = rng.normal(size=(B, p)), rng.normal(size=(B, p))
    q = target[:, None] + rng.normal(size=(B, n, p)) * 4.0
    obstacles = np.empty((B, m, p))
    for o in range(m):
        obstacles[:, o] = q[:, o % n] + rng.normal(size=(B, p)) * 0.9
    return q, target, velocity, obstacles


CASES = {
    "gradient": {},
    "paper_ring": {"ring_jacobian": "paper"},
    "radial_feedforward": {"target_feedforward": "radial"},
    "translation_feedforward": {"target_feedforward": "translation"},
    "constant_chi": {"chi": ChiConfig(mode="constant", value=1.7)},
    "tight_chi_bounds": {"chi": ChiConfig(mode="adaptive", min=1.3, max=2.0)},
    "centroid_task": {"centroid_gain": 1.5},
    "centroid_with_feedforward": {"centroid_gain": 2.0, "target_feedforward": "radial"},
    "robot_avoidance": {"robot_distance": 5.0},
    "robot_avoidance_constant_chi": {"robot_distance": 5.0, "chi": ChiConfig(mode="constant", value=1.7)},
    "every_option": {"robot_distance": 5.0, "centroid_gain": 2.0, "ring_jacobian": "paper"},
}


@pytest.mark.parametrize("p", [2, 3])
@pytest.mark.parametrize("case", list(CASES))
@pytest.mark.parametrize("m", [0, 1, 3])
def test_task_velocity_matches_the_dense_composition(case, p, m):
    B, n = 4, 6
    cfg = _outer(n, p, **CASES[case])
    q, target, velocity, obstacles = _scene(B, n, p, m, seed=m + 10 * p)
    rng = np.random.default_rng(3)
    e_norm, speed = rng.uniform(0.05, 0.5, (B, n)), rng.uniform(0.1, 2.0, (B, n))
    ours, our_errors = package_nsb(q, target, velocity, obstacles, cfg, e_norm, speed)
    theirs, their_errors = oracle_nsb(q, target, velocity, obstacles, cfg, e_norm, speed)
    if m:
        assert (their_errors.obstacle > 0).any()  # task 1 acts somewhere
    if cfg.robot_distance:  # several pairs inside d_r, sharing robots: the joint solve is exercised
        gaps = np.linalg.norm(q[:, :, None] - q[:, None], axis=-1) + np.eye(n) * 1e9
        assert ((gaps < cfg.robot_distance).sum(axis=(1, 2)) >= 4).any()  # two pairs (each counted twice)
    np.testing.assert_allclose(ours, theirs, rtol=1e-8, atol=1e-9)
    for a, b in zip(our_errors, their_errors):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("p", [2, 3])
def test_a_ring_over_some_robots_leaves_the_others_still(p):
    """Robots lost: the ring covers the others; the lost ones get zero velocity and zero task errors."""
    B, n = 3, 6
    members = np.array([4, 0, 5, 2])
    cfg = _outer(n, p, ring_order=members, ring_gain=np.array([2.0, 1.0, 3.0, 1.5]),
                 l=2 * 5.0 * math.sin(math.pi / 4))
    q, target, velocity, obstacles = _scene(B, n, p, 2, seed=5)
    zeros = np.zeros((B, n))
    ours, our_errors = package_nsb(q, target, velocity, obstacles, cfg, zeros + 0.2, zeros + 1.0)
    theirs, their_errors = oracle_nsb(q, target, velocity, obstacles, cfg, zeros + 0.2, zeros + 1.0)
    np.testing.assert_allclose(ours, theirs, rtol=1e-8, atol=1e-9)
    assert not ours[:, [1, 3]].any() and not our_errors.radius[:, [1, 3]].any()
    for a, b in zip(our_errors, their_errors):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("p", [2, 3])
def test_a_singular_ring_takes_the_pseudoinverse(p):
    """Robots on a line (2D: collinear; the ring's Gram matrix loses rank): the least-squares velocity."""
    B, n = 2, 5
    cfg = _outer(n, p, ring_order=np.arange(n))
    q = np.zeros((B, n, p))
    q[:, :, 0] = np.arange(n) * 1.5 + 2.0
    target = np.zeros((B, p))
    ours, _ = package_nsb(q, target, target, None, cfg, np.zeros((B, n)), np.zeros((B, n)))
    theirs, _ = oracle_nsb(q, target, target, None, cfg, np.zeros((B, n)), np.zeros((B, n)))
    assert np.isfinite(ours).all()
    np.testing.assert_allclose(ours, theirs, rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize("mode", ["reference", "measured"])
def test_the_loops_reference_matches_the_oracles(mode):
    p, n, B, h = 3, 6, 2, 0.01
    cfg = _outer(n, p, evaluate_on=mode)
    q0, target, velocity, obstacles = _scene(B, n, p, 2, seed=9)
    ours, theirs = ReferenceStages(cfg, h), OuterLayer(cfg, h)
    ours.reset(q0)
    theirs.reset(q0)
    rng = np.random.default_rng(1)
    q_meas, qdot_meas = q0.copy(), np.zeros_like(q0)
    for k in range(6):
        a = ours.step(q_meas, qdot_meas, target + k * h * velocity, velocity, obstacles)
        b = theirs.step(q_meas, qdot_meas, target + k * h * velocity, velocity, obstacles)
        for x, y in zip(a[:3], b[:3]):
            np.testing.assert_allclose(x, y, rtol=1e-8, atol=1e-9)
        q_meas = q_meas + rng.normal(size=q0.shape) * 0.05
        qdot_meas = rng.normal(size=q0.shape)


def test_error_series_of_a_run_match_the_oracle():
    sc = load_scenario("obstacle_path_2d", ["duration=3"])
    run = simulate(sc, "pd_smc", log_every=1).row(0)
    ours = error_series(run, R=sc.outer.R, l=sc.outer.l, order=sc.outer.ring_order)
    np.testing.assert_allclose(ours["tracking"], np.linalg.norm(run["q_d"] - run["q"], axis=-1), atol=1e-12)
    np.testing.assert_allclose(ours["velocity"], np.linalg.norm(run["qdot_d"] - run["qdot"], axis=-1), atol=1e-12)
    np.testing.assert_allclose(ours["radius"], radius_errors(run["q"], run["target"], sc.outer.R), atol=1e-12)
    np.testing.assert_allclose(ours["spacing"], spacing_errors(run["q"], sc.outer.ring_order, sc.outer.l),
                               atol=1e-12)
    np.testing.assert_allclose(ours["clearance"], obstacle_distances(run["q"], run["obstacles"]).min(axis=(1, 2)),
                               atol=1e-12)
    assert ours["clearance"][0] > 3.0 and ours["clearance"].min() < 2.2  # the obstacle is on the path
