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


ROBOT_RADIUS = 0.3


def metrics(run, duration=20.0, d=2.0, tolerances=TOLERANCES, obstacle_radii=None):
    """The package's metrics of the run, checked against the oracle's on the way; robots of radius 0.3 m, obstacles
    of 0.5 m unless given."""
    m = run["obstacles"].shape[1]
    kw = dict(R=R, l=L, d=d, order=np.arange(N), ctrlrange=(-10.0, 10.0), dt=DT, duration=duration, diverged=False,
              tolerances=tolerances, robot_radius=ROBOT_RADIUS,
              obstacle_radii=[0.5] * m if obstacle_radii is None else obstacle_radii)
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
    points = replace(TOLERANCES, collisions="allow")  # bodies are judged by the collision criterion, not here
    m = metrics(run, tolerances=points)
    assert m["robot_separation_min"] == 0.0
    assert m["robot_separation_final"] == pytest.approx(0.2)
    assert m["success"] is True  # not judged by default
    strict = metrics(run, tolerances=replace(points, final_separation=0.5))
    assert strict["success"] is False
    assert strict["failure"] == "robots 0 and 4 0.2 m apart in the final window < 0.5 m (success.final_separation)"
    assert metrics(run, tolerances=replace(points, final_separation=0.19))["success"] is True


def test_two_robots_whose_bodies_overlap_fail_the_task_with_the_pair_and_the_time():
    run = run_dict()
    T = len(run["t"])
    # robot 3 walks through robot 1 between steps 40 and 60, 0.05 m apart at step 50 (bodies of radius 0.3 m)
    offset = np.abs(np.arange(T) - 50) * 0.1 + 0.05
    close = (np.arange(T) >= 40) & (np.arange(T) <= 60)
    run["q"][close, 3] = run["q"][close, 1] + np.stack([offset[close], 0 * offset[close]], axis=1)
    run["q_d"] = run["q"].copy()
    m = metrics(run)
    # first below 2 × 0.3 m at step 45 (0.55 m); the closest approach 0.05 m
    assert m["collision_time"] == pytest.approx(45 * DT) and m["collision_pair"] == "1-3"
    assert m["success"] is False
    assert m["failure"] == ("robots 1 and 3 collide from t = 4.5 s: their centres come 0.05 m apart < 0.6 m "
                            "(success.collisions: forbid)")
    allowed = metrics(run, tolerances=replace(TOLERANCES, collisions="allow"))
    assert allowed["success"] is True and allowed["collision_time"] == pytest.approx(45 * DT)
    run["q"][close, 3] = run["q"][close, 1] + [0.61, 0.0]  # 0.61 m apart: bodies that do not touch
    run["q_d"] = run["q"].copy()
    assert metrics(run)["collision_time"] is None and metrics(run)["collision_pair"] is None


def test_four_robots_on_two_points_of_the_circle_are_no_formation():
    """Ring edges equal to l on the circle let two robots share one point: 4 robots on the 2 points of a quarter
    circle (edges R√2 = l of the square) have every edge l and every robot on the circle."""
    T, n = 100, 4
    l = 2 * R * np.sin(np.pi / n)
    points = np.array([[R, 0.0], [0.0, R]])
    q = np.broadcast_to(points[[0, 1, 0, 1]], (T, n, 2)).copy()
    run = dict(t=np.arange(T) * DT, q=q, qdot=0 * q, q_d=q.copy(), qdot_d=0 * q, tau_cmd=0 * q, tau_applied=0 * q,
               target=np.zeros((T, 2)), obstacles=np.zeros((T, 0, 2)))
    tolerances = SuccessTolerances(tracking=0.1, radius=0.25, spacing=0.05 * l, clearance_margin=0.5)
    kw = dict(R=R, l=l, d=2.0, order=np.arange(n), ctrlrange=(-10.0, 10.0), dt=DT, duration=10.0, diverged=False,
              robot_radius=ROBOT_RADIUS)
    m = log_metrics(run, tolerances=tolerances, **kw)
    assert m["spacing_error_final"] == pytest.approx(0, abs=1e-12) and m["radius_error_final"] == pytest.approx(0)
    assert m["robot_separation_min"] == 0.0 and m["collision_time"] == 0.0 and m["collision_pair"] == "0-2"
    assert m["success"] is False and m["failure"].startswith("robots 0 and 2 collide from t = 0.0 s")
    assert oracle_metrics(run, tolerances=tolerances, **kw)["success"] is False
    assert log_metrics(run, tolerances=replace(tolerances, collisions="allow"), **kw)["success"] is True


