"""A suite's leaderboard: per controller (or variant), the share of runs that did the task over the suite's
scenarios × seeds and the medians of the key metrics; and the success rate per scenario × controller.

A run counts as a failure when it did not do the task, diverged or raised (status ``error``: no metrics).
Medians are over the runs that have the metric (an error has none; a scenario without obstacles has no
clearance). Pure Python on results rows: no MuJoCo.
"""

from __future__ import annotations

import csv
import io
import statistics
from pathlib import Path

from ..core.metrics import LEADERBOARD_METRICS
from ..files import atomic_write

LEADERBOARD_COLUMNS = ("rank", "controller", "success_rate", "runs", *(f"median_{m}" for m in LEADERBOARD_METRICS))


def succeeded(row: dict) -> bool:
    return row.get("status") == "ok" and row.get("success") is True


def _ordered_names(rows, key: str) -> list:
    return list(dict.fromkeys(r[key] for r in rows))


def leaderboard(rows) -> list[dict]:
    """One entry per controller, best first (success rate, then median tracking_final; ties keep the bench's
    order): rank, controller, success_rate, runs, median_<metric> (None where no run has the metric)."""
    entries = []
    for name in _ordered_names(rows, "controller"):
        mine = [r for r in rows if r["controller"] == name]
        entry = {"controller": name, "success_rate": sum(map(succeeded, mine)) / len(mine), "runs": len(mine)}
        for metric in LEADERBOARD_METRICS:
            values = [r[metric] for r in mine if isinstance(r.get(metric), (int, float)) and r[metric] == r[metric]]
            entry[f"median_{metric}"] = statistics.median(values) if values else None
        entries.append(entry)
    tracking = "median_tracking_final"
    entries.sort(key=lambda e: (-e["success_rate"], e[tracking] if e[tracking] is not None else float("inf")))
    return [{"rank": k + 1, **e} for k, e in enumerate(entries)]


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
    titles = ["rank", "controller", "success", "runs", *LEADERBOARD_METRICS]
    cells = [[str(e["rank"]), e["controller"], f"{e['success_rate']:.0%}", str(e["runs"]),
              *(fmt(e[f"median_{m}"]) for m in LEADERBOARD_METRICS)] for e in entries]
    return titles, cells
