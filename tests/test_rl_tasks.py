"""The task contract (nsb_mujoco.core.tasks): the registry and the compiled choice agree, each task pays its own
reward, a task's keywords are its own, and the tracking task's id is a working Gymnasium env."""

import gymnasium as gym
import numpy as np
import pytest

import nsb_mujoco  # noqa: F401  (registers the ids)
from nsb_mujoco import ScenarioError
from nsb_mujoco.core.tasks import INFO, TASK_NAMES, TASKS, get_task
from nsb_mujoco.core.tasks.base import COMMON_INFO

SHORT = ["duration=0.5"]


def _steps(task, steps=20, **kw):
    """The infos of ``steps`` force-mode steps of the paper's Case 1 (unbounded reward) under ``task``, with a
    fixed, non-zero action."""
    env = gym.make("nsb_mujoco/EscortPaper-v0", scenario="paper_case2_3d", overrides=SHORT, task=task, **kw)
    env.reset(seed=3)
    action = np.linspace(-0.3, 0.2, env.action_space.shape[0])
    return env.unwrapped, [env.step(action) for _ in range(steps)]


@pytest.mark.parametrize("name", TASK_NAMES)
def test_each_task_pays_the_sum_of_its_own_terms(name):
    """The compiled choice (registry.task_outputs) runs the task of the env's code: the reward is the sum of that
    task's terms and its info holds those terms and no other task's."""
    task = get_task(name)
    env, steps = _steps(name)
    others = {term for t in TASKS for term in t.reward_terms} - set(task.reward_terms)
    for _, reward, _, _, info in steps:
        assert not others & set(info), sorted(others & set(info))
        assert reward == pytest.approx(sum(info[term] for term in task.reward_terms), rel=1e-12, abs=1e-12)
        assert reward == pytest.approx(np.mean(info["reward_robots"]), rel=1e-12)
    assert env.task.code == TASKS.index(type(task))


def test_tracking_reward_is_tracking_and_effort_by_hand():
    """tracking: r = −mean_i (w_tracking ‖q_d,i − q_i‖ + w_ctrl mean_a (τ_ia/τ_max)²), computed here from the info's
    own state and forces; the escort task's reward on the same steps is lower (it pays for radius and spacing)."""
    env, steps = _steps("tracking", tracking_cost_weight=2.0, ctrl_cost_weight=0.5)
    tau_max = float(np.abs(env.scenario.ctrlrange).max())
    for _, reward, _, _, info in steps:
        tracking = 2.0 * np.mean(info["tracking_error"])
        effort = 0.5 * np.mean(np.mean((info["tau_cmd"] / tau_max) ** 2, axis=1))
        assert reward == pytest.approx(-(tracking + effort), rel=1e-12)
        assert info["tracking_error"].max() > 0 and np.abs(info["tau_cmd"]).max() > 0
    _, escort = _steps("escort", tracking_cost_weight=2.0, ctrl_cost_weight=0.5)
    assert all(e[1] < t[1] for e, t in zip(escort, steps))


def test_the_same_steps_under_either_task_differ_only_in_the_reward():
    """A task decides what a step pays, not what happens: the same actions give the same states and
    observations under both tasks."""
    _, tracking = _steps("tracking")
    _, escort = _steps("escort")
    for (obs_t, _, te_t, tr_t, info_t), (obs_e, _, te_e, tr_e, info_e) in zip(tracking, escort):
        assert np.array_equal(obs_t, obs_e) and (te_t, tr_t) == (te_e, tr_e)
        assert np.array_equal(info_t["q"], info_e["q"]) and np.array_equal(info_t["tau_cmd"], info_e["tau_cmd"])


def test_a_tasks_keywords_are_its_own():
    with pytest.raises(ScenarioError, match="radius_cost_weight: unknown keyword .*tracking task"):
        gym.make("nsb_mujoco/EscortTracking2D-v0", radius_cost_weight=1.0)
    with pytest.raises(ScenarioError, match="task: expected one of escort, tracking, follow, got 'reach'"):
        gym.make("nsb_mujoco/EscortPaper-v0", task="reach")


def test_the_records_hold_every_tasks_fields_once():
    """The one params record holds each task's weights, the one info record each task's terms (a name shared by two
    tasks once), after the fields every task has."""
    from nsb_mujoco.core.tasks import TASK_PARAMS

    assert INFO.names[:len(COMMON_INFO)] == COMMON_INFO
    for task in TASKS:
        assert set(task.keywords) <= set(TASK_PARAMS.names) and set(task.reward_terms) <= set(INFO.names)
    assert len(set(INFO.names)) == len(INFO.names)


