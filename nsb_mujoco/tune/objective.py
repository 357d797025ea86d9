"""What a trial costs: its gains run on every tuning scenario, each scenario's seeds as one batch (the bench's
units: ``bench.plan`` and ``bench.execute.run_units``), and the runs' metrics reduced to the objective.

Against the default gains on the same scenarios and seeds (``baseline``), with ``s`` the success rate over
scenarios × seeds (a diverged or errored run fails) and, per scenario, each metric's mean over its seeds divided
by the default gains' mean:

- ``score`` (one objective, default): ``10·(1 − s) + c/(1 + c)``, ``c`` the mean of the tracking_rms,
  torque_peak and control_variation ratios over the scenarios: any gain in success outweighs any in cost;
  c/(1 + c) < 1, and the default gains give c = 1, so 0.5 on a fully successful suite.
- ``pareto`` (two): ``(10·(1 − s) + tracking, 10·(1 − s) + effort)``, ``tracking`` the mean tracking_rms ratio,
  ``effort`` the mean of the torque_peak and control_variation ratios.

A metric that a run does not have (it diverged) counts as FAILED_RATIO times the default's; where the default
has none (it diverged, or is 0), the ratio is 1 and the success term decides.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..variants import Variant

COST_METRICS = ("tracking_rms", "torque_peak", "control_variation")
EFFORT_METRICS = ("torque_peak", "control_variation")
FAILED_RATIO = 100.0
OBJECTIVES = ("score", "pareto")


@dataclass(frozen=True)
class Cases:
    """The runs a trial makes: scenarios (shipped names or paths) with overrides, the seeds' count and the
    first seed (0 to tune, 1000 for the held-out check), the duration (None: each scenario's)."""

    scenarios: tuple
    seeds: int
    first_seed: int = 0
    duration: float | None = None
    overrides: tuple = ()


def variant(controller: str, options: dict, name: str | None = None, description: str = "") -> Variant:
    """The gains as a bench variant (what best.yaml holds)."""
    return Variant(name or f"{controller.split(':')[-1].lower()}_tuned", controller, dict(options), {}, description)


def run_cases(controller: str, options: dict, cases: Cases) -> list[list[dict]]:
    """Per scenario, the rows (one per seed) of the controller with these options (the bench's rows: metrics,
    success, status)."""
    from ..bench.execute import run_unit
    from ..bench.plan import plan

    v = variant(controller, options, name="trial")
    units = plan(cases.scenarios, "trial", cases.seeds, cases.duration, cases.overrides, (), {"trial": v},
                 first_seed=cases.first_seed)
    return [run_unit(unit, keep_trajectory=False).rows for unit in units]  # one scenario per unit: a batch each


def means(rows_by_scenario) -> list[dict]:
    """Per scenario: the success rate of its rows and each cost metric's mean over them (None where a run lacks
    it: it diverged or errored)."""
    out = []
    for rows in rows_by_scenario:
        entry = {"success": float(np.mean([r.get("success") is True for r in rows]))}
        for key in COST_METRICS:
            values = [r.get(key) for r in rows]
            ok = [float(v) for v in values if isinstance(v, (int, float)) and math.isfinite(v)]
            entry[key] = float(np.mean(ok)) if len(ok) == len(values) else None
        out.append(entry)
    return out


def ratio(value, default) -> float:
    """value / default, at most FAILED_RATIO (also for a missing value); 1 where the default gives no scale
    (it diverged, or is 0): the success term decides there."""
    if default is None or not default > 0:
        return 1.0
    if value is None:
        return FAILED_RATIO
    return min(value / default, FAILED_RATIO)


def reduce(trial: list[dict], baseline: list[dict]) -> dict:
    """The trial's success rate, cost ratios and both objectives (against the baseline's per-scenario means)."""
    success = float(np.mean([t["success"] for t in trial]))
    ratios = {key: float(np.mean([ratio(t[key], b[key]) for t, b in zip(trial, baseline)])) for key in COST_METRICS}
    c = float(np.mean([ratios[key] for key in COST_METRICS]))
    penalty = 10.0 * (1.0 - success)
    effort = float(np.mean([ratios[key] for key in EFFORT_METRICS]))
    return {"success_rate": success, **{f"{key}_ratio": value for key, value in ratios.items()}, "cost": c,
            "score": penalty + c / (1.0 + c), "tracking": penalty + ratios["tracking_rms"],
            "effort": penalty + effort}


def objective_values(reduced: dict, objective: str):
    return reduced["score"] if objective == "score" else (reduced["tracking"], reduced["effort"])
