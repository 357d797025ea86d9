"""Task success apart from run health: a formation that ends metres off its reference is a failure with
a reason, never "ok and fine"; the paper's Case 1 succeeds for every controller; the CLI says so first."""

import csv
import json
import re

import pytest

from nsb_mujoco import cli
from nsb_mujoco.bench.results import TAIL_COLUMNS
from nsb_mujoco.core.controllers import CONTROLLERS
from nsb_mujoco.scenario import load_scenario
from nsb_mujoco.sim import simulate

FAILURE = re.compile(r"^tracking error (\d+(\.\d+)?) m > 0\.1 m \(robot \d\)$")


def metrics_of(name, controller, overrides=()):
    return simulate(load_scenario(name, list(overrides)), controller, log_every=1000).metrics[0]


@pytest.mark.parametrize("scenario", ["saturated_near_bound_2d", "saturated_case1_2d"])
def test_wound_up_controllers_fail_the_task_with_a_reason_while_apd_smc_succeeds(scenario):
    wound_up = metrics_of(scenario, "irpd_smc")
    assert not wound_up["diverged"]  # the simulation is healthy ...
    assert wound_up["success"] is False  # ... the task is not done
    found = FAILURE.match(wound_up["failure"])
    assert found, wound_up["failure"]
    assert float(found.group(1)) > 10.0  # tens to hundreds of metres off
    converged = metrics_of(scenario, "apd_smc")
    assert converged["success"] is True and converged["failure"] is None


@pytest.mark.parametrize("controller", list(CONTROLLERS))
def test_case_1_succeeds_for_every_controller(controller):
    m = metrics_of("paper_case1_2d", controller)
    assert m["success"] is True, m["failure"]
    if controller == "irpd_smc":
        assert m["settling_time"] is not None and 0 < m["settling_time"] < 80


def test_a_diverged_run_fails_the_task():
    m = metrics_of("paper_case1_2d", "irpd_smc", ["controller.k_a=1e6", "divergence.velocity=5", "duration=3"])
    assert m["diverged"] and m["success"] is False and m["failure"] == "the run diverged"


def test_success_tolerances_come_from_the_scenario():
    sc = load_scenario("paper_case1_2d")
    assert (sc.success.tracking, sc.success.radius, sc.success.clearance_margin) == (0.1, 0.25, 0.5)
    assert sc.success.spacing == pytest.approx(0.05 * sc.outer.l)
    loose = metrics_of("saturated_case1_2d", "irpd_smc", ["success.tracking=100"])
    assert loose["failure"].startswith("radius error")  # 19 m is within 100 m: the next criterion fails
    strict = metrics_of("paper_case1_2d", "pd_smc", ["success.tracking=0.01"])
    assert strict["success"] is False and strict["failure"].startswith("tracking error 0.0635 m > 0.01 m")


def test_run_prints_the_verdict_first_and_a_failed_task_is_no_failed_run(tmp_path, capsys):
    out = tmp_path / "r"
    rc = cli.main(["run", "saturated_case1_2d", "--controller", "irpd_smc", "--out", str(out)])
    assert rc == 0  # healthy: the exit status is about the simulation
    first = capsys.readouterr().out.splitlines()[0]
    assert FAILURE.match(first.removeprefix("FAILED: ")) and first.startswith("FAILED: ")
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["success"] is False and metrics["failure"] == first.removeprefix("FAILED: ")
    assert cli.main(["run", "paper_case1_2d", "--controller", "apd_smc"]) == 0
    assert capsys.readouterr().out.splitlines()[0] == "success"


def test_results_csv_carries_the_verdict_after_status_and_message(tmp_path):
    out = tmp_path / "b"
    assert cli.main(["bench", "saturated_case1_2d", "--controllers", "irpd_smc,apd_smc", "--no-figures",
                     "--quiet", "--out", str(out)]) == 0
    assert TAIL_COLUMNS[:4] == ("status", "message", "success", "failure")
    with open(out / "results.csv", newline="") as f:
        rows = {r["controller"]: r for r in csv.DictReader(f)}
    assert rows["irpd_smc"]["status"] == "ok" and rows["irpd_smc"]["success"] == "False"
    assert FAILURE.match(rows["irpd_smc"]["failure"])
    assert rows["apd_smc"]["success"] == "True" and rows["apd_smc"]["failure"] == ""
    summary = {e["controller"]: e for e in json.loads((out / "summary.json").read_text())}
    assert (summary["irpd_smc"]["successes"], summary["apd_smc"]["successes"]) == (0, 1)


