"""The benchmark's summary (summary.json) and report (report.md): per scenario × grid point × controller."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .. import __version__
from ..core.metrics import METRIC_KEYS
from ..files import atomic_write
from .plan import figure_tag, grid_text

# the direction in which a metric is better, for "best" marks and "worst" values
HIGHER_IS_BETTER = {"obstacle_clearance_min", "robot_separation_min"}
REPORT_COLUMNS = ("tracking_rms", "tracking_final", "velocity_error_final", "radius_error_final",
                  "spacing_error_final", "torque_peak", "torque_applied_peak", "torque_final", "saturation_fraction",
                  "control_variation", "obstacle_clearance_min", "safety_violation_time", "robot_separation_min",
                  "settling_time")

def summarize(rows, grid_keys) -> list[dict]:
    """Per scenario × grid point × controller: mean, std and worst of every metric over seeds."""
    groups: dict = {}
    for row in rows:
        key = (row["scenario"], *[grid_text(row.get(k)) for k in grid_keys], row["controller"])
        groups.setdefault(key, []).append(row)
    out = []
    for key, group in groups.items():
        entry = {"scenario": key[0], "controller": key[-1],
                 "grid": {k: group[0].get(k) for k in grid_keys},
                 "runs": len(group),
                 "failed": sum(r["status"] != "ok" for r in group),
                 "successes": sum(r.get("success") is True for r in group),
                 "success_rate": sum(r.get("success") is True for r in group) / len(group),
                 "failures": sorted({r["failure"] for r in group if r.get("failure")}),
                 "metrics": {}}
        for metric in METRIC_KEYS:
            values = [r.get(metric) for r in group if r["status"] != "error"]
            if metric == "diverged":
                entry["metrics"][metric] = {"any": any(bool(v) for v in values), "count": sum(bool(v) for v in values)}
                continue
            nums = np.array([v for v in values if v is not None and not (isinstance(v, float) and math.isnan(v))],
                            dtype=float)
            if len(nums) == 0:
                entry["metrics"][metric] = {"mean": None, "std": None, "worst": None, "n": 0}
                continue
            worst = nums.min() if metric in HIGHER_IS_BETTER else nums.max()
            entry["metrics"][metric] = {"mean": float(nums.mean()), "std": float(nums.std()),
                                        "worst": float(worst), "n": int(len(nums))}
        out.append(entry)
    return out


def comparison_tables(summary, grid_keys) -> list[tuple[str, list[str], list[list]]]:
    """(title, columns, rows) per scenario × grid point: controllers as rows, metric means as cells."""
    tables: dict = {}
    for entry in summary:
        grid = ", ".join(f"{k}={entry['grid'][k]}" for k in grid_keys)
        title = entry["scenario"] + (f" ({grid})" if grid else "")
        tables.setdefault(title, []).append(entry)
    out = []
    for title, entries in tables.items():
        rows = []
        for e in entries:
            cells = [e["metrics"][m]["mean"] for m in REPORT_COLUMNS]
            status = "ok" if not e["failed"] else f"{e['failed']}/{e['runs']} failed"
            rows.append([e["controller"], f"{e['successes']}/{e['runs']}", *cells, status])
        out.append((title, ["controller", "success", *REPORT_COLUMNS, "status"], rows))
    return out


def _table_tags(summary, grid_keys) -> list[str]:
    tags = []
    for entry in summary:
        tag = figure_tag(entry["scenario"], [(k, entry["grid"][k]) for k in grid_keys])
        if tag not in tags:
            tags.append(tag)
    return tags


def best_per_column(rows, columns_) -> dict:
    """Index of the best row per metric column (lower is better except HIGHER_IS_BETTER)."""
    best = {}
    for j, col in enumerate(columns_):
        if col not in REPORT_COLUMNS:
            continue
        vals = [(r[j], i) for i, r in enumerate(rows) if isinstance(r[j], (int, float)) and r[j] is not None]
        if len(vals) < 2:
            continue
        pick = max(vals) if col in HIGHER_IS_BETTER else min(vals)
        best[col] = pick[1]
    return best


def format_value(value) -> str:
    if value is None:
        return "—"
    if isinstance(value, float):
        return f"{value:.3g}" if abs(value) >= 1e-3 or value == 0 else f"{value:.2e}"
    return str(value)


def write_report(path: Path, summary, grid_keys, figures, units) -> None:
    lines = ["# nsb-mujoco benchmark report", "",
             f"nsb-mujoco {__version__}. Each cell is the mean over seeds; the best value of each column is "
             "**bold** (lowest, except `obstacle_clearance_min`: highest). Worst cases and standard deviations "
             "are in `summary.json`, every run in `results.csv`.", ""]
    seeds = sorted({len(u.seeds) for u in units})
    lines += [f"Seeds per cell: {', '.join(map(str, seeds))}.", ""]
    for (title, cols, rows), tag in zip(comparison_tables(summary, grid_keys), _table_tags(summary, grid_keys)):
        best = best_per_column(rows, cols)
        lines += [f"## {title}", "", "| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
        for i, row in enumerate(rows):
            cells = []
            for col, value in zip(cols, row):
                text = format_value(value)
                cells.append(f"**{text}**" if best.get(col) == i else text)
            lines.append("| " + " | ".join(cells) + " |")
        figs = [f for f in figures if Path(f).stem.startswith(tag + "__")
                and not Path(f).stem[len(tag) + 2:].split("__")[0].count("=")]
        if figs:
            lines += ["", "Figures: " + ", ".join(f"[{Path(f).stem}](figures/{Path(f).name})" for f in figs)]
        videos = [f for f in figures if Path(f).parent.name == "videos" and Path(f).stem == tag]
        if videos:
            lines += ["", "Video: " + ", ".join(f"[{Path(f).name}](videos/{Path(f).name})" for f in videos)]
        lines.append("")
    atomic_write(path, lambda f: f.write("\n".join(lines).encode()))


