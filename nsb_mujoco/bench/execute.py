"""Running the benchmark: units on local worker processes or a Ray cluster, rows written as they finish.

Each unit's seeds run as one batch (and the units that differ only in swept robot masses, damping and ctrlrange,
``PLANT_KEYS``, as one batch too: ``plant_groups``); a unit never raises, a failure becomes its rows with
status ``error``. Under the output directory: ``bench.json``, ``results.csv``, ``summary.json``, ``report.md``,
``figures/`` and ``trajectories/`` (the first seed's figure data of each unit: :mod:`.figure_data`; its full log
too with ``save_trajectories``). A unit's own figure is drawn by the worker that ran it; the others at the end.
"""

from __future__ import annotations

import contextlib
import os
import multiprocessing
import signal
import threading
import time
from concurrent.futures import FIRST_COMPLETED, CancelledError, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from .. import __version__
from ..core.controllers import CONTROLLERS
from ..core.metrics import disabled_text
from ..errors import ScenarioError, one_line
from ..files import atomic_write, ensure_writable_dir, json_text
from ..envs.learned import is_policy
from ..run import simulate_controller
from ..sim import PLANT_KEYS, check_size, trajectory_metrics
from ..sim.loop import warm_up
from .figure_data import figure_data
from .output import Manifest, bench_record, bench_settings, locked, remove_stale_temporaries, row_slug
from .leaderboard import cost_scale, leaderboard, success_matrix, write_leaderboard
from .plan import RunUnit, figure_tag, safe_name
from .report import summarize, write_report
from .results import _row_key, earlier_settings, prepare_output, write_results

@dataclass
class BenchResult:
    rows: list
    summary: list
    grid_keys: list
    failed: int
    out_dir: Path
    figures: list = field(default_factory=list)
    leaderboard: list | None = None  # a suite bench's (bench.leaderboard)


@dataclass
class UnitResult:
    """What running a unit gives back: its rows, the first seed's figure data (None if not kept) and the
    unit's figure, if the worker drew it."""

    rows: list
    data: dict | None = None
    figure: Path | None = None


def run_unit(unit: RunUnit, keep_trajectory: bool = True, step_progress=None, **kw) -> UnitResult:
    """Run a unit (all its seeds as one batch): its rows, and the first seed's figure data.

    Never raises: a failure becomes rows with status error. Runs in a worker process or
    on a Ray node, so it returns everything but the unit's figure instead of writing files.
    """
    return run_units([unit], keep_trajectory, step_progress, **kw)[0]


def runs_once(unit: RunUnit, scenario) -> bool:
    """Whether a unit's seeds are one run: a built-in controller on a scenario that draws nothing per seed
    (Scenario.draws_per_seed) gives the same run for every seed, bit for bit."""
    return unit.runs in CONTROLLERS and not scenario.draws_per_seed


