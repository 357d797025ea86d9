"""The benchmark: scenarios × controllers × seeds (× sweep values), run in parallel, tabulated.

``plan`` validates everything and lists the work before any run starts; ``run_bench``
runs it on local worker processes (one unit = one scenario variant and one controller,
all seeds as one batch; the units that differ only in swept robot masses and damping,
simulation.PLANT_KEYS, as one batch too, ``plant_groups``), or on a Ray cluster, and
writes, under the output directory:

* ``results.csv``: one row per scenario × grid point × controller × seed, rewritten
  atomically after every finished unit, so an interrupted bench keeps what finished
  and ``resume`` skips it;
* ``summary.json``: per scenario × grid point × controller, mean, standard deviation
  and worst case of every metric over seeds;
* ``report.md``: per scenario a comparison table (best value per column in bold) and
  links to the figures; ``figures/`` (see :mod:`nsb_mujoco.figures`);
* ``trajectories/``: the first seed's logged run of each unit, decimated, for figures.
"""

from __future__ import annotations

import csv
import io
import itertools
import json
import math
import os
import traceback
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from . import __version__, fused
from .controllers import CONTROLLERS, make_scenario_controller
from .errors import ScenarioError
from .files import atomic_write, ensure_writable_dir
from .metrics import METRIC_KEYS, trajectory_metrics
from .scenario import load_scenario, parse_override
from .simulation import PLANT_KEYS, PER_RUN_KEYS, check_size, simulate

DEFAULT_SCENARIOS = ("paper_case1_2d", "paper_case2_3d")
BASE_COLUMNS = ("scenario", "controller", "seed")
TAIL_COLUMNS = ("status", "message", *METRIC_KEYS, "steps", "wall_time_s", "steps_per_s", "version")
# the direction in which a metric is better, for "best" marks and "worst" values
HIGHER_IS_BETTER = {"obstacle_clearance_min"}
REPORT_COLUMNS = ("tracking_rms", "tracking_final", "velocity_error_final", "radius_error_final",
                  "spacing_error_final", "torque_peak", "torque_final", "saturation_fraction",
                  "control_variation", "obstacle_clearance_min", "safety_violation_time", "settling_time")
MAX_FIGURE_SAMPLES = 20000


@dataclass(frozen=True)
class RunUnit:
    """One scenario variant with one controller; its seeds run as one batch."""

    scenario: str  # shipped name or path, as given
    name: str  # the scenario's name
    overrides: tuple  # --set strings, then the grid point's
    grid: tuple  # ((key, value), ...) of this grid point
    controller: str
    seeds: tuple
    duration: float | None = None

    @property
    def key(self) -> tuple:
        return (self.name, self.controller, *[v for _, v in self.grid])

    @property
    def slug(self) -> str:
        return figure_tag(self.name, self.grid) + "__" + self.controller.replace(":", "-").replace(".", "-")


@dataclass
class BenchResult:
    rows: list
    summary: list
    grid_keys: list
    failed: int
    out_dir: Path
    figures: list = field(default_factory=list)


# ---------------------------------------------------------------- planning

def parse_grid(texts) -> list[tuple[str, list]]:
    """``key=v1,v2,...`` → (key, [values]); values parsed as YAML, one list item per comma."""
    grid = []
    for text in texts:
        if "=" not in text:
            raise ScenarioError(f"--grid {text!r}: expected key=v1,v2,..., e.g. robots.mass=1,2")
        key, _, values = text.partition("=")
        items = [v for v in _split_top_level(values)]
        if not key.strip() or not items or any(not v.strip() for v in items):
            raise ScenarioError(f"--grid {text!r}: expected key=v1,v2,... with non-empty values")
        parsed = [parse_override(f"{key.strip()}={v}", "--grid")[1] for v in items]
        if key.strip() in {k for k, _ in grid}:
            raise ScenarioError(f"--grid {text!r}: key {key.strip()!r} is swept twice")
        grid.append((key.strip(), parsed))
    return grid


