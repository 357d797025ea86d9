"""Faults as scenario features (``faults:``): actuator failure and bias, sensor dropout, a robot lost.
Each runs to the end and shows in the log, the metrics and the figures; bad fault pieces are
one-line ScenarioErrors naming the key."""

import json
import math

import numpy as np
import pytest

from nsb_mujoco import cli
from nsb_mujoco.errors import ScenarioError
from nsb_mujoco.bench.figure_data import figure_data
from nsb_mujoco.bench.figures import run_figure, series
from nsb_mujoco.run import run_scenario
from nsb_mujoco.scenario import load_scenario
from nsb_mujoco.sim import ClosedLoop


def disabled(traj) -> list[int]:
    """The robots a run's metrics list as disabled."""
    return [d["robot"] for d in traj.metrics[0]["disabled_robots"]]


def faults(*pieces: str) -> str:
    return "faults=[" + ", ".join(pieces) + "]"


def run(name, pieces, controller="irpd_smc", duration=1.0, extra=(), seeds=None):
    sc = load_scenario(name, [faults(*pieces), *extra])
    loop = ClosedLoop(sc, controller, seeds=seeds, duration=duration)
    return loop.run(), loop, sc


# ---------------------------------------------------------------- actuator failure

def test_actuator_failure_scales_the_clipped_command():
    # ±10 N actuators: the initial transient commands more than they give, so clipping matters
    traj, loop, sc = run("saturated_case1_2d", ["{kind: actuator_failure, robots: [0, 3], start: 0.05, "
                                                "scale: [0.5, 0.25]}"], duration=0.3)
    cmd, applied = traj.tau_cmd[0], traj.tau_applied[0]
    clipped = np.clip(cmd, -10, 10)
    k0 = 50  # t = 0.05 s: not yet (start < t)
    np.testing.assert_array_equal(applied[:k0 + 1], clipped[:k0 + 1])
    scale = np.ones((5, 2))
    scale[[0, 3]] = [0.5, 0.25]
    np.testing.assert_allclose(applied[k0 + 1:], scale * clipped[k0 + 1:], rtol=1e-12, atol=1e-12)
    # scale × clip(command), not clip(scale × command): where robot 0 commands 39 N in y it gets 2.5 N, not 10 N
    sat = np.flatnonzero(np.abs(cmd[k0 + 1:, 0, 1]) > 10 / 0.25)
    assert len(sat) and np.allclose(np.abs(applied[k0 + 1 + sat, 0, 1]), 2.5)
    assert traj.metrics[0]["saturation_fraction"] > 0  # the metric still judges the command


def test_a_dead_actuator_zeroes_the_force_and_the_robot_falls_behind():
    healthy, _, _ = run("paper_case1_2d", [], duration=4.0)
    dead, _, _ = run("paper_case1_2d", ["{kind: actuator_failure, robots: [2], start: 1}"], duration=4.0)
    assert np.all(dead.tau_applied[0, 1001:, 2] == 0) and np.abs(dead.tau_cmd[0, 1001:, 2]).max() > 1
    e = lambda tr: np.linalg.norm(tr.q_d[0, -1] - tr.q[0, -1], axis=-1)  # noqa: E731
    assert e(dead)[2] > 10 * e(healthy)[2]  # the dead robot drifts off its reference
    # a robot with every actuator dead is disabled: outside the metrics and the verdict, and reported so
    assert disabled(dead) == [2] and disabled(healthy) == []
    assert dead.metrics[0]["tracking_final"] == healthy.metrics[0]["tracking_final"]  # the others' references
    # (the tasks run on the integrated reference) and states are those of the healthy run
    assert dead.diverged_step[0] == -1  # a fault is not a divergence: the run goes to the end


