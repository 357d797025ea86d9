"""The options beyond the printed laws (default off), each on hand-computed inputs and on the failure it
cures: anti_windup, leakage, rho_max and rbf_input (controllers); robot_avoidance and centroid_task (outer
layer). The relative RBF input's features are checked in test_controllers, each option against the oracle
in test_oracle."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from nsb_mujoco.core.controllers import ControlInput, make_controller
from nsb_mujoco.core.metrics import verdict
from nsb_mujoco.errors import ScenarioError
from nsb_mujoco.scenario import load_scenario
from nsb_mujoco.sim import simulate

DT = 0.001
GOLDEN = json.loads((Path(__file__).parent / "data" / "default_bench_metrics.json").read_text())["metrics"]


def golden(scenario, controller):
    return next(m for m in GOLDEN if m["scenario"] == scenario and m["controller"] == controller)


def one_robot(e, edot):
    """A (1, 1, 2) input with tracking errors e, edot about a reference at rest at (0.3, −0.4)."""
    q_d = np.array([[[0.3, -0.4]]])
    zero = np.zeros_like(q_d)
    return ControlInput(0.0, q_d - np.array(e, float), zero - np.array(edot, float), q_d, zero, zero)


def made(name, ctrlrange=(-5.0, 5.0), **options):
    c = make_controller(name, options)
    c.set_actuator_range(ctrlrange)
    c.setup(1, 1, 2, DT)
    return c


# ---------------------------------------------------------------- the laws, by hand

@pytest.mark.parametrize("name", ["irpd_smc", "rpd_smc", "apd_smc", "asmc"])
def test_conditional_anti_windup_learns_only_on_axes_inside_the_range(name):
    """Axis 0's error commands far beyond ±5 N, axis 1's a small force: only axis 1's estimate moves."""
    x = one_robot((50.0, 0.01), (0.0, 0.0))
    printed, guarded = made(name), made(name, anti_windup="conditional")
    tau = printed(x)[0, 0]
    np.testing.assert_array_equal(guarded(x)[0, 0], tau)  # the command itself is the printed law's
    assert abs(tau[0]) > 5.0 and abs(tau[1]) < 5.0
    start = made(name).memory[0, 0]  # Ŵ(0) or ρ̂(0)
    moved = printed.memory[0, 0] != start
    assert moved[..., 0].any() and moved[..., 1].any()  # the printed law learns on both axes
    np.testing.assert_array_equal(guarded.memory[0, 0][..., 0], start[..., 0])  # clipped axis: no update
    np.testing.assert_array_equal(guarded.memory[0, 0][..., 1], printed.memory[0, 0][..., 1])


def test_leakage_pulls_the_adaptive_gain_back_to_its_start():
    """ρ̂ ← ρ̂ + dt μ (|s| − σ_m (ρ̂ − ρ̂_0)): from ρ̂ = ρ̂_0 the first step is the printed one; then leakage acts."""
    x = one_robot((0.5, -1.5), (-0.2, 0.7))
    c = made("apd_smc", ctrlrange=(-100, 100), leakage=0.5)
    s = np.array([-0.2 + 4 * 0.5, 0.7 + 4 * -1.5])
    rho = np.full(2, 0.1)
    for _ in range(3):
        c(x)
        rho = rho + DT * 2.0 * (np.abs(s) - 0.5 * (rho - 0.1))
        np.testing.assert_allclose(c.memory[0, 0, 0], rho, rtol=1e-12)
    assert (rho < 0.1 + 3 * DT * 2.0 * np.abs(s)).all()  # below the printed law's


def test_leakage_decays_the_network_weights():
    x = one_robot((0.5, -1.5), (-0.2, 0.7))
    printed, leaky = made("irpd_smc", ctrlrange=(-100, 100)), made("irpd_smc", ctrlrange=(-100, 100), leakage=0.3)
    printed(x), leaky(x)
    W1 = printed.memory[0, 0].copy()
    np.testing.assert_array_equal(leaky.memory[0, 0], W1)  # Ŵ(0) = 0: nothing to leak yet
    printed(x), leaky(x)
    np.testing.assert_allclose(leaky.memory[0, 0], printed.memory[0, 0] - DT * 2.0 * 0.3 * W1, rtol=1e-12)