def _split_top_level(text: str) -> list[str]:
    """Split on commas outside brackets, so that ``[1,2],[3,4]`` gives two values."""
    out, depth, cur = [], 0, ""
    for ch in text:
        if ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
        if ch == "," and depth == 0:
            out.append(cur)
            cur = ""
        else:
            cur += ch
    out.append(cur)
    return out


def resolve_controllers(spec: str | None) -> list[str]:
    if spec is None or spec == "all":
        return list(CONTROLLERS)
    names = [c.strip() for c in spec.split(",") if c.strip()]
    if not names:
        raise ScenarioError("--controllers: expected a comma-separated list of controllers, or all")
    for name in names:
        if ":" not in name and name not in CONTROLLERS:
            raise ScenarioError(f"--controllers: unknown controller {name!r} "
                                f"(valid: {', '.join(CONTROLLERS)}, or module:Class)")
    return names


def plan(scenarios=(), controllers=None, seeds: int = 1, duration=None, overrides=(), grid=()) -> list[RunUnit]:
    """All the work of a bench, every scenario variant and controller validated first."""
    if isinstance(seeds, bool) or not isinstance(seeds, int) or seeds < 1:
        raise ScenarioError(f"--seeds: expected a positive number of seeds, got {seeds}")
    if duration is not None and not 0 < duration < math.inf:
        raise ScenarioError(f"--duration: expected a positive number of seconds, got {duration}")
    names = resolve_controllers(controllers)
    grid = parse_grid(grid) if grid and isinstance(grid[0], str) else list(grid)
    units = []
    for scenario in scenarios or DEFAULT_SCENARIOS:
        for point in itertools.product(*[[(k, v) for v in values] for k, values in grid]):
            extra = tuple(overrides) + tuple(f"{k}={json.dumps(v)}" for k, v in point)
            sc = load_scenario(scenario, extra)
            point = tuple((k, grid_text(v)) for k, v in point)
            check_size(sc, seeds, duration)  # seeds run as one batch: refuse one too large before any run
            for name in names:
                _check_controller(sc, name)
                units.append(RunUnit(scenario, sc.name, extra, point, name,
                                     tuple(sc.seed + i for i in range(seeds)), duration))
    labels = {}
    for u in units:
        other = labels.setdefault(u.key, u.scenario)
        if other != u.scenario:
            raise ScenarioError(f"{u.scenario}: has the same name {u.name!r} as {other}: give one a different name")
    return units


def _check_controller(scenario, name: str) -> None:
    make_scenario_controller(name, scenario.controller, scenario.source)


# ---------------------------------------------------------------- running one unit

def run_unit(unit: RunUnit, keep_trajectory: bool = True, step_progress=None) -> tuple[list[dict], dict | None]:
    """Run a unit (all its seeds as one batch): its rows, and the first seed's decimated log for figures.

    Never raises: a failure becomes rows with status error. Runs in a worker process or
    on a Ray node, so it returns everything instead of writing files.
    """
    return run_units([unit], keep_trajectory, step_progress)[0]


def run_units(units, keep_trajectory: bool = True, step_progress=None) -> list[tuple[list[dict], dict | None]]:
    """Run units that differ only in swept PLANT_KEYS (robot masses, damping) as one batch: every seed of
    every unit a row, each on its unit's plant (``ClosedLoop``'s plants); run_unit's results, per unit.
    A batch too large to run at once runs unit by unit. Never raises."""
    try:
        scenarios = [load_scenario(u.scenario, u.overrides) for u in units]
        seeds = [s for u in units for s in u.seeds]
        plants = [sc for u, sc in zip(units, scenarios) for _ in u.seeds]
        if len(units) > 1:
            try:
                check_size(scenarios[0], len(seeds), units[0].duration)
            except ScenarioError:
                return [r for u in units for r in run_units([u], keep_trajectory, step_progress)]
        traj = simulate(scenarios[0], units[0].controller, seeds=seeds, duration=units[0].duration,
                        progress=step_progress, plants=plants if len(units) > 1 else None)
        metrics = trajectory_metrics(traj, scenarios[0])
    except Exception as err:  # recorded in the results, the others go on
        message = f"{type(err).__name__}: {err}".splitlines()[0]
        tb = traceback.extract_tb(err.__traceback__)
        if tb:
            message += f" (at {Path(tb[-1].filename).name}:{tb[-1].lineno})"
        return [(_error_rows(u, message), None) for u in units]
    out, first = [], 0
    per_row_wall = traj.wall_time_s / len(seeds)
    for u, sc in zip(units, scenarios):
        rows = []
        for b, (row, m) in enumerate(zip(_base_rows(u), metrics[first:first + len(u.seeds)]), start=first):
            step = int(traj.diverged_step[b])
            steps = traj.steps if step < 0 else step + 1
            status, message = ("ok", "") if step < 0 else (
                "diverged", f"at step {step} (t = {step * traj.meta['dt']:.3f} s): {traj.diverged_reason[b]}")
            rows.append({**row, "status": status, "message": message, **m, "steps": steps,
                         "wall_time_s": per_row_wall, "steps_per_s": steps / per_row_wall, "version": __version__})
        out.append((rows, _figure_trajectory(traj, sc, first) if keep_trajectory else None))
        first += len(u.seeds)
    return out


