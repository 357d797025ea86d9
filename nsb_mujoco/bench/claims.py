"""The paper's claims (and the printed laws' known failure modes, and the shipped variants that cure them) as
checks on a bench's runs.

Each claim names a shipped scenario and the controllers (or variants) it is about, says what holds with the
threshold it is judged by, and is judged on **every run** the bench made of that scenario with those
controllers (results.csv's rows), never on means over seeds:

- a claim holds only if it holds on every seed; a run that diverged or raised, a seed one of its controllers
  did not run, or a metric a run lacks fails it, with the reason in the measured text;
- a claim about several controllers (every controller, or a comparison between them) is judged seed by seed
  on the runs of the same seed, which must have drawn the same (``draw_*`` columns);
- a claim whose scenario or controllers the bench did not run is ``NOT_RUN``.

A claim's ``note`` says what it rests on (a default that is ours, not the paper's) or, for a failure mode, what
cures it or that no shipped option does; the report prints it beside the claim. The report's "Paper claims"
section judges every claim the bench ran; ``tests/test_paper_claims.py`` asserts the same claims on the same
thresholds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

from .results import DRAW_COLUMNS

REPRODUCED = "reproduced"
NOT_REPRODUCED = "not reproduced"
NOT_RUN = "not run"


class Missing(Exception):
    """A run lacks a metric a claim reads (null where a value is needed, or a column this version has not)."""


class Run:
    """One run's row as a check reads it: ``run[key]`` a metric, raising Missing (naming the run) when it is
    absent or null; ``run.optional(key)`` one whose null means something (``collision_time``: never)."""

    def __init__(self, name: str, row: dict):
        self.name, self.row = name, row

    def __getitem__(self, key):
        value = self.optional(key)
        if value is None or (isinstance(value, float) and math.isnan(value)):
            raise Missing(f"{self.name} has no {key}")
        return value

    def optional(self, key):
        if key not in self.row:
            raise Missing(f"{self.name}'s row has no column {key}")
        value = self.row[key]
        return None if value == "" else value


Numbers = list  # [(label, value, unit)]: what a check measured on one seed, for the report
Check = Callable[[dict], tuple[bool, Numbers]]  # controller → Run of one seed  ↦  (holds, numbers)


@dataclass(frozen=True)
class Claim:
    scenario: str
    statement: str  # what holds, with the threshold
    controllers: tuple[str, ...]  # the controllers and variants (results' names) whose every run it reads
    check: Check
    note: str = ""  # what the claim rests on, or what cures the failure (or that no shipped option does)


def _v(value) -> str:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return str(value)
    return f"{value:.3g}"


# ---- the checks: each reads one seed's runs -------------------------------------------------------------

ALL = ("irpd_smc", "rpd_smc", "pd_smc", "apd_smc", "asmc")
ADAPTIVE = ("apd_smc", "asmc")


def _irpd_null_error(m):
    e, s = m["irpd_smc"]["tracking_final"], m["irpd_smc"]["spacing_error_final"]
    return e < 0.005 and s < 0.01, [("tracking_final", e, "m"), ("spacing_error_final", s, "m")]


def _settles_on_the_disturbance(name):
    def check(m):
        tau = m[name]["torque_final"]
        return 1.9 < tau < 3.0, [(f"{name} torque_final", tau, "N")]
    return check


def _pd_steady_error(m):
    pd, irpd = m["pd_smc"]["tracking_final"], m["irpd_smc"]["tracking_final"]
    return pd > 0.01 and pd > 5 * irpd, [("pd_smc tracking_final", pd, "m"), ("irpd_smc", irpd, "m")]


def _adaptive_between(m):
    irpd, pd = m["irpd_smc"]["tracking_final"], m["pd_smc"]["tracking_final"]
    inner = {name: m[name]["tracking_final"] for name in ADAPTIVE}
    holds = all(irpd < value < pd for value in inner.values())
    return holds, [*((f"{name} tracking_final", value, "m") for name, value in inner.items()),
                   ("irpd_smc", irpd, "m"), ("pd_smc", pd, "m")]


def _worst(metric: str, bound: float, names=ALL):
    """every controller's metric below bound; the worst shown."""
    def check(m):
        worst = max(m[name][metric] for name in names)
        return worst < bound, [(f"worst {metric}", worst, "m")]
    return check


