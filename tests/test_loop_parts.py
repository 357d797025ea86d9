"""ClosedLoop's parts (sim.setup, sim.batch, sim.drive): the one reset puts back every row (rows=None) or exactly
the rows asked for, bit for bit, randomized draws, masses and random streams included; the façade keeps saying
a deprecated controller's warning at its caller's line."""

import warnings

import numpy as np
import pytest

from nsb_mujoco.scenario import load_scenario
from nsb_mujoco.sim import ClosedLoop, stages

# measurement noise (random streams), drawn starts and masses (a row's own model), an adaptive law (memory)
OVERRIDES = ["duration=0.05", "randomize.jitter=0.5", "randomize.mass=[0.5, 1.5]"]


def loop_of(seeds):
    return ClosedLoop(load_scenario("paper_case2_3d", OVERRIDES), "apd_smc", seeds=seeds)


def step(loop, steps):
    loop.run_stages(stages.SENSE, steps * stages.STAGES)


def row(loop, b) -> dict:
    """Everything of batch row b that a run changes and a reset puts back, as bytes."""
    state, record, data = loop.state, loop.record, loop.plant.datas[b]
    model = loop.plant.models[b]  # the one its physics steps on (each row its own with a drawn mass)
    parts = {f"state.{name}": part[b] for name, part in zip(state._fields, state)}
    parts.update({"sums": record.sums[b], "robot_sums": record.robot_sums[b], "recent": record.recent[b],
                  "memory": loop.controller.state["memory"][b], "qpos": data.qpos, "qvel": data.qvel,
                  "time": np.array(data.time), "ring_order": loop.setup.ring_order[b],
                  "ring_gain": loop.setup.ring_gain[b], "seed": np.array(loop.seeds[b]),
                  "masses": np.array([model.body(f"robot{i}_body").mass[0] for i in range(loop.n)])})
    parts.update({f"draws.{name}": np.asarray(value[b]) for name, value in loop.draws._asdict().items()})
    return {name: np.ascontiguousarray(value).tobytes() for name, value in parts.items()}


def test_reset_of_some_rows_leaves_the_others_bit_for_bit_and_gives_the_rows_a_fresh_start():
    loop, twin = loop_of([3, 4]), loop_of([3, 4])
    step(loop, 20)
    step(twin, 20)
    before = row(loop, 0)
    loop.reset(rows=[1], seeds=[9])
    assert row(loop, 0) == before  # untouched
    assert row(loop, 1) == row(loop_of([3, 9]), 1)  # as a loop made with that seed: redrawn start and mass
    assert row(loop, 1) != row(twin, 1)
    step(loop, 10)
    step(twin, 10)
    assert row(loop, 0) == row(twin, 0)  # row 0 went on as if nothing happened: its random streams too
    assert loop.row_k.tolist() == [30, 10]


def test_reset_of_every_row_is_a_fresh_loop_and_new_seeds_draw_again():
    loop = loop_of([3, 4])
    fresh = [row(loop, b) for b in range(2)]
    step(loop, 20)
    assert row(loop, 0) != fresh[0]
    loop.reset()
    assert [row(loop, b) for b in range(2)] == fresh
    loop.reset(seeds=[5, 6])
    other = loop_of([5, 6])
    assert [row(loop, b) for b in range(2)] == [row(other, b) for b in range(2)]
    assert loop.k == 0 and loop.cursor == 0
    step(loop, 10)
    step(other, 10)
    assert [row(loop, b) for b in range(2)] == [row(other, b) for b in range(2)]


def test_a_reset_asked_wrongly_changes_nothing():
    loop = loop_of([3, 4])
    step(loop, 5)
    before = [row(loop, b) for b in range(2)]
    with pytest.raises(ValueError, match=r"reset: expected 1 seeds \(one per row reset\), got 2"):
        loop.reset(rows=[1], seeds=[7, 8])
    with pytest.raises(ValueError, match="reset: expected 2 seeds, got 1"):
        loop.reset(seeds=[7])
    assert [row(loop, b) for b in range(2)] == before


class Old:
    """A controller of the protocol of earlier releases."""

    def reset(self, batch, n, p, dt):
        self.shape = (batch, n, p)

    def __call__(self, x):
        return np.zeros(self.shape)


def test_a_deprecated_controller_is_said_at_the_line_that_made_the_loop():
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        ClosedLoop(load_scenario("paper_case1_2d", ["duration=0.01"]), Old())
    deprecations = [w for w in caught if issubclass(w.category, DeprecationWarning)]
    assert len(deprecations) == 1 and deprecations[0].filename == __file__


def test_the_trajectory_of_a_loop_stepped_by_hand_is_the_one_run_gives():
    """trajectory() (what an env's loop, stepped by its policy, returns: envs.learned) is run()'s: the same log,
    metrics and meta, under the name given."""
    sc = load_scenario("paper_case2_3d", ["duration=0.03"])
    ran = ClosedLoop(sc, "apd_smc", seeds=[1, 2]).run()
    loop = ClosedLoop(sc, "apd_smc", seeds=[1, 2])
    step(loop, loop.steps)
    traj = loop.trajectory(0.5, controller="policy:mine")
    assert traj.meta["controller"] == "policy:mine" and traj.wall_time_s == 0.5 and not traj.meta["compiled"]
    assert {k: v for k, v in traj.meta.items() if k not in ("controller", "compiled")} == {
        k: v for k, v in ran.meta.items() if k not in ("controller", "compiled")}
    assert traj.metrics == ran.metrics and traj.arrays.keys() == ran.arrays.keys()
    for key, value in ran.arrays.items():
        np.testing.assert_array_equal(traj.arrays[key], value, err_msg=key)


def test_a_loop_that_keeps_no_log_says_so_when_asked_for_a_run():
    loop = ClosedLoop(load_scenario("paper_case1_2d", ["duration=0.01"]), "pd_smc", record=False)
    with pytest.raises(ValueError, match=r"^run\(\): this loop keeps no log and no metric sums \(made with "
                                         r"record=False\); step it with run_stages or the stepping API$"):
        loop.run()
    with pytest.raises(ValueError, match=r"^trajectory\(\): this loop keeps no log"):
        loop.trajectory(0.0)
