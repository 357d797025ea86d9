"""Target/obstacle motion, the disturbance schedule and seeded noise."""

import numpy as np
import pytest

from nsb_mujoco.schedules.disturbance import Disturbance, DisturbancePiece, GaussianStream, MeasurementNoise
from nsb_mujoco.schedules.motion import Motion
from nsb_mujoco.scenario import load_scenario
from nsb_mujoco.sim import ClosedLoop


def test_periodic_motion_and_its_velocity():
    m = Motion(np.array([0.0, 3, 0]), np.array([0.1, 0.1, 0]), np.array([0, 0, 1.0]),
               np.array([0, 0, 0.1]), np.zeros(3))
    for t in (0.0, 7.3, 150.0):
        np.testing.assert_allclose(m.position(t), [0.1 * t, 3 + 0.1 * t, np.sin(0.1 * t)])
        fd = (m.position(t + 1e-6) - m.position(t - 1e-6)) / 2e-6
        np.testing.assert_allclose(m.velocity_at(t), fd, atol=1e-8)
    assert m.moving and not Motion.fixed([1.0, 2.0]).moving


def test_waypoints_interpolate_and_hold():
    m = Motion.from_waypoints([0, 10, 20], [[0, 0], [10, 0], [10, 5]])
    np.testing.assert_allclose(m.position(5), [5, 0])
    np.testing.assert_allclose(m.position(15), [10, 2.5])
    np.testing.assert_allclose(m.position(30), [10, 5])
    np.testing.assert_allclose(m.velocity_at(5), [1, 0])
    np.testing.assert_allclose(m.velocity_at(15), [0, 0.5])
    np.testing.assert_allclose(m.velocity_at(25), [0, 0])


def test_case1_disturbance_switches_after_t_40():
    sc = load_scenario("paper_case1_2d")
    dist = Disturbance(sc.disturbance, 1, 5, 2, [0])
    np.testing.assert_allclose(dist.force(40.0)[0, 0], 0.5 * np.sin([20.0, 28.0]))  # t ≤ 40: sine
    np.testing.assert_allclose(dist.force(40.001)[0], np.full((5, 2), 2.0))  # then (2, 2) N
    np.testing.assert_allclose(dist.force(3.0)[0, 4], 0.5 * np.sin([1.5, 2.1]))


def test_case2_disturbance_has_a_cosine_third_axis():
    sc = load_scenario("paper_case2_3d")
    dist = Disturbance(sc.disturbance, 1, 6, 3, [0])
    t = 2.0
    np.testing.assert_allclose(dist.force(t)[0, 2], 0.5 * np.array([np.sin(0.5 * t), np.sin(0.7 * t), np.cos(0.5 * t)]))


def test_pieces_for_listed_robots_and_step():
    pieces = [DisturbancePiece("step", robots=np.array([1]), value=np.array([3.0, 0.0]), at=2.0)]
    dist = Disturbance(pieces, 2, 3, 2, [0, 1])
    assert not dist.force(1.0).any()
    f = dist.force(2.5)
    np.testing.assert_allclose(f[:, 1], [[3, 0], [3, 0]])
    assert not f[:, [0, 2]].any()


def test_gaussian_stream_is_seeded_per_row():
    a = GaussianStream([7, 8], stream=1, shape=(5, 2), chunk=16)
    b = GaussianStream([8], stream=1, shape=(5, 2), chunk=4)
    draws_a = np.stack([a.draw() for _ in range(40)])
    draws_b = np.stack([b.draw() for _ in range(40)])
    np.testing.assert_array_equal(draws_a[:, 1], draws_b[:, 0])  # row's numbers do not depend on the batch
    assert not np.allclose(draws_a[:, 0], draws_a[:, 1])
    assert abs(draws_a.std() - 1) < 0.1


def test_measurement_noise_uses_separate_standard_deviations():
    noise = MeasurementNoise(0.2, 0.0, 1, 200, 3, [3])
    position, velocity = noise.draws(20)
    assert position.shape == (20, 1, 200, 3) and abs(position.std() - 1.0) < 0.02 and velocity is None
    # the loop's sense stage measures q + 0.2 · N(0, 1) and the exact velocity (Case 2's noise)
    loop = ClosedLoop(load_scenario("paper_case2_3d"), "pd_smc", seeds=[3], duration=1.0)
    offsets = []
    for _ in range(200):
        s = loop.sense()
        assert np.array_equal(s.qdot_meas, s.qdot)
        offsets.append(s.q_meas - s.q)
        loop.actuate(s, loop.check(s, loop.command(s, loop.reference(s))))
    assert abs(np.std(offsets) - 0.2) < 0.01 and abs(np.mean(offsets)) < 0.01
    gaussian = [DisturbancePiece("gaussian", robots=None, mean=np.array([1.0, 0, 0]), std=np.array([0.5, 0.5, 0.5]))]
    f = Disturbance(gaussian, 1, 4000, 3, [0]).force(1.0)
    assert abs(f[..., 0].mean() - 1.0) < 0.05 and abs(f.std(axis=1)[0, 1] - 0.5) < 0.05


