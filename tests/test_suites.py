"""Suites and the leaderboard: the shipped suites load, a suite bench ends with its leaderboard (terminal,
leaderboard.csv, report.md, a heat map and a Pareto figure), the leaderboard counts a diverged or errored run as
a failure and ranks equal success by the documented cost (tracking against effort), and a bad suite or suites
file is refused with one line."""

import csv

import pytest

from nsb_mujoco import cli
from nsb_mujoco.bench import plan
from nsb_mujoco.bench.leaderboard import (LEADERBOARD_COLUMNS, SATURATION_WEIGHT, CostScale, cost_scale, leaderboard,
                                          pareto_front, run_cost, success_matrix)
from nsb_mujoco.errors import ScenarioError
from nsb_mujoco.scenario import scenario_dir
from nsb_mujoco.suites import DEFAULT_SUITE, load_suites, suite


def read_csv(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_the_shipped_suites_load_and_every_scenario_plans():
    suites = load_suites()
    assert DEFAULT_SUITE == "paper" and {"paper", "stress"} <= set(suites)
    assert {"paper_case1_2d", "paper_case2_3d"} <= set(suites["paper"].scenarios)
    for entry in suites.values():
        assert entry.description
        units = plan(entry.scenarios, "pd_smc")
        assert [u.name for u in units] == list(entry.scenarios)


def test_the_default_bench_is_the_paper_suite():
    assert [u.scenario for u in plan(controllers="pd_smc")] == list(suite("paper").scenarios)
    # the five printed laws and the shipped variant that cures Case 2's collision
    assert suite("paper").controllers == "all,irpd_smc_formation" and suite("stress").controllers == "all"


def test_a_suite_names_the_controllers_a_bench_of_it_runs_unless_controllers_are_given(tmp_path):
    suites = tmp_path / "suites.yaml"
    suites.write_text("tiny:\n  scenarios: [paper_case1_2d]\n  controllers: [pd_smc, irpd_smc_formation]\n")

    def ran(*more):
        out = tmp_path / f"o{len(list(tmp_path.iterdir()))}"
        assert cli.main(["bench", "--suite", "tiny", "--suites", str(suites), "--duration", "0.1", "--no-figures",
                         "--quiet", "--out", str(out), *more]) == 0
        with open(out / "results.csv", newline="") as f:
            return [r["controller"] for r in csv.DictReader(f)]

    assert ran() == ["pd_smc", "irpd_smc_formation"]
    assert ran("--controllers", "asmc") == ["asmc"]


def row(controller, scenario, status="ok", success=True, **metrics):
    return {"controller": controller, "scenario": scenario, "status": status, "success": success, **metrics}


SCALE = CostScale(tracking_tolerance=0.1, force_bound=100.0)  # Case 1's: 0.02 R, R = 5 m; ctrlrange ±100 N


def effort(controller, scenario, tracking, peak, saturation=0.0, **more):
    return row(controller, scenario, tracking_final=tracking, torque_peak=peak, saturation_fraction=saturation, **more)


def test_the_leaderboard_counts_diverged_and_errored_runs_as_failures():
    rows = [row("a", "s1", tracking_final=0.01, torque_peak=5.0),
            row("a", "s2", status="diverged", success=False, tracking_final=float("nan")),
            row("a", "s3", status="error", success=None),
            row("b", "s1", tracking_final=0.3, torque_peak=9.0),
            row("b", "s2", tracking_final=0.1, torque_peak=1.0),
            row("b", "s3", success=False, tracking_final=2.0, torque_peak=3.0)]
    board = leaderboard(rows, lambda r: SCALE)
    assert [e["controller"] for e in board] == ["b", "a"] and [e["rank"] for e in board] == [1, 2]
    b, a = board
    assert (b["success_rate"], b["runs"]) == (pytest.approx(2 / 3), 3)
    assert (a["success_rate"], a["runs"]) == (pytest.approx(1 / 3), 3)
    assert b["median_tracking_final"] == 0.3 and b["median_torque_peak"] == 3.0  # every run, failed ones too
    assert a["median_tracking_final"] == 0.01  # the NaN of the diverged run and the error's gap are skipped
    assert a["median_obstacle_clearance_min"] is None  # no run has it
    assert set(LEADERBOARD_COLUMNS) == {"rank", *board[0]}


def test_equal_success_ranks_by_the_median_cost_and_the_matrix_marks_missing_cells():
    rows = [effort("slow", "s1", 0.05, 50.0), effort("fast", "s1", 0.01, 50.0),
            effort("fast", "s2", 0.02, 50.0, success=False), effort("slow", "s2", 0.01, 50.0, success=False)]
    board = leaderboard(rows, lambda r: SCALE)
    assert [e["controller"] for e in board] == ["fast", "slow"]  # 50 % each; costs 0.65 < 0.8 (medians)
    assert board[0]["median_cost"] == pytest.approx(0.5 * (0.1 + 0.5) + 0.5 * (0.2 + 0.5))
    scenarios, controllers, rates = success_matrix(rows + [row("other", "s3")])
    assert scenarios == ["s1", "s2", "s3"] and controllers == ["slow", "fast", "other"]
    assert rates == [[1.0, 1.0, None], [0.0, 0.0, None], [None, None, 1.0]]


def test_a_controller_that_tracks_better_by_saturating_ranks_below_one_within_its_actuators():
    """The paper suite's case: ASMC tracks a little better than IRPD-SMC but clips its commands and commands
    beyond the ±100 N actuators; with equal success the cost ranks it below (by the rule docs/metrics.md states)."""
    rows = [effort("clipping", "s1", 0.018, 279.0, 0.265), effort("clipping", "s2", 0.036, 52.6),
            effort("within", "s1", 0.021, 40.9), effort("within", "s2", 0.038, 38.2),
            effort("clipping", "s3", 0.02, 268.0, 0.255, success=False),
            effort("within", "s3", 0.07, 40.9, success=False)]
    board = leaderboard(rows, lambda r: SCALE)
    clipping, within = (next(e for e in board if e["controller"] == c) for c in ("clipping", "within"))
    assert clipping["median_tracking_final"] < within["median_tracking_final"]  # tracks better: the old rank
    assert clipping["success_rate"] == within["success_rate"]
    assert [e["controller"] for e in board] == ["within", "clipping"]
    # the documented cost of one run: tracking_final / success.tracking + torque_peak / bound + 10 × saturation
    assert SATURATION_WEIGHT == 10.0
    assert run_cost(rows[0], SCALE) == {"cost": pytest.approx(0.18 + 2.79 + 2.65),
                                        "tracking_term": pytest.approx(0.18), "effort_term": pytest.approx(5.44)}
    assert within["median_cost"] == pytest.approx(0.38 + 0.382)  # the median of 0.619, 0.762, 1.109
    assert clipping["median_cost"] == pytest.approx(0.2 + 2.68 + 2.55)  # of 5.62, 0.886, 5.43
    # success still comes first: a controller that succeeds more ranks above, whatever its cost
    better = [effort("costly", s, 0.09, 99.0, 0.09) for s in ("s1", "s2", "s3")]
    assert leaderboard(rows + better, lambda r: SCALE)[0]["controller"] == "costly"


def test_the_cost_is_measured_against_each_runs_own_scenario_and_skips_runs_without_metrics():
    loose, tight = CostScale(1.0, 10.0), CostScale(0.01, 1000.0)
    rows = [effort("a", "loose", 0.5, 5.0), effort("a", "tight", 0.005, 500.0), row("a", "broken", status="error",
                                                                                     success=None)]
    board = leaderboard(rows, lambda r: {"loose": loose, "tight": tight, "broken": SCALE}[r["scenario"]])
    assert board[0]["median_cost"] == pytest.approx(1.0)  # both runs cost 0.5 + 0.5; the error has no cost
    assert run_cost(rows[2], SCALE) is None
    scenario = plan(["saturated_near_bound_2d"], "pd_smc")[0].load()
    assert cost_scale(scenario) == CostScale(scenario.success.tracking, 5.0)  # its ±5 N actuators


def test_the_pareto_front_keeps_the_controllers_no_other_beats_on_both_terms():
    def entry(name, tracking, effort_term):
        return {"controller": name, "median_tracking_term": tracking, "median_effort_term": effort_term}

    board = [entry("a", 0.1, 5.0), entry("b", 0.5, 0.4), entry("c", 0.6, 0.5), entry("d", 0.05, 6.0),
             entry("e", 0.5, 0.4), entry("none", None, None)]
    assert [e["controller"] for e in pareto_front(board)] == ["d", "a", "b", "e"]  # c: b is lower on both


def test_a_suite_bench_ends_with_its_leaderboard(tmp_path, capsys):
    suites = tmp_path / "suites.yaml"
    suites.write_text("tiny:\n  description: two short cases\n  scenarios: [paper_case1_2d, obstacle_path_2d]\n")
    out = tmp_path / "b"
    rc = cli.main(["bench", "--suite", "tiny", "--suites", str(suites), "--controllers", "pd_smc,asmc",
                   "--duration", "0.5", "--seeds", "2", "--out", str(out)])
    printed = capsys.readouterr().out
    assert rc == 0
    assert "leaderboard, suite tiny" in printed
    board = read_csv(out / "leaderboard.csv")
    assert [r["controller"] for r in board] and {r["controller"] for r in board} == {"pd_smc", "asmc"}
    assert all(r["runs"] == "4" for r in board)  # 2 scenarios × 2 seeds
    results = read_csv(out / "results.csv")
    for entry in board:  # the rate is the share of that controller's rows in results.csv that did the task
        mine = [r for r in results if r["controller"] == entry["controller"]]
        assert float(entry["success_rate"]) == sum(r["success"] == "True" for r in mine) / len(mine)
    report = (out / "report.md").read_text()
    assert "## Leaderboard: suite tiny" in report and "figures/leaderboard__tiny.png" in report
    assert "figures/pareto__tiny.png" in report and "| cost |" in report
    assert (out / "figures" / "leaderboard__tiny.png").stat().st_size > 1000
    assert (out / "figures" / "pareto__tiny.png").stat().st_size > 1000
    assert "cost" in printed.split("leaderboard, suite tiny")[1].splitlines()[1].split()
    for entry in board:  # the rank follows success, then the median cost
        assert float(entry["median_cost"]) > 0
    ranked = [(-float(e["success_rate"]), float(e["median_cost"])) for e in board]
    assert ranked == sorted(ranked)


def test_a_bench_of_named_scenarios_has_no_leaderboard(tmp_path):
    out = tmp_path / "b"
    assert cli.main(["bench", "paper_case1_2d", "--controllers", "pd_smc", "--duration", "0.2", "--no-figures",
                     "--out", str(out), "--quiet"]) == 0
    assert not (out / "leaderboard.csv").exists()
    assert "Leaderboard" not in (out / "report.md").read_text()


@pytest.mark.parametrize("argv, message", [
    (["--suite", "nope"], "--suite: unknown suite 'nope' (valid: paper, stress"),
    (["--suite", "paper", "paper_case1_2d"], "--suite: give a suite or scenarios, not both"),
    (["--suites", "x.yaml", "paper_case1_2d"], "--suites: names a file to take --suite from"),
])
def test_a_bad_suite_argument_is_refused_with_one_line(tmp_path, capsys, argv, message):
    rc = cli.main(["bench", *argv, "--controllers", "pd_smc", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and message in err, err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("text, message", [
    ("- a\n", r"expected a mapping from suite names"),
    ("Big-1:\n  scenarios: [paper_case1_2d]\n", r"suite name 'Big-1': expected lower-case"),
    ("s:\n  scenarios: []\n", r"s\.scenarios: expected a non-empty list"),
    ("s:\n  scenarios: [paper_case1_2d, paper_case1_2d]\n", r"'paper_case1_2d' is listed twice"),
    ("s:\n  scenarios: [paper_case1_2d]\n  seeds: 3\n", r"s\.seeds: unknown key"),
    ("s:\n  scenarios: [paper_case1_2d]\ns:\n  scenarios: [paper_case2_3d]\n", r"'s' is defined twice"),
    ("s: [\n", r"not valid YAML at line"),
    ("s:\n  scenarios: [paper_case1_2d]\n  controllers: pd_smc\n", r"s\.controllers: expected a non-empty list"),
    ("s:\n  scenarios: [paper_case1_2d]\n  controllers: [pd_smc, 'a,b']\n", r"s\.controllers: expected a non-empty"),
])
def test_a_bad_suites_file_is_refused_with_one_line(tmp_path, capsys, text, message):
    path = tmp_path / "suites.yaml"
    path.write_text(text)
    rc = cli.main(["bench", "--suite", "s", "--suites", str(path), "--controllers", "pd_smc",
                   "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and str(path) in err, err
    with pytest.raises(ScenarioError, match=message):
        load_suites(path)


def test_a_suites_paths_are_relative_to_its_file(tmp_path):
    (tmp_path / "cases").mkdir()
    (tmp_path / "cases" / "mine.yaml").write_text((scenario_dir() / "paper_case1_2d.yaml").read_text())
    (tmp_path / "suites.yaml").write_text("s:\n  scenarios: [cases/mine.yaml, paper_case2_3d]\n")
    entry = suite("s", tmp_path / "suites.yaml")
    assert entry.scenarios == (str(tmp_path / "cases" / "mine.yaml"), "paper_case2_3d")
    assert len(plan(entry.scenarios, "pd_smc")) == 2
