"""The batched vector env (issue 6 part 3 / issue 3 part 7): gym.make_vec's vector_entry_point,
spaces and seeding, and per-env autoreset (NEXT_STEP) against SyncVectorEnv of single envs."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import nsb_mujoco
from nsb_mujoco import ScenarioError
from nsb_mujoco.envs import policies
from nsb_mujoco.envs.escort import EscortEnv
from nsb_mujoco.envs.vector import EscortVectorEnv
from nsb_mujoco.sim import drive

IDS = list(nsb_mujoco.ENV_IDS)
SHORT = ["duration=0.05"]
INFO_KEYS = ("time", "q", "qdot", "target", "obstacles", "tracking_error", "radius_error", "tau_cmd", "tau_applied",
             "disturbance", "diverged", "collision", "reward_robots", "reward_termination")


def make_vec(env_id, num_envs, mode="vector_entry_point", **kw):
    kw.setdefault("overrides", SHORT)
    if env_id.endswith("/EscortPaper-v0"):
        kw.setdefault("scenario", "obstacle_path_3d")
    return gym.make_vec(env_id, num_envs=num_envs, vectorization_mode=mode, **kw)


def episode_lengths(done_flags):
    """Per env, the lengths of its finished episodes, from the (T, N) flags terminated | truncated
    of a NEXT_STEP vector env (the step after a done one is the reset, not part of an episode)."""
    lengths = []
    for flags in np.asarray(done_flags).T:
        ends = np.flatnonzero(flags)
        starts = np.concatenate([[-1], ends[:-1] + 1])  # index of each episode's reset step
        lengths.append((ends - starts).tolist())
    return lengths


# ---------------------------------------------------------------- make_vec, spaces

@pytest.mark.parametrize("env_id", IDS)
def test_make_vec_vector_entry_point_gives_the_batched_env(env_id, monkeypatch):
    venv = make_vec(env_id, 8)
    assert type(venv) is EscortVectorEnv and venv.num_envs == 8 and venv.core.B == 8
    assert venv.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert venv.spec.id == env_id and venv.max_episode_steps == int(0.05 / venv.dt + 1e-9)  # 50 (v0), 2 (v1)
    obs, info = venv.reset(seed=0)
    calls = []
    # one compiled call of the loop's stages moves all rows at once
    driver = drive.driver
    monkeypatch.setattr(drive, "driver", lambda *a: (calls.append(a[0].tolist()), driver(*a))[1])
    obs, reward, terminated, truncated, info = venv.step(venv.action_space.sample())
    assert calls == [list(range(8))]  # all 8 envs in one batched call
    assert obs.shape == (8,) + venv.single_observation_space.shape and reward.shape == (8,)
    # make_vec's default mode for these ids is the batched env too
    assert type(gym.make_vec(env_id, num_envs=2, overrides=SHORT,
                             **({"scenario": "obstacle_path_2d"} if env_id.endswith("/EscortPaper-v0") else {}))) \
        is EscortVectorEnv


@pytest.mark.parametrize("action_mode", ["force", "velocity"])
def test_spaces_shapes_and_dtypes(action_mode):
    N = 3
    venv = make_vec("nsb_mujoco/EscortPaper3D-v0", N, action_mode=action_mode, reset_noise_scale=0.5,
                    overrides=["duration=0.01"])
    single = gym.make("nsb_mujoco/EscortPaper3D-v0", action_mode=action_mode, overrides=["duration=0.01"]).unwrapped
    assert venv.single_observation_space == single.observation_space
    assert venv.single_action_space == single.action_space
    assert venv.observation_space == gym.vector.utils.batch_space(single.observation_space, N)
    assert venv.action_space == gym.vector.utils.batch_space(single.action_space, N)
    assert venv.action_space.sample().shape == (N, 18)
    obs, info = venv.reset(seed=1)
    assert obs.dtype == np.float64 and obs in venv.observation_space
    venv.action_space.seed(0)
    for _ in range(25):  # two autoresets
        obs, reward, terminated, truncated, info = venv.step(venv.action_space.sample())
        assert obs.dtype == np.float64 and obs.shape == (N, single.observation_space.shape[0])
        assert obs in venv.observation_space
        assert reward.dtype == np.float64 and reward.shape == (N,)
        assert terminated.dtype == truncated.dtype == np.bool_ and terminated.shape == truncated.shape == (N,)
        for key in INFO_KEYS:
            assert len(info[key]) == N and info[f"_{key}"].dtype == np.bool_ and info[f"_{key}"].all(), key
        assert info["q"].shape == (N, 6, 3) and info["obstacles"].shape == (N, 1, 3) and info["time"].shape == (N,)
    venv.close()


def test_seeding_is_deterministic():
    kw = dict(reset_noise_scale=0.3, overrides=["duration=0.02", "divergence.velocity=0.5"])
    actions = np.random.default_rng(2).uniform(-1, 1, (60, 4, 18))

    def rollout(venv, seed):
        out = [venv.reset(seed=seed)[0]]
        rewards, flags = [], []
        for a in actions:
            obs, reward, terminated, truncated, _ = venv.step(a)
            out.append(obs)
            rewards.append(reward)
            flags.append((terminated, truncated))
        return np.array(out), np.array(rewards), np.array(flags)

    a, b = make_vec("nsb_mujoco/EscortPaper3D-v0", 4, **kw), make_vec("nsb_mujoco/EscortPaper3D-v0", 4, **kw)
    first = rollout(a, 9)
    for x, y in zip(first, rollout(b, 9)):
        np.testing.assert_array_equal(x, y)
    for x, y in zip(first, rollout(a, 9)):  # the same seed again on a used env
        np.testing.assert_array_equal(x, y)
    assert first[2].any(axis=(0, 1)).all()  # every env had autoresets
    other = rollout(a, 10)[0]
    np.testing.assert_array_equal(other[0, :3], first[0][0, 1:])  # env i of seed 10 starts as env i + 1 of seed 9
    assert not np.array_equal(other[:, 3], first[0][:, 3])
    assert not np.array_equal(rollout(a, None)[0], rollout(a, None)[0])  # no seed: the generators go on


# ---------------------------------------------------------------- per-env autoreset = SyncVectorEnv

@pytest.mark.parametrize("env_id, kw", [
    # force mode, position noise, an obstacle: some episodes diverge, some run to the duration
    ("nsb_mujoco/EscortPaper3D-v0", dict(overrides=["divergence.velocity=0.9"])),
    # velocity mode, gaussian disturbances: the rows' random streams restart with their episodes
    ("nsb_mujoco/EscortPaper3D-v0", dict(action_mode="velocity", inner_controller="apd_smc",
                                    overrides=["divergence.velocity=0.2",
                                               "disturbance=[{kind: gaussian, std: [5, 5, 5]}]"])),
    # a moving target and a moving obstacle at each row's own time
    ("nsb_mujoco/EscortPaper-v0", dict(scenario="obstacle_path_2d", overrides=["divergence.velocity=0.9"])),
])
def test_autoreset_matches_sync_vector_env_step_for_step(env_id, kw):
    N, T = 4, 120
    kw = dict(kw, reset_noise_scale=0.3, overrides=SHORT + kw["overrides"])
    ours, ref = make_vec(env_id, N, **kw), make_vec(env_id, N, mode="sync", **kw)
    assert type(ref) is gym.vector.SyncVectorEnv and ref.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    actions = np.random.default_rng(0).uniform(-1, 1, (T, N) + ours.single_action_space.shape)
    o1, i1 = ours.reset(seed=11)
    o2, i2 = ref.reset(seed=11)
    np.testing.assert_array_equal(o1, o2)
    done, times = [], []
    for k, a in enumerate(actions):
        r1, r2 = ours.step(a), ref.step(a)
        for x, y, what in zip(r1[:4], r2[:4], ("obs", "reward", "terminated", "truncated")):
            np.testing.assert_array_equal(x, y, err_msg=f"{what} at step {k}")
        for key in INFO_KEYS:
            np.testing.assert_array_equal(np.asarray(r1[4][key], dtype=float), np.asarray(r2[4][key], dtype=float),
                                          err_msg=f"info {key} at step {k}")
        done.append(r1[2] | r1[3])
        times.append(r1[4]["time"])
    lengths = episode_lengths(done)
    assert all(len(ls) >= 2 for ls in lengths), lengths
    assert len({n for ls in lengths for n in ls}) > 1, lengths  # episodes of different lengths
    assert any(len(set(t)) > 1 for t in times)  # the rows ran on their own clocks


def test_a_classical_policy_with_autoreset_gives_the_single_env_episodes():
    N, seed = 4, 3
    kw = dict(scenario="paper_case2_3d", overrides=SHORT + ["divergence.velocity=1"], reset_noise_scale=1.0)
    venv = gym.make_vec("nsb_mujoco/EscortPaper-v0", num_envs=N, vectorization_mode="vector_entry_point", **kw)
    policy = policies.make("irpd_smc", venv)  # one batched policy: its rows restart when their time is 0
    obs, _ = venv.reset(seed=seed)
    episodes = [[[obs[i]]] for i in range(N)]  # per env, its episodes' observations
    steps = [[[]] for _ in range(N)]  # and their (reward, terminated, truncated)
    restarting = np.zeros(N, dtype=bool)
    for _ in range(100):
        obs, reward, terminated, truncated, _ = venv.step(policy(obs))
        for i in range(N):
            if restarting[i]:
                episodes[i].append([obs[i]])
                steps[i].append([])
            else:
                episodes[i][-1].append(obs[i])
                steps[i][-1].append((reward[i], terminated[i], truncated[i]))
        restarting = terminated | truncated
    lengths = set()
    for i in range(N):
        env = EscortEnv(**kw)
        single = policies.make("irpd_smc", env)
        finished = episodes[i][:-1]
        assert len(finished) >= 2
        for e, episode in enumerate(finished):
            o, _ = env.reset(seed=seed + i if e == 0 else None)
            seq, out = [o], []
            while not (out and (out[-1][1] or out[-1][2])):
                o, r, te, tr, _ = env.step(single(o))
                seq.append(o)
                out.append((r, te, tr))
            np.testing.assert_array_equal(np.array(seq), np.array(episode), err_msg=f"env {i} episode {e}")
            assert out == steps[i][e]
            lengths.add(len(out))
    assert len(lengths) > 1


# ---------------------------------------------------------------- limits, rendering

class NoRowReset:
    """A custom inner controller without reset_rows (its state cannot restart per row)."""

    name = "no_row_reset"

    def reset(self, batch, n, p, dt):
        pass

    def __call__(self, x):
        return np.zeros_like(x.q)


def test_what_per_env_autoreset_cannot_do():
    venv = make_vec("nsb_mujoco/EscortPaper2D-v0", 3)
    venv.reset(seed=0)
    with pytest.raises(ScenarioError, match="reset_mask"):
        venv.reset(options={"reset_mask": np.array([True, False, True])})
    venv.reset(options={"reset_mask": np.ones(3, dtype=bool)})
    with pytest.raises(ScenarioError, match="reset_rows"):
        EscortVectorEnv(2, action_mode="velocity", inner_controller=f"{__name__}:NoRowReset", overrides=SHORT)
    EscortEnv(action_mode="velocity", inner_controller=f"{__name__}:NoRowReset", overrides=SHORT)  # single env: fine


def test_render_gives_one_frame_per_env_on_its_own_clock():
    from nsb_mujoco.render import RenderError

    venv = EscortVectorEnv(2, "obstacle_path_2d", overrides=["duration=0.02"], render_mode="rgb_array", width=48,
                           height=32)
    sc = venv.scenario
    q0 = np.stack([sc.initial_positions] * 2)
    q0[1, 0] = sc.obstacle_positions(0.0)[0] + [0.2, 0.0]  # env 1 collides at once, then restarts
    venv.reset(seed=0, options={"initial_positions": q0})
    for _ in range(3):
        venv.step(np.zeros((2, 10)))
    assert venv.split_observation(venv.core.obs)["time"][:, 0].tolist() == [0.003, 0.001]
    try:
        frames = venv.render()
    except RenderError as err:  # no OpenGL on this machine
        pytest.skip(str(err))
    assert len(frames) == 2 and all(f.shape == (32, 48, 3) and f.dtype == np.uint8 for f in frames)
    venv.close()
