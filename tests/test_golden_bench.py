"""Regression: every metric of the paper's two cases (paper_case1_2d and paper_case2_3d, every built-in
controller, the scenarios' seed) against tests/data/default_bench_metrics.json, a file recorded from a
real run (its ``recorded_at`` names the commit). Re-record it only on purpose, in a commit of its own,
when a change is meant to move these numbers: ``python tests/record_golden.py``."""

import json
import math
from pathlib import Path

import pytest

from nsb_mujoco.bench import plan, run_units

GOLDEN = json.loads((Path(__file__).parent / "data" / "default_bench_metrics.json").read_text())
RELATIVE, ABSOLUTE = 1e-9, 1e-12


def _close(value, expected) -> bool:
    if expected is None or isinstance(expected, (bool, str)):
        return value == expected
    return value is not None and math.isclose(value, expected, rel_tol=RELATIVE, abs_tol=ABSOLUTE)


@pytest.fixture(scope="module")
def default_bench_rows():
    rows = []
    for unit in plan(["paper_case1_2d", "paper_case2_3d"]):
        rows += run_units([unit], keep_trajectory=False)[0].rows
    return {(r["scenario"], r["controller"], r["seed"]): r for r in rows}


@pytest.mark.parametrize("expected", GOLDEN["metrics"], ids=lambda e: f"{e['scenario']}-{e['controller']}")
def test_default_bench_metrics_match_the_recording(default_bench_rows, expected):
    row = default_bench_rows[(expected["scenario"], expected["controller"], expected["seed"])]
    assert row["status"] == expected["status"]
    moved = {key: (row[key], value) for key, value in expected.items()
             if key not in ("scenario", "controller", "seed", "status") and not _close(row[key], value)}
    assert not moved, f"metrics moved (now, recorded): {moved}"


def test_the_recording_covers_the_default_bench(default_bench_rows):
    assert set(default_bench_rows) == {(e["scenario"], e["controller"], e["seed"]) for e in GOLDEN["metrics"]}