def test_a_robot_whose_body_enters_an_obstacle_fails_the_task_whatever_d_says():
    T = 200
    obstacles = np.zeros((T, 1, 2))
    obstacles[:, 0] = [R + 3.0, 0.0]
    obstacles[80:90, 0] = [R + 0.7, 0.0]  # 0.7 m from robot 0's centre: < 0.3 + 0.5 m, bodies overlap
    loose = replace(TOLERANCES, clearance_margin=1.5)  # d − margin = 0.5 m: the clearance criterion passes
    m = metrics(run_dict(obstacles=obstacles), tolerances=loose)
    assert m["obstacle_clearance_min"] == pytest.approx(0.7)
    assert m["obstacle_collision_time"] == pytest.approx(80 * DT) and m["collision_time"] is None
    assert m["success"] is False
    assert m["failure"] == ("robot 0 hits obstacle 0 from t = 8.0 s: their centres come 0.7 m apart < the sum of "
                            "their radii (success.collisions: forbid)")
    assert metrics(run_dict(obstacles=obstacles), tolerances=loose, obstacle_radii=[0.35])["success"] is True
    assert metrics(run_dict(obstacles=obstacles), tolerances=replace(loose, collisions="allow"))["success"] is True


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


def test_a_ring_edges_final_mean_divides_by_the_steps_that_edge_counted():
    """An edge counts while both its ends work. Robot 2 is disabled over the second half of the final window; over
    the first half robots 1 and 2 stand rotated by the same angle, so that edges 0→1 and 2→3 are δ off l (edge
    1→2 is not). Edge 2→3 counted over the first half only: its mean is δ; divided by robot 3's window steps (all
    of them) it would read δ/2. Edge 0→1 counts over the whole window: about δ/2."""
    from nsb_mujoco.core.metrics import (RECENT, Step, StepErrors, accumulate, metric_params, metric_values,
                                         settling_steps, start_sums)
    from nsb_mujoco.core.outer import Ring

    T, n = 100, N  # a 10 s run: its final window is the last 2 s, steps 80-99
    order = np.arange(n)
    params = metric_params(R, 2.0, DT, T * DT, T, TOLERANCES, ROBOT_RADIUS)
    sums, robot_sums = start_sums(1, n)
    recent = np.zeros((settling_steps(DT), n, RECENT))
    errors = StepErrors(*(np.empty(n) for _ in range(4)))
    ring = Ring(order, np.ones(n), L)
    angles = 2 * np.pi * order / n
    turn = 0.1  # rad: δ ≈ 0.4 m, beyond the spacing tolerance 0.05 l
    first_half = 80 + np.arange(10)
    for k in range(T):
        a = angles + np.where((order == 1) | (order == 2), turn if k in first_half else 0.0, 0.0)
        q = R * np.stack([np.cos(a), np.sin(a)], axis=1)
        lost = np.where((order == 2) & (k >= 90), 1.0, 0.0)
        zeros = np.zeros((n, 2))
        accumulate(sums[0], robot_sums[0], zeros.copy(), recent,
                   Step(k, k * DT, q, zeros, q, zeros, zeros, zeros, np.zeros(2), np.zeros((0, 2)), lost, -10.0, 10.0,
                        np.zeros(n), np.zeros(0)), ring, params[0], errors, np.empty(n))
    a = angles.copy()
    a[[1, 2]] += turn
    moved = R * np.stack([np.cos(a), np.sin(a)], axis=1)
    delta = abs(np.linalg.norm(moved[3] - moved[2]) - L)
    assert abs(np.linalg.norm(moved[1] - moved[0]) - L) / 2 < 0.6 * delta  # edge 0→1's mean: about δ/2
    m = metric_values(sums, robot_sums, [False], params, DT, 0)[0]
    assert m["spacing_error_final"] == pytest.approx(delta, rel=1e-9)
    assert m["failure"] == f"spacing error {delta:.3g} m > {TOLERANCES.spacing:.3g} m (ring edge ending at robot 3)"


def test_the_earlier_of_a_body_in_an_obstacle_and_two_bodies_overlapping_is_the_failure():
    run = run_dict()
    T = len(run["t"])
    obstacles = np.zeros((T, 1, 2))
    obstacles[:, 0] = [R + 3.0, 0.0]
    obstacles[80:90, 0] = [R + 0.7, 0.0]  # robot 0's body in the obstacle's from step 80
    run["obstacles"] = obstacles
    run["q"][30:35, 3] = run["q"][30:35, 1] + [0.1, 0.0]  # robots 1 and 3 overlap from step 30: earlier
    run["q_d"] = run["q"].copy()
    loose = replace(TOLERANCES, clearance_margin=1.5)
    m = metrics(run, tolerances=loose)
    assert m["failure"].startswith("robots 1 and 3 collide from t = 3.0 s")
    run["q"][30:35] = polygon(5)  # no overlap at step 30 ...
    run["q"][95:99, 3] = run["q"][95:99, 1] + [0.1, 0.0]  # ... but at step 95: after the obstacle's, at 80
    run["q_d"] = run["q"].copy()
    assert metrics(run, tolerances=loose)["failure"].startswith("robot 0 hits obstacle 0 from t = 8.0 s")
