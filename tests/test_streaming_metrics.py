"""Metrics summed while running equal the oracle's metrics of the full log; decimated logs."""

import numpy as np
import pytest
from oracle.metrics import compute_metrics

from nsb_mujoco.core.metrics import METRIC_KEYS
from nsb_mujoco.scenario import load_scenario
from nsb_mujoco.sim import default_log_every, simulate


def from_log(traj, sc, b):
    return compute_metrics(traj.row(b), R=sc.outer.R, l=sc.outer.l, d=sc.outer.d, order=sc.outer.ring_order,
                           ctrlrange=sc.ctrlrange, dt=traj.meta["dt"], duration=traj.meta["duration"],
                           diverged=traj.diverged_step[b] >= 0, tolerances=sc.success,
                           robot_radius=sc.robot_radius, obstacle_radii=[o.radius for o in sc.obstacles],
                           t_end=(traj.steps - 1) * traj.meta["dt"])


def assert_same(a, b):
    for key in METRIC_KEYS:
        if a[key] is None or isinstance(a[key], bool):
            assert a[key] == b[key], key
        else:
            assert a[key] == pytest.approx(b[key], rel=1e-9, abs=1e-12), key


@pytest.mark.parametrize("name, overrides", [
    ("obstacle_path_2d", ["duration=4", "robots.initial_positions.0=[4.8, 9.0]"]),  # starts inside d
    ("saturated_case1_2d", ["duration=3"]),  # clipped commands
    ("paper_case2_3d", ["duration=2"]),  # noise
    ("paper_case1_2d", ["duration=12", "outer.target_feedforward=translation"]),  # settles
])
def test_accumulated_metrics_equal_the_full_log(name, overrides):
    sc = load_scenario(name, overrides)
    traj = simulate(sc, "irpd_smc", seeds=[0, 1], log_every=1)
    for b in range(2):
        assert_same(traj.metrics[b], from_log(traj, sc, b))
    if name == "obstacle_path_2d":
        assert traj.metrics[0]["safety_violation_time"] > 0
    if name == "saturated_case1_2d":
        assert traj.metrics[0]["saturation_fraction"] > 0
    if name == "paper_case1_2d":
        assert traj.metrics[0]["settling_time"] is not None


def test_a_diverged_run_is_cut_at_its_step_and_has_no_final_window():
    sc = load_scenario("paper_case1_2d", ["controller.k_a=1e6", "divergence.velocity=5", "duration=3"])
    traj = simulate(sc, "irpd_smc", log_every=1)
    k = traj.diverged_step[0]
    assert 0 < k < traj.steps
    row = traj.row(0)
    assert len(row["t"]) == k + 1 and np.isfinite(row["q"]).all()
    m = traj.metrics[0]
    assert m["diverged"] and m["tracking_final"] is None
    assert_same(m, from_log(traj, sc, 0))


def test_decimated_log_keeps_exact_metrics():
    sc = load_scenario("paper_case1_2d", ["duration=2"])
    full = simulate(sc, "irpd_smc", log_every=1)
    every = simulate(sc, "irpd_smc", log_every=7)
    assert every.q.shape == (1, -(-2000 // 7), 5, 2)
    np.testing.assert_array_equal(every.q[0], full.q[0, ::7])
    np.testing.assert_allclose(every.t, full.t[::7])
    assert every.metrics == full.metrics


def test_default_log_keeps_a_case2_run_small():
    assert default_log_every(80_000, 1, 5, 2) == 1  # Case 1: every step
    k = default_log_every(200_000, 1, 6, 3)  # Case 2, 200 s
    assert 1 < k <= 5
    assert 200_000 / k * 6 * 3 * 9 * 8 <= 64 * 2 ** 20