def test_a_robot_with_one_dead_axis_is_disabled_and_the_docs_example_runs_to_the_end():
    """docs/scenarios.md's faults example on Case 1: robot 4's dead y axis let the constant 2 N push it ~990 m
    and the run read diverged at t = 71.5 s (issue 15, case 12); a robot that cannot push along an axis is
    disabled instead, outside the bounds and the verdict, and the run goes to the end (a task failure, not a
    divergence)."""
    example = ["{kind: actuator_failure, robots: [0], start: 20, scale: 0.3}",
               "{kind: actuator_failure, robots: [4], start: 30, scale: [1, 0]}",
               "{kind: actuator_bias, robots: [2], start: 10, until: 15, value: [3, -3]}",
               "{kind: sensor_dropout, robots: all, start: 40, until: 40.5}",
               "{kind: robot_lost, robots: [1], start: 50}"]
    traj, _, _ = run("paper_case1_2d", example, duration=80.0)
    assert traj.diverged_step[0] == -1 and traj.steps == 80_000
    assert np.linalg.norm(traj.q[0, -1, 4] - traj.target[0, -1]) > 100  # robot 4 really ran away
    assert disabled(traj) == [1, 4]  # robot 0 at 30 % force still counts
    # the task itself fails, honestly: robot 4 stays in the ring, so its runaway drags the references of the others
    assert traj.metrics[0]["success"] is False and traj.metrics[0]["failure"].startswith("tracking error")


# ---------------------------------------------------------------- actuator bias

def test_actuator_bias_adds_to_the_command_inside_its_window():
    traj, _, _ = run("saturated_case1_2d", ["{kind: actuator_bias, robots: [1, 4], start: 0.1, until: 0.2, "
                                            "value: [3, -4]}"], duration=0.3)
    cmd, applied = traj.tau_cmd[0], traj.tau_applied[0]
    bias = np.zeros((300, 5, 2))
    bias[101:201, [1, 4]] = [3, -4]  # 0.1 < t ≤ 0.2
    np.testing.assert_allclose(applied, np.clip(cmd + bias, -10, 10), rtol=1e-12, atol=1e-12)  # clipped together
    np.testing.assert_allclose(applied[101:201, 4, 1] - cmd[101:201, 4, 1], -4, atol=1e-12)  # robot 4 is not saturated


# ---------------------------------------------------------------- sensor dropout

def test_sensor_dropout_freezes_the_measurement_for_its_window():
    sc_args = ["{kind: sensor_dropout, robots: [2, 4], start: 0.05, until: 0.1}"]
    traj, _, _ = run("paper_case2_3d", sc_args, duration=0.2, extra=["noise.velocity_std=0.1"])
    clean, _, _ = run("paper_case2_3d", [], duration=0.2, extra=["noise.velocity_std=0.1"])
    q_meas = traj.q_meas[0]
    held = q_meas[50]  # the last measurement before the window (t = 0.05 is outside it)
    for k in range(51, 101):
        np.testing.assert_array_equal(q_meas[k, [2, 4]], held[[2, 4]])
    np.testing.assert_array_equal(q_meas[:51], clean.q_meas[0, :51])  # the same noise before
    np.testing.assert_array_equal(q_meas[51:, [0, 1, 3, 5]], clean.q_meas[0][51:, [0, 1, 3, 5]])
    assert np.abs(np.diff(q_meas[101:, 2], axis=0)).max() > 0  # fresh again after it
    assert not np.array_equal(traj.tau_cmd[0, 51:, 2], clean.tau_cmd[0, 51:, 2])  # the controller saw it


# ---------------------------------------------------------------- robot lost

def test_a_robot_lost_from_the_start_is_the_scenario_without_it():
    """Lost robots drop out of the outer layer, the commands and the metrics: with robot 1 lost from
    t = 0 the others move, bit for bit, as in the scenario that never had it, and score the same."""
    lost, _, _ = run("paper_case1_2d", ["{kind: robot_lost, robots: [1]}"], duration=1.0)
    sc4 = load_scenario("paper_case1_2d", ["robots.initial_positions=[[5, 10], [-5, -5], [5, -10], [5, 0]]"])
    four = ClosedLoop(sc4, "irpd_smc", duration=1.0).run(compiled=False)  # the path a run with faults takes
    keep = [0, 2, 3, 4]
    for key in ("q", "q_d", "tau_cmd", "tau_applied"):
        np.testing.assert_array_equal(lost.arrays[key][0][:, keep], four.arrays[key][0], err_msg=key)
    assert disabled(lost) == [1] and disabled(four) == []
    assert {**lost.metrics[0], "disabled_robots": []} == four.metrics[0]
    assert np.all(lost.tau_cmd[0, :, 1] == 0) and np.all(lost.qdot_d[0, :, 1] == 0)


