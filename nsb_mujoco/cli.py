"""The ``nsb-mujoco`` command line. Exit status: 0 success, 1 a run failed or diverged, 2 bad usage or input."""

from __future__ import annotations

import argparse
import sys
import threading
import time

from . import __version__
from .errors import OutputError, ScenarioError, one_line
from .files import ensure_writable_dir

# what this module imports at its top is all that `nsb-mujoco --version` loads: none of numpy, numba, MuJoCo or
# Gymnasium (each command imports what it uses)

EXIT_OK, EXIT_RUN_FAILED, EXIT_BAD_INPUT = 0, 1, 2


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2 (argparse prints the usage too)
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message} (see --help)\n")


def _parser() -> argparse.ArgumentParser:
    from .core.controllers import controller_names

    parser = _Parser(prog="nsb-mujoco", description=__doc__)
    parser.add_argument("--version", action="version", version=f"nsb-mujoco {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    run = sub.add_parser("run", help="run one scenario with one controller")
    run.add_argument("scenario", help="a YAML file or a shipped scenario name (see `nsb-mujoco list`)")
    run.add_argument("--variants", metavar="FILE", help="a variants file: more named variants for --controller")
    run.add_argument("--controller", default="irpd_smc",
                     help=f"one of {', '.join(controller_names())}, or module:Class (default irpd_smc)")
    run.add_argument("--duration", type=float, help="seconds to simulate (default: the scenario's)")
    run.add_argument("--seed", type=int, help="seed of noise and random disturbances (default: the scenario's)")
    run.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                     help="override a scenario key, e.g. --set controller.k_a=4 --set outer.R=6")
    run.add_argument("--out", help="directory for metrics.json and trajectory.npz")
    run.add_argument("--log-every", type=int, metavar="K",
                     help="store every K-th control step in trajectory.npz (default: every step while "
                          "the log stays under 64 MB); metrics always use every step")
    run.add_argument("--quiet", action="store_true", help="no progress bar and no summary")

    bench = sub.add_parser("bench", help="run controllers side by side: tables, figures, report")
    bench.add_argument("scenarios", nargs="*", metavar="SCENARIO",
                       help="YAML files or shipped names (default: the paper suite)")
    bench.add_argument("--suite", metavar="NAME",
                       help="run a suite of scenarios (see `nsb-mujoco list`) and end with its leaderboard")
    bench.add_argument("--suites", metavar="FILE", help="a suites file to take --suite from instead of the shipped one")
    bench.add_argument("--controllers", default=None,
                       help="comma-separated controllers, variants (see `nsb-mujoco list`), module:Class, "
                            "and all: the five built-in controllers (default: the suite's controllers, which for "
                            "the paper suite are all and irpd_smc_formation; all for scenarios given by name)")
    bench.add_argument("--variants", metavar="FILE",
                       help="a variants file: named controllers with options and outer keys, beside the shipped ones")
    bench.add_argument("--seeds", type=int, default=1, help="runs per scenario and controller (default 1)")
    bench.add_argument("--first-seed", type=int, default=0, metavar="N",
                       help="run seeds N … N + seeds − 1 after each scenario's own seed (default 0; e.g. 1000 to "
                            "evaluate on seeds that tuning never saw)")
    bench.add_argument("--duration", type=float, help="seconds to simulate (default: each scenario's)")
    bench.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                       help="override a scenario key in every scenario")
    bench.add_argument("--grid", action="append", default=[], metavar="KEY=V1,V2,...",
                       help="sweep a scenario key (repeatable: the Cartesian product runs)")
    bench.add_argument("--workers", type=int, default=0, help="local worker processes (default: one per core)")
    bench.add_argument("--timeout", type=float, default=1800.0, metavar="SECONDS",
                       help="stop a unit (a controller's seeds on a scenario) that runs longer, recording it as "
                            "error rows (default: 1800)")
    bench.add_argument("--executor", choices=("local", "ray"), default="local",
                       help="local processes (default) or a Ray cluster (the optional extra ray)")
    bench.add_argument("--address", help="with --executor ray: the cluster address (default: a local Ray instance)")
    bench.add_argument("--out", default="results",
                       help="output directory (default results/). The same bench again (scenarios, controllers, "
                            "seeds, settings, outputs) runs again there, replacing its rows; a folder holding "
                            "another bench is refused unless --resume or --overwrite")
    bench.add_argument("--resume", action="store_true", help="keep finished rows of --out and run the rest")
    bench.add_argument("--overwrite", action="store_true",
                       help="replace the bench in --out (removes the files its bench.json lists, only those)")
    bench.add_argument("--no-figures", action="store_true", help="skip the figures")
    bench.add_argument("--strict", action="store_true",
                       help="exit 1 also when a run finished but failed the task (for CI): every run must succeed")
    bench.add_argument("--save-trajectories", action="store_true",
                       help="keep each unit's full first-seed log in trajectories/ (default: what figures and "
                            "video need)")
    bench.add_argument("--video", action="store_true",
                       help="also render one tiled video per scenario (a tile per controller) into videos/")
    bench.add_argument("--quiet", action="store_true", help="no progress bar and no table")

    render = sub.add_parser("render", help="render runs as an mp4 or GIF (or one PNG frame), headless")
    render.add_argument("scenario", nargs="?",
                        help="a YAML file or a shipped scenario name (with --from: default the one in metrics.json)")
    render.add_argument("--controller",
                        help="NAME[,NAME...]: simulate each and tile them in lockstep (default irpd_smc)")
    render.add_argument("--from", dest="from_dirs", action="append", default=[], metavar="DIR",
                        help="render the run saved by `nsb-mujoco run --out DIR` instead of simulating "
                             "(repeatable: one tile each)")
    render.add_argument("--out", required=True, help="FILE.mp4 or FILE.gif (FILE.png with --still)")
    render.add_argument("--duration", type=float,
                        help="seconds to simulate and show (default: the scenario's; with --from: the whole log)")
    render.add_argument("--speed", type=float,
                        help="simulated seconds per video second (default 1, faster if the video would "
                             "last more than 30 s)")
    render.add_argument("--fps", type=float, default=30.0, help="video frames per second (default 30)")
    render.add_argument("--width", type=int, default=640, help="pixels per tile (default 640)")
    render.add_argument("--height", type=int, default=480, help="pixels per tile (default 480)")
    render.add_argument("--camera", default="auto",
                        help="auto (top for 2D, follow for 3D), top, follow, free, or a camera of the scene (iso)")
    render.add_argument("--trail", type=float, metavar="SECONDS",
                        help="trail length in simulated seconds (default: 3 s of video, i.e. 3 x speed; 0: none)")
    render.add_argument("--still", type=float, metavar="T", help="write one PNG frame at simulated time T instead")
    render.add_argument("--seed", type=int, help="seed of noise and random disturbances (default: the scenario's)")
    render.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="override a scenario key, as for run")
    render.add_argument("--quiet", action="store_true", help="no progress bar and no summary")

    tune = sub.add_parser("tune", help="tune a controller's gains on scenarios (Optuna, resumable; extra tune)")
    tune.add_argument("controller", help=f"one of {', '.join(controller_names())}, or module:Class with a Gains dataclass")
    tune.add_argument("scenarios", nargs="*", metavar="SCENARIO", help="YAML files or shipped names")
    tune.add_argument("--suite", metavar="NAME", help="tune on a suite's scenarios (e.g. tune)")
    tune.add_argument("--suites", metavar="FILE", help="a suites file to take --suite from instead of the shipped one")
    tune.add_argument("--trials", type=int, default=50, help="finished trials the study should hold (default 50)")
    tune.add_argument("--seeds", type=int, default=4, help="seeds per scenario, one batch per trial (default 4)")
    tune.add_argument("--objective", choices=("score", "pareto"), default="score",
                      help="score: 10 (1 - success) + c/(1 + c), TPE (default); pareto: tracking against effort, "
                           "NSGA-II")
    tune.add_argument("--space", metavar="FILE", help="a YAML file of gain ranges overriding the controller's own")
    tune.add_argument("--duration", type=float, help="seconds to simulate (default: each scenario's)")
    tune.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                      help="override a scenario key in every scenario")
    tune.add_argument("--storage", metavar="URL",
                      help="an Optuna RDB URL for the study (default: sqlite in --out; share one URL to tune on "
                           "several machines)")
    tune.add_argument("--workers", type=int, default=1,
                      help="workers on the study: local processes or Ray tasks (default 1: reproducible)")
    tune.add_argument("--executor", choices=("local", "ray"), default="local",
                      help="local processes (default) or Ray tasks (the extra ray; every node must reach --storage)")
    tune.add_argument("--address", help="with --executor ray: the cluster address (default: a local Ray instance)")
    tune.add_argument("--seed", type=int, default=0, help="the sampler's seed (default 0)")
    tune.add_argument("--out", help="output directory (default tune/CONTROLLER)")
    tune.add_argument("--quiet", action="store_true", help="no progress bar and no summary")

    listing = sub.add_parser("list", help="list shipped scenarios, controllers and variants")
    listing.add_argument("--variants", metavar="FILE", help="also list the variants of this file")
    listing.add_argument("--suites", metavar="FILE", help="list the suites of this file instead of the shipped ones")
    return parser


