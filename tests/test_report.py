"""The bench's summary and report as a reader needs them: confidence intervals, bold only for a clear best,
units in the headers, a glossary of every column."""

import math

import numpy as np
import pytest

from nsb_mujoco.bench.report import REPORT_COLUMNS, best_row, spread, student_t_975, summarize, write_report


def test_student_t_quantiles_match_the_tables():
    assert student_t_975(1) == 12.706 and student_t_975(9) == 2.262
    for df, want in ((40, 2.021), (60, 2.000), (120, 1.980), (10_000, 1.960)):  # printed tables, 3 decimals
        assert student_t_975(df) == pytest.approx(want, abs=6e-4), df
    assert abs(student_t_975(31) - student_t_975(30)) < 0.005  # the expansion joins the table


def test_spread_gives_the_student_t_interval_and_nothing_for_one_seed():
    s = spread([1.0, 2.0, 3.0, 4.0])
    half = 3.182 * np.std([1, 2, 3, 4], ddof=1) / 2  # t(0.975, 3) · s / √4
    assert s["mean"] == 2.5 and s["std"] == pytest.approx(math.sqrt(5 / 3))
    assert s["ci95"] == pytest.approx([2.5 - half, 2.5 + half])
    assert spread([7.0]) == {"mean": 7.0, "std": None, "ci95": None, "n": 1}


def entry(name, values):
    return {"scenario": "s", "controller": name, "grid": {}, "runs": len(values), "failed": 0,
            "successes": len(values), "success_rate": 1.0, "failures": [],
            "metrics": {m: spread(values) for m in REPORT_COLUMNS} | {"diverged": {"any": False, "count": 0}}}


def test_ties_are_not_bold_and_a_clear_best_is():
    assert best_row([entry("a", [2.0]), entry("b", [2.0]), entry("c", [3.0])], "torque_final") is None
    assert best_row([entry("a", [2.0]), entry("b", [2.015]), entry("c", [3.0])], "torque_final") is None  # < 1 %
    assert best_row([entry("a", [3.0]), entry("b", [2.0]), entry("c", [2.5])], "torque_final") == 1
    assert best_row([entry("a", [8.0]), entry("b", [9.0])], "obstacle_clearance_min") == 1  # higher is better
    # with seeds: the gap must exceed the larger std of the two
    noisy = [entry("a", [1.0, 3.0]), entry("b", [2.5, 2.7])]  # means 2.0 and 2.6, stds 1.41 and 0.14
    assert best_row(noisy, "torque_final") is None
    tight = [entry("a", [1.9, 2.1]), entry("b", [2.5, 2.7])]
    assert best_row(tight, "torque_final") == 0


def test_the_report_has_units_a_glossary_and_no_bold_tie(tmp_path):
    rows = []
    for controller, tracking in (("irpd_smc", 0.5), ("pd_smc", 0.5)):
        rows.append({"scenario": "paper_case1_2d", "controller": controller, "seed": 0, "status": "ok",
                     "success": True, "failure": None, **{m: 1.0 for m in REPORT_COLUMNS},
                     "tracking_final": tracking, "torque_peak": 10.0 if controller == "pd_smc" else 40.0,
                     "diverged": False})
    summary = summarize(rows, [])
    assert summary[0]["successes"] == 1 and summary[0]["metrics"]["tracking_final"]["ci95"] is None

    class Unit:
        seeds = [0]
    path = tmp_path / "report.md"
    write_report(path, summary, [], {}, [Unit()], rows)
    text = path.read_text()
    header = next(line for line in text.splitlines() if line.startswith("| controller"))
    assert "| success |" in header and "tracking_final [m]" in header and "torque_peak [N]" in header
    table = "\n".join(line for line in text.splitlines() if line.startswith(("| irpd_smc", "| pd_smc")))
    assert table.count("**") == 2 and "**10**" in table  # only pd_smc's clearly lower peak; the ties plain
    for column in REPORT_COLUMNS:
        assert f"\n| {column} |" in text  # the glossary


def test_the_report_lists_why_runs_failed_the_task_under_each_table(tmp_path):
    rows = []
    for seed, failure in ((0, "robots 1 and 5 collide from t = 65.5 s: their centres come 0.004 m apart < 0.6 m"),
                          (1, "tracking error 0.2 m > 0.1 m (robot 3)"), (2, None)):
        rows.append({"scenario": "paper_case2_3d", "controller": "irpd_smc", "seed": seed, "status": "ok",
                     "success": failure is None, "failure": failure, **{m: 1.0 for m in REPORT_COLUMNS},
                     "diverged": False})
    summary = summarize(rows, [])
    assert summary[0]["failures"] == [rows[0]["failure"], rows[1]["failure"]]  # the runs' order, not sorted

    class Unit:
        seeds = [0, 1, 2]
    write_report(tmp_path / "report.md", summary, [], {}, [Unit()], rows)
    text = (tmp_path / "report.md").read_text()
    assert "Failed the task (each distinct reason; docs/metrics.md, the verdict):" in text
    assert f"- irpd_smc (2/3 runs): {rows[0]['failure']}" in text
    assert "- irpd_smc (2/3 runs): tracking error 0.2 m > 0.1 m (robot 3)" in text
