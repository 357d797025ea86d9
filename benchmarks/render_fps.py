"""Rendered frames per second of nsb_mujoco.render at 640x480, for both paper cases.

Run:  python benchmarks/render_fps.py [--repeats 5] [--frames 150] [--no-write]

Simulates each paper case once (IRPD-SMC, the scenario's duration), then renders
--frames frames spread over the whole run with the defaults of `nsb-mujoco render`
(speed so that the video lasts 30 s, trails of 3 s of video, auto camera), --repeats
times; reports the median frames per second of the frames alone (robots, target, R
circle or sphere, ring edges, obstacles, trails, caption, read back to numpy) and of
`render_video` end to end (frames + H.264 encoding by ffmpeg, on the same cores).
Writes the table into BENCHMARKS.md (section "Rendering") with the machine's CPU,
core count and OpenGL renderer. This is a script, not a test.
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

from nsb_mujoco import render  # the first frame's context sets MUJOCO_GL to its backend, unless set

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from _report import cpu_model, write_section  # noqa: E402

from nsb_mujoco.scenario import load_scenario  # noqa: E402
from nsb_mujoco.sim import simulate  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
WIDTH, HEIGHT = 640, 480


def gl_renderer() -> str:
    """The OpenGL renderer string of the backend nsb_mujoco.render picks (e.g. llvmpipe: software)."""
    sc = load_scenario("paper_case1_2d")
    r = render.Renderer(sc, 64, 64)
    try:
        from OpenGL import GL

        r._gl.make_current()
        name = GL.glGetString(GL.GL_RENDERER).decode()
    except Exception as err:  # noqa: BLE001 (informational only)
        name = f"unknown ({type(err).__name__})"
    finally:
        r.close()
    return f"{r.backend}, {name}"


def measure(sc, runs, frames: int, repeats: int) -> tuple[float, float, int]:
    span = float(runs[0][2]["t"][-1] - runs[0][2]["t"][0])
    speed = max(1.0, span / 30.0)  # the CLI's default
    trail = 3.0 * speed
    times = render.frame_times(runs, 30, speed)
    pick = times[np.linspace(0, len(times) - 1, min(frames, len(times))).round().astype(int)]
    frame_rates = []
    for _ in range(repeats):
        gen = render.iter_frames(runs, pick[:1], WIDTH, HEIGHT, "auto", trail)
        next(gen)  # GL context and model outside the timing
        gen.close()
        gen = render.iter_frames(runs, pick, WIDTH, HEIGHT, "auto", trail)
        first = next(gen)
        start = time.perf_counter()
        count = 0
        for _image in gen:
            count += 1
        frame_rates.append(count / (time.perf_counter() - start))
        del first
    # end to end: a short video of len(pick) frames (speed chosen to give that many)
    video_rates = []
    with tempfile.TemporaryDirectory() as tmp:
        speed_v = span / max(1, len(pick) - 1) * 30.0
        n_frames = len(render.frame_times(runs, 30, speed_v))
        for _ in range(repeats):
            start = time.perf_counter()
            render.render_video(runs, Path(tmp) / "v.mp4", fps=30, speed=speed_v, width=WIDTH, height=HEIGHT,
                                trail_seconds=trail)
            video_rates.append(n_frames / (time.perf_counter() - start))
    return statistics.median(frame_rates), statistics.median(video_rates), len(pick)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--frames", type=int, default=150, help="frames per repeat, spread over the run")
    parser.add_argument("--no-write", action="store_true", help="print only; do not update BENCHMARKS.md")
    args = parser.parse_args()
    rows = []
    for name in ("paper_case1_2d", "paper_case2_3d"):
        sc = load_scenario(name)
        traj = simulate(sc, "irpd_smc")
        runs = [("irpd_smc", sc, traj.row(0))]
        frames, video, count = measure(sc, runs, args.frames, args.repeats)
        camera = "top" if sc.dim == 2 else "follow"
        rows.append((f"{name} ({sc.dim}D, {sc.n} robots, {sc.duration:g} s, camera {camera})",
                     f"{frames:.0f}", f"{video:.0f}"))
        print(f"{rows[-1][0]}: frames {frames:.1f} fps, render_video {video:.1f} fps ({count} frames x {args.repeats})")
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    table = "\n".join(f"| {a} | {b} | {c} |" for a, b, c in rows)
    text = (f"## Rendering\n\nMachine: {cpu_model()}, {os.cpu_count()} cores, no GPU; OpenGL: {gl_renderer()}; "
            f"MuJoCo {mujoco.__version__}. {WIDTH}x{HEIGHT}, IRPD-SMC runs, {args.frames} frames spread over "
            f"each run with the defaults of `nsb-mujoco render` (speed: a 30 s video; trails of 3 s of video), "
            f"medians of {args.repeats} repeats; load average {load:.1f} when measured. "
            f"Measured by `python benchmarks/render_fps.py`.\n\n"
            "| scenario | frames/s (rendered, read back) | frames/s (`render_video`, with H.264 encoding) |\n"
            f"|---|---|---|\n{table}\n")
    if not args.no_write:
        print(f"wrote {write_section('Rendering', text)}")


if __name__ == "__main__":
    main()