def test_the_tracking_id_passes_the_checkers():
    """EscortTracking2D-v0 (v1's episodes, the tracking reward) passes Gymnasium's env checker, bounded rewards."""
    from gymnasium.utils.env_checker import check_env

    env = gym.make("nsb_mujoco/EscortTracking2D-v0")
    check_env(env.unwrapped, skip_render_check=True)
    env.reset(seed=0)
    rewards = [env.step(env.action_space.sample())[1] for _ in range(50)]
    assert all(-10.0 <= r <= 0.0 for r in rewards)


# ---------------------------------------------------------------- the follow task (EscortFollow2D-v0)

FOLLOW = "nsb_mujoco/EscortFollow2D-v0"


def _follow(**kw):
    env = gym.make(FOLLOW, dtype="float64", **kw)
    return env, env.unwrapped


def test_follow_reward_by_hand_is_positive_and_pays_tracking_at_every_distance():
    """r = mean_i (alive + w_p (τ(e_i/σ_p) + τ(e_i/σ_f))/2 + w_v τ(v_i/σ_v) − w_a mean_a a²), τ(x) = 1/(1 + x²),
    e_i and v_i the info's tracking and velocity errors in R, a the action: computed here, to round-off."""
    env, base = _follow()
    k = base.core.task_keywords
    R = base.scenario.outer.R
    env.reset(seed=5)
    rng = np.random.default_rng(0)
    for _ in range(30):
        action = rng.uniform(-0.3, 0.3, env.action_space.shape)
        _, reward, terminated, _, info = env.step(action)
        e, v = info["tracking_error"] / R, info["velocity_error"] / R
        tol = lambda x: 1.0 / (1.0 + x * x)  # noqa: E731
        robots = (k["alive_reward"] + k["position_weight"] * (tol(e / k["position_scale"])
                                                               + tol(e / k["fine_position_scale"])) / 2
                  + k["velocity_weight"] * tol(v / k["velocity_scale"])
                  - k["action_cost_weight"] * np.mean(action.reshape(base.core.n, -1) ** 2, axis=1))
        assert reward == pytest.approx(np.mean(robots), rel=1e-12) and reward > 0
        assert info["tau_cmd"] == pytest.approx(k["force_range"] * action.reshape(base.core.n, -1), rel=1e-12)
        if terminated:
            break


def test_follow_reward_has_a_slope_at_every_distance_inside_the_arena():
    """The follow task's tolerance (core.tasks.follow.tolerance, compiled) strictly falls from 0 to the arena's edge
    at both of the reward's length scales, and is still measurably above zero there: a learner far from its
    reference still sees which way is better (a Gaussian tolerance, exp(−x²), would be flat 0 out there)."""
    from nsb_mujoco.core.tasks.follow import FollowTask, tolerance

    k = FollowTask.keywords
    errors = np.linspace(0.0, k["reference_margin"], 2001)  # in R, up to where the episode ends
    for scale in (k["position_scale"], k["fine_position_scale"]):
        values = np.array([tolerance(e / scale) for e in errors])
        assert (np.diff(values) < 0).all() and values[0] == 1.0
        assert values[-1] - tolerance((errors[-1] + 0.01) / scale) > 1e-8


def test_follow_ends_where_a_robot_leaves_its_arena_and_the_verdict_fails():
    """IRPD-SMC holds the robots while a residual pushes robot 2 away at the actuators' full force: the episode
    terminates when it is reference_margin·R from its reference, info names it, the row is diverged with the task
    as the reason, and the bench's verdict fails."""
    env, base = _follow(track_metrics=True, action_mode="residual", inner_controller="irpd_smc", residual_scale=5.0)
    env.reset(seed=1)
    n, p = base.core.n, base.core.p
    action = np.zeros((n, p))
    action[2, 0] = 1.0
    for step in range(1000):
        _, reward, terminated, truncated, info = env.step(action.ravel())
        assert reward >= 0
        if terminated or truncated:
            break
    assert terminated and not truncated and step < 999
    assert info["out_of_bounds_robot"] == 2 and info["diverged"]
    gap = np.linalg.norm(info["q"][2] - base.core.loop.state.axes["q_d"][0, 2])
    assert gap > base.core.task_keywords["reference_margin"] * base.scenario.outer.R
    assert "robot 2" in info["diverged_reason"] and "task" in info["diverged_reason"]
    metrics = base.episode_metrics()
    assert metrics["success"] is False


