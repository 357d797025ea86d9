"""Soak: 10^5 control steps with measurement noise and switching disturbances (gaussian and step
pieces in alternating windows). Memory stays flat (resident size and the number of live Python
objects in the second half against the first), and no MuJoCo warning was ignored (the counters
stay zero)."""

import gc

import numpy as np

from nsb_mujoco.scenario import load_scenario
from nsb_mujoco.sim import ClosedLoop

STEPS = 100_000
SWITCHING = ("disturbance=["
             "{kind: gaussian, std: 0.5, until: 25}, {kind: step, value: [1, -1], at: 10, until: 25},"
             "{kind: gaussian, mean: 0.2, std: 1.0, start: 25, until: 50}, {kind: sine, amplitude: 0.5, omega: 2, "
             "start: 50, until: 75}, {kind: step, value: [-2, 0.5], at: 60, robots: [0]},"
             "{kind: gaussian, std: 0.3, start: 75}]")


def _rss_bytes() -> int:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * 4096


def test_a_long_noisy_run_keeps_memory_flat_and_warnings_zero():
    sc = load_scenario("paper_case1_2d", [
        "robots.initial_positions=[[6, 2], [-2, 4], [0, -5]]", "duration=100", SWITCHING,
        "noise.position_std=0.02", "noise.velocity_std=0.05",
        "faults=[{kind: sensor_dropout, robots: [1], start: 30, until: 30.5}]"])
    loop = ClosedLoop(sc, "irpd_smc", seeds=[7])
    assert loop.steps == STEPS
    samples = {}

    def progress(done, total):  # a sample at the first report past each of these steps
        for at in (1001, 25001, 50001, 75001, 99001):
            if done >= at and at not in samples:
                gc.collect()
                samples[at] = (_rss_bytes(), len(gc.get_objects()))

    traj = loop.run(progress)
    assert traj.diverged_step.tolist() == [-1], traj.diverged_reason
    assert not loop.mujoco_warnings().any()  # MuJoCo never warned (a warning would have stopped the run)
    m = traj.metrics[0]
    assert m["tracking_final"] < 0.1 and m["radius_error_final"] < 0.5  # it still tracks, under noise
    assert np.isfinite(traj.q).all() and len(traj.t) == STEPS
    rss = {k: v[0] for k, v in samples.items()}
    objects = {k: v[1] for k, v in samples.items()}
    # the log is allocated up front; after that the second half may not grow more than a few MB
    # (a leak of 100 bytes a step would be 5 MB over the half) nor keep Python objects
    assert rss[99001] - rss[50001] < 4 * 2 ** 20, rss
    assert rss[99001] - rss[50001] <= max(rss[50001] - rss[1001], 0) + 2 ** 20, rss
    assert objects[99001] - objects[50001] < 500, objects
