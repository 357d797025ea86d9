"""The benchmark's summary (summary.json) and report (report.md): per scenario × grid point × controller."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .. import __version__
from ..core.metrics import HIGHER_IS_BETTER, METRIC_GLOSSARY, METRIC_KEYS, METRIC_UNITS, REPORT_METRICS
from ..files import atomic_write
from .claims import NOT_RUN, judge
from .leaderboard import SATURATION_WEIGHT, leaderboard_table
from .plan import figure_tag, grid_text, safe_name

REPORT_COLUMNS = REPORT_METRICS  # core.metrics.METRICS: report=True
BOLD_MARGIN_ONE_SEED = 0.01  # with one seed, a best value must beat the second by this share of it

# two-sided 95 % quantiles of Student's t, by degrees of freedom 1..30
T_975 = (12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160, 2.145,
         2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056, 2.052, 2.048,
         2.045, 2.042)


def student_t_975(df: int) -> float:
    """The 97.5 % quantile of Student's t with df degrees of freedom (a table to 30; beyond, the
    Cornish–Fisher expansion around the normal quantile, within 1e-4 there)."""
    if df <= len(T_975):
        return T_975[df - 1]
    z = 1.959963984540054
    return (z + (z ** 3 + z) / (4 * df) + (5 * z ** 5 + 16 * z ** 3 + 3 * z) / (96 * df ** 2)
            + (3 * z ** 7 + 19 * z ** 5 + 17 * z ** 3 - 15 * z) / (384 * df ** 3))


def spread(values) -> dict:
    """mean, std (sample, n − 1), the 95 % Student-t confidence interval of the mean (std and interval
    null with one value) and n of finite values."""
    nums = np.asarray(values, dtype=float)
    n = len(nums)
    mean = float(nums.mean())
    if n < 2:
        return {"mean": mean, "std": None, "ci95": None, "n": n}
    std = float(nums.std(ddof=1))
    half = student_t_975(n - 1) * std / math.sqrt(n)
    return {"mean": mean, "std": std, "ci95": [mean - half, mean + half], "n": n}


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
                 # each distinct reason a run failed the task, in the runs' order (the first seed's first)
                 "failures": list(dict.fromkeys(r["failure"] for r in group if r.get("failure"))),
                 # the robots a fault disabled (the verdict does not count them), each distinct text with its runs
                 "disabled": {text: sum(r.get("disabled_robots") == text for r in group)
                              for text in sorted({r["disabled_robots"] for r in group if r.get("disabled_robots")})},
                 "metrics": {}}
        for metric in METRIC_KEYS:
            values = [r.get(metric) for r in group if r["status"] != "error"]
            if metric == "diverged":
                entry["metrics"][metric] = {"any": any(bool(v) for v in values), "count": sum(bool(v) for v in values)}
                continue
            nums = np.array([v for v in values if v is not None and not (isinstance(v, float) and math.isnan(v))],
                            dtype=float)
            if len(nums) == 0:
                entry["metrics"][metric] = {"mean": None, "std": None, "ci95": None, "worst": None, "n": 0}
                continue
            worst = nums.min() if metric in HIGHER_IS_BETTER else nums.max()
            entry["metrics"][metric] = {**spread(nums), "worst": float(worst)}
        out.append(entry)
    return out


def comparison_tables(summary, grid_keys) -> list[tuple[str, list[str], list[list], dict]]:
    """(title, columns, rows, best) per scenario × grid point: controllers as rows, the success count and
    metric means as cells; best: column → the row whose mean is clearly best (best_rows)."""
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
        best = {m: i for m in REPORT_COLUMNS if (i := best_row(entries, m)) is not None}
        out.append((title, ["controller", "success", *REPORT_COLUMNS, "status"], rows, best))
    return out


def _table_tags(summary, grid_keys) -> list[str]:
    tags = []
    for entry in summary:
        tag = figure_tag(entry["scenario"], [(k, entry["grid"][k]) for k in grid_keys])
        if tag not in tags:
            tags.append(tag)
    return tags


def best_row(entries, metric: str):
    """The entry whose mean of metric is best (lowest; highest in HIGHER_IS_BETTER), if it is clearly so:
    with ≥ 2 seeds, ahead of the second by more than the larger std of the two; with one seed, by more
    than BOLD_MARGIN_ONE_SEED of the second's magnitude. None for a tie or fewer than two values."""
    cells = [(e["metrics"][metric], i) for i, e in enumerate(entries) if e["metrics"][metric]["mean"] is not None]
    if len(cells) < 2:
        return None
    sign = -1.0 if metric in HIGHER_IS_BETTER else 1.0
    cells.sort(key=lambda c: sign * c[0]["mean"])
    (best, at), (second, _) = cells[0], cells[1]
    gap = abs(best["mean"] - second["mean"])
    if best["n"] >= 2 and second["n"] >= 2:
        clear = gap > max(best["std"], second["std"])
    else:
        clear = gap > BOLD_MARGIN_ONE_SEED * abs(second["mean"])
    return at if clear else None


