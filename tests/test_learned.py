"""The learnable task with a learner (the rl extra: skipped where Stable-Baselines3 is not installed): the SB3
checker, the project's vector env as an SB3 VecEnv, a short seeded learning check, and a saved policy in the
bench, seeing exactly the env's observations."""

import json
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest

import nsb_mujoco  # noqa: F401  (registers the ids)

pytest.importorskip("stable_baselines3")

FOLLOW = "nsb_mujoco/EscortFollow2D-v0"
THREE = ["robots.initial_positions=[[5, 10], [-5, -5], [5, -10]]"]  # the follow task with three robots


def test_the_follow_id_passes_sb3s_env_checker_with_no_warning():
    from stable_baselines3.common.env_checker import check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(gym.make(FOLLOW).unwrapped, warn=True)


def test_the_vector_env_is_reproducible_and_resets_an_ended_episode_in_the_same_step():
    """Seeded alike, two EscortSB3VecEnv give the same steps; an episode that ends hands its last observation in
    infos and the row's next observation is a new episode's first (time 0), as SB3's VecEnv contract says."""
    from nsb_mujoco.envs.sb3 import EscortSB3VecEnv

    def run(steps=200):
        venv = EscortSB3VecEnv(3, FOLLOW, overrides=THREE)
        venv.seed(7)
        out = [venv.reset()]
        ends = []
        for _ in range(steps):
            obs, reward, done, infos = venv.step(np.zeros((3, venv.action_space.shape[0]), dtype=np.float32))
            out.append(obs)
            ends += [(b, infos[b]) for b in np.flatnonzero(done)]
        return np.array(out), ends, venv

    first, ends, venv = run()
    second, _, _ = run()
    assert np.array_equal(first, second)
    assert ends, "the zero policy leaves the arena within 200 steps"
    time = venv.core.observation_structure["time"]
    for b, info in ends:
        assert info["terminal_observation"][time][0] > 0 and "TimeLimit.truncated" in info
    b, _ = ends[0]
    step = next(k for k in range(1, len(first)) if first[k, b, time][0] == 0)  # the row's new episode
    assert first[step - 1, b, time][0] > 0


def test_a_short_ppo_training_improves_on_its_first_evaluation():
    """PPO (n_steps 256, batch 64; the rest SB3's defaults) for 30,000 steps on the three-robot follow task: its
    deterministic return on 5 held-out episodes at least doubles from before training (a seeded run)."""
    import torch
    from stable_baselines3 import PPO

    from nsb_mujoco.envs.evaluate import evaluate, summarize
    from nsb_mujoco.envs.sb3 import EscortSB3VecEnv

    torch.set_num_threads(1)
    model = PPO("MlpPolicy", EscortSB3VecEnv(8, FOLLOW, overrides=THREE), seed=0, n_steps=256, batch_size=64,
                device="cpu")
    seeds = range(1000, 1005)
    before = summarize(evaluate(FOLLOW, model, seeds, overrides=THREE))["return_mean"]
    model.learn(total_timesteps=30_000)
    after = summarize(evaluate(FOLLOW, model, seeds, overrides=THREE))["return_mean"]
    assert after >= 2.0 * before, (before, after)


@pytest.fixture(scope="module")
def saved_policy(tmp_path_factory):
    """An untrained PPO policy of the follow task on 2 s episodes, saved with its card (what it does does not matter
    here)."""
    from stable_baselines3 import PPO

    from nsb_mujoco.envs.learned import save_policy
    from nsb_mujoco.envs.sb3 import EscortSB3VecEnv

    path = tmp_path_factory.mktemp("policy") / "ppo_follow"
    model = PPO("MlpPolicy", EscortSB3VecEnv(2, FOLLOW), seed=0, device="cpu")
    save_policy(model, path, FOLLOW, {"action_mode": "force", "overrides": ["duration=2"]}, trained_steps=0)
    return path, model