def plant_groups(units) -> list[list[RunUnit]]:
    """The units, those that differ only in swept PLANT_KEYS grouped (one batch each), in their order."""
    groups = {}
    for u in units:
        key = (u.scenario, u.controller, u.duration, tuple(kv for kv in u.grid if kv[0] not in PLANT_KEYS),
               tuple(o for o in u.overrides if o.split("=", 1)[0].strip() not in PLANT_KEYS))
        groups.setdefault(key, []).append(u)
    return list(groups.values())


def _figure_trajectory(traj, sc, b: int = 0) -> dict:
    """Batch row b's run (a unit's first seed), decimated to at most MAX_FIGURE_SAMPLES steps."""
    row = traj.row(b)
    every = max(1, math.ceil(len(row["t"]) / MAX_FIGURE_SAMPLES))
    arrays = {k: v[::every] for k, v in row.items() if k in ("t", "target", "obstacles", *PER_RUN_KEYS)}
    arrays.update(ring_order=sc.outer.ring_order, R=sc.outer.R, l=sc.outer.l, d=sc.outer.d,
                  ctrlrange=sc.ctrlrange, dim=sc.dim)
    arrays.update(traj.fault_arrays())
    return arrays


# ---------------------------------------------------------------- results files

def columns(grid_keys) -> list[str]:
    return [*BASE_COLUMNS, *grid_keys, *TAIL_COLUMNS]


def _cell(value) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)
    return str(value)


def write_results(path: Path, rows, grid_keys) -> None:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=columns(grid_keys), lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: _cell(row.get(k)) for k in writer.fieldnames})
    atomic_write(path, lambda f: f.write(buf.getvalue().encode()))


def read_results(path: Path, grid_keys) -> list[dict]:
    """Rows of an earlier bench's results.csv; a file that is not one raises ScenarioError."""
    try:
        with open(path, newline="") as f:
            reader = csv.DictReader(f)
            header = reader.fieldnames or []
            rows = list(reader)
    except (OSError, UnicodeDecodeError, csv.Error) as err:
        raise ScenarioError(f"{path}: cannot read the earlier results ({err}); move it away or use another --out")
    if header != columns(grid_keys):
        raise ScenarioError(f"{path}: not the results of this bench (its columns differ: other scenario keys "
                            "swept, or not an nsb-mujoco results file); move it away or use another --out")
    return [_typed(row) for row in rows]


def _typed(row: dict) -> dict:
    out = {}
    for key, value in row.items():
        if key in ("scenario", "controller", "status", "message", "version") or value is None:
            out[key] = value
        elif value == "":
            out[key] = None
        elif value in ("True", "False"):
            out[key] = value == "True"
        else:
            try:
                number = float(value)
                out[key] = int(number) if key in ("seed", "steps") else number
            except ValueError:
                out[key] = value
    return out


def _row_key(row: dict, grid_keys) -> tuple:
    return (row["scenario"], row["controller"], *[grid_text(row.get(k)) for k in grid_keys], int(row["seed"]))