def header(column: str) -> str:
    """A table column's title with its unit (none for dimensionless shares and flags)."""
    unit = METRIC_UNITS.get(column, "")
    return f"{column} [{unit}]" if unit and unit != "1" else column


def format_value(value) -> str:
    if value is None:
        return "—"
    if isinstance(value, float):
        return f"{value:.3g}" if abs(value) >= 1e-3 or value == 0 else f"{value:.2e}"
    return str(value)


def _cell(text: str) -> str:
    """Text for a Markdown table cell (its | escaped)."""
    return text.replace("|", "\\|")


def write_report(path: Path, summary, grid_keys, figures: dict, units, runs, board=None,
                 suite: str | None = None) -> None:
    """report.md: a suite's leaderboard (``board``: bench.leaderboard's entries), then a table per scenario
    variant (figures: its tag → its figure and video files), then the paper claims judged on every run
    (``runs``: the bench's result rows, one per run, as results.csv holds them)."""
    lines = ["# nsb-mujoco benchmark report", "",
             f"nsb-mujoco {__version__}. Each cell is the mean over seeds; `success` counts the runs that did "
             "the task (docs/metrics.md: the verdict). A value is **bold** when it is clearly the best of its "
             "column (lowest; highest for `obstacle_clearance_min`, `robot_separation_min` and "
             "`robot_separation_final`): ahead of the second by more than the larger standard deviation of the two over seeds, or with one seed by more "
             f"than {BOLD_MARGIN_ONE_SEED:.0%} of the second; ties are not bold. Standard deviations, 95 % "
             "confidence intervals and worst cases are in `summary.json`, every run in `results.csv`.", ""]
    seeds = sorted({len(u.seeds) for u in units})
    lines += [f"Seeds per cell: {', '.join(map(str, seeds))}.", ""]
    if board is not None:
        titles, cells = leaderboard_table(board, format_value)
        lines += [f"## Leaderboard: suite {suite}", "",
                  f"Per controller over the suite's {len({u.name for u in units})} scenarios × seeds: `success` the "
                  "share of runs that did the task (a diverged or errored run counts as a failure), `cost` the "
                  "median of its runs' costs, then the median of each metric over the runs that have it. Ranked by "
                  "`success`, then by `cost` (lower first): a run's cost is tracking_final / success.tracking + "
                  f"torque_peak / the actuators' bound + {SATURATION_WEIGHT:g} × saturation_fraction (docs/metrics.md, "
                  "the leaderboard), so a controller that tracks a little better by commanding beyond its actuators "
                  "ranks below one that stays within them. Also in `leaderboard.csv`.", "",
                  "| " + " | ".join(map(header, titles)) + " |", "|" + "---|" * len(titles)]
        lines += ["| " + " | ".join(row) + " |" for row in cells]
        for figure in figures.get(f"leaderboard__{safe_name(suite)}", []):
            what = ("tracking against effort, the Pareto front" if Path(figure).name.startswith("pareto__")
                    else "success per scenario and controller")
            lines += ["", f"![{what}](figures/{Path(figure).name})"]
        lines.append("")
    for (title, cols, rows, best), tag in zip(comparison_tables(summary, grid_keys), _table_tags(summary, grid_keys)):
        lines += [f"## {title}", "", "| " + " | ".join(map(header, cols)) + " |", "|" + "---|" * len(cols)]
        for i, row in enumerate(rows):
            cells = []
            for col, value in zip(cols, row):
                text = format_value(value)
                cells.append(f"**{text}**" if best.get(col) == i else text)
            lines.append("| " + " | ".join(cells) + " |")
        entries = [e for e in summary if _table_tags([e], grid_keys)[0] == tag]
        failed = [f"- {e['controller']} ({e['runs'] - e['successes']}/{e['runs']} runs): {_cell(reason)}"
                  for e in entries for reason in e["failures"]]
        if failed:
            lines += ["", "Failed the task (each distinct reason; docs/metrics.md, the verdict):", "", *failed]
        disabled = [f"{e['controller']}: {text} ({count}/{e['runs']} runs)"
                    for e in entries for text, count in (e.get("disabled") or {}).items()]
        if disabled:
            lines += ["", "Disabled robots (faults; the verdict counts only the robots still working, "
                      "docs/metrics.md): " + "; ".join(disabled) + "."]
        files = figures.get(tag, [])
        figs = [f for f in files if Path(f).suffix == ".png"]
        if figs:
            lines += ["", "Figures: " + ", ".join(f"[{Path(f).stem}](figures/{Path(f).name})" for f in figs)]
        videos = [f for f in files if Path(f).suffix == ".mp4"]
        if videos:
            lines += ["", "Video: " + ", ".join(f"[{Path(f).name}](videos/{Path(f).name})" for f in videos)]
        lines.append("")
    sweeps = [f for tag, files in figures.items() if tag.startswith("sweep__") for f in files]
    if sweeps:
        lines += ["## Sweeps", "", ", ".join(f"[{Path(f).stem}](figures/{Path(f).name})" for f in sweeps), ""]
    judged = [j for j in judge(runs, grid_keys) if j[1] != NOT_RUN]
    if judged:
        lines += ["## Paper claims", "", "What the paper shows, where the printed laws fail and which shipped variant "
                  "cures it, judged on **every run** of this bench by the thresholds stated (the same as the test "
                  "suite's, `tests/test_paper_claims.py`): a claim is reproduced only if it holds on every seed; a run "
                  "that diverged or raised, or lacks a metric, fails every claim about it, with the reason; a claim "
                  "about several controllers compares the runs of one seed (the same draws) and must hold for each "
                  "seed. `measured` gives the range over seeds, or the seeds on which the claim failed. `note` says "
                  "what a claim rests on, or that no shipped option cures a failure.", "",
                  "| scenario | claim | this bench | measured | note |", "|---|---|---|---|---|"]
        lines += [f"| {c.scenario} | {_cell(c.statement)} | {status} | {_cell(numbers)} | {_cell(c.note)} |"
                  for c, status, numbers in judged]
        lines.append("")
    lines += ["## Columns", "", "| column | unit | meaning |", "|---|---|---|",
              "| success | runs | runs that did the task, of those run; a run does it when every criterion holds "
              "(docs/metrics.md: the verdict): (1) it did not diverge or raise and no robot's reference speed was "
              "capped; (2) the final-window means `tracking_final`, `radius_error_final` and `spacing_error_final` "
              "are within the scenario's `success` tolerances (defaults 0.02 R, 0.05 R, 0.05 l); (3) with obstacles, "
              "`obstacle_clearance_min` ≥ d − `clearance_margin` (default 0.25 d); (4) with `outer.robot_avoidance`, "
              "`robot_separation_min` ≥ d_r − `separation_margin` (default 0.25 d_r); (5) with `success.collisions: "
              "forbid` (the default), no two working robots' bodies ever overlap (centres closer than 2 × "
              "`robots.radius`: `collision_time`) and no robot's body ever enters an obstacle's (centres closer than "
              "the two radii: `obstacle_collision_time`); (6) with `success.final_separation` set, "
              "`robot_separation_final` ≥ it. "
              "A disabled robot takes no part |"]
    lines += [f"| {m} | {METRIC_UNITS[m]} | {_cell(METRIC_GLOSSARY[m])} |" for m in REPORT_COLUMNS]
    lines += ["| status | | `ok`, or how many runs failed (an error) or diverged |", ""]
    atomic_write(path, lambda f: f.write("\n".join(lines).encode()))