def run_units(units, keep_trajectory: bool = True, step_progress=None, figure_dir: Path | None = None,
              full_log: bool = False, timeout_rows: bool = True) -> list[UnitResult]:
    """Run units that differ only in swept PLANT_KEYS (robot masses, damping, ctrlrange) as one batch: every seed of
    every unit a row, each on its unit's plant (``ClosedLoop``'s plants); run_unit's results, per unit.
    A scenario that draws nothing per seed (Scenario.draws_per_seed) under a built-in controller runs one
    row per unit: its seeds would repeat that run bit for bit, so their rows are its copies (each with the
    run's wall time). With figure_dir, each unit's figure is drawn there (here, in the worker). A batch too
    large to run at once runs unit by unit (a --timeout, UnitTimeout, then ends the whole batch: ``timeout_rows``
    False passes it up from those calls). Never raises."""
    try:
        scenarios = [u.load() for u in units]
        once = all(runs_once(u, sc) for u, sc in zip(units, scenarios))
        seeds = [u.seeds[0] for u in units] if once else [s for u in units for s in u.seeds]
        plants = scenarios if once else [sc for u, sc in zip(units, scenarios) for _ in u.seeds]
        if len(units) > 1:
            try:
                check_size(scenarios[0], len(seeds), units[0].duration)
            except ScenarioError:
                return [r for u in units for r in run_units([u], keep_trajectory, step_progress, figure_dir,
                                                            full_log, timeout_rows=False)]
        traj = simulate_controller(scenarios[0], units[0].runs, seeds=seeds, duration=units[0].duration,
                                   progress=step_progress, plants=plants if len(units) > 1 else None)
        metrics = trajectory_metrics(traj, scenarios[0])
    except UnitTimeout as err:
        if not timeout_rows:
            raise
        return [UnitResult(_error_rows(u, timeout_message(err.args[0]))) for u in units]
    except BaseException as err:  # recorded in the results, the others go on: even a controller's sys.exit()
        if isinstance(err, KeyboardInterrupt) and not _in_worker:
            raise  # Ctrl-C in the bench's own process stops the bench (its finished rows are written)
        return [UnitResult(_error_rows(u, one_line(err))) for u in units]
    out, first = [], 0
    per_row_wall = traj.wall_time_s / len(seeds)
    for u, sc in zip(units, scenarios):
        rows = []
        for k, row in enumerate(_base_rows(u)):
            b = first + (0 if once else k)  # the batch row this seed's run is
            step = int(traj.diverged_step[b])
            steps = traj.steps if step < 0 else step + 1
            status, message = ("ok", "") if step < 0 else (
                "diverged", f"at step {step} (t = {step * traj.meta['dt']:.3f} s): {traj.diverged_reason[b]}")
            rows.append({**row, "status": status, "message": message, **metrics[b],
                         "disabled_robots": disabled_text(metrics[b].get("disabled_robots") or ()) or None,
                         "steps": steps,
                         "wall_time_s": per_row_wall, "steps_per_s": steps / per_row_wall, "version": __version__,
                         **traj.meta["draws"][b]})
        data = figure_data(traj, sc, first, full_log) if keep_trajectory else None
        out.append(UnitResult(rows, data, _unit_figure(data, u, figure_dir)))
        first += 1 if once else len(u.seeds)
    return out


_in_worker = False  # True in a bench's worker process (local pool or Ray): every exception of a unit is its own
_starts = None  # in a local pool's worker: the queue on which it says when it starts a group (_run_pool's clock)


STEP_REPORTS = 0.5  # s at least between a worker's reports of the share of its group's steps done


def worker_run_units(*args, tag=None) -> list[UnitResult]:
    """run_units in a worker: there a KeyboardInterrupt or SystemExit a unit raises is that unit's error (a
    real Ctrl-C reaches the bench's own process too, which stops the bench). ``tag``: what to say on the
    pool's start queue as the run begins, (tag, when, None), and then, as its steps go on, (tag, when, share of
    the steps done) every STEP_REPORTS s at most (in place of run_units' step_progress)."""
    global _in_worker
    _in_worker = True
    if _starts is not None and tag is not None:
        _starts.put((tag, time.monotonic(), None))
        last = [time.monotonic()]

        def report(done, total):
            now = time.monotonic()
            if now - last[0] >= STEP_REPORTS and done < total:
                last[0] = now
                _starts.put((tag, now, done / total))
        args = (*args[:2], report, *args[3:])
    return run_units(*args)


def _pool_worker(starts) -> None:
    """A local pool's worker process begins: it dies with the bench, and says on ``starts`` when each group of
    units starts to run."""
    global _starts
    _starts = starts
    try:
        os.setpgid(0, 0)  # a process group of its own, which the bench kills with whatever a unit started in it
    except (OSError, AttributeError):
        pass
    die_with_parent()


def _unit_figure(data, unit: RunUnit, figure_dir: Path | None) -> Path | None:
    if data is None or figure_dir is None:
        return None
    from .figures import run_figure, unit_figure_path

    try:
        return run_figure(data, figure_tag(unit.name, unit.grid), unit.controller, unit_figure_path(figure_dir, unit))
    except Exception:  # drawn again, with its error shown, by bench_figures in the main process
        return None


