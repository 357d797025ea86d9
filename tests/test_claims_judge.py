"""The claims' judge (nsb_mujoco.bench.claims) on hand-built per-run rows: every run counts, a diverged or
errored seed fails the claims it covers with the reason, comparisons go seed by seed. Fast: no simulation
(tests/test_paper_claims.py judges real benches)."""

import copy

from nsb_mujoco.bench.claims import CLAIMS, NOT_REPRODUCED, NOT_RUN, REPRODUCED, judge
from nsb_mujoco.bench.report import summarize, write_report
from nsb_mujoco.bench.results import read_results, write_results

# Case 1's numbers as measured (one seed, nsb-mujoco's default bench; docs: the claims' thresholds)
CASE1 = {
    "irpd_smc": {"tracking_final": 5.75e-4, "radius_error_final": 0.0997, "spacing_error_final": 2.19e-4,
                 "torque_peak": 38.2, "torque_final": 2.0},
    "rpd_smc": {"tracking_final": 5.74e-4, "radius_error_final": 0.0996, "spacing_error_final": 2.18e-4,
                "torque_peak": 64.0, "torque_final": 2.0},
    "pd_smc": {"tracking_final": 0.0635, "radius_error_final": 0.144, "spacing_error_final": 2.5e-13,
               "torque_peak": 73.0, "torque_final": 2.0},
    "apd_smc": {"tracking_final": 0.0383, "radius_error_final": 0.126, "spacing_error_final": 0.0016,
                "torque_peak": 64.1, "torque_final": 2.0},
    "asmc": {"tracking_final": 0.0364, "radius_error_final": 0.124, "spacing_error_final": 0.00253,
             "torque_peak": 52.6, "torque_final": 2.0},
}
DRAWS = {"draw_start": None, "draw_mass_scale": None, "draw_disturbance_scale": None, "draw_obstacle": None}


def row(scenario, controller, seed, **metrics):
    base = {"scenario": scenario, "controller": controller, "seed": seed, "status": "ok", "message": "",
            "success": True, "failure": None, "tracking_rms": 0.06, "velocity_error_final": 0.01,
            "torque_applied_peak": 38.0, "saturation_fraction": 0.0, "control_variation": 0.01,
            "obstacle_clearance_min": None, "safety_violation_time": 0.0, "robot_separation_min": 5.8,
            "robot_separation_final": 5.9, "collision_time": None, "collision_pair": None,
            "reference_capped_steps": 0, "settling_time": 3.3, "diverged": False, **DRAWS}
    return {**base, **metrics}


def case1(seeds=(0, 1, 2)):
    return [row("paper_case1_2d", name, seed, **values) for seed in seeds for name, values in CASE1.items()]


def verdicts(rows, scenario="paper_case1_2d"):
    """statement → (status, measured) of the claims on scenario."""
    return {c.statement: (status, numbers) for c, status, numbers in judge(rows) if c.scenario == scenario}


def claim_about(words):
    return next(c.statement for c in CLAIMS if words in c.statement)


PD_ERROR = claim_about("PD-SMC keeps a visible steady-state error")
BETWEEN = claim_about("APD-SMC and ASMC sit in between")
IRPD_NULL = claim_about("IRPD-SMC reaches near-zero error")
CIRCLE = claim_about("end on the circle of radius R")


def test_every_case1_claim_holds_on_the_measured_rows_and_the_others_are_not_run():
    judged = judge(case1())
    assert all(status == REPRODUCED for c, status, _ in judged if c.scenario == "paper_case1_2d"), judged
    assert all(status == NOT_RUN for c, status, _ in judged if c.scenario != "paper_case1_2d")
    status, numbers = verdicts(case1())[PD_ERROR]
    assert "0.0635" in numbers and "over 3 seeds" in numbers


def test_a_diverged_seed_fails_every_claim_it_covers_with_the_reason():
    rows = case1()
    bad = next(r for r in rows if r["controller"] == "pd_smc" and r["seed"] == 1)
    bad.update(status="diverged", message="robot 3 is 1.2e+03 m from the target at t = 12.3 s", success=False,
               diverged=True, tracking_final=None)
    judged = verdicts(rows)
    for statement in (PD_ERROR, BETWEEN, CIRCLE):  # every claim that reads PD-SMC
        status, numbers = judged[statement]
        assert status == NOT_REPRODUCED
        assert "seed 1: pd_smc diverged: robot 3 is 1.2e+03 m from the target" in numbers
        assert "fails on 1 of 3 seeds" in numbers
    assert judged[IRPD_NULL][0] == REPRODUCED  # a claim that does not read PD-SMC is not touched


