"""``nsb-mujoco tune``: a controller's gains tuned on scenarios (an Optuna study), its progress and standings."""

from __future__ import annotations

import sys
import time

from ..errors import ScenarioError
from ..files import ensure_writable_dir
from .common import EXIT_OK, _mute_mujoco_warnings, _scenarios_of


def _cmd_tune(args) -> int:
    from ..core.controllers import controller_class
    from ..tune import Cases, TuneSettings, default_space, read_space, tune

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
    from ..bench import plan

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
    from ..tune.study import optuna_module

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
    from ..tune.output import best_variants, bound_hits, write_outputs
    from ..tune.study import best_trials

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
    from ..tune.output import standing_cells, standing_header, standings

    rows = [standing_header(), *[standing_cells(row) for row in standings(study, settings)]]
    widths = [max(len(row[k]) for row in rows) for k in range(len(rows[0]))]
    for row in rows:
        print("  " + "  ".join(cell.ljust(w) if k < 2 else cell.rjust(w)
                               for k, (cell, w) in enumerate(zip(row, widths))).rstrip())