def plant_groups(units) -> list[list[RunUnit]]:
    """The units, those differing only in swept PLANT_KEYS grouped (one batch each; a saved policy alone), in order."""
    groups = {}
    for u in units:
        key = (u.scenario, u.controller, u.duration, tuple(kv for kv in u.grid if kv[0] not in PLANT_KEYS),
               tuple(o for o in u.overrides if o.split("=", 1)[0].strip() not in PLANT_KEYS),
               id(u) if is_policy(u.runs) else None)
        groups.setdefault(key, []).append(u)
    return list(groups.values())


EXECUTORS = ("local", "ray")
DEFAULT_TIMEOUT = 1800.0  # s a unit may run before the bench stops it (--timeout)


def timeout_message(timeout: float) -> str:
    return (f"TimeoutError: the unit ran longer than --timeout {timeout:g} s and was stopped; --resume (with a "
            "larger --timeout) reruns it")


class UnitTimeout(BaseException):
    """Raised in the bench's own process when a unit outlives --timeout (a BaseException, so that a controller's
    ``except Exception`` does not swallow it); the unit becomes error rows."""


MAX_ALARM = 1e8  # s: a longer --timeout (over three years) is no limit in practice, and beyond setitimer's range


@contextlib.contextmanager
def deadline(timeout: float | None):
    """Raise UnitTimeout in this (main) thread once ``timeout`` s have passed (SIGALRM): Python code, a sleep or
    a compiled chunk is stopped at its next bytecode. Nothing where there is no SIGALRM, off the main thread,
    for a timeout beyond MAX_ALARM, or while the caller has an alarm of its own pending (it is left alone)."""
    usable = (timeout and timeout < MAX_ALARM and hasattr(signal, "setitimer")
              and threading.current_thread() is threading.main_thread()
              and signal.getitimer(signal.ITIMER_REAL)[0] == 0.0)
    if not usable:
        yield
        return

    def expire(signum, frame):
        raise UnitTimeout(timeout)

    previous = signal.getsignal(signal.SIGALRM)
    try:
        signal.signal(signal.SIGALRM, expire)
        signal.setitimer(signal.ITIMER_REAL, timeout)
        yield
    finally:
        try:
            signal.setitimer(signal.ITIMER_REAL, 0)
        finally:
            signal.signal(signal.SIGALRM, previous)


def run_bench(units, out_dir, **options) -> BenchResult:
    """Run the planned units; ``progress(done, total, unit)`` after each finished unit, and
    ``step_progress(done, total)`` as the runs go on: over the control steps when a single unit runs; with
    several, ``done`` is the units finished plus the share of the steps done of each unit under way (from the
    start, 0 of ``total``; a pool's workers report their steps every STEP_REPORTS s at most).

    ``executor``: ``local`` (``workers`` processes, default one per core) or ``ray`` (the
    cluster at ``address``, or a local Ray instance). ``video``: one tiled video per
    scenario variant (a tile per controller) into ``videos/``. ``save_trajectories``: keep each unit's
    full first-seed log in ``trajectories/`` (default: the figures' envelopes and a strided copy).
    ``notify(text)`` says what the bench does after the runs (drawing figures, rendering videos). ``timeout``
    (s, default DEFAULT_TIMEOUT; None: none): a unit that runs longer is stopped and recorded as error rows:
    its worker process is stopped, its Ray task cancelled; in the bench's own process (``workers`` 1) it is
    interrupted (SIGALRM) at its next Python bytecode, which a unit hung inside native code never reaches. An
    ``out_dir`` holding the same bench (output.bench_record) runs it again there, each unit's new rows replacing
    its earlier ones as it finishes; one holding another bench's files is refused unless ``resume`` (finish it,
    if it ran with the same settings: output.bench_settings) or ``overwrite`` (remove the files its bench.json
    lists); one that another live bench is writing to is refused.
    """
    out = ensure_writable_dir(out_dir).absolute()  # before any unit's code runs: an os.chdir moves no output
    with locked(out):  # the directory is this bench's until it ends (output.LOCK)
        return _bench(units, out, **options)


