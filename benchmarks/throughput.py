"""Throughput of nsb-mujoco against MuJoCo's own stepping and a plain-numpy closed loop.

Run:  python benchmarks/throughput.py [--repeats 5] [--no-write]

Measures in one process and prints a table, then writes it into BENCHMARKS.md (section
"Throughput") with the machine's CPU and core count. Every figure is the median of
--repeats runs; ratios are computed within this run. This is a script, not a test.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time
from pathlib import Path

import mujoco
import mujoco.batch
import numpy as np
from _report import cpu_model, write_section

from nsb_mujoco.core.controllers import CONTROLLERS
from nsb_mujoco.scenario import load_scenario
from nsb_mujoco.sim import ClosedLoop
from nsb_mujoco.sim.model import build_model

ROOT = Path(__file__).resolve().parent.parent


def median_rate(fn, work: float, repeats: int) -> float:
    """Median of work / seconds over repeats calls of fn."""
    rates = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        rates.append(work / (time.perf_counter() - start))
    return statistics.median(rates)


def raw_mujoco(sc, steps: int, batch: int, repeats: int, use_batch: bool = False, nthread: int = 0) -> float:
    """Physics steps per second of the scenario's model with zero control (all batch rows counted):
    mj_step on one MjData, or mujoco.batch.Batch (as the closed loop uses it)."""
    m = build_model(sc).model
    if batch == 1 and not use_batch:
        d = mujoco.MjData(m)

        def go():
            for _ in range(steps):
                mujoco.mj_step(m, d)
    else:
        b = mujoco.batch.Batch(m, batch, nthread=nthread or min(2, os.cpu_count() or 1, batch))

        def go():
            for _ in range(steps):
                b.step()
    return median_rate(go, steps * batch, repeats)


def closed_loop(sc, controller: str, steps: int, batch: int, repeats: int, compiled=None) -> float:
    """Control steps per second of ClosedLoop.run (all batch rows counted); compiled=False: step by step."""
    loop = ClosedLoop(sc, controller, seeds=list(range(batch)), duration=steps * sc.control_dt)
    loop.run(compiled=compiled)  # the compiled loop's per-row MjData are made once per ClosedLoop
    return median_rate(lambda: loop.run(compiled=compiled), steps * batch, repeats)


# ---------------------------------------------------------------- the comparison a user would write

def plain_numpy_case1(steps: int) -> None:
    """Case 1 closed loop as straightforward numpy: dense Jacobians and pinv, IRPD-SMC per robot."""
    n, p, h = 5, 2, 0.001
    q = np.array([[5, 10], [-5, 5], [-5, -5], [5, -10], [5, 0]], float)
    v = np.zeros_like(q)
    R, lam2, lam3 = 5.0, 2.0, 2.0
    l = 2 * R * np.sin(np.pi / n)
    order = [2, 3, 4, 0, 1]
    centres = np.arange(-3, 4, dtype=float)
    W = np.zeros((n, 7, p))
    q_d = q.copy()
    qdot_prev = None
    for k in range(steps):
        t = k * h
        target = np.array([3 + 0.1 * t, 0.0])
        x = q_d.reshape(-1)
        J3 = np.zeros((n, n * p))
        f3 = np.zeros(n)
        for i in range(n):
            u = q_d[i] - target
            J3[i, i * p:(i + 1) * p] = u
            f3[i] = R * R / 2 - u @ u / 2
        J2 = np.zeros((n, n * p))
        f2 = np.zeros(n)
        for j in range(n):
            a, b = order[j], order[j - 1]
            dlt = q_d[a] - q_d[b]
            J2[j, a * p:(a + 1) * p] += dlt
            J2[j, b * p:(b + 1) * p] -= dlt
            f2[j] = l * l / 2 - dlt @ dlt / 2
        J2p, J3p = np.linalg.pinv(J2), np.linalg.pinv(J3)
        N2 = np.eye(n * p) - J2p @ J2
        qdot_d = (J2p @ (lam2 * f2) + N2 @ (J3p @ (lam3 * f3))).reshape(n, p)
        qddot_d = np.zeros_like(qdot_d) if qdot_prev is None else (qdot_d - qdot_prev) / h
        qdot_prev = qdot_d
        tau = np.zeros((n, p))
        for i in range(n):
            e, ed = q_d[i] - q[i], qdot_d[i] - v[i]
            s = ed + 4 * e
            X = np.concatenate([e, ed, q_d[i], qdot_d[i], qddot_d[i]])
            phi = np.exp(-((X[None] - centres[:, None]) ** 2).sum(1) / 625)
            tau[i] = W[i].T @ phi + 27.5 * np.arctan(0.2 * e) + 33 * np.arctan(0.2 * ed) + np.tanh(s)
            W[i] += h * 2 * np.outer(phi, s)
        dist = 0.5 * np.array([np.sin(0.5 * t), np.sin(0.7 * t)]) if t <= 40 else np.array([2.0, 2.0])
        v = v + h * (np.clip(tau, -100, 100) - dist)
        q = q + h * v
        q_d = (x + h * qdot_d.reshape(-1)).reshape(n, p)


def mpe2_formation(steps: int, repeats: int):
    """(version, steps per second) of MPE2's newest installed simple_formation (5 agents), if the `peers` extra
    is installed; None (and a line saying so) if not."""
    import importlib

    for version in range(9, -1, -1):  # whichever simple_formation_vK the installed mpe2 has, newest first
        try:
            formation = importlib.import_module(f"mpe2.simple_formation_v{version}")
            break
        except ImportError:
            continue
    else:
        print("MPE2 simple_formation not installed (pip install -e '.[peers]'): its row is left out")
        return None
    env = formation.parallel_env(N=5)
    env.reset(seed=0)

    def go():
        env.reset(seed=0)
        for _ in range(steps):
            actions = {a: env.action_space(a).sample() for a in env.agents}
            env.step(actions)
            if not env.agents:
                env.reset(seed=0)
    return f"v{version}", median_rate(go, steps, repeats)


def env_step(mode: str, num_envs: int, steps: int, repeats: int):
    try:
        import gymnasium as gym

        import nsb_mujoco  # noqa: F401  (registers the envs)
    except ImportError:
        return None
    try:
        if num_envs == 1:
            env = gym.make("nsb_mujoco/EscortPaper2D-v0")
            env = env if mode == "single" else env.unwrapped
        else:
            env = gym.make_vec("nsb_mujoco/EscortPaper2D-v0", num_envs=num_envs, vectorization_mode=mode)
    except Exception:  # the env issue has not landed
        return None
    env.reset(seed=0)
    action = env.action_space.sample() * 0

    def go():  # a single env starts over at an episode's end (a vector env autoresets)
        for _ in range(steps):
            if num_envs == 1:
                _, _, terminated, truncated, _ = env.step(action)
                if terminated or truncated:
                    env.reset()
            else:
                env.step(action)
    rate = median_rate(go, steps * num_envs, repeats)
    env.close()
    return rate


# ---------------------------------------------------------------- report

def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--steps", type=int, default=2000, help="control steps per single-run measurement")
    parser.add_argument("--no-write", action="store_true", help="print only; do not update BENCHMARKS.md")
    args = parser.parse_args()
    R, S = args.repeats, args.steps
    case1, case2 = load_scenario("paper_case1_2d"), load_scenario("paper_case2_3d")
    rows = []

    raw1 = raw_mujoco(case1, 20 * S, 1, R)
    rows.append(("raw MuJoCo mj_step, Case 1 model, zero control", f"{raw1:,.0f} steps/s", ""))
    single = {}
    for label, sc in (("Case 1", case1), ("Case 2", case2)):
        for name in CONTROLLERS:
            rate = closed_loop(sc, name, S, 1, R)
            single[(label, name)] = rate
            rows.append((f"closed loop, {label}, {name}, B = 1", f"{rate:,.0f} control steps/s",
                         f"{rate * sc.control_dt:.1f}× real time" + (f", {rate / raw1:.2f}× raw mj_step"
                                                                      if label == "Case 1" else "")))
    stepwise = closed_loop(case1, "irpd_smc", S, 1, R, compiled=False)
    ours = single[("Case 1", "irpd_smc")]
    rows.append(("closed loop, Case 1, irpd_smc, B = 1, one stage per call (`run(compiled=False)`)",
                 f"{stepwise:,.0f} control steps/s", f"the chunked run is {ours / stepwise:.1f}× this"))
    plain = median_rate(lambda: plain_numpy_case1(S // 4), S // 4, R)
    rows.append(("plain numpy closed loop, Case 1, IRPD-SMC (dense pinv, loops over robots)",
                 f"{plain:,.0f} control steps/s", f"nsb-mujoco is {ours / plain:.1f}× this"))
    for B in (1, 16, 64, 256):
        steps = max(1000, 16 * S // B)  # long enough that allocating the run's log is a small part
        raw = raw_mujoco(case1, steps, B, R, use_batch=True)
        rate = closed_loop(case1, "irpd_smc", steps, B, R)
        rows.append((f"batched closed loop, Case 1, IRPD-SMC, B = {B}", f"{rate * case1.n:,.0f} robot-steps/s",
                     f"{rate / raw:.2f}× raw MuJoCo Batch ({raw * case1.n:,.0f} robot-steps/s)"))
    for nthread in (1, 2):
        raw = raw_mujoco(case1, max(50, S // 32), 256, R, use_batch=True, nthread=nthread)
        rows.append((f"raw MuJoCo Batch, Case 1 model, B = 256, nthread = {nthread}",
                     f"{raw * case1.n:,.0f} robot-steps/s", ""))
    for mode, num in (("single", 1), ("single, unwrapped", 1), ("sync", 8), ("vector_entry_point", 64)):
        rate = env_step(mode, num, 10 * S if num == 1 else S // 2, R)
        if rate is not None:
            label = {"single": "single (gym.make, Gymnasium's wrappers)"}.get(mode, mode)
            rows.append((f"env.step(), force mode, Case 1, {label}" + ("" if num == 1 else f", {num} envs"),
                         f"{rate:,.0f} env-steps/s", f"{rate / raw1:.2f}× raw mj_step" if num == 1 else ""))
    from env_steps import pettingzoo_rate  # benchmarks/ is the script's folder

    pz, _ = pettingzoo_rate(10 * S, R)  # (rate, ratio to gym.make's: not asked for here)
    if pz is not None:
        rows.append(("PettingZoo parallel_env, Case 1, 5 agents, fixed actions", f"{pz:,.0f} steps/s",
                     f"{pz / raw1:.2f}× raw mj_step"))
    mpe = mpe2_formation(S // 2, R)
    if mpe is not None:
        version, rate = mpe
        rows.append((f"MPE2 simple_formation_{version}, 5 agents (peers extra)", f"{rate:,.0f} steps/s", ""))

    width = max(len(r[0]) for r in rows)
    table = "\n".join(f"| {a} | {b} | {c} |" for a, b, c in rows)
    text = (f"## Throughput\n\nMachine: {cpu_model()}, {os.cpu_count()} cores; Python {platform.python_version()}, "
            f"MuJoCo {mujoco.__version__}, NumPy {np.__version__}. Medians of {R} repeats "
            f"({S} control steps per single run), measured by `python benchmarks/throughput.py`.\n\n"
            f"| what | median | ratio |\n|---|---|---|\n{table}\n")
    for a, b, c in rows:
        print(f"{a:<{width}}  {b:>28}  {c}")
    if not args.no_write:
        print(f"wrote {write_section('Throughput', text)}")


if __name__ == "__main__":
    main()
