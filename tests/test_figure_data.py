"""What the bench keeps for its figures: min/max envelopes that lose no spike, small files, the full log
only on request."""

import numpy as np
import pytest

from nsb_mujoco.bench import plan, run_bench
from nsb_mujoco.bench.figure_data import COLUMNS, VIDEO_SAMPLES, envelope, figure_data
from nsb_mujoco.scenario import load_scenario
from nsb_mujoco.sim import simulate


def test_an_envelope_keeps_every_spike_and_the_order_of_min_and_max():
    t = np.arange(100_000) * 1e-3
    y = np.stack([np.sin(t), np.zeros_like(t)], axis=1)
    y[54_321, 0] = 7.0  # one sample
    y[70_000, 1], y[70_001, 1] = -3.0, 2.0  # down, then up, inside one column
    y[10_000:20_000, 1] = np.nan
    te, ye = envelope(t, y)
    assert len(te) <= 2 * COLUMNS and ye.shape == (len(te), 2)
    assert np.nanmax(ye[:, 0]) == 7.0 and np.nanmin(ye[:, 0]) == pytest.approx(-1.0, abs=1e-5)
    at = int(np.flatnonzero(ye[:, 1] == -3.0)[0])
    assert ye[at + 1, 1] == 2.0 and at % 2 == 0  # min first, in the same column, as they occurred
    gap = (te > 10.2) & (te < 19.8)
    assert np.all(np.isnan(ye[gap, 1]))  # a column of NaN stays NaN
    assert np.all(np.diff(te) >= 0) and te[0] == 0 and te[-1] == t[-1]
    short_t, short_y = envelope(t[:2 * COLUMNS], y[:2 * COLUMNS])
    assert np.array_equal(short_t, t[:2 * COLUMNS])
    assert np.array_equal(short_y, y[:2 * COLUMNS])


def test_figure_data_of_a_whole_case_1_run_is_small_and_exact_where_it_counts():
    sc = load_scenario("paper_case1_2d")
    traj = simulate(sc, "irpd_smc")
    data = figure_data(traj, sc)
    assert sum(np.asarray(v).nbytes for v in data.values()) < 2 * 2 ** 20  # the default bench's 10 runs < 20 MB
    assert len(data["t"]) <= VIDEO_SAMPLES and data["q"].shape == (len(data["t"]), 5, 2)
    tau = traj.tau_cmd[0]
    assert np.nanmax(np.abs(data["env_tau"])) == np.abs(tau).max() == data["torque_peak"]
    head = data["head_t"]
    assert head[0] == 0 and head[-1] <= 3.0 + 1e-9
    assert np.nanmax(data["env_worst_tracking"]) == pytest.approx(np.linalg.norm(traj.q_d[0] - traj.q[0],
                                                                                  axis=-1).max())


def test_the_full_log_is_kept_only_with_save_trajectories(tmp_path):
    units = plan(["paper_case1_2d"], "pd_smc", seeds=1, duration=5.0)
    run_bench(units, tmp_path / "small", figures=False, video=False, save_trajectories=True)
    with np.load(tmp_path / "small" / "trajectories" / f"{units[0].slug}.npz") as z:
        assert z["tau_cmd"].shape == (5000, 5, 2) and z["q"].shape == (5000, 5, 2)
    run_bench(units, tmp_path / "default", figures=True)
    with np.load(tmp_path / "default" / "trajectories" / f"{units[0].slug}.npz") as z:
        assert "tau_cmd" not in z.files and len(z["t"]) <= VIDEO_SAMPLES


def test_the_trajectory_figure_marks_where_two_robots_collide(tmp_path, monkeypatch):
    """Case 2 as printed: robots 1 and 5 overlap from t ≈ 65.5 s; the figure data keep where, and the trajectory
    panel marks both robots there (a red x, labelled with the pair and the time). A run without one has none."""
    from nsb_mujoco.bench import figures

    drawn = []
    monkeypatch.setattr(figures, "_save", lambda fig, path: drawn.append(fig) or path)
    sc = load_scenario("paper_case2_3d", ["duration=70"])
    traj = simulate(sc, "irpd_smc", log_every=10)
    data = figure_data(traj, sc)
    assert data["collision_pair"].tolist() == [1, 5] and data["collision_t"] == traj.metrics[0]["collision_time"]
    k = int(np.argmin(np.abs(traj.row(0)["t"] - data["collision_t"])))
    np.testing.assert_allclose(data["collision_q"], traj.row(0)["q"][k, [1, 5]])
    figures.run_figure(data, sc.name, "irpd_smc", tmp_path / "f.png")
    trajectories = drawn[0].axes[0]
    (marker,) = [line for line in trajectories.get_lines() if line.get_label().startswith("robots 1 and 5 collide")]
    assert marker.get_marker() == "x" and marker.get_label() == f"robots 1 and 5 collide, t = {data['collision_t']:.1f} s"
    assert any(text.get_text() == marker.get_label() for text in trajectories.get_legend().get_texts())
    case1 = load_scenario("paper_case1_2d", ["duration=5"])
    calm = figure_data(simulate(case1, "irpd_smc"), case1)
    assert "collision_q" not in calm
    figures.run_figure(calm, case1.name, "irpd_smc", tmp_path / "g.png")
    assert not [line for line in drawn[1].axes[0].get_lines() if "collide" in line.get_label()]