def _bench(units, out_dir, *, workers: int = 0, resume: bool = False, figures: bool = True,
           progress=None, step_progress=None, executor: str = "local", address: str | None = None,
           video: bool = False, overwrite: bool = False, save_trajectories: bool = False,
           notify=None, suite: str | None = None, timeout: float | None = DEFAULT_TIMEOUT) -> BenchResult:
    """run_bench's work, with out locked."""
    out = Path(out_dir)
    grid_keys = [k for k, _ in units[0].grid] if units else []
    settings = bench_settings(units)
    before = earlier_settings(out) if resume else {}
    kept, earlier_files, again = prepare_output(out, grid_keys, resume, overwrite, settings,
                                                bench_record(units, figures, video, save_trajectories, settings))
    remove_stale_temporaries(out)  # what a killed bench or worker left half-written (out is locked)
    kept_slugs = {row_slug(r, grid_keys) for r in kept}
    # the record vouches for every row it keeps: the kept rows' units not planned now keep their settings
    settings = {**settings, "units": {**{k: v for k, v in before.items() if k in kept_slugs}, **settings["units"]}}
    manifest = Manifest(out, bench_record(units, figures, video, save_trajectories, settings), earlier_files)
    fig_dir = out / "figures" if figures else None
    keep = figures or video or save_trajectories
    drawn = {}
    done_keys = set() if again else {_row_key(r, grid_keys) for r in kept}  # the same bench again: all of it
    todo = []
    for u in units:
        missing = tuple(s for s in u.seeds
                        if (*u.key, s) not in done_keys)
        if missing:
            todo.append(replace(u, seeds=missing))
    rows = list(kept)
    write_results(out / "results.csv", rows, grid_keys)
    manifest.add(out / "results.csv")
    count = [0]
    shares = {}  # slug → the share of its steps done, of each unit under way

    def moving(group, share: float) -> None:  # the units of a batch under way have done this share of their steps
        for u in group:
            shares[u.slug] = share
        if step_progress and len(todo) > 1:
            step_progress(count[0] + sum(shares.values()), len(todo))

    def finished(unit, result: UnitResult):
        unit_rows, arrays = result.rows, result.data
        if result.figure is not None:
            drawn[unit.slug] = result.figure
            manifest.add(result.figure)  # listed as it is written: a bench killed later still owns it
        ran = {_row_key(r, grid_keys) for r in unit_rows}  # they replace the earlier rows of these runs, if any
        rows[:] = [r for r in rows if _row_key(r, grid_keys) not in ran] + unit_rows
        # the rows first: a failing write of the figure data loses none of them
        write_results(out / "results.csv", _ordered(rows, units, grid_keys), grid_keys)
        if arrays is not None:
            atomic_write(out / "trajectories" / f"{unit.slug}.npz", lambda f: np.savez(f, **arrays))
            manifest.add(out / "trajectories" / f"{unit.slug}.npz")
        count[0] += 1
        shares.pop(unit.slug, None)
        if progress:
            progress(count[0], len(todo), unit)
        if step_progress and len(todo) > 1:
            step_progress(count[0] + sum(shares.values()), len(todo))

    # biggest units first, so that the workers are not left waiting on one long run at the end
    order = sorted(todo, key=lambda u: -_unit_cost(u))
    # no more processes than batches to run (a forked pool starts all its workers at once)
    workers = min(workers or os.cpu_count() or 1, len(plant_groups(todo)) or 1)
    if step_progress and len(todo) > 1:
        step_progress(0, len(todo))  # the bar's length from the start
    if executor == "ray":
        _run_on_ray(order, address, finished, keep, save_trajectories, timeout)
    elif workers <= 1 or len(todo) <= 1:
        # built-in controllers run here; a plug-in's units each in a worker process the bench can kill at
        # --timeout, whatever it does with signals, threads or child processes (isolated)
        for group in plant_groups(todo):  # in plan order
            if isolated_group(group):
                _run_isolated([group], 1, (keep, None, fig_dir, save_trajectories), finished, timeout, moving)
                continue
            try:
                steps = step_progress if len(todo) == 1 else lambda done, total, g=group: moving(g, done / total)
                with deadline(timeout):
                    results = run_units(group, keep, steps, fig_dir, save_trajectories)
            except UnitTimeout:  # expired outside the unit's own run (its figure data, its figure)
                results = [UnitResult(_error_rows(u, timeout_message(timeout))) for u in group]
            for u, result in zip(group, results):
                finished(u, result)
    else:
        # compiled (or loaded) once here, inherited by the forked workers
        warm_up()
        _run_isolated(plant_groups(order), workers, (keep, None, fig_dir, save_trajectories), finished, timeout,
                      moving)
    rows = _ordered(rows, units, grid_keys)
    write_results(out / "results.csv", rows, grid_keys)
    summary = summarize(rows, grid_keys)
    atomic_write(out / "summary.json", lambda f: f.write(json_text(summary)))  # strict JSON: non-finite → null
    groups: dict = {}
    if figures:
        from .figures import bench_figures

        if notify:
            notify("drawing the figures that compare controllers…")
        groups = bench_figures(out, units, rows, grid_keys, drawn)
    if video:
        if notify:
            notify("rendering videos…")
        for tag, path in bench_videos(out, units):
            groups.setdefault(tag, []).append(path)
    board = None
    if suite is not None:  # a suite's leaderboard: leaderboard.csv, its heat map and a report section
        board = leaderboard(rows, unit_cost_scales(units, grid_keys))
        write_leaderboard(out / "leaderboard.csv", board)
        manifest.add(out / "leaderboard.csv")
        if figures:
            from .figures import leaderboard_figure, pareto_figure

            groups[f"leaderboard__{safe_name(suite)}"] = [
                leaderboard_figure(*success_matrix(rows), suite,
                                   out / "figures" / f"leaderboard__{safe_name(suite)}.png"),
                pareto_figure(board, suite, out / "figures" / f"pareto__{safe_name(suite)}.png")]
    figure_paths = [path for paths in groups.values() for path in paths]
    write_report(out / "report.md", summary, grid_keys, groups, units, rows, board, suite)
    manifest.add(out / "summary.json", out / "report.md", *figure_paths)
    failed = sum(r["status"] != "ok" for r in rows)
    return BenchResult(rows, summary, grid_keys, failed, out, figure_paths, board)


