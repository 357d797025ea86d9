"""The metrics (core.metrics: the sums of every step, log_metrics over a log) on hand-made trajectories,
and against the oracle's numpy forms."""

import numpy as np
import pytest
from oracle.metrics import compute_metrics as oracle_metrics
from oracle.metrics import settling_time

from nsb_mujoco.core.metrics import METRIC_KEYS, final_window_length, log_metrics

R, N, DT = 5.0, 5, 0.1
L = 2 * R * np.sin(np.pi / N)


def polygon(T, radius=R, centre=(0.0, 0.0)):
    ang = 2 * np.pi * np.arange(N) / N
    ring = np.stack([np.cos(ang), np.sin(ang)], axis=1) * radius + np.array(centre)
    return np.broadcast_to(ring, (T, N, 2)).copy()


def run_dict(T=200, **over):
    q = polygon(T)
    run = dict(t=np.arange(T) * DT, q=q, qdot=np.zeros_like(q), q_d=q.copy(), qdot_d=np.zeros_like(q),
               tau_cmd=np.zeros_like(q), target=np.zeros((T, 2)), obstacles=np.zeros((T, 0, 2)))
    run.update(over)
    return run


def metrics(run, duration=20.0, d=2.0):
    """The package's metrics of the run, checked against the oracle's on the way."""
    kw = dict(R=R, l=L, d=d, order=np.arange(N), ctrlrange=(-10.0, 10.0), dt=DT, duration=duration, diverged=False)
    ours, theirs = log_metrics(run, **kw), oracle_metrics(run, **kw)
    for key in METRIC_KEYS:
        if ours[key] is None or isinstance(ours[key], bool):
            assert ours[key] == theirs[key], key
        else:
            assert ours[key] == pytest.approx(theirs[key], rel=1e-9, abs=1e-12), key
    return ours


def test_perfect_formation_has_zero_errors():
    m = metrics(run_dict())
    for key in ("tracking_rms", "tracking_final", "radius_error_final", "spacing_error_final", "torque_peak"):
        assert m[key] == pytest.approx(0, abs=1e-12)
    assert m["settling_time"] == 0.0 and m["obstacle_clearance_min"] is None and m["diverged"] is False


def test_tracking_and_radius_errors_by_hand():
    run = run_dict()
    run["q_d"][:, 2, 0] += 0.3  # robot 2 lags its reference by 0.3 m all the time
    run["q"] = polygon(200, radius=R + 0.1)  # every robot 0.1 m too far out
    run["q_d"] = run["q"].copy()
    run["q_d"][:, 2, 0] += 0.3
    m = metrics(run)
    assert m["tracking_final"] == pytest.approx(0.3)
    assert m["tracking_rms"] == pytest.approx(np.sqrt(0.09 / N))
    assert m["radius_error_final"] == pytest.approx(0.1)
    assert m["spacing_error_final"] == pytest.approx(2 * 0.1 * np.sin(np.pi / N))
    assert m["settling_time"] is None  # radius error 0.1 > 0.05 to the end


def test_forces_saturation_and_variation():
    run = run_dict()
    tau = np.zeros_like(run["q"])
    tau[0, 0, 0] = 30.0  # one command outside ±10
    tau[::2, 1, 1] = 1.0  # toggles 0/1 every step on one axis
    run["tau_cmd"] = tau
    m = metrics(run)
    assert m["torque_peak"] == 30.0
    assert m["torque_final"] == 1.0
    assert m["saturation_fraction"] == pytest.approx(1 / tau.size)
    steps = len(tau) - 1
    want_var = (30 + steps * 1.0) / (steps * N * 2)
    assert m["control_variation"] == pytest.approx(want_var)


def test_obstacle_clearance_and_violation_time():
    T = 200
    obstacles = np.zeros((T, 1, 2))
    obstacles[:, 0] = [R + 3.0, 0.0]  # 3 m from robot 0 ...
    obstacles[50:70, 0] = [R + 1.5, 0.0]  # ... but 1.5 m (inside d = 2) for 20 steps
    m = metrics(run_dict(obstacles=obstacles))
    assert m["obstacle_clearance_min"] == pytest.approx(1.5)
    assert m["safety_violation_time"] == pytest.approx(20 * DT)


def test_settling_time_is_after_the_last_excursion():
    t = np.arange(10) * 1.0
    err = np.array([1, 0.5, 0.01, 0.2, 0.04, 0.01, 0.0, 0.0, 0.01, 0.0])
    assert settling_time(t, err) == 4.0  # the oracle's definition
    assert settling_time(t, np.append(err[:-1], 0.3)) is None
    # the package's: robot 0 off the circle by err (m), at 1 s steps
    run = run_dict(T=10)
    run["t"] = t
    run["q"][:, 0, 0] += err
    run["q_d"] = run["q"].copy()
    m = log_metrics(run, R=R, l=L, d=2.0, order=np.arange(N), ctrlrange=(-10.0, 10.0), dt=1.0, duration=10.0,
                    diverged=False)
    assert m["settling_time"] == 4.0


def test_final_window():
    assert final_window_length(200.0) == 10.0
    assert final_window_length(30.0) == pytest.approx(3.0)
    run = run_dict()
    run["q_d"][-20:, 0, 0] += 1.0  # an error in the last 2 s only: the whole final window of a 20 s run
    assert metrics(run)["tracking_final"] == pytest.approx(1.0)
    run["q_d"][-20:, 0, 0] -= 1.0
    run["q_d"][-21, 0, 0] += 1.0  # just before the window: not counted
    assert metrics(run)["tracking_final"] == pytest.approx(0.0)
