"""The paper's claims (and the printed laws' known failure modes) as checks on a bench's summary.

Each claim names a shipped scenario, says what the paper (or the law as printed) shows with the
threshold it is judged by, and reads the means over seeds of the controllers it needs. The report's
"Paper claims" section judges every claim whose scenario and controllers the bench ran;
``tests/test_paper_claims.py`` asserts the same claims on the same thresholds.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

NOT_RUN = "not run"


@dataclass(frozen=True)
class Claim:
    scenario: str
    statement: str  # what holds, with the threshold
    controllers: tuple[str, ...]
    check: Callable[[dict], tuple[bool, str]]  # controller → metric → mean  ↦  (holds, the numbers)


def _v(value) -> str:
    return f"{value:.3g}"


def _irpd_null_error(m):
    e, s = m["irpd_smc"]["tracking_final"], m["irpd_smc"]["spacing_error_final"]
    return e < 0.005 and s < 0.01, f"tracking_final {_v(e)} m, spacing_error_final {_v(s)} m"


def _irpd_settles_on_the_disturbance(m):
    tau = m["irpd_smc"]["torque_final"]
    return 1.9 < tau < 3.0, f"torque_final {_v(tau)} N"


def _pd_steady_error(m):
    pd, irpd = m["pd_smc"]["tracking_final"], m["irpd_smc"]["tracking_final"]
    return pd > 0.01 and pd > 5 * irpd, f"PD-SMC {_v(pd)} m against IRPD-SMC {_v(irpd)} m"


def _adaptive_between(m):
    irpd, pd = m["irpd_smc"]["tracking_final"], m["pd_smc"]["tracking_final"]
    inner = {name: m[name]["tracking_final"] for name in ("apd_smc", "asmc")}
    holds = all(irpd < value < pd for value in inner.values())
    return holds, ", ".join(f"{name} {_v(value)} m" for name, value in inner.items()) + \
        f" (IRPD-SMC {_v(irpd)}, PD-SMC {_v(pd)})"


def _on_the_circle(m):
    worst = max(values["radius_error_final"] for values in m.values())
    return worst < 0.2, f"worst radius_error_final {_v(worst)} m"


def _lower_peak(m):
    irpd, rpd = m["irpd_smc"]["torque_peak"], m["rpd_smc"]["torque_peak"]
    return irpd < 0.7 * rpd, f"torque_peak {_v(irpd)} N against {_v(rpd)} N"


def _ring_on_the_sphere(m):
    worst = max(values["spacing_error_final"] for values in m.values())
    radius = max(values["radius_error_final"] for values in m.values())
    return worst < 0.1 and radius < 0.3, f"worst spacing_error_final {_v(worst)} m, radius_error_final {_v(radius)} m"


def _adaptive_gains_grow(m):
    shares = {name: m[name]["saturation_fraction"] for name in ("apd_smc", "asmc")}
    return all(value > 0.1 for value in shares.values()), ", ".join(
        f"{name} saturation_fraction {_v(value)}" for name, value in shares.items())


def _wind_up(m):
    lost = {name: m[name]["tracking_final"] for name in ("irpd_smc", "rpd_smc")}
    kept = {name: m[name]["success_rate"] for name in ("pd_smc", "apd_smc", "asmc")}
    holds = all(value > 1.0 for value in lost.values()) and all(value == 1.0 for value in kept.values())
    return holds, ", ".join(f"{name} tracking_final {_v(v)} m" for name, v in lost.items()) + "; " + \
        ", ".join(f"{name} success {_v(v)}" for name, v in kept.items())


ALL = ("irpd_smc", "rpd_smc", "pd_smc", "apd_smc", "asmc")
CLAIMS = (
    Claim("paper_case1_2d", "IRPD-SMC reaches near-zero error despite the constant 2 N disturbance from t = 40 s "
          "(tracking_final < 0.005 m, spacing_error_final < 0.01 m)", ("irpd_smc",), _irpd_null_error),
    Claim("paper_case1_2d", "at the end IRPD-SMC's commands settle near the 2 N disturbance (1.9 N < torque_final "
          "< 3 N)", ("irpd_smc",), _irpd_settles_on_the_disturbance),
    Claim("paper_case1_2d", "PD-SMC keeps a visible steady-state error after t = 40 s (tracking_final > 0.01 m and "
          "> 5 × IRPD-SMC's)", ("pd_smc", "irpd_smc"), _pd_steady_error),
    Claim("paper_case1_2d", "APD-SMC and ASMC sit in between (IRPD-SMC < tracking_final < PD-SMC)",
          ("irpd_smc", "pd_smc", "apd_smc", "asmc"), _adaptive_between),
    Claim("paper_case1_2d", "the robots end on the circle of radius R, with a small lag behind the moving target "
          "(radius_error_final < 0.2 m for every controller)", ALL, _on_the_circle),
    Claim("paper_case1_2d", "IRPD-SMC's initial commanded peak is clearly lower than RPD-SMC's (arctan-bounded "
          "against linear PD terms; torque_peak < 0.7 × RPD-SMC's)", ("irpd_smc", "rpd_smc"), _lower_peak),
    Claim("paper_case2_3d", "the six robots reach a ring of equal edges √2 R on the sphere despite noise and "
          "disturbance (spacing_error_final < 0.1 m, radius_error_final < 0.3 m for every controller)", ALL,
          _ring_on_the_sphere),
    Claim("paper_case2_3d", "law as printed: under noise APD-SMC's and ASMC's adaptive gains grow without bound, "
          "so their commands clip (saturation_fraction > 0.1)", ("apd_smc", "asmc"), _adaptive_gains_grow),
    Claim("saturated_case1_2d", "law as printed: with ±10 N actuators IRPD-SMC and RPD-SMC wind up and lose the "
          "formation (tracking_final > 1 m) while PD-SMC, APD-SMC and ASMC do the task (success 1)", ALL, _wind_up),
)


def judge(summary) -> list[tuple[Claim, str, str]]:
    """(claim, "reproduced" | "not reproduced" | "not run", the numbers) for every claim, from a bench's
    summary entries without swept values (grid {})."""
    means: dict = {}
    for entry in summary:
        if entry["grid"]:
            continue
        values = {k: v["mean"] for k, v in entry["metrics"].items() if k != "diverged"}
        means.setdefault(entry["scenario"], {})[entry["controller"]] = {**values,
                                                                         "success_rate": entry["success_rate"]}
    out = []
    for claim in CLAIMS:
        ran = means.get(claim.scenario, {})
        if not all(name in ran for name in claim.controllers):
            out.append((claim, NOT_RUN, ""))
            continue
        try:
            holds, numbers = claim.check({name: ran[name] for name in claim.controllers})
        except TypeError:  # a metric is None: a run diverged before its final window
            holds, numbers = False, "a metric is missing (a run diverged)"
        out.append((claim, "reproduced" if holds else "not reproduced", numbers))
    return out
