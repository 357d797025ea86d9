"""Steps per second of the Gymnasium env's step() (force mode, paper Case 1).

Run:  python benchmarks/env_steps.py [--steps 5000] [--repeats 5]

Prints the median over --repeats runs of --steps env.step() calls each, for
``gym.make("nsb_mujoco/Escort2D-v0")`` (with Gymnasium's default wrappers) and its
unwrapped env, with a fixed action (the env alone) and with the IRPD-SMC policy
(env + classical inner layer, the CLI's loop through the env API); also the batched
``EscortVectorEnv`` (env-steps per second over all rows). This is a script, not a test.
"""

from __future__ import annotations

import argparse
import statistics
import time

import gymnasium as gym
import numpy as np

import nsb_mujoco  # noqa: F401 (registers the ids)
from nsb_mujoco import policies
from nsb_mujoco.vector_env import EscortVectorEnv


def median_rate(make_run, steps: int, repeats: int) -> float:
    rates = []
    for _ in range(repeats):
        run = make_run()  # reset outside the timed part
        start = time.perf_counter()
        run()
        rates.append(steps / (time.perf_counter() - start))
    return statistics.median(rates)


def env_rate(env, steps: int, repeats: int, policy=None) -> float:
    action = np.zeros(env.action_space.shape)

    def make_run():
        obs, _ = env.reset(seed=0)

        def run():
            o = obs
            for _ in range(steps):
                o, *_ = env.step(action if policy is None else policy(o))
        return run
    return median_rate(make_run, steps, repeats)


def vector_rate(num_envs: int, steps: int, repeats: int) -> float:
    venv = EscortVectorEnv(num_envs, "paper_case1_2d")
    action = np.zeros(venv.action_space.shape)

    def make_run():
        venv.reset(seed=0)

        def run():
            for _ in range(steps):
                venv.step(action)
        return run
    return median_rate(make_run, steps, repeats) * num_envs


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=5000)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args(argv)
    steps, repeats = args.steps, args.repeats

    wrapped = gym.make("nsb_mujoco/Escort2D-v0")
    rows = [
        ("gym.make Escort2D-v0, fixed action", env_rate(wrapped, steps, repeats)),
        ("unwrapped, fixed action", env_rate(wrapped.unwrapped, steps, repeats)),
        ("unwrapped + irpd_smc policy", env_rate(wrapped.unwrapped, steps, repeats,
                                                 policies.make("irpd_smc", wrapped.unwrapped))),
        ("EscortVectorEnv num_envs=64 (all rows)", vector_rate(64, max(1, steps // 10), repeats)),
    ]
    width = max(len(label) for label, _ in rows)
    print(f"env.step() steps/s, force mode, paper Case 1 (median of {repeats} × {steps} steps)")
    for label, rate in rows:
        print(f"  {label:<{width}}  {rate:10.0f}")


if __name__ == "__main__":
    main()
