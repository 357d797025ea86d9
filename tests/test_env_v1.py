"""The v1 envs (issue 14, part 1): a learner's defaults on their own scenario files. Spaces float32, episodes of
1,000 steps of 20 ms, starts drawn per seed, the observation normalised (and undone exactly by
physical_observation), every reward in [-10, 0] with termination included, PettingZoo's tests on v1."""

import functools
import types
import warnings

import gymnasium as gym
import numpy as np
import pytest

import nsb_mujoco
from nsb_mujoco.envs import policies
from nsb_mujoco.scenario import load_scenario

V1_IDS = [env_id for env_id in nsb_mujoco.ENV_IDS if env_id.endswith("-v1")]


def test_every_v1_id_is_registered_on_its_own_scenario_with_1000_steps_of_20_ms():
    assert V1_IDS == ["nsb_mujoco/Escort2D-v1", "nsb_mujoco/Escort3D-v1", "nsb_mujoco/Escort-v1"]
    scenarios = set()
    for env_id in V1_IDS:
        spec = gym.spec(env_id)
        sc = load_scenario(spec.kwargs["scenario"])
        scenarios.add(sc.name)
        assert spec.max_episode_steps == 1000 == sc.control_steps
        assert sc.control_dt == pytest.approx(0.02) and sc.timestep == pytest.approx(0.001)
        assert sc.randomize is not None and sc.randomize.jitter > 0
        env = gym.make(env_id)
        assert env.unwrapped.metadata["render_fps"] == 50
        assert env.observation_space.dtype == np.float32 and env.action_space.dtype == np.float32
        obs, _ = env.reset(seed=0)
        assert obs.dtype == np.float32 and obs in env.observation_space
    assert len(scenarios) == 3
    assert gym.make("nsb_mujoco/EscortPaper2D-v0", overrides=["duration=0.01"]).observation_space.dtype == np.float64


@pytest.mark.parametrize("env_id", V1_IDS)
def test_a_random_v1_episode_ends_within_1000_steps_with_rewards_in_minus_10_0(env_id):
    env = gym.make(env_id)
    env.action_space.seed(0)
    obs, _ = env.reset(seed=0)
    rewards = []
    for _ in range(1001):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert obs in env.observation_space
        rewards.append(reward)
        if terminated or truncated:
            break
    rewards = np.array(rewards)
    assert terminated or truncated
    assert len(rewards) <= 1000
    assert np.isfinite(rewards).all() and rewards.min() >= -10.0 and rewards.max() <= 0.0
    assert rewards.min() < -5.0  # random forces push the robots far off: the bound is reached, not idle


def test_resets_with_different_seeds_start_from_their_own_drawn_positions():
    env = gym.make("nsb_mujoco/Escort2D-v1")
    base = env.unwrapped
    starts = {}
    for seed in (1, 2, 1):
        obs, info = env.reset(seed=seed)
        starts.setdefault(seed, []).append(info["q"].copy())
        # the run's own draw for that seed (nsb-mujoco run --seed), 2 m jitter around the scenario's starts
        np.testing.assert_allclose(info["q"], base.core.loop.starts([seed])[0], rtol=0, atol=1e-12)
        offset = info["q"] - base.scenario.initial_positions
        assert np.abs(offset).max() <= 2.0 and np.abs(offset).max() > 0.1
    np.testing.assert_array_equal(starts[1][0], starts[1][1])
    assert np.abs(starts[1][0] - starts[2][0]).max() > 0.1
    # reset without a seed draws a new episode seed, so a new start
    env.reset()
    assert np.abs(env.unwrapped.core.scene()[0][0] - starts[1][0]).max() > 1e-6


def test_vector_env_rows_draw_their_own_starts_again_at_autoreset():
    venv = gym.make_vec("nsb_mujoco/Escort2D-v1", 2, vectorization_mode="vector_entry_point",
                        overrides=["duration=0.04"])
    obs, info = venv.reset(seed=10)
    first = info["q"].copy()
    for b, seed in enumerate((10, 11)):
        np.testing.assert_allclose(first[b], venv.core.loop.starts([seed])[0], atol=1e-12)
    for _ in range(3):  # 2 steps end the episodes; the third starts new ones from the rows' generators
        obs, reward, terminated, truncated, info = venv.step(np.zeros(venv.action_space.shape))
    assert (venv.split_observation(obs)["time"] == 0).all()
    seeds = venv.core.loop.seeds
    np.testing.assert_allclose(info["q"], venv.core.loop.starts(seeds), atol=1e-12)
    assert np.abs(info["q"] - first).max() > 0.1


