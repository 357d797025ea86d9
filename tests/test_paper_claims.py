"""The paper's Case 1 claims (the paper's qualitative results) on the full 80 s run, and Case 2 / obstacle claims on shortened runs."""

import json

import numpy as np
import pytest

from nsb_mujoco.bench import plan, run_bench
from nsb_mujoco.run import run_scenario
from nsb_mujoco.scenario import load_scenario


@pytest.fixture(scope="module")
def case1(tmp_path_factory):
    """The full 80 s Case 1 for all five controllers, through the bench; claims read from summary.json."""
    out = tmp_path_factory.mktemp("case1")
    result = run_bench(plan(["paper_case1_2d"], "all"), out, workers=2, figures=False)
    assert result.failed == 0
    summary = json.loads((out / "summary.json").read_text())
    return {e["controller"]: {k: v["mean"] for k, v in e["metrics"].items() if k != "diverged"}
            | {"diverged": e["metrics"]["diverged"]["any"]} for e in summary}


def test_irpd_smc_reaches_near_zero_error_despite_the_constant_disturbance(case1):
    m = case1["irpd_smc"]
    assert not m["diverged"]
    assert m["tracking_final"] < 0.005
    assert m["spacing_error_final"] < 0.01
    assert m["torque_final"] < 3.0
    # at the end the command cancels the 2 N disturbance (the only force left)
    assert m["torque_final"] > 1.9


def test_pd_smc_keeps_a_steady_state_error(case1):
    assert case1["pd_smc"]["tracking_final"] > 5 * case1["irpd_smc"]["tracking_final"]
    assert case1["pd_smc"]["tracking_final"] > 0.01


def test_adaptive_baselines_sit_in_between(case1):
    for name in ("apd_smc", "asmc"):
        assert case1["irpd_smc"]["tracking_final"] < case1[name]["tracking_final"] < case1["pd_smc"]["tracking_final"]


def test_robots_end_on_the_circle_with_a_small_lag(case1):
    for m in case1.values():
        assert m["radius_error_final"] < 0.2  # lag behind the 0.1 m/s target, no feed-forward


def test_irpd_smc_initial_peak_below_rpd_smc(case1):
    irpd, rpd = case1["irpd_smc"]["torque_peak"], case1["rpd_smc"]["torque_peak"]
    assert irpd < 0.7 * rpd
    # the RBF network learns the constant disturbance: RPD-SMC also ends with zero error
    assert case1["rpd_smc"]["tracking_final"] < 0.005


def test_target_feedforward_reduces_or_removes_the_radial_lag():
    def lag(feedforward):
        sc = load_scenario("paper_case1_2d", [f"outer.target_feedforward={feedforward}", "duration=30"])
        return run_scenario(sc, "irpd_smc").metrics["radius_error_final"]

    without, radial, translation = lag("none"), lag("radial"), lag("translation")
    assert without > 0.05  # the paper's outer layer lags behind the 0.1 m/s target
    # the radial J_3⁺J_3(1 ⊗ q̇_t) is partly undone by the ring task's projection: it only reduces the lag
    assert radial < 0.7 * without
    # the whole target velocity lies in the null space of J_2 and removes it
    assert translation < 0.1 * without


def test_obstacle_on_the_path_is_avoided_and_the_formation_recovers():
    sc = load_scenario("obstacle_path_2d", ["duration=30"])
    m = run_scenario(sc, "irpd_smc").metrics
    d = sc.outer.d
    assert m["safety_violation_time"] > 0  # task 1 really fires ...
    assert m["obstacle_clearance_min"] > 0.85 * d  # ... and keeps the robot near the safety distance
    assert m["spacing_error_final"] < 0.01
    # without task 1 (a tiny d) the robot runs much closer to the obstacle
    blind = run_scenario(load_scenario("obstacle_path_2d", ["duration=30", "outer.d=0.01"]), "irpd_smc").metrics
    assert blind["obstacle_clearance_min"] < 0.7 * m["obstacle_clearance_min"]


def test_case2_reaches_the_ring_on_the_sphere_despite_noise():
    """The octahedral ring: the ring's six edges reach l = √2 R on the sphere of
    radius R. (The ring alone does not make an octahedron: the robots may gather on one side.)"""
    sc = load_scenario("paper_case2_3d", ["duration=40"])
    r = run_scenario(sc, "irpd_smc")
    m = r.metrics
    assert not m["diverged"]
    assert m["spacing_error_final"] < 0.1 and m["radius_error_final"] < 0.3
    q = r.trajectory.q[0, -1]
    target = r.trajectory.target[-1]
    np.testing.assert_allclose(np.linalg.norm(q - target, axis=1), 5.0, atol=0.4)
    edges = np.linalg.norm(q - np.roll(q, 1, axis=0), axis=1)  # index ring order in 3D
    np.testing.assert_allclose(edges, np.sqrt(2) * 5.0, atol=0.3)
