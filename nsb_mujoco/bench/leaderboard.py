"""A suite's leaderboard: per controller (or variant), the share of runs that did the task over the suite's
scenarios × seeds, the median cost of its runs and the medians of the key metrics; and the success rate per
scenario × controller.

A run counts as a failure when it did not do the task, diverged or raised (status ``error``: no metrics).
Medians are over the runs that have the metric (an error has none; a scenario without obstacles has no
clearance). The rank is the success rate, then the median cost (:func:`run_cost`: tracking against its
tolerance plus effort against the actuators' range, docs/metrics.md). Pure Python on results rows: no MuJoCo.
"""

from __future__ import annotations

import csv
import io
import math
import statistics
from pathlib import Path
from typing import Callable, NamedTuple

from ..core.metrics import LEADERBOARD_METRICS
from ..files import atomic_write

# a run's cost (run_cost): its tracking term and its effort term, whose sum ranks equal success rates
COST_TERMS = ("tracking_term", "effort_term")
SATURATION_WEIGHT = 10.0  # each 10 % of actuator-steps commanded outside ctrlrange costs as much as 1
LEADERBOARD_COLUMNS = ("rank", "controller", "success_rate", "runs", "median_cost",
                       *(f"median_{m}" for m in COST_TERMS), *(f"median_{m}" for m in LEADERBOARD_METRICS))


class CostScale(NamedTuple):
    """What a run's cost measures it against: its scenario's (as the unit ran it)."""

    tracking_tolerance: float  # m: success.tracking, the final-window tracking error that still does the task
    force_bound: float  # N: the larger magnitude of robots.ctrlrange's two bounds


def cost_scale(scenario) -> CostScale:
    """A scenario's CostScale (its success.tracking and robots.ctrlrange)."""
    return CostScale(float(scenario.success.tracking), float(max(abs(float(b)) for b in scenario.ctrlrange)))


def _number(value):
    """value as a float if it is a number (not NaN), else None."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or math.isnan(value):
        return None
    return float(value)


def run_cost(row: dict, scale: CostScale) -> dict | None:
    """A run's cost and its two terms (None for a run without the three metrics, e.g. an error):

    * ``tracking_term`` = tracking_final / success.tracking (1: the error at the tolerance);
    * ``effort_term`` = torque_peak / force bound + SATURATION_WEIGHT · saturation_fraction (1: a commanded peak
      at the actuators' bound; every command beyond it counts again in the saturation fraction);
    * ``cost`` = tracking_term + effort_term."""
    tracking, peak, saturation = (_number(row.get(k)) for k in ("tracking_final", "torque_peak",
                                                                "saturation_fraction"))
    if tracking is None or peak is None or saturation is None:
        return None
    terms = {"tracking_term": tracking / scale.tracking_tolerance,
             "effort_term": peak / scale.force_bound + SATURATION_WEIGHT * saturation}
    return {"cost": terms["tracking_term"] + terms["effort_term"], **terms}


def succeeded(row: dict) -> bool:
    return row.get("status") == "ok" and row.get("success") is True


def _ordered_names(rows, key: str) -> list:
    return list(dict.fromkeys(r[key] for r in rows))


def _median(values):
    values = [v for v in values if v is not None]
    return statistics.median(values) if values else None


def leaderboard(rows, scale: Callable[[dict], CostScale]) -> list[dict]:
    """One entry per controller, best first (success rate, then median cost, run_cost; ties keep the bench's
    order): rank, controller, success_rate, runs, median_cost, median_tracking_term, median_effort_term,
    median_<metric> (None where no run has it). ``scale(row)``: the CostScale of the scenario a row ran."""
    entries = []
    for name in _ordered_names(rows, "controller"):
        mine = [r for r in rows if r["controller"] == name]
        entry = {"controller": name, "success_rate": sum(map(succeeded, mine)) / len(mine), "runs": len(mine)}
        costs = [run_cost(r, scale(r)) for r in mine]
        for key in ("cost", *COST_TERMS):
            entry[f"median_{key}"] = _median(c[key] for c in costs if c is not None)
        for metric in LEADERBOARD_METRICS:
            entry[f"median_{metric}"] = _median(_number(r.get(metric)) for r in mine)
        entries.append(entry)
    entries.sort(key=lambda e: (-e["success_rate"], math.inf if e["median_cost"] is None else e["median_cost"]))
    return [{"rank": k + 1, **e} for k, e in enumerate(entries)]


def pareto_front(entries) -> list[dict]:
    """The entries that no other entry beats on both median terms (tracking and effort, lower is better; to beat:
    as low on both and lower on one), by their tracking term; entries without the terms take no part."""
    def terms(e):
        return e["median_tracking_term"], e["median_effort_term"]

    points = [e for e in entries if None not in terms(e)]
    front = [e for e in points if not any(terms(o) != terms(e) and all(a <= b for a, b in zip(terms(o), terms(e)))
                                          for o in points)]
    return sorted(front, key=terms)


def success_matrix(rows) -> tuple[list, list, list[list]]:
    """(scenarios, controllers, rates): rates[i][j] the share of scenario i's runs of controller j that did
    the task (None where it was not run)."""
    scenarios, controllers = _ordered_names(rows, "scenario"), _ordered_names(rows, "controller")
    rates = []
    for s in scenarios:
        line = []
        for c in controllers:
            mine = [r for r in rows if r["scenario"] == s and r["controller"] == c]
            line.append(sum(map(succeeded, mine)) / len(mine) if mine else None)
        rates.append(line)
    return scenarios, controllers, rates


def write_leaderboard(path: Path, entries) -> None:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=LEADERBOARD_COLUMNS, lineterminator="\n")
    writer.writeheader()
    for entry in entries:
        writer.writerow({k: "" if entry[k] is None else (repr(entry[k]) if isinstance(entry[k], float) else entry[k])
                         for k in LEADERBOARD_COLUMNS})
    atomic_write(path, lambda f: f.write(buf.getvalue().encode()))


def leaderboard_table(entries, fmt) -> tuple[list[str], list[list[str]]]:
    """Column titles and formatted cells (``fmt``: a value's text) for the terminal and report.md."""
    titles = ["rank", "controller", "success", "runs", "cost", *LEADERBOARD_METRICS]
    cells = [[str(e["rank"]), e["controller"], f"{e['success_rate']:.0%}", str(e["runs"]), fmt(e["median_cost"]),
              *(fmt(e[f"median_{m}"]) for m in LEADERBOARD_METRICS)] for e in entries]
    return titles, cells