def test_follow_observation_is_the_error_its_integral_and_the_last_action():
    """The observation's parts: position_error (q_d − q̂)/R, the error's integral Σ h (q_d − q̂)/R from the reset
    (zero there), last_action the action just taken (zero at the reset), inner_force zero in force mode."""
    env, base = _follow()
    h = base.core.dt
    obs, _ = env.reset(seed=2)
    parts = base.split_observation(obs)
    assert not parts["error_integral"].any() and not parts["last_action"].any()
    integral = np.zeros_like(parts["error_integral"])
    rng = np.random.default_rng(1)
    for _ in range(20):
        action = rng.uniform(-0.2, 0.2, env.action_space.shape)
        obs, _, terminated, _, info = env.step(action)
        parts = base.split_observation(obs)
        integral += h * parts["position_error"]
        np.testing.assert_allclose(parts["error_integral"], integral, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(parts["last_action"], action.reshape(parts["last_action"].shape), rtol=1e-12)
        assert not parts["inner_force"].any()
        R = base.scenario.outer.R
        q_d, q_meas = base.core.loop.state.axes["q_d"][0], base.core.loop.state.axes["q_meas"][0]
        np.testing.assert_allclose(parts["position_error"], (q_d - q_meas) / R, rtol=1e-12, atol=1e-15)
        assert not terminated


def test_follow_classical_runs_succeed_where_zero_fails():
    """IRPD-SMC (the env's inner controller under a zero residual) keeps every robot in its arena to the end and
    the bench's verdict passes; the zero policy leaves the arena within seconds."""
    from nsb_mujoco.envs.evaluate import episode, make_policy

    env = gym.make(FOLLOW, track_metrics=True, action_mode="residual", inner_controller="irpd_smc")
    irpd = episode(env, make_policy("zero", env), 1000)
    assert irpd["steps"] == 1000 and not irpd["terminated"] and irpd["success"]
    env = gym.make(FOLLOW, track_metrics=True)
    zero = episode(env, make_policy("zero", env), 1000)
    assert zero["terminated"] and zero["steps"] < 300 and not zero["success"] and zero["return"] < irpd["return"] / 5


@pytest.mark.skipif(__import__("importlib").util.find_spec("stable_baselines3") is not None,
                    reason="checks the message where the rl extra is missing")
def test_a_saved_policy_without_the_rl_extra_is_one_line_naming_it(tmp_path):
    """Stable-Baselines3 is imported only for a policy:PATH controller; where it is missing, one line names the
    extra, exit 2, before anything runs."""
    import json
    import subprocess
    import sys

    (tmp_path / "p.zip").write_bytes(b"PK")
    (tmp_path / "p.json").write_text(json.dumps({"format": "nsb-mujoco policy 1", "algorithm": "PPO",
                                                 "env_id": FOLLOW, "env_kwargs": {}}))
    for command in (["bench", "escort_2d_v1", "--controllers", f"policy:{tmp_path / 'p'}", "--out", str(tmp_path / "b")],
                    ["run", "escort_2d_v1", "--controller", f"policy:{tmp_path / 'p'}"]):
        run = subprocess.run([sys.executable, "-m", "nsb_mujoco.cli", *command], capture_output=True, text=True,
                             timeout=600)
        assert run.returncode == 2 and 'pip install -e ".[rl]"' in run.stderr, run.stderr
        assert len(run.stderr.strip().splitlines()) == 1 and "Traceback" not in run.stderr


def test_a_rows_reset_in_the_step_just_taken_starts_its_memory_and_last_action_at_zero():
    """A vector env's row reset (EscortCore.reset(rows)) zeroes that row's error integral and last action in its
    first observation, and leaves the other row's as they were."""
    from nsb_mujoco.envs.core import EscortCore

    core = EscortCore(2, "escort_2d_v1", task="follow", normalize_observation=True)
    core.reset(seeds=[1, 2])
    for _ in range(5):
        obs = core.step(np.full((2, core.action_space.shape[0]), 0.1))[0]
    before = core.split_observation(obs)
    assert np.abs(before["error_integral"]).max() > 0 and np.abs(before["last_action"]).max() > 0
    obs, _ = core.reset(rows=[1], seeds=[3])
    parts = core.split_observation(obs)
    assert not parts["error_integral"][1].any() and not parts["last_action"][1].any()
    np.testing.assert_array_equal(parts["error_integral"][0], before["error_integral"][0])
    assert not core._env.memory[1].any()


def test_the_follow_task_refuses_what_it_cannot_honour():
    for kw, words in (({"absorb_divergence": True}, "absorb_divergence: the follow task does not take it"),
                      ({"reward_bound": 10.0}, "reward_bound: the follow task does not take it"),
                      ({"force_range": 0.0}, "force_range: expected a positive"),
                      ({"arena_radius": -1.0}, "arena_radius: expected a positive")):
        with pytest.raises(ScenarioError, match=words):
            gym.make(FOLLOW, **kw)
    from nsb_mujoco.envs.pettingzoo import parallel_env

    with pytest.raises(ScenarioError, match="per-agent split reads the escort task's observation"):
        parallel_env(env_id=FOLLOW)
