"""``ring_order: auto`` per batch row: each row's ring is sorted from its own starts (after ``randomize:`` drew
them), at every reset and per-row reset, and for ``reset(initial_positions=...)``; the rings after a robot is
lost keep that row's order; an explicit order stays as given. A drawn start on the other side of a neighbour
left a robot 1.4 m off the circle with the nominal order (Escort2D-v1 seeds 1006 and 1007)."""

import json

import numpy as np
import pytest

from nsb_mujoco import cli
from nsb_mujoco.scenario import auto_ring_order, load_scenario
from nsb_mujoco.sim.loop import ClosedLoop


def angular_order(starts, target0):
    """The oracle: robots by their angle around the target, counter-clockwise from −π."""
    rel = np.asarray(starts) - target0
    return sorted(range(len(rel)), key=lambda i: np.arctan2(rel[i, 1], rel[i, 0]))


def test_each_row_takes_its_ring_from_its_own_drawn_starts():
    sc = load_scenario("escort_2d_v1")
    seeds = [1005, 1006, 1007]
    loop = ClosedLoop(sc, "irpd_smc", seeds=seeds, record=False)
    starts = loop.starts(seeds)
    target0 = sc.target.position(0.0)
    orders = [loop.ring_order(b).tolist() for b in range(3)]
    assert orders == [angular_order(starts[b], target0) for b in range(3)]
    assert orders[1] != sc.outer.ring_order.tolist()  # seed 1006's drawn starts change the ring's order
    # a per-row reset to other seeds takes those rows' new starts; the others keep theirs
    loop.reset([1], seeds=[1000])
    assert loop.ring_order(1).tolist() == angular_order(loop.starts([1000])[0], target0)
    assert loop.ring_order(2).tolist() == orders[2]
    # explicit starts
    mirrored = starts.copy()
    mirrored[..., 1] *= -1.0
    loop.reset(initial_positions=mirrored)
    assert [loop.ring_order(b).tolist() for b in range(3)] == [angular_order(mirrored[b], target0) for b in range(3)]


def test_an_explicit_ring_order_stays_as_given_whatever_the_starts():
    sc = load_scenario("escort_2d_v1", ["outer.ring_order=[0, 1, 2, 3, 4]"])
    loop = ClosedLoop(sc, "irpd_smc", seeds=[1006, 1007], record=False)
    assert [loop.ring_order(b).tolist() for b in range(2)] == [[0, 1, 2, 3, 4]] * 2


def test_a_lost_robots_ring_keeps_the_rows_order_without_it():
    sc = load_scenario("escort_2d_v1", ["faults=[{kind: robot_lost, robots: [2], start: 5}]"])
    loop = ClosedLoop(sc, "irpd_smc", seeds=[1006, 1007], record=False)
    for b in range(2):
        order = loop.ring_order(b).tolist()
        (_, first, _), (_, after, _) = loop.ring_changes(b)
        assert first == order and after == [r for r in order if r != 2]


def test_auto_ring_order_in_3d_is_index_order_and_batches():
    q0 = np.random.default_rng(0).normal(size=(4, 6, 3))
    assert auto_ring_order(q0, np.zeros(3)).tolist() == [list(range(6))] * 4


@pytest.mark.parametrize("seed", [1006, 1007])
def test_escort2d_v1_seeds_whose_starts_cross_a_neighbour_succeed(seed):
    from nsb_mujoco.envs.evaluate import evaluate

    (episode,) = evaluate("nsb_mujoco/Escort2D-v1", "irpd_smc", seeds=(seed,))
    sc = load_scenario("escort_2d_v1")
    assert episode["success"] is True, episode["failure"]
    assert episode["radius_error_final"] <= sc.success.radius  # robot 4 too: on the circle


