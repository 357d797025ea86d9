"""Steps per second of the Gymnasium env's step() (force mode, paper Case 1).

Run:  python benchmarks/env_steps.py [--steps 5000] [--repeats 5]

Prints the median over --repeats runs of --steps env.step() calls each, for
``gym.make("nsb_mujoco/EscortPaper2D-v0")`` (with Gymnasium's default wrappers) and its
unwrapped env, with a fixed action (the env alone) and with the IRPD-SMC policy
(env + classical inner layer, the CLI's loop through the env API); also the batched
``EscortVectorEnv`` (env-steps per second over all rows), directly and as
``gym.make_vec(..., vectorization_mode="vector_entry_point")`` with episodes short enough
(``--episode`` s) that the per-env autoreset runs, with a fixed action and with the batched
IRPD-SMC policy, against ``vectorization_mode="sync"`` (one EscortEnv per env); and, with the
``pettingzoo`` extra, PettingZoo's ``parallel_env()`` (a dict of actions in, dicts out) with its
ratio to ``gym.make`` (each repeat's ratio to a gym.make measurement just before it; the median). This is a script, not a test.
"""

from __future__ import annotations

import argparse
import statistics
import time

import gymnasium as gym
import numpy as np

import nsb_mujoco  # noqa: F401 (registers the ids)
from nsb_mujoco.envs import EscortVectorEnv, policies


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


def make_vec_rate(num_envs: int, steps: int, repeats: int, mode: str, episode: float, policy=None) -> float:
    """Env-steps per second of gym.make_vec over all envs; episodes of ``episode`` s, so that they autoreset."""
    venv = gym.make_vec("nsb_mujoco/EscortPaper2D-v0", num_envs=num_envs, vectorization_mode=mode,
                        overrides=[f"duration={episode}"])
    action = np.zeros(venv.action_space.shape)
    pi = None if policy is None else policies.make(policy, venv)

    def make_run():
        obs, _ = venv.reset(seed=0)

        def run():
            o = obs
            for _ in range(steps):
                o, *_ = venv.step(action if pi is None else pi(o))
        return run
    rate = median_rate(make_run, steps, repeats) * num_envs
    venv.close()
    return rate


def pettingzoo_rate(steps: int, repeats: int, wrapped=None):
    """steps/s of nsb_mujoco.envs.pettingzoo.parallel_env() on Case 1 with fixed actions (None without the extra),
    and the median over repeats of its ratio to ``wrapped``'s (gym.make's) rate measured right before it each
    time, so that the VM's drift cancels."""
    try:
        from nsb_mujoco.envs.pettingzoo import parallel_env
    except ImportError:
        return None, None
    env = parallel_env()

    def make_run():
        env.reset(seed=0)
        actions = {agent: np.zeros(env.action_space(agent).shape) for agent in env.agents}

        def run():
            for _ in range(steps):
                env.step(actions)
        return run

    rates, ratios = [], []
    for _ in range(repeats):
        base = env_rate(wrapped, steps, 1) if wrapped is not None else None
        rates.append(median_rate(make_run, steps, 1))
        if base:
            ratios.append(rates[-1] / base)
    return statistics.median(rates), (statistics.median(ratios) if ratios else None)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=5000)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--num-envs", type=int, default=64)
    parser.add_argument("--episode", type=float, default=0.1, help="episode length (s) of the make_vec rows")
    args = parser.parse_args(argv)
    steps, repeats, N, episode = args.steps, args.repeats, args.num_envs, args.episode
    vec_steps = max(1, steps // 10)

    wrapped = gym.make("nsb_mujoco/EscortPaper2D-v0")
    rows = [
        ("gym.make EscortPaper2D-v0, fixed action", env_rate(wrapped, steps, repeats)),
        ("unwrapped, fixed action", env_rate(wrapped.unwrapped, steps, repeats)),
        ("unwrapped + irpd_smc policy", env_rate(wrapped.unwrapped, steps, repeats,
                                                 policies.make("irpd_smc", wrapped.unwrapped))),
        (f"EscortVectorEnv num_envs={N} (all rows)", vector_rate(N, vec_steps, repeats)),
        (f"make_vec vector_entry_point num_envs={N}, autoreset every {episode:g} s",
         make_vec_rate(N, vec_steps, repeats, "vector_entry_point", episode)),
        (f"make_vec vector_entry_point num_envs={N} + irpd_smc policy",
         make_vec_rate(N, vec_steps, repeats, "vector_entry_point", episode, "irpd_smc")),
        (f"make_vec sync num_envs={N}, autoreset every {episode:g} s",
         make_vec_rate(N, max(1, vec_steps // 10), repeats, "sync", episode)),
    ]
    pz, ratio = pettingzoo_rate(steps, repeats, wrapped)
    if pz is not None:
        rows.append((f"PettingZoo parallel_env, fixed actions ({ratio:.2f}x gym.make, paired)", pz))
    width = max(len(label) for label, _ in rows)
    print(f"env.step() steps/s (vector envs: env-steps/s over all envs), force mode, paper Case 1 "
          f"(median of {repeats} × {steps} steps; vector envs {vec_steps}, sync {max(1, vec_steps // 10)})")
    for label, rate in rows:
        print(f"  {label:<{width}}  {rate:10.0f}")


if __name__ == "__main__":
    main()
