"""Where the time of one closed-loop control step goes, stage by stage (B = 1 by default).

Run:  python benchmarks/profile_step.py [--scenario paper_case1_2d] [--controller irpd_smc] [--batch 1]

Times each stage of ClosedLoop's step (sense, reference, command, check, actuate) with
perf_counter over many steps and prints the median per stage, plus the same for the
numpy reference path (NSB_MUJOCO_KERNELS=0 in a subprocess). A script, not a test.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time

from nsb_mujoco import kernels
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenario", default="paper_case1_2d")
    parser.add_argument("--controller", default="irpd_smc")
    parser.add_argument("--batch", type=int, default=1)
    parser.add_argument("--steps", type=int, default=5000)
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    result = profile(args.scenario, args.controller, args.batch, args.steps)
    if args.child:
        print(" ".join(f"{result[s]:.2f}" for s in STAGES))
        return
    env = dict(os.environ, NSB_MUJOCO_KERNELS="0")
    out = subprocess.run([sys.executable, __file__, "--scenario", args.scenario, "--controller", args.controller,
                          "--batch", str(args.batch), "--steps", str(args.steps), "--child"],
                         capture_output=True, text=True, env=env, check=True).stdout.split()
    reference = dict(zip(STAGES, map(float, out)))
    print(f"{args.scenario}, {args.controller}, B = {args.batch}: median µs per control step")
    print(f"{'stage':<10} {'kernels' if kernels.AVAILABLE else 'numpy':>10} {'numpy':>10}")
    for s in STAGES:
        print(f"{s:<10} {result[s]:>10.1f} {reference[s]:>10.1f}")
    print(f"{'total':<10} {sum(result.values()):>10.1f} {sum(reference.values()):>10.1f}")


if __name__ == "__main__":
    main()