def _progress(quiet: bool):
    if quiet or not sys.stderr.isatty():
        return None, lambda: None
    from tqdm import tqdm

    bar = tqdm(total=None, unit="step", unit_scale=True, delay=2.0, leave=False, file=sys.stderr)

    def update(done, total):
        bar.total = total
        bar.n = done
        bar.refresh()
    return update, bar.close


def _fmt(value) -> str:
    if value is None:
        return "—"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


def _unit(unit: str | None, value) -> str:
    """What follows a metric's value in run's summary: a space and its unit, e.g. ' m' (nothing for a share, a
    count, a flag or a missing value)."""
    return f" {unit}" if unit and unit != "1" and value is not None and not isinstance(value, bool) else ""


def _summary(metrics: dict, out_paths) -> str:
    from .core.metrics import METRIC_KEYS, METRIC_UNITS, disabled_text

    verdict = "success" if metrics["success"] else f"FAILED: {metrics['failure']}"
    disabled = disabled_text(metrics.get("disabled_robots") or ())
    if disabled and "disabled" not in (metrics["failure"] or ""):  # the robots the verdict did not count
        verdict += f" ({disabled})"
    lines = [verdict, f"{metrics['scenario']} · {metrics['controller']} · seed {metrics['seed']} · "
             f"{metrics['duration']:g} s · {metrics['steps']} steps in {metrics['wall_time_s']:.1f} s "
             f"({metrics['steps_per_s']:.0f} steps/s)"]
    if "diverged_reason" in metrics:
        lines.append(f"DIVERGED at t = {metrics['diverged_at_time']:.3f} s: {metrics['diverged_reason']}")
    if metrics.get("faults"):
        lines.append("faults: " + "; ".join(metrics["faults"]))
    width = max(map(len, METRIC_KEYS))
    lines += [f"  {key:<{width}}  {_fmt(metrics[key])}{_unit(METRIC_UNITS.get(key), metrics[key])}"
              for key in METRIC_KEYS]
    if out_paths:
        lines.append("wrote " + ", ".join(map(str, out_paths)))
    return "\n".join(lines)