def _every_success(names):
    def check(m):
        failed = [f"{name}: {m[name].optional('failure')}" for name in names if m[name]["success"] is not True]
        return not failed, [("failed", "; ".join(failed), "")] if failed else [("success", f"{len(names)} of "
                                                                                          f"{len(names)}", "")]
    return check


def _lower_peak(m):
    irpd, rpd = m["irpd_smc"]["torque_peak"], m["rpd_smc"]["torque_peak"]
    return irpd < 0.7 * rpd, [("irpd_smc torque_peak", irpd, "N"), ("rpd_smc", rpd, "N")]


def _ring_on_the_sphere(m):
    worst = max(m[name]["spacing_error_final"] for name in ALL)
    radius = max(m[name]["radius_error_final"] for name in ALL)
    return worst < 0.1 and radius < 0.3, [("worst spacing_error_final", worst, "m"),
                                          ("worst radius_error_final", radius, "m")]


def _when(time) -> tuple:
    """(value, unit) of a time that may be null (never)."""
    return ("none", "") if time is None else (time, "s")


def _collide(names):
    """the printed laws' bodies overlap: collision_time set, the task failed, for each of names."""
    def check(m):
        numbers, holds = [], True
        for name in names:
            when, success = m[name].optional("collision_time"), m[name]["success"]
            apart = m[name]["robot_separation_min"]
            holds &= when is not None and success is False
            numbers.append((f"{name} collision_time", *_when(when)))
            numbers.append(("robot_separation_min", apart, "m"))
        return holds, numbers
    return check


def _apart(name):
    """no collision and the task done (success), for the variant name."""
    def check(m):
        run = m[name]
        when, success, apart = run.optional("collision_time"), run["success"], run["robot_separation_min"]
        numbers = [(f"{name} robot_separation_min", apart, "m"), ("collision_time", *_when(when))]
        if success is not True:
            numbers.append(("failure", run.optional("failure"), ""))
        return when is None and success is True, numbers  # collision_time null: never closer than the bodies
    return check


def _adaptive_gains_grow(m):
    shares = {name: m[name]["saturation_fraction"] for name in ADAPTIVE}
    return all(value > 0.1 for value in shares.values()), [(f"{name} saturation_fraction", value, "")
                                                           for name, value in shares.items()]


def _leak_bounds_the_gains(names, share: float, torque: float):
    def check(m):
        numbers, holds = [], True
        for name in names:
            s, tau = m[name]["saturation_fraction"], m[name]["torque_final"]
            holds &= s < share and tau < torque
            numbers += [(f"{name} saturation_fraction", s, ""), ("torque_final", tau, "N")]
        return holds, numbers
    return check


def _wind_up(kept=("pd_smc", "apd_smc", "asmc"), done=("pd_smc", "apd_smc", "asmc"), bound=None):
    """IRPD-SMC and RPD-SMC lose the formation (tracking_final > 1 m); kept's errors below bound (if any) and
    done's runs do the task."""
    lost = ("irpd_smc", "rpd_smc")

    def check(m):
        errors = {name: m[name]["tracking_final"] for name in (*lost, *kept)}
        success = {name: m[name]["success"] for name in done}
        holds = (all(errors[name] > 1.0 for name in lost) and all(value is True for value in success.values())
                 and (bound is None or all(errors[name] < bound for name in kept)))
        return holds, [*((f"{name} tracking_final", errors[name], "m") for name in (*lost, *(kept if bound else ()))),
                       *((f"{name} success", v, "") for name, v in success.items())]
    return check


def _cured(names):
    """each of names does the task (success)."""
    def check(m):
        numbers, holds = [], True
        for name in names:
            run = m[name]
            holds &= run["success"] is True
            numbers.append((f"{name} tracking_final", run["tracking_final"], "m"))
            if run["success"] is not True:
                numbers.append(("failure", run.optional("failure"), ""))
        return holds, numbers
    return check