def unit_cost_scales(units, grid_keys):
    """row → the CostScale (bench.leaderboard) of the scenario its unit ran (each scenario variant loaded
    once)."""
    loaded: dict = {}
    by_key = {}
    for u in units:
        source = (u.scenario, u.overrides, u.duration)
        if source not in loaded:
            loaded[source] = cost_scale(u.load())
        by_key[u.key] = loaded[source]
    return lambda row: by_key[_row_key(row, grid_keys)[:-1]]


def bench_videos(out: Path, units, width: int = 480, height: int = 360) -> list[tuple[str, Path]]:
    """One mp4 per scenario variant, a tile per controller in lockstep, from the saved first-seed logs:
    (tag, path) each."""
    from ..render import render_video

    groups: dict = {}
    for u in units:
        f = out / "trajectories" / f"{u.slug}.npz"
        if f.exists():
            groups.setdefault(figure_tag(u.name, u.grid), []).append((u, f))
    paths = []
    for tag, members in groups.items():
        runs = [(u.controller, u.load(), dict(np.load(f))) for u, f in members]
        duration = float(runs[0][2]["t"][-1])
        speed = max(1.0, duration / 30.0)  # at most 30 s of video
        paths.append((tag, render_video(runs, out / "videos" / f"{tag}.mp4", fps=30, speed=speed,
                                        width=width, height=height)))
    return paths


def connect_ray(address: str | None):
    """Import Ray and connect to the cluster at ``address`` (None: start a local instance)."""
    try:
        import ray
    except ImportError:
        raise ScenarioError("--executor ray: Ray is not installed (pip install -e '.[ray]' in the repository, or "
                            "pip install ray)") from None
    if not ray.is_initialized():
        try:
            ray.init(address=address, include_dashboard=False, log_to_driver=False)
        except (ConnectionError, ValueError, RuntimeError) as err:
            raise ScenarioError(f"--address {address}: cannot connect to a Ray cluster ({err})") from None
    return ray