class _CompileNotice:
    """What a command says while the package compiles (the first run in an installation, or after an update of its
    compiled sources; later runs load the code from numba's cache): a line when the first compile starts (with
    the seconds this installation's last compile of the closed loop took, where one was measured: none the first
    time), then on a terminal a live line, what compiles and the seconds so far, updated in place each second
    (``show``: a progress bar's text instead, for the bench), and a line when the closed loop's driver is
    compiled. The library's own message of that compile (a logging warning, sim.compiles) is held back: the
    command says it. ``close()`` ends the watch (and the live line)."""

    def __init__(self, stream=None, live: bool | None = None, clock=time.perf_counter, tick: float = 1.0):
        import logging

        from .core.jit import watch_compiles
        from .sim.compiles import COMPILE_RECORD

        self.stream = sys.stderr if stream is None else stream
        self.live = self.stream.isatty() if live is None else live
        self.clock, self.tick = clock, tick
        self.show = self._in_place
        self.say = lambda text: print(text, file=self.stream, flush=True)
        self.first = None  # when the first compile started
        self.current = None  # (name, when it started, its last compile's seconds here) of the compile under way
        self._shown = False
        self._logger = logging.getLogger("nsb_mujoco")
        self._quiet = lambda record: not hasattr(record, COMPILE_RECORD)  # a logging filter
        self._logger.addFilter(self._quiet)
        self._stop = watch_compiles(self.started, self.ended)
        self._ticker = None
        self._lock = threading.Lock()

    def started(self, name: str) -> None:
        from .sim.compiles import DRIVER, compile_message, earlier_seconds

        now = self.clock()
        self.current = (name, now, earlier_seconds(name))
        if self.first is None:
            self.first = now
            self.say(compile_message("the closed loop", earlier_seconds(DRIVER)))
        if self.live and self._ticker is None:
            self._done = threading.Event()
            self._ticker = threading.Thread(target=self._run_ticker, name="nsb-mujoco compile notice", daemon=True)
            self._ticker.start()

    def ended(self, name: str, seconds: float) -> None:
        from .sim.compiles import DRIVER

        self.current = None
        self._clear()
        if name == DRIVER and self.first is not None:
            self.say(f"compiled the closed loop in {self.clock() - self.first:.0f} s")

    def text(self) -> str | None:
        """The live line now: what compiles and for how long so far (None: nothing compiles)."""
        from .sim.compiles import compile_words

        current = self.current
        if current is None:
            return None
        name, since, last = current
        return (f"compiling {compile_words(name)}: {self.clock() - since:.0f} s"
                + (f" (its last compile here: {last:.0f} s)" if last is not None else ""))

    def update(self) -> None:
        """Show the live line once (the ticker's work, each ``tick`` seconds; nothing off a terminal)."""
        with self._lock:
            text = self.text() if self.live else None
            if text is not None:
                self.show(text)
                self._shown = True

    def _run_ticker(self) -> None:
        while not self._done.wait(self.tick):
            self.update()

    def _in_place(self, text: str) -> None:
        self.stream.write(f"\r{text}\x1b[K")
        self.stream.flush()

    def _clear(self) -> None:
        with self._lock:
            if self._shown:
                self._shown = False
                self.show("")

    def attach(self, show, say) -> None:
        """Give the live line to a progress bar's text (``show``) and the lines to its writer (``say``)."""
        self.show, self.say = show, say

    def close(self) -> None:
        self._stop()
        self._logger.removeFilter(self._quiet)
        if self._ticker is not None:
            self._done.set()
            self._ticker.join()
        self.current = None
        self._clear()


