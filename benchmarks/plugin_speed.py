"""How much slower a controller of your own runs than a built-in one (docs/developing.md, "Adding a controller").

Run:  python benchmarks/plugin_speed.py [--duration 10] [--seeds 1 8] [--repeats 3]

Case 1 (paper_case1_2d), control steps per second of one batch of B seeds (one run per B, after a warm-up run
that compiles or loads what it uses), for: the built-in ``pd_smc`` (a law of about the same cost, run inside the
one compiled driver, whole chunks of steps per call), the example plug-in ``SaturatedPD``
(docs/examples/saturated_pd.py: its compiled law, called from Python once per control step for the whole
batch) and ``SaturatedPDPython`` (the same law in numpy, called the same way). The best of --repeats runs each.
A script, not a test.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "docs" / "examples"))  # saturated_pd

CONTROLLERS = ("pd_smc", "saturated_pd:SaturatedPD", "saturated_pd:SaturatedPDPython")


def steps_per_second(controller: str, seeds: int, duration: float, repeats: int) -> float:
    from nsb_mujoco.scenario import load_scenario
    from nsb_mujoco.sim import simulate

    sc = load_scenario("paper_case1_2d", [f"duration={duration}"])
    simulate(load_scenario("paper_case1_2d", ["duration=0.05"]), controller, seeds=list(range(seeds)))  # warm-up
    best = 0.0
    for _ in range(repeats):
        start = time.perf_counter()
        traj = simulate(sc, controller, seeds=list(range(seeds)))
        wall = time.perf_counter() - start
        assert (traj.diverged_step < 0).all(), traj.diverged_reason
        best = max(best, sc.control_steps / wall)
    return best


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=10.0, help="simulated seconds per run (default 10)")
    parser.add_argument("--seeds", type=int, nargs="+", default=[1, 8], help="batch sizes B (default 1 8)")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)
    warnings.filterwarnings("ignore")
    print(f"paper_case1_2d, {args.duration:g} s ({args.duration / 0.001:,.0f} control steps), best of {args.repeats}")
    print(f"  {'controller':<32} {'B':>3} {'steps/s':>10} {'run-steps/s':>12} {'built-in / this':>16}")
    for seeds in args.seeds:
        rates = {c: steps_per_second(c, seeds, args.duration, args.repeats) for c in CONTROLLERS}
        for c, rate in rates.items():
            print(f"  {c:<32} {seeds:>3} {rate:>10,.0f} {rate * seeds:>12,.0f} {rates['pd_smc'] / rate:>15.1f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