@pytest.mark.parametrize("t", [0.0, 12.5])
def test_obstacle_positions(t):
    sc = load_scenario("paper_case2_3d")
    np.testing.assert_allclose(sc.obstacle_positions(t), [[15, 3, -4.5]])


def test_one_clock_per_batch_row():
    ts = np.array([0.0, 7.3, 40.0, 41.0])
    for m in (Motion(np.array([0.0, 3, 0]), np.array([0.1, 0.1, 0]), np.array([0, 0, 1.0]),
                     np.array([0, 0, 0.1]), np.zeros(3)),
              Motion.from_waypoints([0, 10, 20], [[0, 0, 0], [10, 0, 1], [10, 5, 2]])):
        np.testing.assert_allclose(m.position(ts), np.stack([m.position(t) for t in ts]))
        np.testing.assert_allclose(m.velocity_at(ts), np.stack([m.velocity_at(t) for t in ts]))
    sc = load_scenario("paper_case1_2d", ["disturbance.1.kind=step", "disturbance.1.at=40.5"])
    ts = np.array([7.3, 40.0, 40.2, 41.0])
    rows = Disturbance(sc.disturbance, 4, 5, 2, [0, 1, 2, 3]).force(ts)
    for b, t in enumerate(ts):
        np.testing.assert_allclose(rows[b], Disturbance(sc.disturbance, 1, 5, 2, [b]).force(t)[0])
    np.testing.assert_allclose(rows[1], np.tile(0.5 * np.sin([20.0, 28.0]), (5, 1)))  # t ≤ 40: the sine
    assert not rows[2].any()  # after the sine, before the step at 40.5
    np.testing.assert_allclose(rows[3], 2.0)


def test_resetting_rows_restarts_a_stream_as_if_new():
    a = GaussianStream([1, 2, 3], stream=1, shape=(2,), chunk=8)
    for _ in range(5):
        a.draw()
    a.reset([1], seeds=[9])
    fresh = GaussianStream([9], stream=1, shape=(2,), chunk=3)
    got = np.stack([a.draw()[1] for _ in range(20)])
    np.testing.assert_array_equal(got, np.stack([fresh.draw()[0] for _ in range(20)]))


@pytest.mark.parametrize("name", ["irpd_smc", "rpd_smc", "pd_smc", "apd_smc", "asmc"])
def test_controller_reset_of_some_rows(name):
    from nsb_mujoco.core.controllers import ControlInput, make_controller

    c, fresh = make_controller(name), make_controller(name)
    c.setup(2, 3, 2, 1e-3)
    fresh.setup(2, 3, 2, 1e-3)
    rng = np.random.default_rng(0)
    x = ControlInput(0.0, *(rng.normal(size=(2, 3, 2)) for _ in range(5)))
    for _ in range(5):
        c(x)
    c.reset([0])
    # row 0 now acts as a fresh controller; row 1 keeps its learned state
    np.testing.assert_allclose(c(x)[0], fresh(x)[0])
    if name not in ("pd_smc",):
        assert not np.allclose(c(x)[1], fresh(x)[1])


def test_forces_over_many_times_equal_the_force_at_each_time_in_any_order():
    """Disturbance.forces takes a piece's force only over the range of times it is active at (ascending times
    of one clock): the same numbers as one time at a time, for times in order, shuffled (pieces active on
    scattered times) and one clock per row; a gaussian piece adds the draws of its own times."""
    sc = load_scenario("paper_case1_2d", ["disturbance.1.kind=step", "disturbance.1.at=40.5",
                                          "disturbance.1.robots=[1, 3]"])
    pieces = sc.disturbance + (DisturbancePiece("gaussian", robots=None, std=0.3, start=39.0, until=41.0),)
    times = np.linspace(38.0, 42.0, 41)
    one_by_one = np.stack([Disturbance(pieces, 2, 5, 2, [4, 5]).forces(times[:k + 1])[k] for k in range(len(times))])
    np.testing.assert_array_equal(Disturbance(pieces, 2, 5, 2, [4, 5]).forces(times), one_by_one)
    assert one_by_one[:, :, 1].any() and one_by_one[times <= 39.0, :, :, :].any()
    shuffled = np.random.default_rng(0).permutation(len(times))
    deterministic = Disturbance(sc.disturbance, 1, 5, 2, [0])
    np.testing.assert_array_equal(deterministic.forces(times[shuffled]), deterministic.forces(times)[shuffled])
    per_row = np.stack([times, times[::-1]], axis=1)  # (T, 2): one clock per row
    both = Disturbance(sc.disturbance, 2, 5, 2, [0, 1]).forces(per_row)
    np.testing.assert_array_equal(both[:, 0], deterministic.forces(times)[:, 0])
    np.testing.assert_array_equal(both[:, 1], deterministic.forces(times[::-1])[:, 0])