def _check_plugins(flag: str, names) -> None:
    """Import each module:Class among ``names`` (what ``flag`` gave) before anything runs: one that cannot be
    imported is one line naming the flag, and where its module is not found at all, how to make it importable
    (the command runs from an installed script: the working directory is not on Python's path)."""
    import importlib.util

    from .core.controllers import controller_class

    for name in names:
        if ":" not in name:
            continue
        try:
            controller_class(name)
        except ScenarioError as err:
            top = name.partition(":")[0].split(".")[0]
            try:
                missing = importlib.util.find_spec(top) is None
            except (ImportError, ValueError):
                missing = True
            hint = (f"; no module {top} on Python's path: install it, or put the folder that holds {top}/ (or "
                    f"{top}.py) on PYTHONPATH, e.g. PYTHONPATH=. nsb-mujoco … from that folder") if missing else ""
            raise ScenarioError(f"{flag}: {err}{hint}") from None


def _mute_mujoco_warnings() -> None:
    """MuJoCo prints each warning (and appends it to MUJOCO_LOG.TXT in the working directory). The closed
    loop reads MuJoCo's warning counters instead and marks the run diverged with MuJoCo's text as the
    reason, which the summary, metrics.json and results.csv show; so the command drops the print."""
    import mujoco

    mujoco.set_mju_user_warning(lambda message: None)