@pytest.mark.parametrize("name", ["apd_smc", "asmc"])
def test_rho_max_bounds_the_adaptive_gain(name):
    x = one_robot((3.0, -2.0), (1.0, 1.0))
    c = made(name, ctrlrange=(-1e3, 1e3), mu=500.0, rho_max=0.8)
    for _ in range(20):
        c(x)
    np.testing.assert_array_equal(c.memory[0, 0, 0], [0.8, 0.8])
    free = made(name, ctrlrange=(-1e3, 1e3), mu=500.0)
    for _ in range(20):
        free(x)
    assert (free.memory[0, 0, 0] > 5.0).all()


def test_bad_option_words_are_named():
    with pytest.raises(ScenarioError, match=r"anti_windup: expected one of none, conditional, got 'always'"):
        make_controller("irpd_smc", {"anti_windup": "always"})
    with pytest.raises(ScenarioError, match="rho_max"):
        make_controller("irpd_smc", {"rho_max": 3.0})  # the network laws have no ρ̂
    with pytest.raises(ScenarioError, match="anti_windup"):
        make_controller("pd_smc", {"anti_windup": "conditional"})  # nothing to wind up


# ---------------------------------------------------------------- the failures they cure

def final(name, controller, overrides=()):
    return simulate(load_scenario(name, list(overrides)), controller, log_every=1000).metrics[0]


def test_conditional_anti_windup_cures_irpd_smc_at_the_actuator_bound():
    """±5 N against a 4.5 N disturbance: the printed IRPD-SMC ends hundreds of metres off; conditional
    integration succeeds within 5 mm."""
    printed = final("saturated_near_bound_2d", "irpd_smc")
    assert printed["success"] is False and printed["tracking_final"] > 10.0
    cured = final("saturated_near_bound_2d", "irpd_smc", ["controller.anti_windup=conditional"])
    assert cured["success"] is True, cured["failure"]
    assert cured["tracking_final"] < 0.005


def test_leakage_keeps_apd_smc_torque_bounded_under_noise():
    printed = golden("paper_case2_3d", "apd_smc")
    assert printed["torque_final"] > 100.0  # ρ̂ grows without bound under the noise
    # Case 2's robots 1 and 5 still collide (the tasks leave the shape free: test_verdicts); the gains are the point
    cured = final("paper_case2_3d", "apd_smc", ["controller.leakage=0.1", "success.collisions=allow"])
    assert cured["torque_final"] < 30.0
    assert cured["success"] is True, cured["failure"]


def test_the_relative_rbf_input_keeps_irpd_smc_accurate_far_from_the_origin():
    """Case 2's formation travels 28 m from the origin: with q_d in its input the network's features fade
    (centres in [−3, 3]); relative to the target they do not."""
    printed = golden("paper_case2_3d", "irpd_smc")["tracking_final"]
    relative = final("paper_case2_3d", "irpd_smc", ["controller.rbf_input=relative", "success.collisions=allow"])
    assert relative["tracking_final"] < 0.5 * printed
    assert relative["success"] is True, relative["failure"]


def centroid_offset(trajectory):
    q, target = trajectory.arrays["q"][0], trajectory.arrays["target"]
    return np.linalg.norm(q.mean(axis=1) - target, axis=-1)


def test_the_centroid_task_gathers_case_2_around_the_target():
    sc = load_scenario("paper_case2_3d", ["duration=40"])
    printed = centroid_offset(simulate(sc, "irpd_smc"))
    assert printed[-1] > 2.0  # the six robots gather on one side
    with_task = simulate(load_scenario("paper_case2_3d", ["outer.centroid_task.gain=2.0"]), "irpd_smc")
    offset = centroid_offset(with_task)
    assert offset[-1] < 0.3
    assert with_task.metrics[0]["success"] is True, with_task.metrics[0]["failure"]
    q = with_task.arrays["q"][0, -1]  # the octahedron: each robot's opposite lies through the target
    gaps = np.linalg.norm(q[:, None] - q[None], axis=-1)
    assert np.sort(gaps.max(axis=1)) == pytest.approx(np.full(6, 10.0), abs=0.3)


def test_robot_avoidance_keeps_case_2_robots_apart():
    assert golden("paper_case2_3d", "irpd_smc")["robot_separation_min"] < 0.01  # 4 mm without it
    m = final("paper_case2_3d", "irpd_smc", ["outer.robot_avoidance.distance=1.0"])
    assert m["robot_separation_min"] >= 0.9
    assert m["success"] is True, m["failure"]


