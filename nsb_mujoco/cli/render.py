"""``nsb-mujoco render``: simulated or saved runs as a video (tiled in lockstep) or one PNG frame."""

from __future__ import annotations

import sys

from ..errors import ScenarioError
from ..files import ensure_writable_dir
from .common import EXIT_OK, EXIT_RUN_FAILED, _check_plugins
from .printing import _CompileNotice, _progress


def _cmd_render(args) -> int:
    import math
    from dataclasses import replace

    from .. import render
    from ..run import load_saved_run
    from ..scenario import load_scenario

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
        from ..bench.plan import duration_override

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
        from ..sim import simulate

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