def _cmd_run(args) -> int:
    from .run import run_scenario
    from .scenario import load_scenario

    from .bench.plan import duration_override
    from .variants import load_variants

    args.out = _absolute(args.out)  # before any user code runs: a controller's os.chdir moves no output
    variant = load_variants(args.variants).get(args.controller)
    _check_plugins("--controller", [variant.controller if variant else args.controller])
    keys = list(args.overrides) + list(variant.overrides() if variant else ())
    if args.duration is not None and 0 < args.duration < float("inf"):
        keys += duration_override(args.duration)  # validated with the duration that runs
    scenario = load_scenario(args.scenario, keys)
    _mute_mujoco_warnings()
    if args.duration is not None and not 0 < args.duration < float("inf"):
        raise ScenarioError(f"--duration: expected a positive number of seconds, got {args.duration}")
    if args.seed is not None and args.seed < 0:
        raise ScenarioError(f"--seed: expected a non-negative integer, got {args.seed}")
    if args.out is not None:
        ensure_writable_dir(args.out)
    notice = None if args.quiet else _CompileNotice()
    progress, close = _progress(args.quiet)
    try:
        result = run_scenario(scenario, variant.controller if variant else args.controller, seed=args.seed,
                              duration=args.duration, progress=progress, log_every=args.log_every)
        if variant:
            result.metrics.update(controller=variant.name, variant_of=variant.controller)
    except (ScenarioError, OutputError, KeyboardInterrupt):
        raise
    except BaseException as err:  # the controller's code failed (even by sys.exit()): one line, exit 1
        print(f"nsb-mujoco: error: the run failed: {one_line(err)}", file=sys.stderr)
        return EXIT_RUN_FAILED
    finally:
        close()
        if notice is not None:
            notice.close()
    paths = result.save(args.out) if args.out is not None else ()
    if not args.quiet:
        print(_summary(result.metrics, paths))
    return EXIT_RUN_FAILED if result.metrics["diverged"] else EXIT_OK


def _absolute(path):
    """An --out as an absolute path (None stays None; an empty one is left for the check that names it)."""
    import os

    return os.path.abspath(path) if path is not None and str(path).strip() else path


def _scenarios_of(args, suite_name):
    """The scenarios a command's SCENARIO... or --suite NAME [--suites FILE] names (suite_name: the suite to read,
    None for the positional scenarios)."""
    from .suites import suite

    if args.suite is not None and args.scenarios:
        raise ScenarioError("--suite: give a suite or scenarios, not both")
    if args.suites is not None and args.suite is None:
        raise ScenarioError("--suites: names a file to take --suite from; give --suite NAME too")
    return suite(suite_name, args.suites).scenarios if suite_name else args.scenarios


def _cmd_bench(args) -> int:
    from .bench import comparison_tables, format_value, header, plan, run_bench

    args.out = _absolute(args.out)  # before any user code runs (a plug-in's import): its os.chdir moves no output
    if args.workers < 0:
        raise ScenarioError(f"--workers: expected a non-negative number of processes, got {args.workers}")
    if not 0 < args.timeout < float("inf"):
        raise ScenarioError(f"--timeout: expected a positive number of seconds, got {args.timeout}")
    from .suites import DEFAULT_SUITE, suite
    from .variants import load_variants

    suite_name = args.suite if args.suite is not None else (None if args.scenarios else DEFAULT_SUITE)
    scenarios = _scenarios_of(args, suite_name)
    controllers = args.controllers
    _check_plugins("--controllers", [c.strip() for c in (controllers or "").split(",")])
    if controllers is None:  # a suite's own list (the paper suite adds the variant that cures Case 2), else all
        controllers = suite(suite_name, args.suites).controllers if suite_name else "all"
    units = plan(scenarios, controllers, args.seeds, args.duration, args.overrides, args.grid,
                 load_variants(args.variants), first_seed=args.first_seed)
    _mute_mujoco_warnings()
    from .bench import prepare_output

    if args.resume and args.overwrite:
        raise ScenarioError("--resume and --overwrite: choose one (finish the bench in --out, or replace it)")
    from .bench.output import bench_record, bench_settings

    record = bench_record(units, not args.no_figures, args.video, args.save_trajectories)
    earlier = prepare_output(args.out, [k for k, _ in units[0].grid], args.resume, args.overwrite,  # before any run
                             bench_settings(units), record)
    if earlier.again and not args.quiet:
        print(f"bench: {args.out}/ holds this same bench from an earlier run: running it again there (each unit's "
              "new rows replace its earlier ones as it finishes)", file=sys.stderr, flush=True)
    if args.executor == "ray":
        from .bench import connect_ray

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
            from .bench.leaderboard import leaderboard_table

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


TABLE_WIDTH = 120  # columns a printed table fits in (report.md holds every table whole)


def _print_table(table, left: int = 1, width: int | None = TABLE_WIDTH) -> None:
    """Rows of cells, columns aligned: the first ``left`` left-aligned (they name the row), the others
    right-aligned. A table wider than ``width`` characters is printed in parts, one under the other, each with
    the naming columns again and as many of the others as fit."""
    widths = [max(len(str(row[j])) for row in table) for j in range(len(table[0]))]
    for part, columns in enumerate(_table_parts(widths, left, width)):
        if part:
            print()
        for row in table:
            print(("  " + "  ".join(str(row[j]).ljust(widths[j]) if j < left else str(row[j]).rjust(widths[j])
                                    for j in columns)).rstrip())