def test_a_diverged_run_with_every_metric_still_fails():
    """Its metrics may even meet the thresholds: a run that did not end healthy proves nothing."""
    rows = case1((0,))
    next(r for r in rows if r["controller"] == "irpd_smc").update(status="diverged", message="non-finite state")
    status, numbers = verdicts(rows)[IRPD_NULL]
    assert status == NOT_REPRODUCED and numbers == "seed 0: irpd_smc diverged: non-finite state"


def test_an_errored_run_fails_with_its_message():
    rows = case1()
    errored = next(r for r in rows if r["controller"] == "asmc" and r["seed"] == 2)
    for key in list(errored):
        if key not in ("scenario", "controller", "seed"):
            errored[key] = None
    errored.update(status="error", message="ValueError: a bad gain")
    status, numbers = verdicts(rows)[BETWEEN]
    assert status == NOT_REPRODUCED and "seed 2: asmc error: ValueError: a bad gain" in numbers


def test_a_missing_metric_fails_and_says_which():
    rows = case1()
    next(r for r in rows if r["controller"] == "apd_smc" and r["seed"] == 0)["tracking_final"] = None
    status, numbers = verdicts(rows)[BETWEEN]
    assert status == NOT_REPRODUCED and "seed 0: apd_smc has no tracking_final" in numbers


def test_a_seed_one_controller_did_not_run_fails_a_claim_about_it():
    rows = [r for r in case1() if not (r["controller"] == "pd_smc" and r["seed"] == 2)]
    status, numbers = verdicts(rows)[PD_ERROR]
    assert status == NOT_REPRODUCED and "seed 2: no run of pd_smc" in numbers


def test_a_comparison_is_judged_seed_by_seed_not_on_the_means():
    """PD-SMC's error is > 5 × IRPD-SMC's on the means (0.04 against 0.0028 m) but not on seed 1."""
    rows = case1((0, 1))
    for r in rows:
        if r["seed"] == 1:
            r["tracking_final"] = {"pd_smc": 0.02, "irpd_smc": 0.005}.get(r["controller"], r["tracking_final"])
    summary = summarize(rows, [])
    means = {e["controller"]: e["metrics"]["tracking_final"]["mean"] for e in summary}
    assert means["pd_smc"] > 5 * means["irpd_smc"]  # what the old judge read
    status, numbers = verdicts(rows)[PD_ERROR]
    assert status == NOT_REPRODUCED
    assert numbers.startswith("seed 1: pd_smc tracking_final 0.02 m, irpd_smc 0.005 m")


def test_a_comparison_needs_the_same_draws_on_a_seed():
    rows = case1((0,))
    next(r for r in rows if r["controller"] == "pd_smc")["draw_start"] = "[[1, 2]]"
    status, numbers = verdicts(rows)[PD_ERROR]
    assert status == NOT_REPRODUCED and "drew different" in numbers


def test_doctoring_one_run_flips_the_claim():
    rows = case1()
    assert verdicts(rows)[PD_ERROR][0] == REPRODUCED
    doctored = copy.deepcopy(rows)
    next(r for r in doctored if r["controller"] == "pd_smc" and r["seed"] == 0)["tracking_final"] = 1e-4
    assert verdicts(doctored)[PD_ERROR][0] == NOT_REPRODUCED
    assert verdicts(doctored)[BETWEEN][0] == NOT_REPRODUCED


def test_swept_rows_and_other_scenarios_are_not_judged():
    swept = [{**r, "robots.mass": 2} for r in case1()]
    assert all(status == NOT_RUN for _, status, _ in judge(swept, ["robots.mass"]))
    assert all(status == NOT_RUN for c, status, _ in judge(case1()[:3]) if c.scenario == "paper_case1_2d"
               and any(name not in ("irpd_smc", "rpd_smc", "pd_smc") for name in c.controllers))


def case2(scenario="paper_case2_3d", seeds=(0, 1)):
    """The printed laws collide (as measured: robots 0.003-0.015 m apart); irpd_smc_formation keeps them apart."""
    rows = []
    for seed in seeds:
        for name in ("irpd_smc", "rpd_smc", "pd_smc", "apd_smc", "asmc"):
            rows.append(row(scenario, name, seed, success=False, collision_time=159.2, collision_pair="1-5",
                            failure="robots 1 and 5 collide at t = 159.2 s: 0.004 m apart < 0.6 m",
                            robot_separation_min=0.004, tracking_final=0.07, radius_error_final=0.19,
                            spacing_error_final=0.03, obstacle_clearance_min=1.97, safety_violation_time=13.0))
        rows.append(row(scenario, "irpd_smc_formation", seed, robot_separation_min=6.8, tracking_final=0.074,
                        radius_error_final=0.057, spacing_error_final=0.03, obstacle_clearance_min=1.96,
                        safety_violation_time=11.5))
    return rows