def grid_text(value) -> str:
    """A swept value as it stands in results.csv and file names: YAML/JSON flow style."""
    if isinstance(value, float) and value.is_integer():
        value = int(value)
    if isinstance(value, (list, tuple, dict)):
        return json.dumps(value)
    return str(value)




# ---------------------------------------------------------------- summary and report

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
            rows.append([e["controller"], *cells, status])
        out.append((title, ["controller", *REPORT_COLUMNS, "status"], rows))
    return out


def figure_tag(name: str, grid) -> str:
    """The prefix of a scenario variant's figure files: name, then __key=value per swept key."""
    return name + "".join(f"__{k.split('.')[-1]}={v}" for k, v in grid)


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


# ---------------------------------------------------------------- the bench

def prepare_output(out_dir, grid_keys, resume: bool) -> list[dict]:
    """Check the output directory is writable; return the finished rows to keep when resuming."""
    out = ensure_writable_dir(out_dir)
    results = out / "results.csv"
    if not results.exists():
        return []
    earlier = read_results(results, grid_keys)  # a foreign or corrupt file is reported, never overwritten
    return [r for r in earlier if r["status"] in ("ok", "diverged")] if resume else []


EXECUTORS = ("local", "ray")


def run_bench(units, out_dir, *, workers: int = 0, resume: bool = False, figures: bool = True,
              progress=None, step_progress=None, executor: str = "local", address: str | None = None,
              video: bool = False) -> BenchResult:
    """Run the planned units; ``progress(done, total, unit)`` after each finished unit, and
    ``step_progress(done, total)`` over the control steps when a single unit runs.

    ``executor``: ``local`` (``workers`` processes, default one per core) or ``ray`` (the
    cluster at ``address``, or a local Ray instance). ``video``: one tiled video per
    scenario variant (a tile per controller) into ``videos/``.
    """
    out = Path(out_dir)
    grid_keys = [k for k, _ in units[0].grid] if units else []
    kept = prepare_output(out, grid_keys, resume)
    done_keys = {_row_key(r, grid_keys) for r in kept}
    todo = []
    for u in units:
        missing = tuple(s for s in u.seeds
                        if (*u.key, s) not in done_keys)
        if missing:
            todo.append(replace(u, seeds=missing))
    rows = list(kept)
    write_results(out / "results.csv", rows, grid_keys)
    count = [0]

    def finished(unit, result):
        unit_rows, arrays = result
        if arrays is not None:
            atomic_write(out / "trajectories" / f"{unit.slug}.npz", lambda f: np.savez(f, **arrays))
        rows.extend(unit_rows)
        write_results(out / "results.csv", _ordered(rows, units, grid_keys), grid_keys)
        count[0] += 1
        if progress:
            progress(count[0], len(todo), unit)

    # biggest units first, so that the workers are not left waiting on one long run at the end
    order = sorted(todo, key=lambda u: -_unit_cost(u))
    workers = workers or min(len(todo), os.cpu_count() or 1)
    if executor == "ray":
        _run_on_ray(order, address, finished, figures or video)
    elif workers <= 1 or len(todo) <= 1:
        for group in plant_groups(todo):
            for u, result in zip(group, run_units(group, figures or video, step_progress if len(todo) == 1 else None)):
                finished(u, result)
    else:
        fused.warm_up()  # compiled once here, inherited by the forked workers
        with ProcessPoolExecutor(max_workers=workers) as pool:
            futures = {pool.submit(run_units, group, figures or video): group for group in plant_groups(order)}
            try:
                for fut in as_completed(futures):
                    for u, result in zip(futures[fut], _pool_result(futures[fut], fut)):
                        finished(u, result)
            except KeyboardInterrupt:  # the finished rows are written; the queued units do not start
                pool.shutdown(wait=False, cancel_futures=True)
                raise
    rows = _ordered(rows, units, grid_keys)
    write_results(out / "results.csv", rows, grid_keys)
    summary = summarize(rows, grid_keys)
    atomic_write(out / "summary.json", lambda f: f.write(json.dumps(summary, indent=2).encode() + b"\n"))
    figure_paths = []
    if figures:
        from .figures import bench_figures

        figure_paths = bench_figures(out, units, rows, grid_keys)
    if video:
        figure_paths += bench_videos(out, units)
    write_report(out / "report.md", summary, grid_keys, figure_paths, units)
    failed = sum(r["status"] != "ok" for r in rows)
    return BenchResult(rows, summary, grid_keys, failed, out, figure_paths)