def _avoided_and_recovered(names, d: float, margin: float, tracking: float, radius: float, spacing: float):
    def check(m):
        numbers, holds = [], True
        for name in names:
            run = m[name]
            clear, inside = run["obstacle_clearance_min"], run["safety_violation_time"]
            e, r, s = run["tracking_final"], run["radius_error_final"], run["spacing_error_final"]
            if not (inside > 0 and clear >= d - margin and e <= tracking and r <= radius and s <= spacing):
                holds = False
                numbers.append((f"{name} misses", f"clearance {_v(clear)} m after {_v(inside)} s inside d, errors "
                                f"{_v(e)}, {_v(r)}, {_v(s)} m", ""))
        worst = {key: max(m[name][key] for name in names) for key in
                 ("tracking_final", "radius_error_final", "spacing_error_final")}
        numbers += [("least obstacle_clearance_min", min(m[name]["obstacle_clearance_min"] for name in names), "m"),
                    ("least safety_violation_time", min(m[name]["safety_violation_time"] for name in names), "s"),
                    *((f"worst {key}", value, "m") for key, value in worst.items())]
        return holds, numbers
    return check


def _heavy(m):
    rpd, irpd = m["rpd_smc"], m["irpd_smc"]
    settles, e, rms = rpd.optional("settling_time"), rpd["tracking_final"], irpd["tracking_rms"]
    holds = settles is None and e > 1.0 and rms > 2.0 and rpd["success"] is False and irpd["success"] is False
    return holds, [("rpd_smc settling_time", *_when(settles)),
                   ("tracking_final", e, "m"), ("irpd_smc tracking_rms", rms, "m"),
                   ("irpd_smc failure", irpd.optional("failure"), "")]


def _far_from_the_origin(m):
    e = m["irpd_smc"]["tracking_final"]
    return e > 0.05, [("irpd_smc tracking_final", e, "m")]


def _relative_input(m):
    rel, irpd = m["irpd_smc_rel"]["tracking_final"], m["irpd_smc"]["tracking_final"]
    return rel < 0.03 and rel < 0.5 * irpd, [("irpd_smc_rel tracking_final", rel, "m"), ("irpd_smc", irpd, "m")]


# ---- the claims ----------------------------------------------------------------------------------------

TANH = ("rests on `switch: tanh` (docs/math.md; our default, the paper's figures'): the error is tanh's boundary "
        "layer (5 e + 10 tanh(4 e) = 2 gives 0.0635 m); with `switch: sign` PD-SMC's k = 10 > 2 N drives it to 2.1e-4 m "
        "(measured), chattering (control_variation 17.6 N against 7.1e-4 N)")
BETWEEN = ("rests on `switch: tanh` (docs/math.md): the upper bound, PD-SMC's error, is tanh's boundary layer; with "
           "`switch: sign` all four end below 1e-3 m (measured: PD-SMC 2.1e-4, APD-SMC 7.1e-4, ASMC 5.0e-4, "
           "IRPD-SMC 2.3e-4 m) and the order does not hold")
NO_CURE_HEAVY = ("no shipped option cures it: irpd_smc_aw, rpd_smc_aw, irpd_smc_rel, irpd_smc_cured and "
                 "irpd_smc_formation each fail the task here too (measured; tests/test_paper_claims.py). PD-SMC and "
                 "APD-SMC do the task")
