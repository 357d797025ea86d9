"""The paper's claims, the printed laws' known failure modes and the shipped variants that cure them
(nsb_mujoco.bench.claims, which the report judges by the same thresholds) on whole runs of their scenarios,
judged on every run; the feed-forward, obstacle and Case 2 geometry claims on shortened runs.
tests/test_claims_judge.py tests the judge itself on hand-built rows."""

import copy

import numpy as np
import pytest

from nsb_mujoco.bench import plan, run_bench
from nsb_mujoco.bench.claims import CLAIMS, NOT_REPRODUCED, NOT_RUN, REPRODUCED, judge
from nsb_mujoco.run import run_scenario
from nsb_mujoco.scenario import load_scenario
from nsb_mujoco.variants import load_variants

# the shipped variants that do not cure the heavy robot (the report's note says none does)
NO_CURE_HEAVY = ("irpd_smc_aw", "rpd_smc_aw", "irpd_smc_rel", "irpd_smc_cured", "irpd_smc_formation")
# per scenario, every controller and variant a claim about it reads
CONTROLLERS = {scenario: list(dict.fromkeys(name for claim in CLAIMS if claim.scenario == scenario
                                            for name in claim.controllers)) for scenario in
               dict.fromkeys(claim.scenario for claim in CLAIMS)}
CONTROLLERS["heavy_robot_2d"] += [name for name in NO_CURE_HEAVY if name not in CONTROLLERS["heavy_robot_2d"]]
SEEDS = 2  # Case 2's noise differs per seed: every claim is judged on both (the noise-free cases run once)


@pytest.fixture(scope="module")
def bench(tmp_path_factory):
    """Every scenario a claim is about, whole, with every controller and variant its claims read, 2 seeds."""
    out = tmp_path_factory.mktemp("claims")
    variants = load_variants()
    units = [u for scenario, names in CONTROLLERS.items()
             for u in plan([scenario], ",".join(names), seeds=SEEDS, variants=variants)]
    result = run_bench(units, out, workers=2, figures=False)
    assert result.failed == 0
    return result


@pytest.mark.parametrize("index", range(len(CLAIMS)), ids=[f"{c.scenario}-{i}" for i, c in enumerate(CLAIMS)])
def test_the_bench_reproduces_each_claim(bench, index):
    claim, status, numbers = judge(bench.rows)[index]
    assert status == REPRODUCED, f"{claim.scenario}: {claim.statement}: {numbers}"


def test_the_report_judges_every_run_and_says_what_a_claim_rests_on(bench):
    text = (bench.out_dir / "report.md").read_text()
    lines = [line for line in text.splitlines()
             if line.startswith("| ") and line.split(" | ")[0][2:] in CONTROLLERS and line.count(" | ") >= 3]
    assert len(lines) == len(CLAIMS)
    assert "judged on **every run**" in text
    for claim, line in zip(CLAIMS, lines):
        assert claim.note.replace("|", "\\|") in line
        if "sit in between" in claim.statement or "keeps a visible steady-state error" in claim.statement:
            assert "`switch: tanh`" in line  # the two claims that rest on our default say so beside them


def _rows_of(rows, scenario, controller, seed=None):
    return [r for r in rows if r["scenario"] == scenario and r["controller"] == controller
            and (seed is None or r["seed"] == seed)]


def test_a_claim_that_fails_is_reported_so(bench):
    """The judge can fail: one run doctored, or one seed diverged, flips the claims that read it."""
    seeds = sorted({r["seed"] for r in bench.rows})
    doctored = copy.deepcopy(bench.rows)
    for r in _rows_of(doctored, "paper_case1_2d", "pd_smc", seeds[-1]):
        r["tracking_final"] = 1e-4  # PD-SMC made to track perfectly on one seed
    verdicts = {claim.statement[:20]: (status, numbers) for claim, status, numbers in judge(doctored)}
    assert verdicts["PD-SMC keeps a visib"][0] == NOT_REPRODUCED
    assert verdicts["PD-SMC keeps a visib"][1].startswith(f"seed {seeds[-1]}: pd_smc tracking_final 0.0001 m")
    assert verdicts["APD-SMC and ASMC sit"][0] == NOT_REPRODUCED

    diverged = copy.deepcopy(bench.rows)
    for r in _rows_of(diverged, "paper_case2_3d", "asmc", seeds[0]):
        r.update(status="diverged", message="robot 2 is 1.1e+03 m from the target at t = 90 s", success=False)
    before = {claim.statement: status for claim, status, _ in judge(bench.rows)}
    for claim, status, numbers in judge(diverged):
        if claim.scenario == "paper_case2_3d" and "asmc" in claim.controllers:
            assert status == NOT_REPRODUCED and f"seed {seeds[0]}: asmc diverged: robot 2 is 1.1e+03 m" in numbers
        else:  # a claim that does not read the diverged run keeps its verdict
            assert status == before[claim.statement], (claim.statement, numbers)

    assert all(status == NOT_RUN for claim, status, _ in judge([r for r in bench.rows
                                                               if r["scenario"] != "paper_case2_3d"])
               if claim.scenario == "paper_case2_3d")


def test_the_rbf_network_learns_the_constant_disturbance(bench):
    runs = _rows_of(bench.rows, "paper_case1_2d", "rpd_smc")
    assert runs and all(r["tracking_final"] < 0.005 for r in runs)  # RPD-SMC too ends with zero error


def test_no_shipped_option_cures_the_heavy_robot(bench):
    """What the heavy-robot claim's note says: every shipped variant of the network laws fails the task."""
    for name in NO_CURE_HEAVY:
        runs = _rows_of(bench.rows, "heavy_robot_2d", name)
        assert runs and all(r["status"] == "ok" and r["success"] is False for r in runs), name


def _window_errors(controller, overrides):
    """Case 2 without noise: the worst robot's tracking error, mean per 20 s from t = 20 s, as the formation
    travels away from the origin."""
    sc = load_scenario("paper_case2_3d", ["noise.position_std=0", *overrides])
    traj = run_scenario(sc, controller, log_every=100).trajectory
    t, e = traj.t, np.linalg.norm(traj.q_d[0] - traj.q[0], axis=-1).max(axis=1)
    return np.array([e[(t >= lo) & (t < lo + 20)].mean() for lo in range(20, 200, 20)])


def test_irpd_smc_accuracy_decays_away_from_the_origin_and_the_relative_input_keeps_it():
    """The distance claims' notes: the printed network input q_d makes the error grow along Case 2's path
    (0.010 m at 20-40 s, the target 7 m from the origin, to 0.060 m at 180-200 s, 29 m); fed q_d − q_t
    (irpd_smc_rel) it stays at 0.008 m."""
    printed = _window_errors("irpd_smc", [])
    assert printed[-1] > 3 * printed[0] and np.all(np.diff(printed[2:]) > 0)
    relative = _window_errors("irpd_smc", ["controller.irpd_smc.rbf_input=relative"])
    assert relative.max() < 1.5 * relative.min() and relative[-1] < 0.25 * printed[-1]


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