def _run_on_ray(order, address, finished, keep: bool, save_trajectories: bool, timeout: float | None) -> None:
    """Each batch (plant_groups) a Ray task; rows are written as the tasks complete. A task whose
    worker dies becomes error rows (the others go on). No more tasks are in flight than the cluster has CPUs
    (each takes one), so that a task runs from its submission: one that has not returned ``timeout`` s after it
    is cancelled (its worker killed) and becomes timeout error rows."""
    ray = connect_ray(address)
    task = ray.remote(worker_run_units)
    slots = max(1, int(ray.cluster_resources().get("CPU", 1)))
    queue, pending = list(plant_groups(order)), {}
    while queue or pending:
        while queue and len(pending) < slots:
            group = queue.pop(0)
            pending[task.remote(group, keep, None, None, save_trajectories)] = (group, time.monotonic())
        ready, _ = ray.wait(list(pending), num_returns=len(pending), timeout=1.0)  # all that are done within 1 s
        for ref in ready:
            group, _ = pending.pop(ref)
            try:
                results = ray.get(ref)
            except Exception as err:  # the task's worker died or Ray failed it
                message = f"{type(err).__name__}: {str(err).splitlines()[0] if str(err) else ''}"
                results = [UnitResult(_error_rows(u, message)) for u in group]
            for unit, result in zip(group, results):
                finished(unit, result)
        now = time.monotonic()
        for ref in [r for r, (_, began) in pending.items() if timeout and now - began > timeout]:
            ray.cancel(ref, force=True)
            for unit in pending.pop(ref)[0]:
                finished(unit, UnitResult(_error_rows(unit, timeout_message(timeout))))


def _base_rows(unit: RunUnit) -> list[dict]:
    """The identifying columns of a unit's rows, one per seed."""
    return [{"scenario": unit.name, "controller": unit.controller, "seed": s, **dict(unit.grid)} for s in unit.seeds]


def _error_rows(unit: RunUnit, message: str) -> list[dict]:
    return [{**row, "status": "error", "message": message, "version": __version__} for row in _base_rows(unit)]


def isolated_group(group) -> bool:
    """Whether a batch runs a plug-in controller (module:Class): such code runs in a worker process, always."""
    return any(u.runs not in CONTROLLERS for u in group)


def _run_isolated(groups, workers: int, args, finished, timeout: float | None, moving=None) -> None:
    """Run groups on ``workers`` processes (_run_pool), then each group the pool broke for again in a process
    of its own, so that only the unit that kills its worker fails; every group ends as rows (``finished``)."""
    broken, timed_out = _run_pool(groups, workers, args, finished, timeout, moving=moving)
    for group in broken:  # each again in a process of its own: only the unit that kills its worker fails
        again, late = _run_pool([group], 1, args, finished, timeout, moving=moving)
        timed_out += late
        for u in (u for g in again for u in g):
            finished(u, UnitResult(_error_rows(u, "BrokenProcessPool: a worker process died (killed, out of "
                                                  "memory or crashed) before this unit finished; run the bench "
                                                  "again with --resume to rerun it")))
    for u in (u for g in timed_out for u in g):
        finished(u, UnitResult(_error_rows(u, timeout_message(timeout))))


def overdue(pending, started: dict, now: float, timeout: float | None) -> set:
    """The futures of ``pending`` that ran longer than ``timeout`` s: each counted from ``started`` (when its
    worker began it); one not started yet (queued behind others) is never overdue."""
    return {f for f in pending if timeout and f in started and now - started[f] > timeout}