R, D, L3 = 5.0, 2.0, math.sqrt(2) * 5.0  # Case 2's R, d and l
CLAIMS = (
    Claim("paper_case1_2d", "IRPD-SMC reaches near-zero error despite the constant 2 N disturbance from t = 40 s "
          "(tracking_final < 0.005 m, spacing_error_final < 0.01 m)", ("irpd_smc",), _irpd_null_error),
    Claim("paper_case1_2d", "at the end IRPD-SMC's commands settle near the 2 N disturbance (1.9 N < torque_final "
          "< 3 N)", ("irpd_smc",), _settles_on_the_disturbance("irpd_smc")),
    Claim("paper_case1_2d", "at the end RPD-SMC's commands too settle near the 2 N disturbance (1.9 N < "
          "torque_final < 3 N)", ("rpd_smc",), _settles_on_the_disturbance("rpd_smc")),
    Claim("paper_case1_2d", "PD-SMC keeps a visible steady-state error after t = 40 s (tracking_final > 0.01 m and "
          "> 5 × IRPD-SMC's)", ("pd_smc", "irpd_smc"), _pd_steady_error, TANH),
    Claim("paper_case1_2d", "APD-SMC and ASMC sit in between (IRPD-SMC < tracking_final < PD-SMC)",
          ("irpd_smc", "pd_smc", "apd_smc", "asmc"), _adaptive_between, BETWEEN),
    Claim("paper_case1_2d", "the robots end on the circle of radius R, with a small lag behind the moving target "
          "(radius_error_final < 0.2 m for every controller)", ALL, _worst("radius_error_final", 0.2)),
    Claim("paper_case1_2d", "every controller does the task (success: within 0.02 R, 0.05 R and 0.05 l, no "
          "collision)", ALL, _every_success(ALL)),
    Claim("paper_case1_2d", "IRPD-SMC's initial commanded peak is clearly lower than RPD-SMC's (arctan-bounded "
          "against linear PD terms; torque_peak < 0.7 × RPD-SMC's)", ("irpd_smc", "rpd_smc"), _lower_peak),
    Claim("paper_case2_3d", "the six robots reach a ring of equal edges √2 R on the sphere despite noise and "
          "disturbance (spacing_error_final < 0.1 m, radius_error_final < 0.3 m for every controller)", ALL,
          _ring_on_the_sphere,
          "a ring, not the octahedron: the paper's tasks leave the shape free (docs/math.md)"),
    Claim("paper_case2_3d", "law as printed: two robots' bodies overlap (centres closer than 2 × robots.radius: "
          "collision_time set) and every printed law fails the task; the paper's "
          "\"distributed evenly\" is not reproduced", ALL, _collide(ALL),
          "the ring task holds the edges at l, not the robots apart (docs/metrics.md, the verdict)"),
    Claim("paper_case2_3d", "cure: irpd_smc_formation (centroid task and robot avoidance at 1 m) keeps the bodies "
          "apart (collision_time null) and does the task (success)",
          ("irpd_smc_formation",), _apart("irpd_smc_formation")),
    Claim("paper_case2_3d", "law as printed: under noise APD-SMC's and ASMC's adaptive gains grow without bound, "
          "so their commands clip (saturation_fraction > 0.1)", ADAPTIVE, _adaptive_gains_grow),
    Claim("paper_case2_3d", "cure: σ-modification 0.1 (apd_smc_leak, asmc_leak) bounds the gains "
          "(saturation_fraction < 0.01, torque_final < 40 N, where the printed laws end near 270 N)",
          ("apd_smc_leak", "asmc_leak"), _leak_bounds_the_gains(("apd_smc_leak", "asmc_leak"), 0.01, 40.0),
          "judged on the gains only: these runs still fail the task on Case 2's collision"),
    Claim("paper_case2_3d", "law as printed: IRPD-SMC's accuracy decays as the formation moves away from the origin "
          "(the network's input holds q_d and its centres lie in [−3, 3]): at the end of Case 2, the target about "
          "30 m from the origin, tracking_final > 0.05 m", ("irpd_smc",), _far_from_the_origin,
          "the rows hold the final window only; the growth along the path (without noise 0.010 m at 20-40 s, 7 m "
          "from the origin, to 0.060 m at 180-200 s) is measured on the logged error in tests/test_paper_claims.py"),
    Claim("paper_case2_3d", "cure: irpd_smc_rel (`rbf_input: relative`, the network fed q_d − q_t) keeps its "
          "accuracy far from the origin (tracking_final < 0.03 m and < 0.5 × IRPD-SMC's on the same seed)",
          ("irpd_smc_rel", "irpd_smc"), _relative_input,
          "without noise its error stays at 0.008 m along the whole path, where the printed input's grows to "
          "0.060 m (measured; tests/test_paper_claims.py); under noise 0.5 (noisy_case2_3d) it halves the final "
          "error only (0.040-0.046 against 0.080-0.094 m over 8 seeds). Judged on the accuracy only: these runs "
          "still fail the task on Case 2's collision, and over the stress suite the variant's verdicts barely move"),
    Claim("obstacle_path_3d", f"the obstacle on robot 2's path is avoided and the formation recovers for every "
          f"controller: task 1 fires (safety_violation_time > 0), obstacle_clearance_min ≥ d − 0.25 d = "
          f"{0.75 * D:g} m, final-window errors within the success tolerances (tracking_final ≤ 0.02 R = "
          f"{0.02 * R:g} m, radius_error_final ≤ 0.05 R = {0.05 * R:g} m, spacing_error_final ≤ 0.05 l = "
          f"{0.05 * L3:.3g} m)", ALL,
          _avoided_and_recovered(ALL, D, 0.25 * D, 0.02 * R, 0.05 * R, 0.05 * L3),
          "the task's verdict still fails on the collision below (success needs both)"),
    Claim("obstacle_path_3d", "law as printed: two robots' bodies overlap (centres closer than 2 × robots.radius: "
          "collision_time set) and every printed law fails the task", ALL, _collide(ALL)),
    Claim("obstacle_path_3d", "cure: irpd_smc_formation keeps the bodies apart (collision_time null) and does the task "
          "(success)", ("irpd_smc_formation",),
          _apart("irpd_smc_formation")),
    Claim("saturated_case1_2d", "law as printed: with ±10 N actuators IRPD-SMC and RPD-SMC wind up and lose the "
          "formation (tracking_final > 1 m) while PD-SMC, APD-SMC and ASMC do the task (success)", ALL, _wind_up()),
    Claim("saturated_case1_2d", "cure: conditional anti-windup (irpd_smc_aw, rpd_smc_aw) does the task at ±10 N "
          "(success)", ("irpd_smc_aw", "rpd_smc_aw"), _cured(("irpd_smc_aw", "rpd_smc_aw"))),
    Claim("saturated_near_bound_2d", "law as printed: with ±5 N actuators against a 4.5 N disturbance IRPD-SMC and "
          "RPD-SMC wind up and lose the formation (tracking_final > 1 m) while PD-SMC, APD-SMC and ASMC keep it "
          "(tracking_final < 0.2 m) and APD-SMC and ASMC do the task (success)", ALL,
          _wind_up(done=ADAPTIVE, bound=0.2),
          "PD-SMC's error under the 4.5 N push (0.15 m) is tanh's boundary layer, above the 0.1 m tolerance"),
    Claim("saturated_near_bound_2d", "cure: conditional anti-windup (irpd_smc_aw, rpd_smc_aw) does the task at ±5 N "
          "(success)", ("irpd_smc_aw", "rpd_smc_aw"), _cured(("irpd_smc_aw", "rpd_smc_aw"))),
    Claim("heavy_robot_2d", "law as printed: with robots of 1, 2, 0.5 and 3 kg (the laws tuned for 1 kg) RPD-SMC "
          "never settles (settling_time null, tracking_final > 1 m) and IRPD-SMC swings out before it settles "
          "(tracking_rms > 2 m: its 3 kg robot 40 m off its reference at t = 12 s); both fail the task",
          ("irpd_smc", "rpd_smc"), _heavy, NO_CURE_HEAVY),
)