def _table_parts(widths, left: int, width: int | None) -> list[list[int]]:
    """The columns of each part of a table whose columns are ``widths`` wide (two spaces before each): the naming
    columns (the first ``left``), then the others in order, as many per part as fit in ``width``."""
    naming = list(range(min(left, len(widths))))
    used = sum(widths[j] + 2 for j in naming)
    parts, current, size = [], [], used
    for j in range(len(naming), len(widths)):
        if current and width is not None and size + widths[j] + 2 > width:
            parts.append(naming + current)
            current, size = [], used
        current.append(j)
        size += widths[j] + 2
    return parts + [naming + current] if current or not parts else parts


def _cmd_render(args) -> int:
    import math
    from dataclasses import replace

    from . import render
    from .run import load_saved_run
    from .scenario import load_scenario

    def positive(flag, value, allow_zero=False):
        if value is not None and not ((0 <= value if allow_zero else 0 < value) and math.isfinite(value)):
            raise ScenarioError(f"{flag}: expected a {'non-negative' if allow_zero else 'positive'} number, got {value}")

    def cannot_render(scenario) -> bool:  # GL backend and camera, checked before any simulation
        try:
            render.probe(scenario, args.width, args.height, args.camera)
        except render.RenderError as err:  # no OpenGL: not bad input, but one line too
            print(f"nsb-mujoco: error: {err}", file=sys.stderr)
            return True
        return False

    def still_within(span, what):  # a frame at a time the run does not reach is not written
        if args.still is not None and args.still > span:
            raise ScenarioError(f"--still {args.still:g}: after the end of the run (t = {span:g} s, {what}); give a "
                                f"time in 0 … {span:g} s")

    positive("--duration", args.duration)
    positive("--speed", args.speed)
    positive("--fps", args.fps)
    positive("--trail", args.trail, allow_zero=True)
    positive("--still", args.still, allow_zero=True)
    for flag, value in (("--width", args.width), ("--height", args.height)):
        if not 16 <= value <= render.MAX_SIZE:
            raise ScenarioError(f"{flag}: expected a number of pixels in 16..{render.MAX_SIZE}, got {value}")
    if args.seed is not None and args.seed < 0:
        raise ScenarioError(f"--seed: expected a non-negative integer, got {args.seed}")
    suffixes = (".png",) if args.still is not None else render.VIDEO_SUFFIXES
    out = render.check_out_path(args.out, suffixes)
    if out.suffix.lower() == ".mp4" and (args.width % 2 or args.height % 2):
        raise ScenarioError(f"--width, --height: an mp4 needs even sizes, got {args.width}x{args.height}")
    ensure_writable_dir(str(out.parent))

    runs = []
    if args.from_dirs:
        for flag, value in (("--controller", args.controller), ("--seed", args.seed)):
            if value is not None:
                raise ScenarioError(f"{flag}: not with --from (the saved run has its own)")
        scenario = load_scenario(args.scenario, args.overrides) if args.scenario else None
        for run_dir in args.from_dirs:
            label, sc, arrays = load_saved_run(run_dir, scenario)
            if args.duration is not None:
                keep = arrays["t"] <= arrays["t"][0] + args.duration
                arrays = {k: v[keep] if k in ("t", "q", "target", "obstacles") else v for k, v in arrays.items()}
            runs.append((label, sc, arrays))
        if cannot_render(runs[0][1]):
            return EXIT_RUN_FAILED
    else:
        if not args.scenario:
            raise ScenarioError("render: expected a SCENARIO (or --from DIR)")
        from .bench.plan import duration_override

        scenario = load_scenario(args.scenario, [*args.overrides, *duration_override(args.duration)])
        if args.seed is not None:
            scenario = replace(scenario, seed=args.seed)
        names = [c.strip() for c in (args.controller or "irpd_smc").split(",")]
        if not all(names):
            raise ScenarioError(f"--controller: expected NAME[,NAME...], got {args.controller!r}")
        _check_plugins("--controller", names)
        span = args.duration if args.duration is not None else scenario.duration
        still_within(span, "--duration" if args.duration is not None else "the scenario's duration")
        if cannot_render(scenario):
            return EXIT_RUN_FAILED
        from .sim import simulate

        duration = args.duration
        if args.still is not None and args.still < span:  # no need to simulate past the frame
            duration = min(span, args.still + 2 * scenario.control_dt)
        for name in names:
            notice = None if args.quiet else _CompileNotice()
            progress, close = _progress(args.quiet)
            try:
                traj = simulate(scenario, name, duration=duration, progress=progress)
            finally:
                close()
                if notice is not None:
                    notice.close()
            if traj.diverged_step[0] >= 0 and not args.quiet:
                print(f"note: {traj.meta['controller']} diverged ({traj.diverged_reason[0]}); "
                      "its tile holds the last state", file=sys.stderr)
            runs.append((traj.meta["controller"], scenario, {**traj.row(0), **traj.ring_arrays(0)}))

    if args.from_dirs:
        span = max(float(a["t"][-1] - a["t"][0]) for _, _, a in runs)
        still_within(span, "the saved run" + ("s" if len(runs) > 1 else "") + (
            " within --duration" if args.duration is not None else ""))
    speed = args.speed if args.speed is not None else max(1.0, span / 30.0)
    trail = args.trail if args.trail is not None else 3.0 * speed
    options = dict(width=args.width, height=args.height, camera=args.camera, trail_seconds=trail)
    try:
        if args.still is not None:
            path = render.render_still(runs, out, args.still, **options)
            summary = f"wrote {path} (the frame at t = {args.still:g} s)"
        else:
            frames = len(render.frame_times(runs, args.fps, speed))
            progress, close = _progress(args.quiet)
            try:
                path = render.render_video(runs, out, fps=args.fps, speed=speed, progress=progress, **options)
            finally:
                close()
            summary = (f"wrote {path} ({frames} frames at {args.fps:g} fps, {speed:.3g}x, "
                       f"{len(runs)} tile{'s' if len(runs) > 1 else ''} of {args.width}x{args.height})")
            if path.suffix.lower() != out.suffix.lower():
                summary += f"; no ffmpeg for mp4 ({render.ffmpeg_available()[1]}), so a GIF"
    except render.RenderError as err:
        print(f"nsb-mujoco: error: {err}", file=sys.stderr)
        return EXIT_RUN_FAILED
    if not args.quiet:
        print(summary)
    return EXIT_OK


