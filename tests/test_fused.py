"""The compiled closed loop (nsb_mujoco.fused) computes what the step-by-step loop computes.

Both read the same random streams in the same order and call the same kernels and the same
MuJoCo step, so every logged array is bit for bit the same; the metrics are summed in another
order (per step in the kernel, per chunk in numpy), so they agree to round-off.
"""

import copy

import numpy as np
import pytest

from nsb_mujoco import fused, kernels
from nsb_mujoco.controllers import make_controller
from nsb_mujoco.scenario import load_scenario, validate
from nsb_mujoco.simulation import PER_RUN_KEYS, ClosedLoop

pytestmark = pytest.mark.skipif(fused.unsupported is None or not kernels.AVAILABLE, reason="numba not installed")

CONTROLLERS = ["irpd_smc", "rpd_smc", "pd_smc", "apd_smc", "asmc"]

# every feature the compiled loop covers: decimation, damping, unequal masses, a moving target, a
# waypoint obstacle and a static one (robot 1 starts inside both safety distances), every kind of
# disturbance piece, noise, the adaptive obstacle gain, the translation feedforward
FEATURES = {
    "name": "features", "dim": 2, "duration": 0.4, "timestep": 0.002, "control_decimation": 2, "seed": 3,
    "robots": {"initial_positions": [[5, 10], [-5, 5], [-5, -5], [5, -10], [5, 0]], "mass": [1, 1, 2, 1, 1],
               "damping": 0.1, "radius": 0.3, "ctrlrange": [-20, 20]},
    "target": {"motion": {"start": [3, 0], "velocity": [0.1, 0], "amplitude": 0.5, "omega": [0.2, 0.1],
                          "phase": 0.3}},
    "obstacles": [{"motion": {"waypoints": [{"t": 0, "pos": [-4.2, 5.5]}, {"t": 20, "pos": [-4, 9]}]}, "radius": 0.4},
                  {"motion": {"start": [-5.5, 4.2]}}],
    "outer": {"R": 5.0, "d": 2.0, "l": "auto", "ring_order": [2, 3, 4, 0, 1], "ring_jacobian": "gradient",
              "gains": {"ring": [2, 2, 2, 2, 2], "radius": 2.0}, "evaluate_on": "reference",
              "target_feedforward": "translation",
              "chi": {"mode": "adaptive", "value": 1.0, "rho": 0.1, "r": 4, "gamma": 4, "min": 1, "max": 50}},
    "disturbance": [{"kind": "sine", "amplitude": [0.5, 0.5], "omega": [0.5, 0.7], "until": 0.2},
                    {"kind": "step", "value": 1, "at": 0.1, "robots": [0, 2]},
                    {"kind": "constant", "value": [0.3, -0.2], "start": 0.05, "robots": [4]},
                    {"kind": "gaussian", "mean": 0, "std": 0.3, "start": 0.1}],
    "noise": {"position_std": 0.01, "velocity_std": 0.02},
}


def features(**changes):
    raw = copy.deepcopy(FEATURES)
    for path, value in changes.items():
        *parents, key = path.split("__")
        node = raw
        for part in parents:
            node = node[part]
        node[key] = value
    return validate(raw, "features.yaml")


def assert_same_runs(sc, controller, seeds, duration=None, **kw):
    loops = [ClosedLoop(sc, controller, seeds=seeds, duration=duration, **kw) for _ in range(2)]
    fast, slow = loops[0].run(compiled=True), loops[1].run(compiled=False)
    assert fast.meta["compiled"] and not slow.meta["compiled"]
    np.testing.assert_array_equal(fast.diverged_step, slow.diverged_step)
    assert fast.diverged_reason == slow.diverged_reason
    assert loops[0].k == loops[1].k and np.array_equal(loops[0].row_k, loops[1].row_k)  # where each stopped
    for b in range(len(seeds)):
        a, c = fast.row(b), slow.row(b)
        for key in PER_RUN_KEYS + ("t", "target", "obstacles"):
            np.testing.assert_array_equal(a[key], c[key], err_msg=f"row {b} {key}")
    for a, c in zip(fast.metrics, slow.metrics):
        assert a.keys() == c.keys()
        for key in a:
            if a[key] is None or isinstance(a[key], bool):
                assert a[key] == c[key], key
            else:
                assert a[key] == pytest.approx(c[key], rel=1e-12, abs=1e-15), key
    return fast, slow


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_the_compiled_loop_runs_every_feature_as_the_step_by_step_loop(controller):
    fast, _ = assert_same_runs(features(), controller, seeds=[0, 1, 2], nthread=2)
    m = fast.metrics[0]
    assert m["safety_violation_time"] > 0  # the obstacle task was active
    assert np.all(fast.disturbance[:, 60:] != 0)  # the gaussian piece acts


@pytest.mark.parametrize("options", [
    {"outer__ring_jacobian": "paper", "outer__target_feedforward": "radial"},
    {"outer__evaluate_on": "measured", "outer__chi": {"mode": "constant", "value": 3.0},
     "outer__target_feedforward": "none"},
    {"robots__initial_positions": [[0, 0], [1, 0], [2, 0], [3, 0], [4, 0]]},  # collinear: singular ring Gram
])
def test_the_compiled_loop_covers_the_outer_layer_options(options):
    assert_same_runs(features(**options), "irpd_smc", seeds=[4])