# ---- the judge ----------------------------------------------------------------------------------------

def _draws(row: dict) -> tuple:
    return tuple(None if row.get(k) in (None, "") else str(row.get(k)) for k in DRAW_COLUMNS)


def _message(row: dict) -> str:
    text = " ".join(str(row.get("message") or "").split())
    return text if len(text) <= 160 else text[:157] + "..."


def _seed(claim: Claim, runs: dict, seed) -> tuple[bool, Numbers | str]:
    """(holds, numbers) of claim on one seed, or (False, the reason) where a run is missing, unhealthy or
    lacks a metric."""
    problems = []
    for name in claim.controllers:
        row = runs[name].get(seed)
        if row is None:
            problems.append(f"no run of {name}")
        elif row.get("status") != "ok" or row.get("diverged") is True:
            status = row.get("status") if row.get("status") != "ok" else "diverged"
            problems.append(f"{name} {status}" + (f": {_message(row)}" if _message(row) else ""))
    if not problems and len({_draws(runs[name][seed]) for name in claim.controllers}) > 1:
        problems.append("its runs drew different starts, masses or disturbances: " + ", ".join(
            f"{name} {'/'.join(str(v) for v in _draws(runs[name][seed]) if v is not None)}"
            for name in claim.controllers))
    if problems:
        return False, "; ".join(problems)
    try:
        return claim.check({name: Run(name, runs[name][seed]) for name in claim.controllers})
    except Missing as err:
        return False, str(err)