def test_robot_avoidance_pushes_a_close_pair_apart_along_their_line():
    """Two robots 0.2 m apart on the ring, d_r = 1: their desired velocities separate them along q_i − q_j
    (symmetric about the target, so the pair row is the only asymmetry)."""
    from rows import nsb_velocity

    from nsb_mujoco.scenario import OuterConfig, ChiConfig

    cfg = OuterConfig(R=5.0, d=2.0, l=5.0, ring_order=np.arange(3), ring_jacobian="gradient",
                      ring_gain=np.full(3, 2.0), radius_gain=np.full(3, 2.0), chi=ChiConfig(mode="constant", value=3.0),
                      evaluate_on="reference", target_feedforward="none")
    q = np.array([[[5.0, 0.1], [5.0, -0.1], [-5.0, 0.0]]])
    off, _ = nsb_velocity(q, np.zeros(2), np.zeros(2), None, cfg, np.zeros((1, 3)), np.zeros((1, 3)))
    on, _ = nsb_velocity(q, np.zeros(2), np.zeros(2), None, OuterConfig(**{**cfg.__dict__, "robot_distance": 1.0}),
                         np.zeros((1, 3)), np.zeros((1, 3)))
    rhat = np.array([0.0, 1.0])
    # one active row J = [r̂ᵀ, −r̂ᵀ, 0] (‖J‖² = 2): J q̇_d = χ f̃ exactly, f̃ = 1 − 0.2
    assert (on[0, 0] - on[0, 1]) @ rhat == pytest.approx(3.0 * 0.8, rel=1e-9)
    assert abs((off[0, 0] - off[0, 1]) @ rhat - 2.4) > 1.0  # without it the ring task sets the rate (124 m/s)
    change = on[0] - off[0]
    np.testing.assert_allclose(change[:2, 0], 0.0, atol=1e-12)  # along r̂ only ...
    np.testing.assert_allclose(change[0], -change[1], atol=1e-12)  # ... equal and opposite
    np.testing.assert_array_equal(change[2], 0.0)  # the third robot is not in the pair


def test_separation_enters_the_verdict_only_with_robot_avoidance():
    params = {"tracking_tolerance": 1.0, "radius_tolerance": 1.0, "spacing_tolerance": 1.0, "minimum_clearance": 1.5,
              "minimum_separation": 0.75, "final_separation": 0.0, "forbid_collisions": 1}
    worst = {key: (0.0, 0) for key in ("tracking", "radius", "spacing")}
    close = {"obstacle_clearance_min": None, "robot_separation_min": 0.5}
    assert verdict(close, worst, params, 0.001, False) == {
        "success": False, "failure": "robot separation 0.5 m < 0.75 m (robot avoidance distance − separation margin)"}
    assert verdict(close, worst, {**params, "minimum_separation": 0.0}, 0.001, False)["success"] is True
    sc = load_scenario("paper_case2_3d", ["outer.robot_avoidance.distance=1.2"])
    assert sc.success.minimum_separation == pytest.approx(0.9)
    assert load_scenario("paper_case2_3d").success.minimum_separation == 0.0


@pytest.mark.parametrize("override, message", [
    ("outer.robot_avoidance={}", r"outer\.robot_avoidance\.distance: missing required key"),
    ("outer.robot_avoidance.distance=-1", r"outer\.robot_avoidance\.distance"),
    ("outer.centroid_task.rate=2", r"outer\.centroid_task\.rate: unknown key"),
    ("success.separation_margin=0.1", r"success\.separation_margin: applies only with outer\.robot_avoidance"),
    ("success.final_separation=-0.5", r"success\.final_separation: "),
    ("success.final_separation=near", r"success\.final_separation: "),
])
def test_bad_outer_options_are_named(override, message):
    with pytest.raises(ScenarioError, match=message):
        load_scenario("paper_case2_3d", [override])


def test_an_empty_centroid_section_takes_the_default_gain():
    assert load_scenario("paper_case2_3d", ["outer.centroid_task={}"]).outer.centroid_gain == 2.0
    assert load_scenario("paper_case2_3d").outer.centroid_gain == 0.0
    assert math.isclose(load_scenario("paper_case2_3d", ["outer.centroid_task.gain=0.5"]).outer.centroid_gain, 0.5)
