"""The paper's claims (and the printed laws' known failure modes) as checks on a bench's runs.

Each claim names a shipped scenario and the controllers (or variants) it is about, says what holds with the
threshold it is judged by, and is judged on **every run** the bench made of that scenario with those
controllers (results.csv's rows), never on means over seeds:

- a claim holds only if it holds on every seed; a run that diverged or raised, a seed one of its controllers
  did not run, or a metric a run lacks fails it, with the reason in the measured text;
- a claim about several controllers (every controller, or a comparison between them) is judged seed by seed
  on the runs of the same seed, which must have drawn the same (``draw_*`` columns);
- a claim whose scenario or controllers the bench did not run is ``NOT_RUN``.

The report's "Paper claims"
section judges every claim the bench ran; ``tests/test_paper_claims.py`` asserts the same claims on the same
thresholds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

REPRODUCED = "reproduced"
NOT_REPRODUCED = "not reproduced"
NOT_RUN = "not run"
DRAW_COLUMNS = ("draw_start", "draw_mass_scale", "draw_disturbance_scale", "draw_obstacle")  # bench.results'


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


def _lower_peak(m):
    irpd, rpd = m["irpd_smc"]["torque_peak"], m["rpd_smc"]["torque_peak"]
    return irpd < 0.7 * rpd, [("irpd_smc torque_peak", irpd, "N"), ("rpd_smc", rpd, "N")]


def _ring_on_the_sphere(m):
    worst = max(m[name]["spacing_error_final"] for name in ALL)
    radius = max(m[name]["radius_error_final"] for name in ALL)
    return worst < 0.1 and radius < 0.3, [("worst spacing_error_final", worst, "m"),
                                          ("worst radius_error_final", radius, "m")]


def _adaptive_gains_grow(m):
    shares = {name: m[name]["saturation_fraction"] for name in ADAPTIVE}
    return all(value > 0.1 for value in shares.values()), [(f"{name} saturation_fraction", value, "")
                                                           for name, value in shares.items()]


def _wind_up(m):
    lost = {name: m[name]["tracking_final"] for name in ("irpd_smc", "rpd_smc")}
    kept = {name: m[name]["success"] for name in ("pd_smc", "apd_smc", "asmc")}
    holds = all(value > 1.0 for value in lost.values()) and all(value is True for value in kept.values())
    return holds, [*((f"{name} tracking_final", v, "m") for name, v in lost.items()),
                   *((f"{name} success", v, "") for name, v in kept.items())]


# ---- the claims ----------------------------------------------------------------------------------------

CLAIMS = (
    Claim("paper_case1_2d", "IRPD-SMC reaches near-zero error despite the constant 2 N disturbance from t = 40 s "
          "(tracking_final < 0.005 m, spacing_error_final < 0.01 m)", ("irpd_smc",), _irpd_null_error),
    Claim("paper_case1_2d", "at the end IRPD-SMC's commands settle near the 2 N disturbance (1.9 N < torque_final "
          "< 3 N)", ("irpd_smc",), _settles_on_the_disturbance("irpd_smc")),
    Claim("paper_case1_2d", "PD-SMC keeps a visible steady-state error after t = 40 s (tracking_final > 0.01 m and "
          "> 5 × IRPD-SMC's)", ("pd_smc", "irpd_smc"), _pd_steady_error),
    Claim("paper_case1_2d", "APD-SMC and ASMC sit in between (IRPD-SMC < tracking_final < PD-SMC)",
          ("irpd_smc", "pd_smc", "apd_smc", "asmc"), _adaptive_between),
    Claim("paper_case1_2d", "the robots end on the circle of radius R, with a small lag behind the moving target "
          "(radius_error_final < 0.2 m for every controller)", ALL, _worst("radius_error_final", 0.2)),
    Claim("paper_case1_2d", "IRPD-SMC's initial commanded peak is clearly lower than RPD-SMC's (arctan-bounded "
          "against linear PD terms; torque_peak < 0.7 × RPD-SMC's)", ("irpd_smc", "rpd_smc"), _lower_peak),
    Claim("paper_case2_3d", "the six robots reach a ring of equal edges √2 R on the sphere despite noise and "
          "disturbance (spacing_error_final < 0.1 m, radius_error_final < 0.3 m for every controller)", ALL,
          _ring_on_the_sphere),
    Claim("paper_case2_3d", "law as printed: under noise APD-SMC's and ASMC's adaptive gains grow without bound, "
          "so their commands clip (saturation_fraction > 0.1)", ADAPTIVE, _adaptive_gains_grow),
    Claim("saturated_case1_2d", "law as printed: with ±10 N actuators IRPD-SMC and RPD-SMC wind up and lose the "
          "formation (tracking_final > 1 m) while PD-SMC, APD-SMC and ASMC do the task (success)", ALL, _wind_up),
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
