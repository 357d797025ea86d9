"""Suites and the leaderboard: the shipped suites load, a suite bench ends with its leaderboard (terminal,
leaderboard.csv, report.md, a heat map), the leaderboard counts a diverged or errored run as a failure,
and a bad suite or suites file is refused with one line."""

import csv

import pytest

from nsb_mujoco import cli
from nsb_mujoco.bench import plan
from nsb_mujoco.bench.leaderboard import LEADERBOARD_COLUMNS, leaderboard, success_matrix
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


def test_the_leaderboard_counts_diverged_and_errored_runs_as_failures():
    rows = [row("a", "s1", tracking_final=0.01, torque_peak=5.0),
            row("a", "s2", status="diverged", success=False, tracking_final=float("nan")),
            row("a", "s3", status="error", success=None),
            row("b", "s1", tracking_final=0.3, torque_peak=9.0),
            row("b", "s2", tracking_final=0.1, torque_peak=1.0),
            row("b", "s3", success=False, tracking_final=2.0, torque_peak=3.0)]
    board = leaderboard(rows)
    assert [e["controller"] for e in board] == ["b", "a"] and [e["rank"] for e in board] == [1, 2]
    b, a = board
    assert (b["success_rate"], b["runs"]) == (pytest.approx(2 / 3), 3)
    assert (a["success_rate"], a["runs"]) == (pytest.approx(1 / 3), 3)
    assert b["median_tracking_final"] == 0.3 and b["median_torque_peak"] == 3.0  # every run, failed ones too
    assert a["median_tracking_final"] == 0.01  # the NaN of the diverged run and the error's gap are skipped
    assert a["median_obstacle_clearance_min"] is None  # no run has it
    assert set(LEADERBOARD_COLUMNS) == {"rank", *board[0]}


def test_equal_success_ranks_by_median_tracking_and_the_matrix_marks_missing_cells():
    rows = [row("slow", "s1", tracking_final=0.5), row("fast", "s1", tracking_final=0.1),
            row("fast", "s2", success=False, tracking_final=0.2), row("slow", "s2", success=False, tracking_final=0.1)]
    assert [e["controller"] for e in leaderboard(rows)] == ["fast", "slow"]  # 50 % each; 0.15 < 0.3
    scenarios, controllers, rates = success_matrix(rows + [row("other", "s3")])
    assert scenarios == ["s1", "s2", "s3"] and controllers == ["slow", "fast", "other"]
    assert rates == [[1.0, 1.0, None], [0.0, 0.0, None], [None, None, 1.0]]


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
    assert (out / "figures" / "leaderboard__tiny.png").stat().st_size > 1000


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
