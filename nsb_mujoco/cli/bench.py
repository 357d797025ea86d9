"""``nsb-mujoco bench``: controllers side by side on scenarios (suites, seeds, grids), its progress and tables."""

from __future__ import annotations

import sys
import time

from ..errors import ScenarioError
from .common import EXIT_OK, EXIT_RUN_FAILED, _absolute, _check_plugins, _mute_mujoco_warnings, _scenarios_of
from .printing import _CompileNotice, _print_table


def _cmd_bench(args) -> int:
    from ..bench import comparison_tables, format_value, header, plan, run_bench

    args.out = _absolute(args.out)  # before any user code runs (a plug-in's import): its os.chdir moves no output
    if args.workers < 0:
        raise ScenarioError(f"--workers: expected a non-negative number of processes, got {args.workers}")
    if not 0 < args.timeout < float("inf"):
        raise ScenarioError(f"--timeout: expected a positive number of seconds, got {args.timeout}")
    from ..suites import DEFAULT_SUITE, suite
    from ..variants import load_variants

    suite_name = args.suite if args.suite is not None else (None if args.scenarios else DEFAULT_SUITE)
    scenarios = _scenarios_of(args, suite_name)
    controllers = args.controllers
    _check_plugins("--controllers", [c.strip() for c in (controllers or "").split(",")])
    if controllers is None:  # a suite's own list (the paper suite adds the variant that cures Case 2), else all
        controllers = suite(suite_name, args.suites).controllers if suite_name else "all"
    units = plan(scenarios, controllers, args.seeds, args.duration, args.overrides, args.grid,
                 load_variants(args.variants), first_seed=args.first_seed)
    _mute_mujoco_warnings()
    from ..bench import prepare_output

    if args.resume and args.overwrite:
        raise ScenarioError("--resume and --overwrite: choose one (finish the bench in --out, or replace it)")
    from ..bench.output import bench_record, bench_settings

    record = bench_record(units, not args.no_figures, args.video, args.save_trajectories)
    earlier = prepare_output(args.out, [k for k, _ in units[0].grid], args.resume, args.overwrite,  # before any run
                             bench_settings(units), record)
    if earlier.again and not args.quiet:
        print(f"bench: {args.out}/ holds this same bench from an earlier run: running it again there (each unit's "
              "new rows replace its earlier ones as it finishes)", file=sys.stderr, flush=True)
    if args.executor == "ray":
        from ..bench import connect_ray

        connect_ray(args.address)
    elif args.address:
        raise ScenarioError("--address: only with --executor ray")
    started = time.perf_counter()
    notice = None if args.quiet else _CompileNotice()
    bar = None
    if not args.quiet and sys.stderr.isatty():
        from tqdm import tqdm

        one = len(units) == 1  # one run: a bar over its steps instead
        # units finished plus the share of the steps done of those under way (execute.run_bench's progress)
        units_format = "{desc}: {percentage:3.0f}%|{bar}| {n:.1f}/{total_fmt} units [{elapsed}<{remaining}{postfix}]"
        bar = tqdm(total=None if one else len(units), unit="step", unit_scale=one, desc="bench", file=sys.stderr,
                   bar_format=None if one else units_format)
        notice.attach(bar.set_postfix_str, lambda text: tqdm.write(text, file=sys.stderr))

    def progress(done, total, unit=None):  # run_bench's progress (a unit finished) and step_progress (unit None)
        if bar is not None:
            if unit is not None:  # its name; the count follows from step_progress (with the runs under way)
                bar.set_postfix_str(unit.slug, refresh=False)
            else:
                bar.total, bar.n = total, done
            bar.refresh()
        elif not args.quiet and unit is not None:  # no terminal: a line per finished unit
            print(f"bench: {done}/{total} done: {unit.slug}", file=sys.stderr, flush=True)

    def notify(text):
        if bar is not None:
            bar.set_postfix_str(text)
        elif not args.quiet:
            print(f"bench: {text}", file=sys.stderr, flush=True)

    try:
        result = run_bench(units, args.out, workers=args.workers, resume=args.resume, overwrite=args.overwrite,
                           save_trajectories=args.save_trajectories,
                           figures=not args.no_figures, progress=progress, step_progress=progress,
                           executor=args.executor, address=args.address, video=args.video, notify=notify,
                           suite=suite_name, timeout=args.timeout)
    finally:
        if notice is not None:
            notice.close()
        if bar is not None:
            bar.close()
    if not args.quiet:
        short = ("tracking_final", "velocity_error_final", "radius_error_final", "spacing_error_final",
                 "torque_peak", "torque_final", "saturation_fraction", "control_variation",
                 "obstacle_clearance_min")
        for title, cols, rows, _ in comparison_tables(result.summary, result.grid_keys):
            keep = [0, 1] + [cols.index(c) for c in short] + [len(cols) - 1]
            table = [[header(cols[j]) for j in keep]] + [[format_value(r[j]) for j in keep] for r in rows]
            print(f"\n{title}")
            _print_table(table)
        if result.leaderboard is not None:
            from ..bench.leaderboard import leaderboard_table

            titles, cells = leaderboard_table(result.leaderboard, format_value)
            print(f"\nleaderboard, suite {suite_name} (success over scenarios × seeds; medians)")
            _print_table([titles] + cells, left=2)
        reasons = _failure_lines(result.summary, result.grid_keys)
        if reasons:
            print("\nfailed the task (the first seed's reason of each; results.csv has every run's):")
            _print_table(reasons, left=4, width=None)  # a reason a line
        successes = sum(r.get("success") is True for r in result.rows)
        missed = sum(r.get("status") == "ok" and r.get("success") is not True for r in result.rows)
        print(f"\n{len(result.rows)} runs in {time.perf_counter() - started:.1f} s: {successes} did the task, "
              f"{missed} failed the task, {result.failed} diverged or errored; results in {result.out_dir}/ "
              "(report.md, results.csv, summary.json" + (f", {len(result.figures)} figures" if result.figures else "")
              + ")")
    missed_task = any(r.get("success") is not True for r in result.rows)
    return EXIT_RUN_FAILED if result.failed or (args.strict and missed_task) else EXIT_OK


def _failure_lines(summary, grid_keys) -> list[list[str]]:
    """[scenario (and swept values), controller, runs that failed of runs, reason] per scenario × controller with
    a failure: its first distinct reason, and how many others its runs gave (their numbers differ by seed)."""
    lines = []
    for entry in summary:
        reasons = entry.get("failures") or ()
        if not reasons:
            continue
        grid = ", ".join(f"{k}={entry['grid'][k]}" for k in grid_keys)
        others = len(reasons) - 1
        more = f" (+{others} other reason{'s' if others > 1 else ''}: results.csv)" if others else ""
        lines.append([entry["scenario"] + (f" ({grid})" if grid else ""), entry["controller"],
                      f"{entry['runs'] - entry['successes']}/{entry['runs']}", reasons[0] + more])
    return lines