COLLIDE = claim_about("law as printed: two robots' bodies overlap")
APART = claim_about("cure: irpd_smc_formation (centroid task")


def test_the_collision_claims_read_collision_time():
    judged = verdicts(case2(), "paper_case2_3d")
    assert judged[COLLIDE][0] == REPRODUCED and "collision_time 159 s" in judged[COLLIDE][1]
    assert judged[APART][0] == REPRODUCED
    # a printed law that does not collide on one seed breaks "every printed law collides"
    rows = case2()
    next(r for r in rows if r["controller"] == "rpd_smc" and r["seed"] == 1).update(
        collision_time=None, collision_pair=None, success=True, failure=None, robot_separation_min=1.2)
    status, numbers = verdicts(rows, "paper_case2_3d")[COLLIDE]
    assert status == NOT_REPRODUCED and "seed 1:" in numbers and "rpd_smc collision_time none" in numbers
    # the cure collides on one seed: no cure
    rows = case2()
    next(r for r in rows if r["controller"] == "irpd_smc_formation" and r["seed"] == 0).update(
        collision_time=80.0, collision_pair="2-3", success=False, failure="robots 2 and 3 collide ...")
    assert verdicts(rows, "paper_case2_3d")[APART][0] == NOT_REPRODUCED


def test_rows_of_a_version_without_the_collision_metric_fail_the_collision_claims():
    rows = [{k: v for k, v in r.items() if k not in ("collision_time", "collision_pair")} for r in case2()]
    status, numbers = verdicts(rows, "paper_case2_3d")[COLLIDE]
    assert status == NOT_REPRODUCED and "has no column collision_time" in numbers


def test_the_avoidance_claim_on_obstacle_path_3d():
    avoid = claim_about("the obstacle on robot 2's path is avoided")
    rows = case2("obstacle_path_3d")
    assert verdicts(rows, "obstacle_path_3d")[avoid][0] == REPRODUCED
    next(r for r in rows if r["controller"] == "asmc" and r["seed"] == 1)["obstacle_clearance_min"] = 1.4
    status, numbers = verdicts(rows, "obstacle_path_3d")[avoid]
    assert status == NOT_REPRODUCED and "seed 1:" in numbers and "obstacle_clearance_min 1.4 m" in numbers
    blind = case2("obstacle_path_3d")
    for r in blind:
        r["safety_violation_time"] = 0.0  # task 1 never fired: nothing was avoided
    assert verdicts(blind, "obstacle_path_3d")[avoid][0] == NOT_REPRODUCED


def test_the_report_judges_the_rows_beside_it_and_says_what_the_claims_rest_on(tmp_path):
    rows = case1()
    next(r for r in rows if r["controller"] == "pd_smc" and r["seed"] == 1).update(
        status="diverged", message="non-finite state", success=False)
    write_results(tmp_path / "results.csv", rows, [])

    class Unit:
        seeds = [0, 1, 2]
    write_report(tmp_path / "report.md", summarize(rows, []), [], {}, [Unit()], read_results(tmp_path / "results.csv",
                                                                                          []))
    text = (tmp_path / "report.md").read_text()
    lines = {line.split(" | ")[1]: line for line in text.splitlines() if line.startswith("| paper_case1_2d | ")}
    assert "| not reproduced | seed 1: pd_smc diverged: non-finite state (fails on 1 of 3 seeds) |" in lines[PD_ERROR]
    assert "`switch: tanh`" in lines[PD_ERROR] and "`switch: sign`" in lines[PD_ERROR]
    assert "`switch: tanh`" in lines[BETWEEN]
    assert "| reproduced |" in lines[IRPD_NULL]
    assert "paper_case2_3d" not in text  # not run: not shown
    # rows given are judged as given
    write_report(tmp_path / "report.md", summarize(case1(), []), [], {}, [Unit()], case1())
    assert "not reproduced" not in (tmp_path / "report.md").read_text()


def test_the_success_legend_lists_every_criterion(tmp_path):
    class Unit:
        seeds = [0]
    write_report(tmp_path / "report.md", summarize(case1((0,)), []), [], {}, [Unit()], [])
    legend = next(line for line in (tmp_path / "report.md").read_text().splitlines() if line.startswith("| success |"))
    for criterion in ("diverge", "reference speed", "tracking_final", "radius_error_final", "spacing_error_final",
                      "clearance_margin", "collisions: forbid", "2 × `robots.radius`", "obstacle's",
                      "separation_margin", "final_separation"):
        assert criterion in legend, criterion