def _run_pool(groups, workers: int, args, finished, timeout: float | None,
              clock=time.monotonic, moving=None) -> tuple[list, list]:
    """Run groups of units on ``workers`` processes, ``finished(unit, result)`` as each ends, and
    ``moving(group, share)`` as a worker says what share of a group's steps it has done. Returns
    (broken, timed_out): the groups to run again, alone (a worker died and the pool broke for every group
    in flight, or the pool was stopped for another group's time), and the groups that ran longer than
    ``timeout`` s, counted from when their worker began them (each worker says so on a queue: a group the
    pool has queued for a busy worker is not yet on the clock). Ctrl-C stops the workers at once:
    what finished is kept."""
    broken, timed_out = [], []
    # (group's index, when its worker began it, None), then (index, when, share of its steps done)
    starts = multiprocessing.get_context().SimpleQueue()
    pool = ProcessPoolExecutor(max_workers=workers, initializer=_pool_worker, initargs=(starts,))
    try:
        futures = {pool.submit(worker_run_units, group, *args, tag=k): group for k, group in enumerate(groups)}
        by_tag = dict(enumerate(futures))
        started, pending = {}, set(futures)
        while pending:
            done, pending = wait(pending, timeout=1.0, return_when=FIRST_COMPLETED)
            for fut in done:
                try:
                    results = fut.result()
                except (BrokenProcessPool, CancelledError):
                    broken.append(futures[fut])
                    continue
                for u, result in zip(futures[fut], results):
                    finished(u, result)
            while not starts.empty():  # a queued group's clock starts when a worker takes it up, not before
                tag, when, share = starts.get()
                if share is None:
                    started[by_tag[tag]] = when
                elif moving is not None and by_tag[tag] in pending:
                    moving(futures[by_tag[tag]], share)
            now = clock()  # (a test's fake clock: the workers' start times stay time.monotonic's)
            late = overdue(pending, started, now, timeout)
            if late:  # a unit hangs: stop the workers; the others in flight run again, alone
                timed_out += [futures[f] for f in late]
                broken += [futures[f] for f in pending - late]
                _stop_workers(pool)
                break
    except KeyboardInterrupt:
        _stop_workers(pool)
        raise
    finally:
        _kill_worker_groups(pool)  # every row is in: nothing a unit started (threads, children) outlives it
        pool.shutdown(wait=True, cancel_futures=True)
    return broken, timed_out


def _worker_pids(pool) -> list[int]:
    processes = getattr(pool, "_processes", None) or {}
    return [pid for pid in list(processes)] or [child.pid for child in multiprocessing.active_children()]


def _kill_groups(pids) -> None:
    """SIGKILL each worker's process group (a worker leads its own: _pool_worker), or the worker alone where its
    group cannot be signalled: the worker, a non-daemon thread a unit started in it, and the processes a unit
    forked, which would keep the bench alive or outlive it."""
    for pid in pids:
        for kill in (lambda: os.killpg(pid, signal.SIGKILL), lambda: os.kill(pid, signal.SIGKILL)):
            try:
                kill()
                break
            except (ProcessLookupError, PermissionError, OSError):
                continue


def _kill_worker_groups(pool) -> None:
    """SIGKILL the process group of each of the pool's workers (_kill_groups)."""
    _kill_groups(_worker_pids(pool))


def _stop_workers(pool) -> None:
    """End this process's worker processes now (SIGKILL to each one's process group: a unit cannot catch it;
    the pool breaks) and drop the queued work."""
    pids = _worker_pids(pool)
    pool.shutdown(wait=False, cancel_futures=True)
    _kill_groups(pids)


def die_with_parent() -> None:
    """A worker process's first act: end when the bench's process ends, however it ends (Linux's parent-death
    signal; elsewhere nothing), so that no worker outlives a killed bench."""
    import ctypes
    import signal

    try:
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        return
    if os.getppid() == 1:  # the bench was gone before the signal was set
        os._exit(1)


def _unit_cost(unit: RunUnit) -> float:
    try:
        sc = unit.load()
        duration = unit.duration or sc.duration
        return duration / sc.control_dt * sc.n * (1 if runs_once(unit, sc) else len(unit.seeds))
    except ScenarioError:
        return 0.0


def _ordered(rows, units, grid_keys) -> list[dict]:
    """Rows in plan order (scenario, grid point, controller, seed), whatever order they finished in."""
    rank = {}
    for i, u in enumerate(units):
        for j, s in enumerate(u.seeds):
            rank[(*u.key, s)] = (i, j)
    return sorted(rows, key=lambda r: rank.get(_row_key(r, grid_keys), (len(units), 0)))
