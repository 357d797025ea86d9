"""Where the time of one closed-loop control step goes (B = 1 by default).

Run:  python benchmarks/profile_step.py [--scenario paper_case1_2d] [--controller irpd_smc] [--batch 1]

The compiled loop (ClosedLoop.run, nsb_mujoco.fused): µs per control step of the whole run,
of the compiled calls in it, and of MuJoCo's physics alone (mj_step on the same per-row MjData,
called the same way from a compiled loop). The step-by-step path (the stepping API the env and
your own controllers use): each stage (sense, reference, command, check, actuate) timed with
perf_counter over many steps, median per stage, with the kernels and with the numpy reference
(NSB_MUJOCO_KERNELS=0 in a subprocess). A script, not a test.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time

import numpy as np

from nsb_mujoco import fused, kernels
from nsb_mujoco.scenario import load_scenario
from nsb_mujoco.simulation import ClosedLoop

STAGES = ("sense", "reference", "command", "check", "actuate")


def profile(scenario: str, controller: str, batch: int, steps: int) -> dict:
    sc = load_scenario(scenario)
    loop = ClosedLoop(sc, controller, seeds=list(range(batch)), duration=(steps + 10) * sc.control_dt)
    loop.reset()
    times = {s: [] for s in STAGES}
    clock = time.perf_counter
    for _ in range(steps):
        t0 = clock()
        s = loop.sense()
        t1 = clock()
        ref = loop.reference(s)
        t2 = clock()
        tau = loop.command(s, ref)
        t3 = clock()
        tau = loop.check(s, tau)
        t4 = clock()
        loop.actuate(s, tau)
        t5 = clock()
        for name, a, b in zip(STAGES, (t0, t1, t2, t3, t4), (t1, t2, t3, t4, t5)):
            times[name].append(b - a)
    return {name: statistics.median(v[steps // 10:]) * 1e6 for name, v in times.items()}


if kernels.AVAILABLE:
    from numba import njit

    @njit(cache=True, nogil=True)
    def _physics_only(fn, model, data_addr, steps):
        for b in range(data_addr.shape[0]):
            for _ in range(steps):
                fused._call_step(fn, model, data_addr[b])


def profile_compiled(scenario: str, controller: str, batch: int, steps: int, repeats: int = 5) -> dict:
    """Median µs per control step (all rows): the run, the compiled calls in it, the physics alone."""
    sc = load_scenario(scenario)
    loop = ClosedLoop(sc, controller, seeds=list(range(batch)), duration=steps * sc.control_dt)
    loop.run()  # compiles (or loads) the kernel, makes the per-row MjData
    inner, kernel_time = fused._chunk, []

    def timed(*args):
        start = time.perf_counter()
        inner(*args)
        kernel_time.append(time.perf_counter() - start)
    totals, kernels_ = [], []
    fused._chunk = timed
    try:
        for _ in range(repeats):
            kernel_time.clear()
            start = time.perf_counter()
            loop.run()
            totals.append(time.perf_counter() - start)
            kernels_.append(sum(kernel_time))
    finally:
        fused._chunk = inner
    rows = fused.RowData(loop.sm.model, batch)
    decimation = sc.control_decimation
    _physics_only(fused.FUNCTIONS[0], loop.sm.model._address, rows.data_addr, 2)
    physics = []
    for _ in range(repeats):
        start = time.perf_counter()
        _physics_only(fused.FUNCTIONS[0], loop.sm.model._address, rows.data_addr, steps * decimation)
        physics.append(time.perf_counter() - start)
    per = 1e6 / steps
    note = "" if loop.nthread <= 1 else f" (summed over {loop.nthread} threads)"
    return {"run": statistics.median(totals) * per, f"compiled calls{note}": statistics.median(kernels_) * per,
            "physics alone (1 thread)": statistics.median(physics) * per}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenario", default="paper_case1_2d")
    parser.add_argument("--controller", default="irpd_smc")
    parser.add_argument("--batch", type=int, default=1)
    parser.add_argument("--steps", type=int, default=5000)
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if not args.child and kernels.AVAILABLE:
        compiled = profile_compiled(args.scenario, args.controller, args.batch, max(args.steps, 20000 // args.batch))
        print(f"{args.scenario}, {args.controller}, B = {args.batch}, compiled loop: median µs per control step")
        for label, value in compiled.items():
            print(f"{label:<40} {value:>10.1f}")
    result = profile(args.scenario, args.controller, args.batch, args.steps)
    if args.child:
        print(" ".join(f"{result[s]:.2f}" for s in STAGES))
        return
    env = dict(os.environ, NSB_MUJOCO_KERNELS="0")
    out = subprocess.run([sys.executable, __file__, "--scenario", args.scenario, "--controller", args.controller,
                          "--batch", str(args.batch), "--steps", str(args.steps), "--child"],
                         capture_output=True, text=True, env=env, check=True).stdout.split()
    reference = dict(zip(STAGES, map(float, out)))
    print(f"{args.scenario}, {args.controller}, B = {args.batch}, step by step: median µs per control step")
    print(f"{'stage':<10} {'kernels' if kernels.AVAILABLE else 'numpy':>10} {'numpy':>10}")
    for s in STAGES:
        print(f"{s:<10} {result[s]:>10.1f} {reference[s]:>10.1f}")
    print(f"{'total':<10} {sum(result.values()):>10.1f} {sum(reference.values()):>10.1f}")


if __name__ == "__main__":
    main()
