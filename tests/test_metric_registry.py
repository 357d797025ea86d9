"""One table of metrics (core.metrics.METRICS): the report's columns, results.csv's schema, the figures', the
leaderboard's and docs/metrics.md's table all follow it."""

import re
from pathlib import Path

from nsb_mujoco.bench import leaderboard, report, results
from nsb_mujoco.bench import figures
from nsb_mujoco.core import metrics

DOCS = Path(__file__).resolve().parents[1] / "docs" / "metrics.md"


def test_docs_metrics_table_lists_every_metric_with_its_unit_in_the_registry_order():
    rows = re.findall(r"^\| `([a-z_]+)` \|([^|]*)\|", DOCS.read_text(), flags=re.M)
    assert [(key, unit.strip()) for key, unit in rows] == [(m.name, m.unit) for m in metrics.METRICS]


def test_every_table_derives_from_the_registry():
    by_name = {m.name: m for m in metrics.METRICS}
    assert len(by_name) == len(metrics.METRICS)  # one entry per key
    assert report.REPORT_COLUMNS == tuple(m.name for m in metrics.METRICS if m.report)
    assert set(report.HIGHER_IS_BETTER) == {"obstacle_clearance_min", "robot_separation_min", "robot_separation_final"}
    assert all(by_name[m].better == "higher" for m in report.HIGHER_IS_BETTER)
    assert list(metrics.METRIC_KEYS) == [c for c in results.TAIL_COLUMNS if c in by_name]
    assert "reference_capped_steps" in results.INTEGER_COLUMNS and "tracking_rms" not in results.INTEGER_COLUMNS
    assert set(figures.SWEEP_METRICS) <= set(by_name) and set(leaderboard.LEADERBOARD_METRICS) <= set(by_name)
    assert all(m.better in ("lower", "higher", "") and m.kind in ("float", "int") for m in metrics.METRICS)
    assert all(m.unit == metrics.METRIC_UNITS[m.name] and m.doc == metrics.METRIC_GLOSSARY[m.name]
               for m in metrics.METRICS)


def test_a_run_gives_every_registered_metric():
    from nsb_mujoco.scenario import load_scenario
    from nsb_mujoco.sim import simulate

    traj = simulate(load_scenario("paper_case1_2d", ["duration=0.1"]), "pd_smc")
    assert set(metrics.METRIC_KEYS) <= set(traj.metrics[0])