def test_run_saves_the_rows_ring_order_in_trajectory_npz(tmp_path):
    out = tmp_path / "r"
    assert cli.main(["run", "escort_2d_v1", "--seed", "1006", "--duration", "0.2", "--quiet", "--out", str(out)]) == 0
    sc = load_scenario("escort_2d_v1")
    starts = ClosedLoop(sc, "irpd_smc", seeds=[1006], record=False).starts([1006])[0]
    with np.load(out / "trajectory.npz") as z:
        assert z["ring_order"].tolist() == angular_order(starts, sc.target.position(0.0))
    assert json.loads((out / "metrics.json").read_text())["seed"] == 1006


def test_a_pettingzoo_agent_sees_the_ring_edge_ending_at_it_in_each_episodes_ring():
    pytest.importorskip("pettingzoo")
    from nsb_mujoco.envs.pettingzoo import EscortParallelEnv

    env = EscortParallelEnv(scenario="escort_2d_v1", overrides=["duration=0.1"])
    seen = set()
    for seed in (1005, 1006):
        obs, _ = env.reset(seed=seed)
        order = env.core.loop.ring_order(0).tolist()
        seen.add(tuple(order))
        ring_error = env.env.split_observation(env.state())["ring_error"]  # by ring position
        at = env.observation_structure["ring_error"]
        for position, robot in enumerate(order):
            assert obs[f"robot_{robot}"][at][0] == ring_error[position]
    assert len(seen) == 2  # the two seeds' starts give two rings


def test_an_envs_frames_draw_the_episodes_ring():
    import gymnasium as gym

    env = gym.make("nsb_mujoco/Escort2D-v1", render_mode="rgb_array")
    env.reset(seed=1006)
    drawn = []

    class Renderer:  # stands in for render.Renderer (no OpenGL needed): what the env hands it
        def set_ring_order(self, order):
            drawn.append(np.asarray(order).tolist())

        def frame(self, q, target, obstacles, t, caption="", trail=None):
            return np.zeros((2, 2, 3), dtype=np.uint8)

    env.unwrapped.frames.renderer = lambda: Renderer()
    env.render()
    order = env.unwrapped.core.loop.ring_order(0).tolist()
    assert drawn == [order] and order != load_scenario("escort_2d_v1").outer.ring_order.tolist()
    env.close()


def test_the_streamed_metrics_of_a_row_use_its_own_ring():
    """A seed whose drawn starts reorder the ring: the metrics summed while it ran equal log_metrics over its log
    with the row's ring, and the nominal ring would read other spacing errors; robot 4 ends on the circle."""
    from nsb_mujoco.core.metrics import log_metrics
    from nsb_mujoco.sim import simulate

    sc = load_scenario("escort_2d_v1")
    traj = simulate(sc, "irpd_smc", seeds=[1006], log_every=1)
    row, order = traj.row(0), traj.ring_arrays(0)["ring_order"]
    assert order.tolist() != sc.outer.ring_order.tolist()
    kw = dict(R=sc.outer.R, d=sc.outer.d, l=sc.outer.l, ctrlrange=sc.ctrlrange, dt=traj.meta["dt"],
              duration=sc.duration, diverged=False, tolerances=sc.success, robot_radius=sc.robot_radius,
              t_end=(traj.steps - 1) * traj.meta["dt"])
    streamed, logged = traj.metrics[0], log_metrics(row, order=order, **kw)
    for key in ("tracking_final", "radius_error_final", "spacing_error_final", "settling_time", "success"):
        assert streamed[key] == pytest.approx(logged[key], rel=1e-9), key
    nominal = log_metrics(row, order=sc.outer.ring_order, **kw)
    assert nominal["spacing_error_final"] > 10 * streamed["spacing_error_final"]
    window = row["t"] >= row["t"][-1] - 0.2 * sc.duration + 0.5 * traj.meta["dt"]
    robot_4 = np.abs(np.linalg.norm(row["q"][window, 4] - row["target"][window], axis=-1) - sc.outer.R).mean()
    assert robot_4 <= sc.success.radius  # the robot the nominal ring left 1.4 m off the circle
