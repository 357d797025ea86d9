"""Where the time of one closed-loop control step goes (B = 1 by default).

Run:  python benchmarks/profile_step.py [--scenario paper_case1_2d] [--controller irpd_smc] [--batch 1]

The run (ClosedLoop.run: chunks of steps in one compiled call each): µs per control step of the
whole run, of the compiled calls in it, and of MuJoCo's physics alone (mj_step on the same per-row
MjData, called the same way from compiled code). Then each stage of sim/stages.py, one compiled call
per stage (the stepping API: sense, reference (stages 2-3), command, check, actuate (stages 6-7)),
median µs per call with perf_counter over many steps. Last, each stage timed inside compiled code: a
compiled loop calls one stage N times on row 0 of a loop 500 steps into its run (no dispatch, no Python;
actuate steps the physics each time, record puts the clock back each time), against N whole steps from
there in one call of the driver. A script, not a test.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from nsb_mujoco.core.jit import jit
from nsb_mujoco.scenario import load_scenario
from nsb_mujoco.sim import ClosedLoop, stages
from nsb_mujoco.sim import drive
from nsb_mujoco.sim.plant import Plant, step_physics

STAGES = ("sense", "reference", "command", "check", "actuate")


def profile_stages(scenario: str, controller: str, batch: int, steps: int) -> dict:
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


@jit
def _physics_only(rows, function, steps):
    for b in range(rows.shape[0]):
        for _ in range(steps):
            step_physics(rows[b], function)


def profile_run(scenario: str, controller: str, batch: int, steps: int, repeats: int = 5) -> dict:
    """Median µs per control step (all rows): the run, the compiled calls in it, the physics alone."""
    sc = load_scenario(scenario)
    loop = ClosedLoop(sc, controller, seeds=list(range(batch)), duration=steps * sc.control_dt)
    loop.run()  # compiles (or loads) the driver
    driver, calls = drive.driver, []

    def timed(*args):
        start = time.perf_counter()
        driver(*args)
        calls.append(time.perf_counter() - start)
    totals, compiled = [], []
    drive.driver = timed
    try:
        for _ in range(repeats):
            calls.clear()
            start = time.perf_counter()
            loop.run()
            totals.append(time.perf_counter() - start)
            compiled.append(sum(calls))
    finally:
        drive.driver = driver
    plant = Plant(loop.sm.model, batch)
    plant.reset()
    _physics_only(plant.rows, plant.mj_step, 2)
    physics = []
    for _ in range(repeats):
        start = time.perf_counter()
        _physics_only(plant.rows, plant.mj_step, steps * sc.control_decimation)
        physics.append(time.perf_counter() - start)
    per = 1e6 / steps
    note = "" if loop.nthread <= 1 else f" (summed over {loop.nthread} threads)"
    return {"run": statistics.median(totals) * per, f"compiled calls{note}": statistics.median(compiled) * per,
            "physics alone (1 thread)": statistics.median(physics) * per}


IN_COMPILED = ("sense", "outer_layer", "advance_reference", "command", "check", "actuate", "record")


@jit
def _one_stage(which, count, bundle):
    setup, control, state, window, plant, rec, work, scratch, env = stages.unpack(bundle)
    for _ in range(count):
        if which == 0:
            stages.sense(0, 0, setup, state, window, plant)
        elif which == 1:
            stages.outer_layer(0, 0, setup, state, window, work)
        elif which == 2:
            stages.advance_reference(0, setup, state)
        elif which == 3:
            stages.command(0, 0, control, state, window, scratch)
        elif which == 4:
            stages.check(0, 0, setup, state, window)
        elif which == 5:
            stages.actuate(0, 0, setup, state, window, plant)
        else:
            stages.record(0, 0, setup, state, window, rec, work, env.collide_at)
            state.rows[0].clock -= 1


def profile_in_compiled(scenario: str, controller: str, count: int, repeats: int = 7) -> dict:
    """Median µs per call of each stage inside compiled code (row 0, 500 steps into a run), and of a whole step
    as the driver runs it (``count`` steps in one call from there), interleaved in each repeat so that the
    machine's drift reaches both alike."""
    sc = load_scenario(scenario)

    def fresh():
        loop = ClosedLoop(sc, controller, duration=20.0)
        loop.reset()
        loop.run_stages(stages.SENSE, 500 * stages.STAGES)
        return loop
    times = {name: [] for name in IN_COMPILED + ("the driver, a whole step",)}
    for _ in range(repeats):
        loop = fresh()
        start = time.perf_counter()
        loop.run_stages(stages.SENSE, count * stages.STAGES)
        times["the driver, a whole step"].append((time.perf_counter() - start) / count)
        for which, name in enumerate(IN_COMPILED):
            loop = fresh()
            bundle = loop.step_arguments()[5]  # the driver's: the loop's bundle
            _one_stage(which, 1, bundle)
            start = time.perf_counter()
            _one_stage(which, count, bundle)
            times[name].append((time.perf_counter() - start) / count)
    return {name: statistics.median(v) * 1e6 for name, v in times.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenario", default="paper_case1_2d")
    parser.add_argument("--controller", default="irpd_smc")
    parser.add_argument("--batch", type=int, default=1)
    parser.add_argument("--steps", type=int, default=5000)
    args = parser.parse_args()
    run = profile_run(args.scenario, args.controller, args.batch, max(args.steps, 20000 // args.batch))
    print(f"{args.scenario}, {args.controller}, B = {args.batch}, the run: median µs per control step")
    for label, value in run.items():
        print(f"{label:<40} {value:>10.1f}")
    result = profile_stages(args.scenario, args.controller, args.batch, args.steps)
    print(f"{args.scenario}, {args.controller}, B = {args.batch}, one stage per call: median µs per control step")
    for s in STAGES:
        print(f"{s:<10} {result[s]:>10.1f}")
    print(f"{'total':<10} {sum(result.values()):>10.1f}")
    inside = profile_in_compiled(args.scenario, args.controller, 400)
    driver = inside.pop("the driver, a whole step")
    print(f"{args.scenario}, {args.controller}, row 0, each stage inside compiled code: median µs per call")
    for name, value in inside.items():
        print(f"{name:<26} {value:>8.2f}")
    print(f"{'the stages in all':<26} {sum(inside.values()):>8.2f}")
    print(f"{'the driver, a whole step':<26} {driver:>8.2f}")


if __name__ == "__main__":
    np.seterr(all="ignore")
    main()
