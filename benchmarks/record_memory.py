"""Peak memory of recording one v1 episode to mp4 with RecordEpisodes (frames streamed to the encoder).

Run:  python benchmarks/record_memory.py [--env nsb_mujoco/Escort2D-v1] [--out /tmp/episode.mp4]

Prints the process's peak RSS (``ru_maxrss``) before the first step (Python, MuJoCo, numba, the env) and
after the whole episode was filmed, the frames written and the wall time. This is a script, not a test.
"""

from __future__ import annotations

import argparse
import resource
import time

import gymnasium as gym

import nsb_mujoco  # noqa: F401 (registers the ids)
from nsb_mujoco.envs import RecordEpisodes, policies


def peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # kB on Linux


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--env", default="nsb_mujoco/Escort2D-v1")
    parser.add_argument("--out", default="/tmp/episode.mp4")
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--height", type=int, default=480)
    args = parser.parse_args(argv)
    env = gym.make(args.env, render_mode="rgb_array", width=args.width, height=args.height)
    policy = policies.make("irpd_smc", env)
    video = RecordEpisodes(env, args.out, fps=env.unwrapped.metadata["render_fps"])
    obs, _ = video.reset(seed=0)
    before = peak_mb()
    start = time.perf_counter()
    steps = 0
    while True:
        obs, _, terminated, truncated, _ = video.step(policy(obs))
        steps += 1
        if terminated or truncated:
            break
    video.close()
    wall = time.perf_counter() - start
    print(f"{args.env}: {steps} steps, {steps + 1} frames of {args.width}x{args.height} to {args.out} in "
          f"{wall:.1f} s; peak RSS {before:.0f} MB before the first step, {peak_mb():.0f} MB at the end")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