def _cmd_list(args) -> int:
    from .core.controllers import CONTROLLERS, controller_class
    from .scenario import load_scenario, shipped_scenarios
    from .suites import load_suites
    from .variants import load_variants

    # every file read and checked before the first line: a bad --variants or --suites is one line, nothing else
    suites = load_suites(getattr(args, "suites", None))
    variants = load_variants(getattr(args, "variants", None))
    scenarios = [(name, load_scenario(name)) for name in shipped_scenarios()]
    print("scenarios:")
    for name, sc in scenarios:
        print(f"  {name:<24} {sc.dim}D, {sc.n} robots, {sc.duration:g} s  {sc.description}")
    print("controllers:")
    for name in CONTROLLERS:
        cls = controller_class(name)
        print(f"  {name:<24} {(sys.modules[cls.__module__].__doc__ or '').splitlines()[0]}")
    print("suites (bench --suite NAME):")
    for name, entry in suites.items():
        print(f"  {name:<24} {len(entry.scenarios)} scenarios: {entry.description}")
    print("variants (--controllers NAME; --variants FILE adds more):")
    for name, variant in variants.items():
        print(f"  {name:<24} {variant.description or variant.controller}")
    return EXIT_OK


def _cmd_tune(args) -> int:
    from .core.controllers import controller_class
    from .tune import Cases, TuneSettings, default_space, read_space, tune

    scenarios = _scenarios_of(args, args.suite)
    if not scenarios:
        raise ScenarioError("tune: give scenarios or --suite NAME")
    for flag, value in (("--trials", args.trials), ("--seeds", args.seeds), ("--workers", args.workers)):
        if value < 1:
            raise ScenarioError(f"{flag}: expected a positive number, got {value}")
    if not 0 <= args.seed < 2**31:  # the samplers take seed + trials (+ 1000 per worker) below 2**32
        raise ScenarioError(f"--seed: expected a seed in [0, 2**31), got {args.seed}")
    controller_class(args.controller)  # an unknown controller: one line
    space = read_space(args.space, args.controller) if args.space else default_space(args.controller)
    from .bench import plan

    plan(scenarios, args.controller, 1, args.duration, args.overrides)  # every scenario and override checked first
    out = ensure_writable_dir(args.out or f"tune/{args.controller.replace(':', '_').replace('.', '_')}")
    cases = Cases(scenarios=tuple(scenarios), seeds=args.seeds, duration=args.duration,
                  overrides=tuple(args.overrides))
    settings = TuneSettings(controller=args.controller, cases=cases, space=space, trials=args.trials,
                            objective=args.objective, seed=args.seed, storage=args.storage, workers=args.workers,
                            out=out, executor=args.executor, address=args.address)
    if args.address and args.executor != "ray":
        raise ScenarioError("--address: only with --executor ray")
    _mute_mujoco_warnings()
    from .tune.study import optuna_module

    optuna = optuna_module()
    optuna.logging.set_verbosity(optuna.logging.ERROR)  # no line per trial: trials.csv holds every trial
    bar = None
    if not args.quiet:
        from tqdm import tqdm

        bar = tqdm(total=args.trials, unit="trial", desc=f"tune {args.controller}", file=sys.stderr,
                   disable=not sys.stderr.isatty())
    started = time.perf_counter()

    def progress(done, total, best):
        if bar is not None:
            bar.n = done
            if best is not None:
                bar.set_postfix_str(f"best {best:.4g}", refresh=False)
            bar.refresh()

    try:
        study = tune(settings, progress)
    finally:
        if bar is not None:
            bar.close()
    from .tune.output import best_variants, bound_hits, write_outputs
    from .tune.study import best_trials

    paths = write_outputs(study, settings)
    if not args.quiet:
        best = next(iter(best_variants(study, settings).items()))
        print(f"{len(study.trials)} trials in the study ({time.perf_counter() - started:.1f} s this session); "
              f"best: {best[0]} {best[1]['options']}")
        for hit in bound_hits(best_trials(study, settings)[0].params, settings.space):
            print(f"  {hit.name} = {hit.value:.4g} sits on its search range's {hit.side} bound {hit.bound:g}: the "
                  "best may lie beyond it (widen the range with --space)")
        _print_standings(study, settings)
        print(f"results in {out}/ (best.yaml, trials.csv, {paths['figure'].name}, report.md)")
    return EXIT_OK