def test_a_robot_lost_mid_run_leaves_a_ring_of_the_others(tmp_path):
    res = run_scenario(load_scenario("paper_case1_2d", [faults("{kind: robot_lost, robots: [1], start: 5}")]),
                       "irpd_smc", duration=20.0)
    traj, m = res.trajectory, res.metrics
    l4 = 2 * 5 * math.sin(math.pi / 4)
    assert traj.meta["ring_changes"][0][1:] == [(5001, [2, 3, 4, 0], pytest.approx(l4))]
    q = traj.q[0, -1]
    order = [2, 3, 4, 0]
    edges = np.linalg.norm(q[order] - q[np.roll(order, 1)], axis=-1)
    np.testing.assert_allclose(edges, l4, atol=0.02)  # re-spaced on a ring of 4
    np.testing.assert_allclose(np.linalg.norm(q[order] - traj.target[-1], axis=-1), 5, atol=0.15)
    assert np.all(traj.tau_cmd[0, 5001:, 1] == 0) and np.all(traj.tau_applied[0, 5002:, 1] == 0)
    assert m["diverged"] is False and m["spacing_error_final"] < 0.01  # measured on the ring of 4 against l4
    assert m["faults"] == ["robot(s) 1 lost after t = 5 s"]
    arrays = res.trajectory_arrays()
    assert arrays["ring_t"].tolist() == [pytest.approx(5.001)] and arrays["ring_orders"][0].tolist() == [2, 3, 4, 0, -1]
    # the figures follow the ring of the others and hide the lost robot
    errors = series(arrays)
    e, spacing = errors["tracking"], errors["spacing"]
    assert np.isnan(e[-1, 1]) and not np.isnan(e[-1, [0, 2, 3, 4]]).any()
    assert np.isnan(spacing[-1, 4]) and np.all(spacing[-1, :4] < 0.02)  # the ring of 4, against l4
    assert spacing[0].max() > 1.0  # the start: far from the ring of 5
    path = run_figure(figure_data(res.trajectory, res.scenario), "paper_case1_2d", "irpd_smc", tmp_path / "fig.png")
    assert path.stat().st_size > 20_000


def test_robots_lost_twice_and_in_3d():
    traj, loop, sc = run("paper_case2_3d", ["{kind: robot_lost, robots: [5], start: 0.01}",
                                           "{kind: robot_lost, robots: [4], start: 0.02}"],
                         duration=0.05, extra=["outer.l=6"])
    assert [k for k, _, _ in traj.meta["ring_changes"][0][1:]] == [11, 21]
    assert [order for _, order, _ in traj.meta["ring_changes"][0][1:]] == [[0, 1, 2, 3, 4], [0, 1, 2, 3]]
    assert all(l == 6 for _, _, l in traj.meta["ring_changes"][0][1:])  # an explicit l stays
    assert np.all(traj.qdot_d[0, 22:, 4:] == 0) and traj.diverged_step[0] == -1
    sc6 = load_scenario("paper_case2_3d", [faults("{kind: robot_lost, robots: [4, 5], start: 1}")])
    assert sc6.faults[0].outer.l == pytest.approx(math.sqrt(8 / 3) * 5)  # auto: the tetrahedron's edge


def distance_from_target(traj):
    return np.linalg.norm(traj.q[0] - traj.target[:, None], axis=-1)  # (T, n)


@pytest.mark.parametrize("piece", ["{kind: robot_lost, robots: [0], start: 0.05}",
                                   "{kind: actuator_failure, robots: [0], start: 0.05}"])
def test_a_lost_or_dead_robot_leaving_the_bounds_is_no_divergence(piece):
    # robot 0 starts 10.2 m from the target; pushed away with 100 N its actuators cannot answer
    traj, _, _ = run("paper_case1_2d", [piece], duration=0.5,
                     extra=["divergence.distance=10.5",
                            "disturbance=[{kind: constant, value: [0, -100], robots: [0], start: 0.05}]"])
    assert traj.diverged_step[0] == -1
    assert distance_from_target(traj)[-1, 0] > 10.5  # robot 0 drifted out, the run did not care