def _text(numbers: Numbers) -> str:
    return ", ".join(f"{label} {_v(value)}{' ' + unit if unit else ''}" for label, value, unit in numbers)


def _over_seeds(per_seed: list[Numbers]) -> str:
    """The numbers of every seed in one line: a label's range where the seeds differ."""
    if len(per_seed) == 1:
        return _text(per_seed[0])
    parts = []
    for k, (label, _, unit) in enumerate(per_seed[0]):
        values = [numbers[k][1] for numbers in per_seed if k < len(numbers)]
        if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
            lo, hi = min(values), max(values)
            text = _v(lo) if _v(lo) == _v(hi) else f"{_v(lo)} … {_v(hi)}"
        else:
            distinct = list(dict.fromkeys(_v(v) for v in values))
            text = " / ".join(distinct[:3]) + (" / …" if len(distinct) > 3 else "")
        parts.append(f"{label} {text}{' ' + unit if unit else ''}")
    return ", ".join(parts) + f" (over {len(per_seed)} seeds)"


def judge_claim(claim: Claim, runs: dict) -> tuple[str, str]:
    """(REPRODUCED | NOT_REPRODUCED, the numbers) of one claim on runs: controller → seed → row, holding
    every controller of the claim; every seed any of them ran is judged."""
    seeds = sorted({seed for name in claim.controllers for seed in runs[name]})
    held, failed = [], []
    for seed in seeds:
        holds, numbers = _seed(claim, runs, seed)
        if holds:
            held.append(numbers)
        else:
            failed.append((seed, numbers if isinstance(numbers, str) else _text(numbers)))
    if not failed:
        return REPRODUCED, _over_seeds(held)
    reasons: dict = {}  # the same reason on many seeds is said once
    for seed, text in failed:
        reasons.setdefault(text, []).append(seed)
    shown = "; ".join(f"{_seeds(where)}: {text}" for text, where in list(reasons.items())[:3])
    more = f"; and {len(reasons) - 3} other reasons" if len(reasons) > 3 else ""
    of = f" (fails on {len(failed)} of {len(seeds)} seeds)" if len(seeds) > 1 else ""
    return NOT_REPRODUCED, shown + more + of


def _seeds(seeds: list) -> str:
    if len(seeds) == 1:
        return f"seed {seeds[0]}"
    if len(seeds) <= 4:
        return "seeds " + ", ".join(map(str, seeds))
    return f"seeds {seeds[0]}, {seeds[1]}, …, {seeds[-1]}"


def judge(rows, grid_keys=()) -> list[tuple[Claim, str, str]]:
    """(claim, REPRODUCED | NOT_REPRODUCED | NOT_RUN, the numbers) for every claim, judged on a bench's rows
    (results.csv's: scenario, controller, seed, status, message, success, failure, the metrics and draws).
    Rows of a swept grid point (a value in a grid_keys column) are another scenario: not judged."""
    runs: dict = {}
    for row in rows:
        if any(row.get(k) not in (None, "") for k in grid_keys):
            continue
        runs.setdefault(row["scenario"], {}).setdefault(row["controller"], {})[row["seed"]] = row
    out = []
    for claim in CLAIMS:
        ran = runs.get(claim.scenario, {})
        if not all(name in ran for name in claim.controllers):
            out.append((claim, NOT_RUN, ""))
            continue
        out.append((claim, *judge_claim(claim, ran)))
    return out