def test_the_bench_sees_exactly_the_envs_observations(saved_policy):
    """simulate_policy (the bench's run of policy:PATH) and an EscortEnv episode of the same seed, the policy
    acting on each: the observations are equal to 1e-12 at every step, and so are the metrics."""
    from nsb_mujoco.envs.evaluate import ModelPolicy, episode
    from nsb_mujoco.envs.learned import simulate_policy
    from nsb_mujoco.scenario import load_scenario

    path, model = saved_policy
    seen = []
    traj = simulate_policy(load_scenario("escort_2d_v1", ["duration=2"]), f"policy:{path}", [1003], observations=seen)
    env = gym.make(FOLLOW, track_metrics=True, overrides=["duration=2"])
    policy = ModelPolicy(model)
    observed = []
    recording = lambda obs: (observed.append(obs), policy(obs))[1]  # noqa: E731
    ran = episode(env, recording, 1003)
    assert len(observed) == len(seen) == ran["steps"]
    np.testing.assert_allclose(np.array(observed), np.array(seen)[:, 0], rtol=0, atol=1e-12)
    for key in ("tracking_final", "torque_peak", "success"):
        assert traj.metrics[0][key] == ran[key]


def test_bench_runs_a_saved_policy_beside_a_classical_controller(saved_policy, tmp_path):
    path, _ = saved_policy
    out = tmp_path / "bench"
    run = subprocess.run([sys.executable, "-m", "nsb_mujoco.cli", "bench", "escort_2d_v1", "--controllers",
                          f"irpd_smc,policy:{path}", "--seeds", "2", "--duration", "2", "--out", str(out)],
                         capture_output=True, text=True, timeout=900)
    assert run.returncode in (0, 1), run.stderr[-2000:]  # 1: some run failed the task (the untrained policy's)
    rows = [json.loads(line) for line in (out / "results.jsonl").read_text().splitlines()] if (
        out / "results.jsonl").exists() else None
    text = (out / "results.csv").read_text()
    assert f"policy:{path}" in text and "irpd_smc" in text
    assert rows is None or {r["controller"] for r in rows} == {"irpd_smc", f"policy:{path}"}


def test_a_policy_without_its_card_or_on_the_wrong_scenario_is_one_line_exit_2(saved_policy, tmp_path):
    path, _ = saved_policy
    bare = tmp_path / "bare.zip"
    bare.write_bytes((path.with_suffix(".zip")).read_bytes())
    for spec, scenario, words in ((f"policy:{tmp_path / 'bare'}", "escort_2d_v1", "no policy card"),
                                  (f"policy:{tmp_path / 'none'}", "escort_2d_v1", "no such model file"),
                                  (f"policy:{path}", "escort_3d_v1", "its observation size differs on"),
                                  (f"policy:{path}", "escort_2d_v1", "its time unit differs on")):
        duration = "3" if "time unit" in words else "2"  # trained on 2 s episodes
        run = subprocess.run([sys.executable, "-m", "nsb_mujoco.cli", "bench", scenario, "--controllers", spec,
                              "--duration", duration, "--out", str(tmp_path / "b")], capture_output=True, text=True,
                             timeout=600)
        assert run.returncode == 2 and words in run.stderr and "Traceback" not in run.stderr, run.stderr
        assert len(run.stderr.strip().splitlines()) == 1, run.stderr


def test_run_takes_a_saved_policy_and_says_its_verdict(saved_policy, tmp_path):
    path, _ = saved_policy
    run = subprocess.run([sys.executable, "-m", "nsb_mujoco.cli", "run", "escort_2d_v1", "--controller",
                          f"policy:{path}", "--duration", "2", "--seed", "1003", "--quiet", "--out", str(tmp_path)],
                         capture_output=True, text=True, timeout=600)
    assert run.returncode in (0, 1), run.stderr[-2000:]
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["controller"] == f"policy:{path}" and metrics["seed"] == 1003 and "success" in metrics