def test_a_robot_with_one_axis_failed_is_outside_the_divergence_bounds_but_a_working_one_is_not():
    """SPEC §6 (issue 15, case 12): a robot whose actuator failed, on any axis, is disabled like a lost one;
    the same push on a robot whose actuators work is a divergence."""
    push = ["divergence.distance=10.5", "disturbance=[{kind: constant, value: [0, -100], robots: [0], start: 0.05}]"]
    dead, _, _ = run("paper_case1_2d", ["{kind: actuator_failure, robots: [0], start: 0.05, scale: [1, 0]}"],
                     duration=0.5, extra=push)
    assert dead.diverged_step[0] == -1 and disabled(dead) == [0]
    assert np.linalg.norm(dead.q[0, -1, 0] - dead.target[0, -1]) > 10.5  # beyond the bound, and not counted
    weak, loop, _ = run("paper_case1_2d", ["{kind: actuator_failure, robots: [0], start: 0.05, scale: [1, 0.01]}"],
                        duration=0.5, extra=push)
    assert weak.diverged_step[0] > 0
    assert loop.reason(0) == "distance from the target of robot 0 beyond 10.5"


def test_faults_in_a_batch_act_in_every_row_and_the_cli_reports_them(tmp_path, capsys):
    traj, _, _ = run("paper_case2_3d", ["{kind: actuator_failure, robots: [1], start: 0.01}"],
                     duration=0.03, seeds=[0, 1, 2])
    assert np.all(traj.tau_applied[:, 11:, 1] == 0) and np.all(traj.tau_applied[:, :11, 1] != 0)
    rc = cli.main(["run", "paper_case1_2d", "--duration", "0.05", "--out", str(tmp_path),
                   "--set", faults("{kind: sensor_dropout, robots: all, start: 0.01, until: 0.02}")])
    assert rc == 0
    assert "faults: measurements of robot(s) 0, 1, 2, 3, 4 frozen after t = 0.01 s until t = 0.02 s" in (
        capsys.readouterr().out)
    assert json.loads((tmp_path / "metrics.json").read_text())["faults"][0].startswith("measurements of robot(s)")
    with np.load(tmp_path / "trajectory.npz") as z:
        assert z["fault_t"].tolist() == [0.01] and z["ring_t"].shape == (0,)


# ---------------------------------------------------------------- bad fault pieces

@pytest.mark.parametrize("pieces, key, fragment", [
    ("{kind: broken, robots: [0]}", "faults[0].kind",
     "expected one of actuator_failure, actuator_bias, sensor_dropout, robot_lost"),
    ("{kind: actuator_failure}", "faults[0].robots", "missing required key"),
    ("{kind: actuator_failure, robots: [0], scale: 1.5}", "faults[0].scale", "expected factors in [0, 1]"),
    ("{kind: actuator_failure, robots: [0], scale: [0.5, -1]}", "faults[0].scale", "expected factors in [0, 1]"),
    ("{kind: actuator_failure, robots: [0], until: 3}", "faults[0].until", "not a key of a actuator_failure"),
    ("{kind: actuator_failure, robots: [5]}", "faults[0].robots", "robot indices must lie in 0..4"),
    ("{kind: actuator_bias, robots: [0]}", "faults[0].value", "missing required key"),
    ("{kind: actuator_bias, robots: [0], value: .nan}", "faults[0].value", "expected a finite number"),
    ("{kind: actuator_bias, robots: [0], value: 1, start: 3, until: 2}", "faults[0].until", "must be after start"),
    ("{kind: sensor_dropout, robots: []}", "faults[0].robots", "expected 'all' or a list of robot indices"),
    ("{kind: sensor_dropout, robots: [1], scale: 0}", "faults[0].scale", "not a key of a sensor_dropout"),
    ("{kind: robot_lost, robots: all}", "faults[0].robots", "expected a non-empty list of robot indices"),
    ("{kind: robot_lost, robots: [0, 1, 2]}", "faults[0].robots", "leaves 2 robot(s) from the start"),
    ("{kind: robot_lost, robots: [0], start: 1}, {kind: robot_lost, robots: [1, 2], start: 2}", "faults[1].robots",
     "leaves 2 robot(s) after t = 2 s; the ring needs at least 3"),
    ("{kind: robot_lost, robots: [0], start: 1.5}", None, None),  # fine in 2D
])
def test_bad_fault_pieces_name_the_key(pieces, key, fragment):
    text = faults(pieces)
    if key is None:
        assert load_scenario("paper_case1_2d", [text]).faults[0].kind == "robot_lost"
        return
    with pytest.raises(ScenarioError) as info:
        load_scenario("paper_case1_2d", [text])
    message = str(info.value)
    # the --set named first, with the key; the scenario by name at the end
    assert message.startswith(f"--set {text}: {key}: ") and message.endswith("(scenario paper_case1_2d)"), message
    assert fragment in message and "\n" not in message