def _print_standings(study, settings) -> None:
    """The default gains beside the best: success, tracking and effort (means over the runs; the best's ratio to
    the default's in parentheses)."""
    from .tune.output import standing_cells, standing_header, standings

    rows = [standing_header(), *[standing_cells(row) for row in standings(study, settings)]]
    widths = [max(len(row[k]) for row in rows) for k in range(len(rows[0]))]
    for row in rows:
        print("  " + "  ".join(cell.ljust(w) if k < 2 else cell.rjust(w)
                               for k, (cell, w) in enumerate(zip(row, widths))).rstrip())


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv == ["--version"]:  # at once: building the parser imports the controllers' registry (numba)
        print(f"nsb-mujoco {__version__}")
        return EXIT_OK
    args = _parser().parse_args(argv)
    try:
        return {"run": _cmd_run, "bench": _cmd_bench, "render": _cmd_render, "list": _cmd_list,
                "tune": _cmd_tune}[args.command](args)
    except ScenarioError as err:
        print(f"nsb-mujoco: error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OutputError as err:  # a full disk, a permission lost mid-run: what was written before stays whole
        print(f"nsb-mujoco: error: {err}", file=sys.stderr)
        return EXIT_RUN_FAILED
    except KeyboardInterrupt:
        print("nsb-mujoco: interrupted", file=sys.stderr)
        return 130
    except ValueError:
        if not getattr(sys.stdout, "closed", False):
            raise
        # a controller's code closed standard output (run's controllers run in this process): the files are
        # written, the summary cannot be printed
        print("nsb-mujoco: error: standard output was closed during the command (by the controller's code?): "
              "its files are written, its summary is not printed", file=sys.stderr)
        return EXIT_RUN_FAILED
    except BrokenPipeError:  # the reader of stdout left (`nsb-mujoco list | head`): every file is written already
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # so that Python's exit flush is quiet
        return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
