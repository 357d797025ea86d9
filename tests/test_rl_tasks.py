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