@pytest.mark.parametrize("env_id", ["nsb_mujoco/Escort2D-v1", "nsb_mujoco/Escort-v1"])
def test_the_normalised_observation_is_the_physical_one_in_units_of_r_relative_to_the_target(env_id):
    """v1 and the same scenario with v0's units, stepped with the same forces: physical_observation undoes
    the normalisation to float32 round-off, and the relative parts are relative to the target."""
    v1 = gym.make(env_id, overrides=["duration=1"])
    v0 = gym.make(env_id, overrides=["duration=1"], normalize_observation=False, dtype="float64")
    R = v1.unwrapped.scenario.outer.R
    assert v1.unwrapped.observation_units == (R, 1.0, True)
    rng = np.random.default_rng(0)
    o1, _ = v1.reset(seed=3)
    o0, _ = v0.reset(seed=3)
    for step in range(40):
        got, want = v1.unwrapped.physical_observation(o1), v0.unwrapped.split_observation(o0)
        for key, value in want.items():
            np.testing.assert_allclose(got[key], value, rtol=2e-6, atol=2e-5 * R, err_msg=f"{key} at step {step}")
        parts = v1.unwrapped.split_observation(o1)
        np.testing.assert_allclose(parts["q"], (want["q"] - want["target"]) / R, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(parts["time"], want["time"] / 1.0, atol=1e-7)  # duration 1 s: time in episodes
        action = rng.uniform(-0.3, 0.3, v1.action_space.shape)
        o1, r1, *_ = v1.step(action.astype(np.float32))
        o0, r0, *_ = v0.step(action.astype(np.float32).astype(np.float64))


def test_the_bounded_reward_is_minus_b_tanh_of_the_cost_in_units_of_r():
    """Without the control term (its weight 0) the bounded robot reward is −b·tanh(c/(b·R)) of the unbounded
    one's cost c (lengths in metres); the reward is the robots' mean."""
    kw = dict(overrides=["duration=2"], ctrl_cost_weight=0.0)
    bounded = gym.make("nsb_mujoco/Escort2D-v1", **kw)
    plain = gym.make("nsb_mujoco/Escort2D-v1", reward_bound=None, **kw)
    R = bounded.unwrapped.scenario.outer.R
    bounded.reset(seed=4)
    plain.reset(seed=4)
    for _ in range(30):
        action = np.full(bounded.action_space.shape, 0.7, dtype=np.float32)
        _, rb, *_, ib = bounded.step(action)
        _, rp, *_, ip = plain.step(action)
        cost = -ip["reward_robots"]
        assert (cost > 1.0).any()  # far enough off for tanh to bend
        np.testing.assert_allclose(ib["reward_robots"], -10.0 * np.tanh(cost / (10.0 * R)), rtol=1e-12)
        assert rb == pytest.approx(ib["reward_robots"].mean(), rel=1e-12) and rp == pytest.approx(-cost.mean())


def test_a_diverged_v1_episode_is_absorbing_so_ending_early_never_pays():
    """A NaN action diverges the episode: it does not end; the frozen row pays the bound, −10, at every step
    until the truncation at 1,000 steps, so its return is the worst a v1 episode has."""
    env = gym.make("nsb_mujoco/Escort2D-v1")
    env.reset(seed=0)
    action = np.zeros(env.action_space.shape, dtype=np.float32)
    action[0] = np.nan
    _, reward, terminated, truncated, info = env.step(action)
    assert not terminated and not truncated and info["diverged"] and "action of robot 0" in info["diverged_reason"]
    frozen = "; the episode goes on frozen (absorb_divergence), each step paying the termination cost, until it is"
    assert frozen in info["diverged_reason"] and "ends" not in info["diverged_reason"]  # as its flags say
    rewards = [reward]
    while not truncated:
        _, reward, terminated, truncated, info = env.step(np.zeros(env.action_space.shape, dtype=np.float32))
        assert not terminated and info["diverged"] and frozen in info["diverged_reason"]
        rewards.append(reward)
    assert len(rewards) == 1000 and max(rewards) < -9.99 and min(rewards) >= -10.0
    # the same NaN in v0 ends the episode at once, and its reason says so
    v0 = gym.make("nsb_mujoco/EscortPaper2D-v0", overrides=["duration=0.1"])
    v0.reset(seed=0)
    bad = np.zeros(v0.action_space.shape)
    bad[0] = np.nan
    _, _, terminated, truncated, info = v0.step(bad)
    assert terminated is True and not truncated
    assert info["diverged_reason"] == ("action of robot 0 non-finite or beyond ±1e+150 (zero sent); "
                                       "the episode terminated")


def test_a_vector_env_reason_says_what_became_of_each_episode():
    venv = gym.make_vec("nsb_mujoco/Escort2D-v1", num_envs=2, vectorization_mode="vector_entry_point")
    venv.reset(seed=0)
    action = np.zeros(venv.action_space.shape, dtype=np.float32)
    action[0, 0] = np.nan
    _, _, terminated, truncated, info = venv.step(action)
    assert not terminated.any() and not truncated.any() and info["diverged"].tolist() == [True, False]
    assert "goes on frozen" in info["diverged_reason"][0] and info["diverged_reason"][1] == ""


def test_v1_does_not_terminate_on_collision_and_charges_the_depth():
    """Escort-v1 puts an obstacle on robot 0's path: driving robot 0 through it collides, charges the
    obstacle term every step inside d, and the episode goes on."""
    env = gym.make("nsb_mujoco/Escort-v1")
    obs, info = env.reset(seed=0)
    base = env.unwrapped
    collided = False
    for _ in range(300):
        parts = base.physical_observation(obs)
        heading = parts["obstacles"][0] - parts["q"][0]
        action = np.zeros((base.core.n, base.core.p))
        action[0] = 0.3 * heading / np.linalg.norm(heading)
        obs, reward, terminated, truncated, info = env.step(action.reshape(-1).astype(np.float32))
        assert not terminated
        if info["collision"]:
            collided = True
            assert info["reward_obstacle"] < 0
            break
    assert collided


@pytest.mark.parametrize("name,mode", [("irpd_smc", "force"), ("pd_smc", "force"), ("nsb", "velocity")])
def test_classical_policies_read_the_normalised_observation_and_succeed(name, mode):
    """A classical policy reads physical units through the observation's units: on Escort2D-v1 it brings the
    formation onto the ring within the 20 s episode (radius and tracking errors small at the end)."""
    env = gym.make("nsb_mujoco/Escort2D-v1", action_mode=mode)
    policy = policies.make(name, env)
    obs, _ = env.reset(seed=7)
    total = 0.0
    while True:
        obs, reward, terminated, truncated, info = env.step(policy(obs))
        total += reward
        if terminated or truncated:
            break
    assert truncated and not terminated
    assert np.abs(info["radius_error"]).max() < 0.3 and info["tracking_error"].max() < 0.2
    assert -300 < total < 0


# ---------------------------------------------------------------- PettingZoo on v1

def test_pettingzoo_tests_pass_on_the_v1_task():
    pytest.importorskip("pettingzoo")
    from pettingzoo.test import api_test, max_cycles_test, parallel_api_test, parallel_seed_test, seed_test

    from nsb_mujoco.envs import pettingzoo as pz

    env_id = "nsb_mujoco/Escort2D-v1"
    parallel = pz.parallel_env(env_id=env_id)
    assert parallel.max_cycles == 1000
    agent = parallel.possible_agents[0]
    assert parallel.observation_space(agent).dtype == np.float32 and parallel.action_space(agent).dtype == np.float32
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parallel_api_test(pz.parallel_env(env_id=env_id), num_cycles=100)
        parallel_seed_test(lambda: pz.parallel_env(env_id=env_id))
        api_test(pz.env(env_id=env_id), num_cycles=50)
        seed_test(lambda: pz.env(env_id=env_id), num_cycles=20)
    module = types.SimpleNamespace(parallel_env=functools.partial(pz.parallel_env, env_id=env_id),
                                   env=functools.partial(pz.env, env_id=env_id))
    max_cycles_test(module)
    with pytest.raises(nsb_mujoco.ScenarioError, match="env_id"):
        pz.parallel_env(env_id="CartPole-v1")


# ---------------------------------------------------------------- evaluation (issue 14, part 3's table)

def test_an_evaluated_episode_has_the_benchmarks_metrics_of_the_same_seed():
    """A force-mode classical policy in physical float64 units is the bench's closed loop: the metrics summed in
    the env equal simulate()'s for that seed to round-off, verdict included; the v1 float32 observation changes
    them only at its precision; the zero policy fails the task."""
    from nsb_mujoco.envs.evaluate import evaluate, summarize
    from nsb_mujoco.sim.loop import simulate

    sc = load_scenario("escort_2d_v1")
    bench = simulate(sc, "irpd_smc", seeds=[1003]).metrics[0]
    (exact,) = evaluate("nsb_mujoco/Escort2D-v1", "irpd_smc", seeds=[1003], dtype="float64",
                        normalize_observation=False)
    (v1,) = evaluate("nsb_mujoco/Escort2D-v1", "irpd_smc", seeds=[1003])
    for key in ("tracking_rms", "tracking_final", "radius_error_final", "spacing_error_final", "torque_peak",
                "control_variation", "settling_time"):
        assert exact[key] == pytest.approx(bench[key], rel=1e-12), key
        assert v1[key] == pytest.approx(bench[key], rel=2e-2, abs=1e-4), key
    assert exact["success"] is bench["success"] is True and v1["success"]
    assert exact["steps"] == 1000 and not exact["terminated"]
    zero = evaluate("nsb_mujoco/Escort2D-v1", "zero", seeds=[1003, 1004])
    row = summarize(zero)
    assert row["success_rate"] == 0.0 and row["radius_error_final"] > 10 and row["return_mean"] < -1000
    assert row["episodes"] == 2 and row["return_se"] > 0
