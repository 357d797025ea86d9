"""`nsb-mujoco run` and `list` end to end (in-process), outputs and reproducibility."""

import json

import numpy as np
import pytest

from nsb_mujoco import cli
from nsb_mujoco.core.metrics import METRIC_KEYS
from nsb_mujoco.scenario import load_scenario
from nsb_mujoco.sim import simulate

RUN_KEYS = {"scenario", "controller", "seed", "duration", "dt", "steps", "wall_time_s", "steps_per_s", "version"}


def test_run_writes_metrics_and_trajectory(tmp_path, capsys):
    out = tmp_path / "c1"
    rc = cli.main(["run", "scenarios/paper_case1_2d.yaml", "--controller", "irpd_smc", "--duration", "0.5",
                   "--out", str(out), "--set", "controller.k_a=4"])
    assert rc == 0
    printed = capsys.readouterr().out
    assert "paper_case1_2d · irpd_smc" in printed and "tracking_final" in printed
    metrics = json.loads((out / "metrics.json").read_text())
    assert set(METRIC_KEYS) | RUN_KEYS <= set(metrics)
    assert metrics["steps"] == 500 and metrics["dt"] == 0.001 and metrics["controller"] == "irpd_smc"
    z = np.load(out / "trajectory.npz")
    T, n, p = 500, 5, 2
    assert z["t"].shape == (T,)
    for key in ("q", "qdot", "q_d", "qdot_d", "tau_cmd", "tau_applied"):
        assert z[key].shape == (T, n, p), key
    assert z["target"].shape == (T, p)
    np.testing.assert_allclose(z["q"][0], [[5, 10], [-5, 5], [-5, -5], [5, -10], [5, 0]])
    # the metrics file is the metrics of the saved trajectory
    assert metrics["torque_peak"] == pytest.approx(np.abs(z["tau_cmd"]).max())


def test_run_quiet_prints_nothing(tmp_path, capsys):
    assert cli.main(["run", "paper_case1_2d", "--duration", "0.05", "--quiet"]) == 0
    assert capsys.readouterr().out == ""


def test_list_names_scenarios_and_controllers(capsys):
    assert cli.main(["list"]) == 0
    out = capsys.readouterr().out
    for name in ("paper_case1_2d", "paper_case2_3d", "obstacle_path_2d", "obstacle_path_3d",
                 "saturated_case1_2d", "irpd_smc", "rpd_smc", "pd_smc", "apd_smc", "asmc"):
        assert name in out


def test_same_seed_same_metrics_different_seed_different_noise():
    sc = load_scenario("paper_case2_3d")
    a = simulate(sc, "irpd_smc", seeds=[1], duration=0.3)
    b = simulate(sc, "irpd_smc", seeds=[1], duration=0.3)
    c = simulate(sc, "irpd_smc", seeds=[2], duration=0.3)
    np.testing.assert_array_equal(a.q_meas, b.q_meas)
    np.testing.assert_array_equal(a.tau_cmd, b.tau_cmd)
    assert not np.allclose(a.q_meas, c.q_meas)
    noise = a.q_meas - a.q
    assert 0.15 < noise.std() < 0.25  # Case 2: std 0.2 per axis


def test_a_batch_row_equals_the_single_run():
    sc = load_scenario("paper_case2_3d")
    both = simulate(sc, "irpd_smc", seeds=[1, 2], duration=0.2)
    single = simulate(sc, "irpd_smc", seeds=[2], duration=0.2)
    np.testing.assert_array_equal(both.q[1], single.q[0])
    np.testing.assert_array_equal(both.tau_cmd[1], single.tau_cmd[0])


def test_divergence_is_reported_with_exit_status_1(tmp_path, capsys):
    rc = cli.main(["run", "paper_case1_2d", "--duration", "2", "--set", "controller.k_a=1e6",
                   "--set", "divergence.velocity=5", "--out", str(tmp_path)])
    assert rc == 1
    out = capsys.readouterr().out
    assert "DIVERGED" in out and "speed of robot" in out
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["diverged"] is True and metrics["steps"] < 2000


def test_a_log_too_large_is_refused_before_allocation(capsys):
    rc = cli.main(["run", "paper_case2_3d", "--duration", "1e5", "--log-every", "1", "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2
    assert "would need 120.7 GiB (limit 4 GiB)" in err and len(err.splitlines()) == 1