def test_long_work_says_what_it_does(tmp_path, capsys):
    """(The line a first compile prints: tests/test_compile_once.py, on an empty cache.)"""
    out = tmp_path / "b"
    assert cli.main(["bench", "paper_case1_2d", "--controllers", "pd_smc,asmc", "--duration", "0.2",
                     "--out", str(out)]) == 0
    captured = capsys.readouterr()
    lines = captured.err.splitlines()  # not a terminal: one line per finished unit, then what follows
    done = [line for line in lines if " done: " in line]
    assert [line[:len("bench: 1/2 done: ")] for line in done] == ["bench: 1/2 done: ", "bench: 2/2 done: "]
    assert sorted(line.rsplit(" ", 1)[1] for line in done) == ["paper_case1_2d__asmc", "paper_case1_2d__pd_smc"]
    assert "bench: drawing the figures that compare controllers…" in lines
    printed = captured.out.strip().splitlines()
    assert re.match(rf"2 runs in \d+\.\d s: 0 did the task, 2 failed the task, 0 diverged or errored; results in "
                    rf"{out}/ \(report.md", printed[-1]), printed[-1]
    # each distinct reason under the tables: a 0.2 s run is nowhere near its formation
    at = printed.index("failed the task (the first seed's reason of each; results.csv has every run's):")
    reasons = [line.split() for line in printed[at + 1:-1] if line.strip()]
    assert [(r[0], r[1], r[2], r[3]) for r in reasons] == [("paper_case1_2d", "pd_smc", "1/1", "tracking"),
                                                          ("paper_case1_2d", "asmc", "1/1", "tracking")]


def test_case_2_as_printed_ends_with_two_robots_overlapping_and_fails_while_the_formation_variant_succeeds():
    """The tasks leave Case 2's shape free: robots 1 and 5 pass 4 mm apart (bodies of radius 0.3 m) while every
    ring edge is l. That is no formation: the printed law fails with the pair and the time; the centroid task
    with robot avoidance (the shipped irpd_smc_formation) keeps them apart; collisions: allow reads it as before."""
    printed = metrics_of("paper_case2_3d", "irpd_smc")
    assert printed["spacing_error_final"] < 0.1 and printed["radius_error_final"] < 0.3  # the ring itself is met
    assert printed["collision_pair"] == "1-5" and printed["robot_separation_min"] < 0.01
    assert printed["success"] is False
    assert re.fullmatch(r"robots 1 and 5 collide from t = \S+ s: their centres come 0\.00\d+ m apart < 0\.6 m "
                        r"\(success\.collisions: forbid\)", printed["failure"]), printed["failure"]
    points = metrics_of("paper_case2_3d", "irpd_smc", ["success.collisions=allow"])
    assert points["success"] is True and points["collision_time"] == printed["collision_time"]
    formation = metrics_of("paper_case2_3d", "irpd_smc", ["outer.centroid_task={gain: 2.0}",
                                                          "outer.robot_avoidance={distance: 1.0}"])
    assert formation["success"] is True and formation["collision_time"] is None


def test_an_obstacle_path_run_fails_when_a_robots_body_enters_the_obstacle():
    """outer.d = 0.8 m (the two radii) with a clearance margin that would let 0.5 m pass: the robot's body touches
    the obstacle's and the task fails on that, whatever d and the margin say."""
    m = metrics_of("obstacle_path_2d", "irpd_smc", ["outer.d=0.8", "success.clearance_margin=0.3", "duration=30"])
    assert m["obstacle_collision_time"] is not None and m["obstacle_clearance_min"] < 0.8
    assert m["success"] is False and m["failure"].startswith("robot 0 hits obstacle 0 from t = ")


def test_the_bench_prints_one_failure_line_per_scenario_and_controller():
    entry = {"scenario": "noisy_case2_3d", "controller": "asmc", "grid": {"outer.R": 5}, "runs": 8, "successes": 1,
             "failures": ["robots 1 and 5 collide from t = 63.5 s: …", "robots 1 and 5 collide from t = 64.2 s: …"]}
    fine = {**entry, "controller": "irpd_smc_formation", "successes": 8, "failures": []}
    assert cli._failure_lines([entry, fine], ["outer.R"]) == [
        ["noisy_case2_3d (outer.R=5)", "asmc", "7/8",
         "robots 1 and 5 collide from t = 63.5 s: … (+1 other reason: results.csv)"]]


def test_strict_makes_a_bench_whose_runs_fail_the_task_exit_1(tmp_path):
    """A 0.2 s run ends healthy but far from its formation: exit 0 by default, 1 with --strict (for CI)."""
    base = ["bench", "paper_case1_2d", "--controllers", "pd_smc", "--duration", "0.2", "--no-figures", "--quiet"]
    assert cli.main([*base, "--out", str(tmp_path / "a")]) == 0
    assert cli.main([*base, "--strict", "--out", str(tmp_path / "b")]) == 1
    assert cli.main(["bench", "paper_case1_2d", "--controllers", "pd_smc", "--no-figures", "--quiet", "--strict",
                     "--out", str(tmp_path / "c")]) == 0  # the whole run does its task
