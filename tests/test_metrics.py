"""The metrics (core.metrics: the sums of every step, log_metrics over a log) on hand-made trajectories,
and against the oracle's numpy forms."""

from dataclasses import replace

import numpy as np
import pytest
from oracle.metrics import compute_metrics as oracle_metrics
from oracle.metrics import settling_time

from nsb_mujoco.core.metrics import METRIC_KEYS, final_window_length, log_metrics
from nsb_mujoco.scenario import SuccessTolerances

R, N, DT = 5.0, 5, 0.1
L = 2 * R * np.sin(np.pi / N)
TOLERANCES = SuccessTolerances(tracking=0.02 * R, radius=0.05 * R, spacing=0.05 * L, clearance_margin=0.5)


def polygon(T, radius=R, centre=(0.0, 0.0)):
    ang = 2 * np.pi * np.arange(N) / N
    ring = np.stack([np.cos(ang), np.sin(ang)], axis=1) * radius + np.array(centre)
    return np.broadcast_to(ring, (T, N, 2)).copy()


def run_dict(T=200, **over):
    q = polygon(T)
    run = dict(t=np.arange(T) * DT, q=q, qdot=np.zeros_like(q), q_d=q.copy(), qdot_d=np.zeros_like(q),
               tau_cmd=np.zeros_like(q), target=np.zeros((T, 2)), obstacles=np.zeros((T, 0, 2)))
    run.update(over)
    run.setdefault("tau_applied", np.clip(run["tau_cmd"], -10.0, 10.0))
    return run


def metrics(run, duration=20.0, d=2.0, tolerances=TOLERANCES):
    """The package's metrics of the run, checked against the oracle's on the way."""
    kw = dict(R=R, l=L, d=d, order=np.arange(N), ctrlrange=(-10.0, 10.0), dt=DT, duration=duration, diverged=False,
              tolerances=tolerances)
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
    assert m["success"] is True and m["failure"] is None
    assert m["robot_separation_min"] == pytest.approx(L)  # neighbours on the pentagon
    assert m["robot_separation_final"] == pytest.approx(L)


def test_the_final_separation_is_the_closest_pair_of_the_final_window_only():
    run = run_dict()
    T = len(run["t"])
    run["q"][: T // 2, 3] = run["q"][: T // 2, 1]  # robots 1 and 3 at one point in the first half only
    run["q"][-3, 4] = run["q"][-3, 0] + [0.2, 0.0]  # robots 0 and 4 0.2 m apart at one final-window step
    run["q_d"] = run["q"].copy()
    m = metrics(run)
    assert m["robot_separation_min"] == 0.0
    assert m["robot_separation_final"] == pytest.approx(0.2)
    assert m["success"] is True  # not judged by default
    strict = metrics(run, tolerances=replace(TOLERANCES, final_separation=0.5))
    assert strict["success"] is False
    assert strict["failure"] == "robots 0 and 4 0.2 m apart in the final window < 0.5 m (success.final_separation)"
    assert metrics(run, tolerances=replace(TOLERANCES, final_separation=0.19))["success"] is True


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
    assert m["settling_time"] is None  # tracking error 0.3 > 0.02 R = 0.1 to the end
    assert m["success"] is False and m["failure"] == "tracking error 0.3 m > 0.1 m (robot 2)"


def test_forces_saturation_and_variation():
    tau = np.zeros((200, N, 2))
    tau[0, 0, 0] = 30.0  # one command outside ±10
    tau[::2, 1, 1] = 1.0  # toggles 0/1 every step on one axis
    m = metrics(run_dict(tau_cmd=tau))
    assert m["torque_peak"] == 30.0
    assert m["torque_applied_peak"] == 10.0  # what MuJoCo applied: clipped to ±10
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


def test_settling_time_is_after_the_last_excursion_of_a_moving_mean():
    # robot 0 off the circle by err (m) at 0.1 s steps: its 1 s moving mean (10 steps) of the radius error
    # (tolerance 0.05 R = 0.25 m) exceeds 0.25 while the 3 m excursion at step 20 is in the window
    T = 60
    err = np.zeros(T)
    err[:5] = 1.0  # mean over steps 0..k: above 0.25 up to step 19 (5/20 = 0.25 is not above)
    err[20] = 3.0  # steps 20..29 hold it: 3/10 = 0.3 > 0.25
    run = run_dict(T=T)
    run["q"][:, 0, 0] += err
    run["q_d"] = run["q"].copy()
    m = metrics(run)
    assert m["settling_time"] == pytest.approx(30 * DT)
    run["q"][-1, 0, 0] += 3.0  # beyond again at the last step: never settled
    run["q_d"] = run["q"].copy()
    assert metrics(run)["settling_time"] is None


def test_success_names_the_first_criterion_missed():
    run = run_dict()
    run["q"] = polygon(200, radius=R + 0.3)  # radius error 0.3 m > 0.25 m; spacing 2·0.3·sin 36° = 0.353 > 0.294
    run["q_d"] = run["q"].copy()
    m = metrics(run)
    assert m["success"] is False and m["failure"].startswith("radius error 0.3 m > 0.25 m (robot ")
    obstacles = np.zeros((200, 1, 2))
    obstacles[:, 0] = [R + 1.4, 0.0]  # 1.4 m from robot 0: below d − margin = 1.5 m
    m = metrics(run_dict(obstacles=obstacles))
    assert m["success"] is False and m["failure"] == "obstacle clearance 1.4 m < 1.5 m (d − clearance margin)"
    obstacles[:, 0] = [R + 1.6, 0.0]  # inside d = 2, but within the margin: the task is done
    assert metrics(run_dict(obstacles=obstacles))["success"] is True


def test_final_window():
    assert final_window_length(200.0) == 10.0
    assert final_window_length(50.0) == 10.0
    assert final_window_length(30.0) == pytest.approx(6.0)  # shorter than 50 s: the last 20 %
    run = run_dict()
    run["q_d"][-40:, 0, 0] += 1.0  # an error in the last 4 s only: the whole final window of a 20 s run
    assert metrics(run)["tracking_final"] == pytest.approx(1.0)
    run["q_d"][-40:, 0, 0] -= 1.0
    run["q_d"][-41, 0, 0] += 1.0  # just before the window: not counted
    assert metrics(run)["tracking_final"] == pytest.approx(0.0)