def bench_videos(out: Path, units, width: int = 480, height: int = 360) -> list[Path]:
    """One mp4 per scenario variant, a tile per controller in lockstep, from the saved first-seed logs."""
    from .render import render_video

    groups: dict = {}
    for u in units:
        f = out / "trajectories" / f"{u.slug}.npz"
        if f.exists():
            groups.setdefault(figure_tag(u.name, u.grid), []).append((u, f))
    paths = []
    for tag, members in groups.items():
        scenario = load_scenario(members[0][0].scenario, members[0][0].overrides)
        runs = [(u.controller, scenario, dict(np.load(f))) for u, f in members]
        duration = float(runs[0][2]["t"][-1])
        speed = max(1.0, duration / 30.0)  # at most 30 s of video
        paths.append(render_video(runs, out / "videos" / f"{tag}.mp4", fps=30, speed=speed,
                                  width=width, height=height))
    return paths


def connect_ray(address: str | None):
    """Import Ray and connect to the cluster at ``address`` (None: start a local instance)."""
    try:
        import ray
    except ImportError:
        raise ScenarioError("--executor ray: Ray is not installed (pip install 'nsb-mujoco[ray]')") from None
    if not ray.is_initialized():
        try:
            ray.init(address=address, include_dashboard=False, log_to_driver=False)
        except (ConnectionError, ValueError, RuntimeError) as err:
            raise ScenarioError(f"--address {address}: cannot connect to a Ray cluster ({err})") from None
    return ray


def _run_on_ray(order, address, finished, figures: bool) -> None:
    """Each batch (plant_groups) a Ray task; rows are written as the tasks complete. A task whose
    worker dies becomes error rows (the others go on)."""
    ray = connect_ray(address)
    task = ray.remote(run_units)
    pending = {task.remote(group, figures): group for group in plant_groups(order)}
    while pending:
        ready, _ = ray.wait(list(pending), num_returns=1)
        group = pending.pop(ready[0])
        try:
            results = ray.get(ready[0])
        except Exception as err:  # the task's worker died or Ray failed it
            message = f"{type(err).__name__}: {str(err).splitlines()[0] if str(err) else ''}"
            results = [(_error_rows(u, message), None) for u in group]
        for unit, result in zip(group, results):
            finished(unit, result)


def _base_rows(unit: RunUnit) -> list[dict]:
    """The identifying columns of a unit's rows, one per seed."""
    return [{"scenario": unit.name, "controller": unit.controller, "seed": s, **dict(unit.grid)} for s in unit.seeds]


def _error_rows(unit: RunUnit, message: str) -> list[dict]:
    return [{**row, "status": "error", "message": message, "version": __version__} for row in _base_rows(unit)]


def _pool_result(units, fut):
    """A worker's results for its units; if a worker process died (killed, out of memory, a crash in native
    code), error rows for each unit that had not finished, so that the bench goes on and --resume reruns them."""
    try:
        return fut.result()
    except BrokenProcessPool:
        return [(_error_rows(u, "BrokenProcessPool: a worker process died (killed, out of memory or crashed) "
                                "before this unit finished; run the bench again with --resume to rerun it"), None)
                for u in units]


def _unit_cost(unit: RunUnit) -> float:
    try:
        sc = load_scenario(unit.scenario, unit.overrides)
        duration = unit.duration or sc.duration
        return duration / sc.control_dt * sc.n * len(unit.seeds)
    except ScenarioError:
        return 0.0


def _ordered(rows, units, grid_keys) -> list[dict]:
    """Rows in plan order (scenario, grid point, controller, seed), whatever order they finished in."""
    rank = {}
    for i, u in enumerate(units):
        for j, s in enumerate(u.seeds):
            rank[(*u.key, s)] = (i, j)
    return sorted(rows, key=lambda r: rank.get(_row_key(r, grid_keys), (len(units), 0)))
