"""A run's chunks on several threads: the rows are shared among them in parts, each part run by the first thread
free with whichever per-thread scratch set is free, and every row gives the numbers of its run alone."""

import numpy as np

from nsb_mujoco.scenario import load_scenario
from nsb_mujoco.sim import ClosedLoop, drive


def test_rows_shared_among_threads_in_parts_run_as_alone(monkeypatch):
    sc = load_scenario("paper_case2_3d")  # measurement noise: every seed's run differs
    seeds = [3, 1, 4, 1, 5, 9, 2, 6, 5]
    loop = ClosedLoop(sc, "irpd_smc", seeds=seeds, duration=0.06, nthread=2)
    loop.drive.window_steps = 16  # 60 steps: four chunks
    calls = []
    driver = drive.driver

    def counted(*a):
        calls.append(a[0].tolist())  # the rows of the call
        driver(*a)
    monkeypatch.setattr(drive, "driver", counted)
    traj = loop.run()
    parts = 2 * drive.PARTS_PER_THREAD
    assert len(calls) == 4 * parts  # each chunk in more parts than threads
    assert all(sorted(sum(calls[c * parts:(c + 1) * parts], [])) == list(range(9)) for c in range(4))
    for b in (0, 4, 8):
        alone = ClosedLoop(sc, "irpd_smc", seeds=[seeds[b]], duration=0.06, nthread=1).run()
        for key in ("q", "qdot", "tau_cmd", "tau_applied", "q_meas"):
            np.testing.assert_array_equal(traj.arrays[key][b], alone.arrays[key][0], err_msg=key)
        assert traj.metrics[b] == alone.metrics[0]
