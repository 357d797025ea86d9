"""Divergence: a non-finite or runaway command or state, or a MuJoCo warning, stops that run at the
step it happened, marks it diverged with the step, the time and the robot, and keeps its log up
to there; the other rows of the batch finish exactly as they would alone. No NaN reaches MuJoCo."""

import json

import mujoco
import numpy as np
import pytest

from nsb_mujoco import cli
from nsb_mujoco.core.controllers import make_controller
from nsb_mujoco.errors import ScenarioError
from nsb_mujoco.run import run_scenario
from nsb_mujoco.scenario import load_scenario
from nsb_mujoco.sim import ClosedLoop
from nsb_mujoco.sim.trajectory import PER_RUN_KEYS

BADQACC = int(mujoco.mjtWarning.mjWARN_BADQACC)
BADCTRL = int(mujoco.mjtWarning.mjWARN_BADCTRL)


@pytest.fixture(autouse=True)
def _in_tmp(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # MuJoCo writes MUJOCO_LOG.TXT into the working directory on a warning


class Sabotaged:
    """pd_smc, except that batch row ``row`` commands ``value`` to robot ``robot`` from step ``at`` on."""

    name = "sabotaged"

    def __init__(self, row, at, value, robot=2):
        self.inner = make_controller("pd_smc")
        self.row, self.at, self.value, self.robot = row, at, value, robot
        self.k = 0

    def reset(self, batch, n, p, dt):
        self.inner.setup(batch, n, p, dt)
        self.k = 0

    def __call__(self, x):
        tau = self.inner(x)
        if self.k >= self.at and self.row < len(tau):
            tau[self.row, self.robot, 0] = self.value
        self.k += 1
        return tau


def _solo(sc, seed, duration):
    return ClosedLoop(sc, Sabotaged(row=99, at=0, value=0.0), seeds=[seed], duration=duration).run()


@pytest.mark.parametrize("value, reason", [(np.nan, "command of robot 2 non-finite"),
                                           (np.inf, "command of robot 2 non-finite"),
                                           (5e8, "speed of robot 2 beyond 1000")])
def test_only_the_bad_row_stops_and_the_others_finish_as_alone(value, reason):
    sc = load_scenario("paper_case2_3d", ["robots.ctrlrange=[-1e9, 1e9]"])  # noise: the rows differ
    loop = ClosedLoop(sc, Sabotaged(row=1, at=37, value=value), seeds=[0, 1, 2], duration=0.08)
    traj = loop.run()
    runaway = np.isfinite(value)  # a huge force: the velocity leaves its bound one step later
    step = 38 if runaway else 37
    assert traj.diverged_step.tolist() == [-1, step, -1]
    assert reason in traj.diverged_reason[1]
    row = traj.row(1)
    assert len(row["t"]) == step + 1 and row["t"][-1] == pytest.approx(step * 1e-3)  # the log up to there
    assert np.isfinite(row["q"]).all() and np.isfinite(row["tau_cmd"]).all()
    assert traj.metrics[1]["diverged"] and traj.metrics[1]["tracking_final"] is None  # no final window
    assert not loop.mujoco_warnings().any()  # MuJoCo never saw the NaN
    for b, seed in ((0, 0), (2, 2)):
        alone = _solo(sc, seed, 0.08)
        for key in ("q", "qdot", "tau_cmd", "tau_applied"):
            np.testing.assert_array_equal(traj.arrays[key][b], alone.arrays[key][0], err_msg=key)
        assert traj.metrics[b] == alone.metrics[0]


def test_a_nan_command_never_reaches_mujoco_even_past_check():
    """actuate() called without check(): the row is marked, its control is not sent, MuJoCo stays silent."""
    sc = load_scenario("paper_case1_2d")
    loop = ClosedLoop(sc, "pd_smc", seeds=[0, 1], duration=0.01)
    loop.reset()
    s = loop.sense()
    tau = loop.command(s, loop.reference(s))
    tau[0, 3, 1] = np.nan
    loop.actuate(s, tau)
    assert loop.diverged_step.tolist() == [0, -1] and not loop.alive[0]
    assert loop.diverged_reason[0] == "command of robot 3 non-finite (not sent to MuJoCo)"
    assert np.isfinite(np.stack([d.ctrl for d in loop.plant.datas])).all()
    assert loop.mujoco_warnings()[:, BADCTRL].tolist() == [0, 0]


# twice 1e10 N (the largest force a scenario may give) on robot 2 of 1 kg: |q̈| = 2e10 > mjMAXVAL, so
# MuJoCo resets that simulation and only prints a warning
BADQACC_DISTURBANCE = ("disturbance=[{kind: constant, value: [1e10, 0], start: 0.0105, robots: [2]},"
                       " {kind: constant, value: [1e10, 0], start: 0.0105, robots: [2]}]")


def _badqacc_scenario():
    return load_scenario("paper_case1_2d", [BADQACC_DISTURBANCE])


def test_a_mujoco_warning_marks_the_run_diverged_at_its_step():
    sc = _badqacc_scenario()
    loop = ClosedLoop(sc, "irpd_smc", seeds=[0], duration=0.05)
    traj = loop.run()
    # the force acts from t = 0.011 (start < t), so the physics step of control step 11 warns
    assert traj.diverged_step.tolist() == [11]
    reason = traj.diverged_reason[0]
    assert reason.startswith("MuJoCo warning mjWARN_BADQACC: Nan, Inf or huge value in QACC at DOF 4")
    assert "(robot 2)" in reason and "MuJoCo reset the simulation" in reason
    assert loop.mujoco_warnings()[0, BADQACC] >= 1
    row = traj.row(0)
    assert len(row["t"]) == 12
    # the log stops before MuJoCo's reset: the robots are where they were, not at the model's origin
    np.testing.assert_allclose(row["q"][-1], sc.initial_positions, atol=0.01)
    assert traj.metrics[0]["diverged"] is True


def test_a_mujoco_warning_in_one_row_leaves_the_others_alone():
    sc = load_scenario("paper_case2_3d", ["robots.ctrlrange=[-1e10, 1e10]", "robots.mass=0.5"])
    loop = ClosedLoop(sc, Sabotaged(row=0, at=5, value=1e10), seeds=[0, 1], duration=0.03)
    traj = loop.run()
    assert traj.diverged_step.tolist() == [5, -1]
    assert "mjWARN_BADQACC" in traj.diverged_reason[0] and "(robot 2)" in traj.diverged_reason[0]
    assert loop.mujoco_warnings()[1].sum() == 0
    alone = ClosedLoop(sc, Sabotaged(row=99, at=0, value=0.0), seeds=[1], duration=0.03).run()
    np.testing.assert_array_equal(traj.q[1], alone.q[0])


def test_metrics_json_and_cli_report_a_mujoco_warning(tmp_path, capsys):
    rc = cli.main(["run", "paper_case1_2d", "--duration", "0.05", "--out", str(tmp_path / "out"),
                   "--set", BADQACC_DISTURBANCE])
    assert rc == 1
    out = capsys.readouterr().out
    assert "DIVERGED at t = 0.011 s: MuJoCo warning mjWARN_BADQACC" in out
    metrics = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert metrics["diverged"] is True and metrics["diverged_at_step"] == 11
    assert metrics["diverged_at_time"] == pytest.approx(0.011) and "robot 2" in metrics["diverged_reason"]
    assert metrics["steps"] == 12
    with np.load(tmp_path / "out" / "trajectory.npz") as z:
        assert z["q"].shape[0] == 12


def test_state_beyond_the_bounds_names_the_robot():
    sc = load_scenario("paper_case1_2d", ["divergence.velocity=0.5"])
    res = run_scenario(sc, "irpd_smc", duration=0.5)
    k = res.metrics["diverged_at_step"]
    assert res.metrics["diverged"] is True and 0 < k < 500
    qdot = res.trajectory.row(0)["qdot"]
    assert len(qdot) == k + 1 and np.abs(qdot[:-1]).max() <= 0.5  # inside the bound until that step
    robot = int(np.argwhere(np.abs(qdot[-1]) > 0.5)[0][0])
    assert res.metrics["diverged_reason"] == f"speed of robot {robot} beyond 0.5"


def test_a_mujoco_error_in_one_simulation_marks_that_run_only(monkeypatch):
    """With contacts on, MuJoCo may raise an error mid-run (out of arena memory): the physics then goes through
    the bindings, which turn it into an exception. Simulation 1 raises in its 6th step: that run is marked
    diverged with MuJoCo's message, keeps its state, and the others finish as they would alone."""
    sc = load_scenario("paper_case2_3d", ["physics.contacts=true"])
    loop = ClosedLoop(sc, "irpd_smc", seeds=[0, 1, 2], duration=0.02)
    failing, calls, real = loop.plant.datas[1], [0], mujoco.mj_step

    def mj_step(m, d):
        if d is failing:
            calls[0] += 1
            if calls[0] == 6:
                raise mujoco.FatalError("mj_stackAlloc: out of memory, stack overflow at mj_collision\n  max = 15728640")
        real(m, d)

    monkeypatch.setattr(mujoco, "mj_step", mj_step)
    traj = loop.run()
    assert not traj.meta["compiled"]  # contacts: the physics through the bindings
    assert traj.diverged_step.tolist() == [-1, 5, -1]
    assert traj.diverged_reason[1] == "MuJoCo error: mj_stackAlloc: out of memory, stack overflow at mj_collision"
    monkeypatch.setattr(mujoco, "mj_step", real)
    alone = ClosedLoop(sc, "irpd_smc", seeds=[2], duration=0.02).run()
    np.testing.assert_array_equal(traj.q[2], alone.q[0])


def test_a_formation_far_from_the_origin_is_not_diverged():
    """The bound is a distance from the target: a run 10 km from the origin, robots around the target, runs on;
    the same robot 1001 m from the target is refused at load time."""
    shift = 10_000.0
    q0 = [[5 + shift, 10], [-5 + shift, 5], [-5 + shift, -5], [5 + shift, -10], [5 + shift, 0]]
    far = [f"target.motion.start=[{3 + shift}, 0]", f"robots.initial_positions={q0}", "duration=1"]
    sc = load_scenario("paper_case1_2d", far)
    traj = ClosedLoop(sc, "pd_smc").run()
    assert traj.diverged_step[0] == -1
    assert np.all(np.abs(traj.q[0, -1, :, 0] - shift) < 20)  # it really ran out there
    with pytest.raises(ScenarioError, match=r"robots.initial_positions\[0\]: starts 1001 m from the target"):
        load_scenario("paper_case1_2d", [f"target.motion.start=[{3 + shift}, 0]",
                                         f"robots.initial_positions={[[3 + shift, 1001]] + q0[1:]}"])


def test_a_robot_beyond_the_distance_from_the_target_diverges_with_the_reason():
    sc = load_scenario("paper_case1_2d", ["divergence.distance=10.5", "duration=2",
                                          "disturbance=[{kind: constant, value: [0, -100], robots: [0]}]"])
    loop = ClosedLoop(sc, "pd_smc")
    traj = loop.run()
    k = traj.diverged_step[0]
    assert k > 0
    d = np.linalg.norm(traj.q[0, :, 0] - traj.target, axis=-1)
    assert d[k] > 10.5 and np.all(d[:k] <= 10.5)  # stopped at the first step beyond
    assert loop.reason(0) == "distance from the target of robot 0 beyond 10.5"


@pytest.mark.parametrize("log_every", [1, 3])
def test_the_log_past_the_step_a_run_stopped_is_nan_and_every_entry_before_it_is_written(log_every):
    """The record stage writes each log entry a row reaches (every log_every-th step up to the one it stopped
    at); the entries past it are NaN (every field, and the target)."""
    sc = load_scenario("paper_case1_2d", ["controller.k_a=1e6", "divergence.velocity=5"])
    traj = ClosedLoop(sc, "irpd_smc", duration=1, log_every=log_every).run()
    k = int(traj.diverged_step[0])
    reached = k // log_every + 1  # entries 0, K, 2K, … up to step k
    assert 0 < k and reached < len(traj.arrays["t"])
    for key in ("q", "qdot", "q_d", "tau_cmd"):
        values = traj.arrays[key][0]
        assert np.isfinite(values[:reached]).all(), key
    for key in PER_RUN_KEYS:  # every field of the entries never reached
        assert np.isnan(traj.arrays[key][0][reached:]).all(), key
    assert np.isfinite(traj.arrays["target"][:reached]).all() and np.isnan(traj.arrays["target"][reached:]).all()
    healthy = ClosedLoop(load_scenario("paper_case1_2d"), "irpd_smc", duration=0.05, log_every=log_every).run()
    assert np.isfinite(healthy.arrays["q"]).all() and np.isfinite(healthy.arrays["target"]).all()
