"""The paper's claims and the printed laws' known failure modes (nsb_mujoco.bench.claims, which the report
judges by the same thresholds) on whole runs of their scenarios; the feed-forward, obstacle and Case 2
geometry claims on shortened runs."""

import copy
import json

import numpy as np
import pytest

from nsb_mujoco.bench import plan, run_bench
from nsb_mujoco.bench.claims import CLAIMS, judge
from nsb_mujoco.run import run_scenario
from nsb_mujoco.scenario import load_scenario


SCENARIOS = sorted({claim.scenario for claim in CLAIMS})


@pytest.fixture(scope="module")
def summary(tmp_path_factory):
    """Every scenario a claim is about, whole, with all five controllers, through the bench."""
    out = tmp_path_factory.mktemp("claims")
    result = run_bench(plan(SCENARIOS, "all"), out, workers=2, figures=False)
    assert result.failed == 0
    return json.loads((out / "summary.json").read_text())


@pytest.mark.parametrize("index", range(len(CLAIMS)), ids=[f"{c.scenario}-{i}" for i, c in enumerate(CLAIMS)])
def test_the_bench_reproduces_each_claim(summary, index):
    claim, status, numbers = judge(summary)[index]
    assert status == "reproduced", f"{claim.scenario}: {claim.statement}: {numbers}"


def test_a_claim_that_fails_is_reported_so(summary):
    """The judge can fail: Case 1 with PD-SMC made to track perfectly breaks "PD-SMC keeps an error"."""
    doctored = copy.deepcopy(summary)
    for entry in doctored:
        if entry["scenario"] == "paper_case1_2d" and entry["controller"] == "pd_smc":
            entry["metrics"]["tracking_final"]["mean"] = 1e-4
    verdicts = {claim.statement[:20]: status for claim, status, _ in judge(doctored)}
    assert verdicts["PD-SMC keeps a visib"] == "not reproduced"
    assert verdicts["APD-SMC and ASMC sit"] == "not reproduced"
    assert all(status == "not run" for claim, status, _ in judge([e for e in summary
                                                                  if e["scenario"] != "paper_case2_3d"])
               if claim.scenario == "paper_case2_3d")


def test_the_rbf_network_learns_the_constant_disturbance(summary):
    rpd = next(e for e in summary if e["scenario"] == "paper_case1_2d" and e["controller"] == "rpd_smc")
    assert rpd["metrics"]["tracking_final"]["mean"] < 0.005  # RPD-SMC too ends with zero error


def test_target_feedforward_reduces_or_removes_the_radial_lag():
    def lag(feedforward):
        sc = load_scenario("paper_case1_2d", [f"outer.target_feedforward={feedforward}", "duration=30"])
        return run_scenario(sc, "irpd_smc").metrics["radius_error_final"]

    without, radial, translation = lag("none"), lag("radial"), lag("translation")
    assert without > 0.05  # the paper's outer layer lags behind the 0.1 m/s target
    # the radial J_3⁺J_3(1 ⊗ q̇_t) is partly undone by the ring task's projection: it only reduces the lag
    assert radial < 0.7 * without
    # the whole target velocity lies in the null space of J_2 and removes it
    assert translation < 0.1 * without


def test_obstacle_on_the_path_is_avoided_and_the_formation_recovers():
    sc = load_scenario("obstacle_path_2d", ["duration=30"])
    m = run_scenario(sc, "irpd_smc").metrics
    d = sc.outer.d
    assert m["safety_violation_time"] > 0  # task 1 really fires ...
    assert m["obstacle_clearance_min"] > 0.85 * d  # ... and keeps the robot near the safety distance
    assert m["spacing_error_final"] < 0.01
    # with the least d the bodies allow (obstacle radius 0.5 + robot radius 0.3) the robot runs much closer
    blind = run_scenario(load_scenario("obstacle_path_2d", ["duration=30", "outer.d=0.8"]), "irpd_smc").metrics
    assert blind["obstacle_clearance_min"] < 0.7 * m["obstacle_clearance_min"]


def test_case2_reaches_the_ring_on_the_sphere_despite_noise():
    """The octahedral ring: the ring's six edges reach l = √2 R on the sphere of
    radius R. (The ring alone does not make an octahedron: the robots may gather on one side.)"""
    sc = load_scenario("paper_case2_3d", ["duration=40"])
    r = run_scenario(sc, "irpd_smc")
    m = r.metrics
    assert not m["diverged"]
    assert m["spacing_error_final"] < 0.1 and m["radius_error_final"] < 0.3
    q = r.trajectory.q[0, -1]
    target = r.trajectory.target[-1]
    np.testing.assert_allclose(np.linalg.norm(q - target, axis=1), 5.0, atol=0.4)
    edges = np.linalg.norm(q - np.roll(q, 1, axis=0), axis=1)  # index ring order in 3D
    np.testing.assert_allclose(edges, np.sqrt(2) * 5.0, atol=0.3)
