"""Per-env reset: one batch row restarts while the others go on, each as if it ran alone."""

import numpy as np
import pytest

from nsb_mujoco.scenario import load_scenario
from nsb_mujoco.sim import ClosedLoop


def roll(loop, steps, log):
    for _ in range(steps):
        s = loop.sense()
        ref = loop.reference(s)
        tau = loop.check(s, loop.command(s, ref))
        loop.actuate(s, tau)
        log.append((s.q.copy(), tau.copy()))


@pytest.mark.parametrize("name", ["paper_case2_3d", "obstacle_path_2d"])
@pytest.mark.parametrize("controller", ["irpd_smc", "apd_smc"])
def test_a_restarted_row_runs_as_if_alone(name, controller):
    sc = load_scenario(name)
    both = ClosedLoop(sc, controller, seeds=[3, 4])
    both.reset()
    log = []
    roll(both, 40, log)
    both.reset([1], seeds=[7])
    roll(both, 60, log)
    t = both.sense().t
    assert t.shape == (2,) and t[0] != t[1]  # the rows' clocks differ now

    alone0 = ClosedLoop(sc, controller, seeds=[3])
    alone0.reset()
    log0 = []
    roll(alone0, 100, log0)
    fresh = ClosedLoop(sc, controller, seeds=[7])
    fresh.reset()
    log1 = []
    roll(fresh, 60, log1)
    for k in range(100):  # row 0 never noticed
        np.testing.assert_allclose(log[k][0][0], log0[k][0][0], rtol=0, atol=1e-12)
    for k in range(60):  # row 1 is a fresh run with seed 7
        np.testing.assert_allclose(log[40 + k][0][1], log1[k][0][0], rtol=0, atol=1e-12)
        np.testing.assert_allclose(log[40 + k][1][1], log1[k][1][0], rtol=1e-12, atol=1e-9)


def test_rows_back_in_step_share_one_clock_again():
    sc = load_scenario("paper_case1_2d")
    loop = ClosedLoop(sc, "pd_smc", seeds=[0, 1])
    loop.reset()
    roll(loop, 5, [])
    loop.reset([0, 1], seeds=[5, 6])  # every row restarts: one clock again, at t = 0
    s = loop.sense()
    assert s.t.tolist() == [0.0, 0.0]  # the time is always one per row (B,)
    loop.actuate(s, loop.check(s, loop.command(s, loop.reference(s))))
    assert loop.sense().t.tolist() == [sc.control_dt] * 2