def test_a_robot_lost_in_3d_with_auto_l_needs_4_or_6_left(capsys):
    rc = cli.main(["run", "paper_case2_3d", "--duration", "0.01", "--quiet",
                   "--set", faults("{kind: robot_lost, robots: [3], start: 2}")])
    err = capsys.readouterr().err
    assert rc == 2 and len(err.splitlines()) == 1
    assert "faults[0].robots: leaves 5 robots after t = 2 s, and outer.l 'auto' in 3D supports 4 or 6" in err


def test_the_documented_fault_examples_load_and_run():
    import re
    from pathlib import Path

    import yaml

    root = Path(__file__).resolve().parents[1]
    docs = (root / "docs" / "scenarios.md").read_text()
    block = re.search(r"## faults\n.*?```yaml\n(.*?)```", docs, re.S).group(1)
    pieces = yaml.safe_load(block)["faults"]
    assert {p["kind"] for p in pieces} == {"actuator_failure", "actuator_bias", "sensor_dropout", "robot_lost"}
    sc = load_scenario("paper_case1_2d", ["faults=" + json.dumps(pieces)])
    traj = ClosedLoop(sc, "irpd_smc", duration=0.01).run()
    assert traj.diverged_step[0] == -1
    readme = (root / "README.md").read_text()
    command = re.search(r'`nsb-mujoco run paper_case1_2d --set "(faults=[^"]+)"`', readme).group(1)
    assert load_scenario("paper_case1_2d", [command]).faults[0].kind == "robot_lost"


def test_faults_follow_each_rows_clock_after_a_per_row_restart():
    sc = load_scenario("paper_case1_2d", [faults("{kind: actuator_failure, robots: [0], start: 0.005}",
                                                 "{kind: actuator_bias, robots: [1], start: 0.005, value: 2}")])
    loop = ClosedLoop(sc, "pd_smc", seeds=[0, 1], duration=1.0)
    loop.reset()

    def step():
        s = loop.sense()
        tau = loop.check(s, loop.command(s, loop.reference(s)))
        applied, _ = loop.actuate(s, tau)
        return tau, applied

    for _ in range(10):
        tau, applied = step()
    np.testing.assert_array_equal(applied[:, 0], 0)  # t = 0.009 in both rows: robot 0 dead, robot 1 biased
    np.testing.assert_allclose(applied[:, 1] - tau[:, 1], 2, atol=1e-12)
    loop.reset([1], seeds=[5])
    tau, applied = step()  # row 0 at t = 0.010, row 1 back at t = 0
    assert np.all(applied[0, 0] == 0) and np.all(applied[1, 0] == tau[1, 0])
    np.testing.assert_allclose(applied[1, 1], tau[1, 1], atol=1e-12)
    with pytest.raises(ValueError, match="robot_lost faults .* cannot restart single batch rows"):
        lost = ClosedLoop(load_scenario("paper_case1_2d", [faults("{kind: robot_lost, robots: [0], start: 1}")]),
                          "pd_smc", seeds=[0, 1])
        lost.reset()
        lost.reset([1], seeds=[5])
