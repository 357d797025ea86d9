"""``nsb-mujoco run``: one scenario with one controller, its summary, metrics.json and trajectory.npz."""

from __future__ import annotations

import sys

from ..errors import OutputError, ScenarioError, one_line
from ..files import ensure_writable_dir
from .common import EXIT_OK, EXIT_RUN_FAILED, _absolute, _check_plugins, _mute_mujoco_warnings
from .printing import _CompileNotice, _progress


def _cmd_run(args) -> int:
    from ..run import run_scenario
    from ..scenario import load_scenario

    from ..bench.plan import duration_override
    from ..variants import load_variants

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
    from ..core.metrics import METRIC_KEYS, METRIC_UNITS, disabled_text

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