def test_the_compiled_loop_on_the_paper_case_2():
    assert_same_runs(load_scenario("paper_case2_3d"), "irpd_smc", seeds=[0, 1], duration=0.3)


def test_a_divergence_is_the_same_step_and_reason_in_both_loops():
    sc = features(divergence={"position": 1000, "velocity": 0.5})  # the robots start at rest, then speed up
    fast, _ = assert_same_runs(sc, "pd_smc", seeds=[0, 1])
    assert (fast.diverged_step > 0).all()
    assert fast.diverged_reason[0].startswith("velocity of robot") and "beyond 0.5" in fast.diverged_reason[0]
    assert all(m["diverged"] for m in fast.metrics)


def test_the_compiled_loop_steps_each_row_as_a_run_of_its_own():
    sc = features()
    batch = ClosedLoop(sc, "irpd_smc", seeds=[5, 6, 7], nthread=2).run()
    alone = ClosedLoop(sc, "irpd_smc", seeds=[6]).run()
    for key in PER_RUN_KEYS:
        np.testing.assert_array_equal(batch.arrays[key][1], alone.arrays[key][0], err_msg=key)
    assert batch.metrics[1] == alone.metrics[0]


@pytest.mark.parametrize("controller", ["apd_smc", "irpd_smc"])
def test_the_state_after_a_compiled_run_continues_step_by_step(controller):
    """The compiled loop leaves the batch's state rows, the controller and the reference where the
    step-by-step loop would: stepping on gives the same commands and states."""
    sc = features()
    a, b = (ClosedLoop(sc, controller, seeds=[1, 2], duration=0.2) for _ in range(2))
    a.run(compiled=True)
    b.run(compiled=False)
    np.testing.assert_array_equal(a.batch.state, b.batch.state)
    np.testing.assert_array_equal(a.outer.q_d, b.outer.q_d)
    for _ in range(3):
        taus = []
        for loop in (a, b):
            s = loop.sense()
            tau = loop.check(s, loop.command(s, loop.reference(s)))
            loop.actuate(s, tau)
            taus.append(tau)
        np.testing.assert_array_equal(*taus)
    np.testing.assert_array_equal(a.batch.state, b.batch.state)


def test_every_row_stopping_ends_the_run_where_the_step_by_step_loop_ends_it():
    sc = features(divergence={"position": 1000, "velocity": 0.3}, noise={"position_std": 0.0, "velocity_std": 0.0})
    fast, _ = assert_same_runs(sc, "pd_smc", seeds=[3])
    assert fast.diverged_step[0] > 0 and len(fast.row(0)["t"]) == fast.diverged_step[0] + 1


class Proportional:
    """A controller of one's own: no compiled form."""

    name = "proportional"

    def reset(self, batch, n, p, dt):
        pass

    def __call__(self, x):
        return 5.0 * x.e + 2.0 * x.edot


def test_what_the_compiled_loop_does_not_cover_runs_step_by_step():
    sc = features()
    assert fused.unsupported(ClosedLoop(sc, Proportional())) == "controller 'proportional' has no compiled form"
    assert not ClosedLoop(sc, Proportional()).run().meta["compiled"]
    faulty = load_scenario("paper_case1_2d", ["faults=[{kind: actuator_failure, robots: [0], start: 0.01}]"])
    loop = ClosedLoop(faulty, "irpd_smc", duration=0.02)
    assert fused.unsupported(loop) == "the scenario has faults" and not loop.run().meta["compiled"]
    with pytest.raises(ValueError, match="the compiled loop cannot run this: the scenario has faults"):
        loop.run(compiled=True)
    assert make_controller("irpd_smc").kernel_spec  # the built-in ones have one


def test_rows_on_their_own_plants_and_starts_are_the_separate_runs():
    """plants (masses, damping) and initial_positions per row: each row is the separate run of its plant
    and start, on both paths."""
    base = features()
    plants = [features(robots__mass=[1, 1, 2, 1, 1]), features(robots__mass=3.0, robots__damping=0.5)]
    q0 = np.asarray(FEATURES["robots"]["initial_positions"], dtype=float)
    starts = np.stack([q0, q0 + 0.25])
    for compiled in (True, False):
        batch = ClosedLoop(base, "irpd_smc", seeds=[1, 2], plants=plants, initial_positions=starts).run(compiled=compiled)
        np.testing.assert_array_equal(batch.q[:, 0], starts)
        for b, plant in enumerate(plants):
            alone = ClosedLoop(plant, "irpd_smc", seeds=[b + 1], initial_positions=starts[b:b + 1]).run(compiled=compiled)
            for key in PER_RUN_KEYS:
                np.testing.assert_array_equal(batch.arrays[key][b], alone.arrays[key][0], err_msg=key)
    with pytest.raises(ValueError, match=r"plants\[0\] \(features.yaml\): differs from features.yaml in more than"):
        ClosedLoop(base, "irpd_smc", seeds=[0], plants=[features(outer__R=6.0)])
    with pytest.raises(ValueError, match="initial_positions: expected 2 × 5 × 2 finite numbers"):
        ClosedLoop(base, "irpd_smc", seeds=[0, 1], initial_positions=q0)
