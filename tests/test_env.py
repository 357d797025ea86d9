"""The Gymnasium env (issue 3): registration, Gymnasium's checker, observation, reward, episode end,
the classical policies against `nsb-mujoco run`, vector envs, PettingZoo and rendering."""

import os
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import nsb_mujoco
from nsb_mujoco import ScenarioError
from nsb_mujoco.envs import policies
from nsb_mujoco.envs.escort import EscortEnv
from oracle.metrics import compute_metrics

from nsb_mujoco.core.metrics import METRIC_KEYS
from nsb_mujoco.run import run_scenario
from nsb_mujoco.scenario import load_scenario
from nsb_mujoco.envs.vector import EscortVectorEnv

IDS = list(nsb_mujoco.ENV_IDS)
SHORT = ["duration=0.05"]
LOG_KEYS = ("t", "q", "qdot", "q_meas", "q_d", "qdot_d", "qddot_d", "tau_cmd", "tau_applied", "disturbance",
            "target", "obstacles")


def make(env_id="nsb_mujoco/EscortPaper2D-v0", **kw):
    kw.setdefault("overrides", SHORT)
    return gym.make(env_id, **kw)


def rollout(env, policy, seed):
    """Roll one episode; log the arrays of simulation.Trajectory (time-leading, one run)."""
    base = env.unwrapped
    obs, info = env.reset(seed=seed)
    logs = {key: [] for key in LOG_KEYS}
    while True:
        parts = base.split_observation(obs)
        for key in ("q", "qdot", "target", "obstacles"):
            logs[key].append(info[key])
        logs["t"].append(info["time"])
        logs["q_meas"].append(parts["q"])
        for key in ("q_d", "qdot_d", "qddot_d"):
            logs[key].append(parts[key])
        obs, reward, terminated, truncated, info = env.step(policy(obs))
        for key in ("tau_cmd", "tau_applied", "disturbance"):
            logs[key].append(info[key])
        if terminated or truncated:
            assert truncated and not terminated
            return {key: np.array(value) for key, value in logs.items()}


def assert_same_metrics(ours, theirs):
    assert ours["torque_peak"] > 1.0 and ours["tracking_rms"] > 1e-3  # not a trivial run
    for key in METRIC_KEYS:
        a, b = ours[key], theirs[key]
        if a is None or isinstance(a, bool):
            assert a == b, key
        else:
            assert a == pytest.approx(b, rel=1e-9, abs=1e-12), key


# ---------------------------------------------------------------- registration, checker

def test_registered_ids_follow_the_scenario_duration_and_frame_skip():
    for env_id, (kwargs, steps) in nsb_mujoco.ENV_IDS.items():
        spec = gym.spec(env_id)
        if "scenario" in kwargs:
            assert spec.max_episode_steps == steps == load_scenario(kwargs["scenario"]).control_steps
        env = gym.make(env_id, overrides=["duration=0.3"], frame_skip=10)
        assert env.unwrapped.dt == pytest.approx(0.01)
        assert env.unwrapped.scenario.control_decimation == 10
        assert env.unwrapped.max_episode_steps == 30
        assert env.unwrapped.metadata["render_fps"] == 100
    assert gym.make("nsb_mujoco/EscortPaper3D-v0", overrides=SHORT).unwrapped.scenario.name == "paper_case2_3d"
    env = gym.make("nsb_mujoco/EscortPaper-v0", scenario="obstacle_path_2d", overrides=SHORT)
    assert env.unwrapped.scenario.name == "obstacle_path_2d"


def test_module_colon_id_form_registers_on_import():
    code = ("import sys, gymnasium as gym\n"
            "assert 'nsb_mujoco' not in sys.modules\n"
            "env = gym.make('nsb_mujoco:nsb_mujoco/EscortPaper2D-v0', overrides=['duration=0.01'])\n"
            "obs, info = env.reset(seed=0)\n"
            "print(env.spec.max_episode_steps, obs.shape[0])\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["80000", "65"]


@pytest.mark.parametrize("action_mode", ["force", "velocity"])
@pytest.mark.parametrize("env_id", IDS)
def test_gymnasium_check_env_passes_without_warnings(env_id, action_mode):
    """Every current id: gym.make (Gymnasium's registry: no "out of date" note, since no other task's version
    supersedes it) and check_env warn of nothing."""
    kw = {"scenario": "obstacle_path_3d"} if env_id.endswith("/EscortPaper-v0") else {}
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = make(env_id, action_mode=action_mode, render_mode="rgb_array", width=64, height=48, **kw)
        check_env(env.unwrapped)
    env.close()


def test_no_current_id_is_an_older_version_of_another():
    """Gymnasium reads a higher version of a name as the newer form of the same task: among the current ids each
    name has one version, and the renamed ids are the only ones below a current version."""
    from gymnasium.envs.registration import parse_env_id

    names = [parse_env_id(env_id)[:2] for env_id in nsb_mujoco.ENV_IDS]
    assert len(set(names)) == len(names)
    for old, new in nsb_mujoco.RENAMED_IDS.items():
        assert new in nsb_mujoco.ENV_IDS and parse_env_id(old)[1] != parse_env_id(new)[1]


def test_a_renamed_id_makes_its_replacement_after_exactly_one_deprecation_warning_naming_it():
    """With Python's default warning filters (a fresh process, as a user runs it): each old id's env, vector env
    and PettingZoo env are the new id's, and each old id warns once, naming its replacement; Gymnasium's own
    "out of date, upgrade to v1" note (another task) is not shown; the new ids warn of nothing."""
    code = """
import gymnasium as gym
import nsb_mujoco
from nsb_mujoco.envs.escort import EscortEnv
from nsb_mujoco.envs.vector import EscortVectorEnv
from nsb_mujoco.envs.pettingzoo import parallel_env

for old, new in nsb_mujoco.RENAMED_IDS.items():
    kw = {} if nsb_mujoco.ENV_IDS[new][0] else {"scenario": "paper_case1_2d"}
    for _ in range(2):  # a second make from the same line: Python shows a warning once per place
        a = gym.make(old, overrides=["duration=0.01"], **kw)
    b = gym.make(new, overrides=["duration=0.01"], **kw)
    assert type(a.unwrapped) is type(b.unwrapped) is EscortEnv, old
    assert a.spec.kwargs == b.spec.kwargs and a.spec.max_episode_steps == b.spec.max_episode_steps, old
    assert a.unwrapped.scenario.name == b.unwrapped.scenario.name, old
print("new ids made")
vec = gym.make_vec("nsb_mujoco/Escort3D-v0", num_envs=2, vectorization_mode="vector_entry_point",
                   overrides=["duration=0.01"])
assert isinstance(vec, EscortVectorEnv) and vec.unwrapped.scenario.name == "paper_case2_3d"
print("vector made")
zoo = parallel_env(env_id="nsb_mujoco/Escort-v0", scenario="paper_case1_2d", overrides=["duration=0.01"])
print("pettingzoo made")
"""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONWARNINGS"}
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=600)
    assert run.returncode == 0, run.stderr[-3000:]
    warned = [line for line in run.stderr.splitlines() if "Warning" in line]
    made = run.stdout.splitlines()
    assert made == ["new ids made", "vector made", "pettingzoo made"]
    expected = [f"DeprecationWarning: {old} is deprecated: use {new}" for old, new in nsb_mujoco.RENAMED_IDS.items()]
    # the loop's three, then make_vec's and parallel_env's (other lines: shown again)
    expected += [expected[1], expected[2]]
    assert len(warned) == len(expected), run.stderr
    for line, text in zip(warned, expected):
        assert text in line, (line, text)
    assert "out of date" not in run.stderr


# ---------------------------------------------------------------- observation, actions

@pytest.mark.parametrize("scenario", ["paper_case1_2d", "obstacle_path_3d"])
def test_observation_structure_covers_the_observation(scenario):
    env = make("nsb_mujoco/EscortPaper-v0", scenario=scenario)
    base = env.unwrapped
    sc = base.scenario
    obs, info = env.reset(seed=0)
    structure, start = base.observation_structure, 0
    for name, sl in structure.items():
        assert sl.start == start and sl.stop - sl.start == int(np.prod(base.observation_shapes[name])), name
        start = sl.stop
    assert start == obs.shape[0] == base.observation_space.shape[0]
    assert list(structure) == ["time", "q", "qdot", "target", "target_velocity", "obstacles", "q_d", "qdot_d",
                               "qddot_d", "radius_error", "ring_error", "obstacle_error"]
    parts = base.split_observation(obs)
    assert parts["time"][0] == 0.0
    np.testing.assert_array_equal(parts["target"], sc.target.position(0.0))
    np.testing.assert_array_equal(parts["target_velocity"], sc.target.velocity_at(0.0))
    np.testing.assert_array_equal(parts["obstacles"], sc.obstacle_positions(0.0))
    np.testing.assert_array_equal(parts["q_d"], parts["q"])  # q_d(0) = measured q(0)
    np.testing.assert_array_equal(parts["qddot_d"], 0.0)
    offset = parts["q_d"] - sc.target.position(0.0)
    np.testing.assert_allclose(parts["radius_error"], 0.5 * sc.outer.R ** 2 - 0.5 * (offset ** 2).sum(-1))
    if sc.position_noise_std == 0:
        np.testing.assert_array_equal(parts["q"], sc.initial_positions)
    else:  # measurement noise applies to what the policy sees
        assert 0 < np.abs(parts["q"] - info["q"]).max() < 1.5
    # batched split
    two = base.split_observation(np.stack([obs, obs]))
    assert two["q"].shape == (2, sc.n, sc.dim)


def test_force_action_is_scaled_to_ctrlrange_and_clipped_by_mujoco():
    env = make()
    base = env.unwrapped
    env.reset(seed=0)
    n, p = base.scenario.n, base.scenario.dim
    a = np.zeros(n * p)
    a[0], a[1] = 0.5, 2.0  # 50 N, and 200 N beyond the ±100 N ctrlrange
    _, _, _, _, info = env.step(a)
    assert info["tau_cmd"][0, 0] == pytest.approx(50.0) and info["tau_cmd"][0, 1] == pytest.approx(200.0)
    assert info["tau_applied"][0, 0] == pytest.approx(50.0) and info["tau_applied"][0, 1] == pytest.approx(100.0)
    assert info["saturation_fraction"] == pytest.approx(1 / (n * p))
    raw = make(normalize_action=False).unwrapped
    np.testing.assert_array_equal(raw.action_space.high, 100.0)


def test_velocity_mode_replaces_the_outer_layer():
    env = make(action_mode="velocity", overrides=["duration=0.2"], inner_controller="pd_smc")
    base = env.unwrapped
    obs, _ = env.reset(seed=0)
    q0 = base.split_observation(obs)["q_d"].copy()
    v = np.zeros(base.action_space.shape)
    v[0] = 0.2  # robot 0 at 0.2 · 5 m/s = 1 m/s along x; the others hold their place
    for _ in range(100):
        obs, *_ = env.step(v)
    q_d = base.split_observation(obs)["q_d"]
    np.testing.assert_allclose(q_d[0], q0[0] + [100 * 0.001 * 1.0, 0.0], atol=1e-12)
    np.testing.assert_array_equal(q_d[1:], q0[1:])
    # the inner controller tracks the reference: the robot moved towards it, the others stay close
    q = base.split_observation(obs)["q"]
    assert q[0, 0] - q0[0, 0] > 0.01 and np.abs(q[1:] - q0[1:]).max() < 0.01
    # velocities beyond the Box are clipped to ±velocity_limit
    env.reset(seed=0)
    obs, *_ = env.step(np.full(base.action_space.shape, 10.0))
    obs, *_ = env.step(np.full(base.action_space.shape, 10.0))
    np.testing.assert_allclose(base.split_observation(obs)["q_d"] - q0, 2 * 0.001 * 5.0)


# ---------------------------------------------------------------- determinism, reset

def test_reset_and_step_are_deterministic_under_a_seed():
    kw = dict(scenario="paper_case2_3d", reset_noise_scale=0.5, overrides=["duration=0.03"])
    actions = np.random.default_rng(0).uniform(-1, 1, (30, 18))

    def episode(env, seed):
        obs, info = env.reset(seed=seed)
        out = [obs]
        rewards = []
        for a in actions:
            obs, r, *_ = env.step(a)
            out.append(obs)
            rewards.append(r)
        return np.array(out), np.array(rewards), info

    a, b = gym.make("nsb_mujoco/EscortPaper-v0", **kw), gym.make("nsb_mujoco/EscortPaper-v0", **kw)
    oa, ra, ia = episode(a, 3)
    ob, rb, ib = episode(b, 3)
    np.testing.assert_array_equal(oa, ob)
    np.testing.assert_array_equal(ra, rb)
    oc, _, ic = episode(a, 4)
    q0 = load_scenario("paper_case2_3d").initial_positions
    for info in (ia, ic):  # the initial spread, within reset_noise_scale
        assert 0.1 < np.abs(info["q"] - q0).max() <= 0.5
    assert not np.allclose(ia["q"], ic["q"]) and not np.allclose(oa[0], oc[0])
    # the same seed again on a used env gives the same episode; reset() without one a new one
    np.testing.assert_array_equal(episode(a, 3)[0], oa)
    first, second = episode(a, None)[0], episode(a, None)[0]
    assert not np.allclose(first, second)


def test_reset_options_set_the_initial_positions():
    env = make()
    q0 = load_scenario("paper_case1_2d").initial_positions + 1.0
    _, info = env.reset(seed=0, options={"initial_positions": q0})
    np.testing.assert_array_equal(info["q"], q0)
    with pytest.raises(ScenarioError, match="initial_positions"):
        env.reset(options={"initial_positions": q0[:2]})


# ---------------------------------------------------------------- reward, termination, info

def test_reward_is_the_documented_weighted_sum():
    weights = dict(radius_cost_weight=0.7, spacing_cost_weight=0.3, tracking_cost_weight=2.0,
                   ctrl_cost_weight=0.5, obstacle_cost_weight=4.0)
    env = make("nsb_mujoco/EscortPaper-v0", scenario="obstacle_path_2d", **weights)
    sc = env.unwrapped.scenario
    q0 = sc.initial_positions.copy()
    q0[0] = sc.obstacle_positions(0.0)[0] + [1.5, 0.0]  # inside the safety distance d = 2
    env.reset(seed=0, options={"initial_positions": q0})
    a = np.linspace(-0.5, 0.5, 10)
    obs, reward, terminated, truncated, info = env.step(a)
    tau = 100 * a.reshape(5, 2)
    d = np.linalg.norm(info["q"][:, None] - info["obstacles"][None], axis=-1)
    expected = -(0.7 * info["radius_error"].mean() + 0.3 * info["spacing_error"].mean()
                 + 2.0 * info["tracking_error"].mean() + 0.5 * np.mean((tau / 100) ** 2)
                 + 4.0 * np.maximum(sc.outer.d - d, 0).sum(axis=1).mean())
    assert reward == pytest.approx(expected, rel=1e-12)
    assert info["reward_obstacle"] == pytest.approx(-4.0 * np.maximum(sc.outer.d - d, 0).sum(axis=1).mean())
    assert info["reward_obstacle"] < -0.5 * 4.0 / 5
    terms = sum(info[k] for k in ("reward_radius", "reward_spacing", "reward_tracking", "reward_ctrl",
                                  "reward_obstacle", "reward_termination"))
    assert reward == pytest.approx(terms, rel=1e-12) and reward == pytest.approx(info["reward_robots"].mean())
    assert info["safety_violation"] and not info["collision"] and not terminated
    assert info["obstacle_clearance"] == pytest.approx(d.min())
    # the info quantities are the metrics' per-step ones on the true state
    centre = np.linalg.norm(info["q"] - info["target"], axis=-1)
    np.testing.assert_allclose(info["radius_error"], np.abs(centre - sc.outer.R))
    q_d = env.unwrapped.split_observation(obs)["q_d"]
    np.testing.assert_allclose(info["tracking_error"], np.linalg.norm(q_d - info["q"], axis=-1))


def test_reset_info_has_the_step_keys():
    env = make("nsb_mujoco/EscortPaper-v0", scenario="obstacle_path_2d")
    _, reset_info = env.reset(seed=0)
    _, _, _, _, step_info = env.step(env.action_space.sample())
    assert set(reset_info) == set(step_info)
    assert {"tracking_error", "radius_error", "spacing_error", "tau_cmd", "tau_applied", "obstacle_clearance",
            "diverged", "collision", "safety_violation", "saturation_fraction", "disturbance"} <= set(step_info)
    assert reset_info["reward_radius"] == 0.0 and np.all(reset_info["tau_cmd"] == 0.0)


@pytest.mark.parametrize("terminate", [True, False])
def test_collision_with_an_obstacle_terminates(terminate):
    env = make("nsb_mujoco/EscortPaper-v0", scenario="obstacle_path_2d", terminate_on_collision=terminate,
               termination_cost=50.0)
    sc = env.unwrapped.scenario
    q0 = sc.initial_positions.copy()
    # closer than the obstacle's radius + the robot's: a collision
    q0[2] = sc.obstacle_positions(0.0)[0] + [sc.obstacles[0].radius + sc.robot_radius - 0.05, 0.0]
    env.reset(seed=0, options={"initial_positions": q0})
    _, reward, terminated, truncated, info = env.step(np.zeros(10))
    assert info["collision"] and terminated is terminate and not truncated
    assert (info["reward_termination"] == -50.0) is terminate
    # just outside: no collision
    q0[2, 0] += 0.1
    env.reset(seed=0, options={"initial_positions": q0})
    assert not env.step(np.zeros(10))[4]["collision"]


def test_divergence_terminates_with_the_reason():
    env = make(overrides=["duration=1", "divergence.velocity=0.5"])
    env.reset(seed=0)
    for k in range(1000):
        _, reward, terminated, truncated, info = env.step(np.ones(10))
        if terminated:
            break
    assert terminated and not truncated and info["diverged"]
    assert "speed of robot" in info["diverged_reason"]
    # 100 N on a 1 kg robot reaches 0.5 m/s after ~5 ms
    assert 3 <= k <= 8 and reward < -100


def test_truncation_at_the_scenario_duration():
    env = make(overrides=["duration=0.012"])
    env.reset(seed=0)
    flags = [env.step(np.zeros(10))[2:4] for _ in range(12)]
    assert flags[-1] == (False, True) and all(f == (False, False) for f in flags[:-1])


def test_bad_keywords_raise_scenario_errors(monkeypatch):
    cases = [
        (dict(action_mode="torque"), "action_mode"),
        (dict(frame_skip=0), "frame_skip"),
        (dict(velocity_limit=-1), "velocity_limit"),
        (dict(reset_noise_scale=float("nan")), "reset_noise_scale"),
        (dict(overrides="duration=1"), "overrides"),
        (dict(overrides=["outer.R=-1"]), "outer.R"),
        (dict(inner_controller="lqr"), "lqr"),
        (dict(ctrl_cost_weight=-1), "ctrl_cost_weight"),
        (dict(ctrl_weight=1), "ctrl_weight"),
        (dict(camera_name="top", camera_id=0), "camera"),
        (dict(camera_name="nope"), "camera_name"),
        (dict(default_camera_config={"zoom": 2}), "default_camera_config"),
        (dict(render_mode="ansi"), "render_mode"),
        (dict(scenario="no_such_scenario"), "no_such_scenario"),
    ]
    for kw, what in cases:
        with pytest.raises(ScenarioError, match=what) as err:
            EscortEnv(**{"overrides": SHORT, **kw})
        assert "\n" not in str(err.value)
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    if sys.platform.startswith("linux"):
        with pytest.raises(ScenarioError, match="no display"):
            EscortEnv(render_mode="human", overrides=SHORT)
        assert "human" not in EscortEnv(overrides=SHORT).metadata["render_modes"]
    env = EscortEnv(overrides=SHORT)
    env.reset(seed=0)
    with pytest.raises(ScenarioError, match="expected 10 values"):
        env.step(np.zeros(9))


# ---------------------------------------------------------------- classical policies = the CLI

@pytest.mark.parametrize("scenario, controller, seed, frame_skip", [
    ("paper_case1_2d", "irpd_smc", 0, None),
    ("paper_case2_3d", "apd_smc", 3, None),  # position noise, obstacle
    ("obstacle_path_2d", "pd_smc", 1, 5),  # frame_skip = control_decimation 5
])
def test_force_mode_policy_reproduces_the_cli(scenario, controller, seed, frame_skip):
    overrides = ["duration=0.3", "controller.k=1.5"]
    env = gym.make("nsb_mujoco/EscortPaper-v0", scenario=scenario, overrides=overrides, frame_skip=frame_skip)
    logged = rollout(env, policies.make(controller, env), seed)
    sc = env.unwrapped.scenario
    ours = compute_metrics(logged, R=sc.outer.R, l=sc.outer.l, d=sc.outer.d, order=sc.outer.ring_order,
                           ctrlrange=sc.ctrlrange, dt=sc.control_dt, duration=sc.duration, diverged=False,
                           tolerances=sc.success, robot_radius=sc.robot_radius,
                           obstacle_radii=[o.radius for o in sc.obstacles])
    cli_overrides = overrides + ([] if frame_skip is None else [f"control_decimation={frame_skip}"])
    result = run_scenario(load_scenario(scenario, cli_overrides), controller, seed=seed)
    assert_same_metrics(ours, result.metrics)
    row = result.trajectory.row(0)
    for key in ("q", "q_meas", "q_d", "tau_cmd", "tau_applied"):
        np.testing.assert_allclose(logged[key], row[key], rtol=0, atol=1e-9, err_msg=key)


def test_velocity_mode_nsb_policy_reproduces_the_cli():
    overrides = ["duration=0.3"]
    env = gym.make("nsb_mujoco/EscortPaper3D-v0", overrides=overrides, action_mode="velocity",
                   inner_controller="rpd_smc", velocity_limit=20.0)
    logged = rollout(env, policies.make("nsb", env), 2)
    sc = env.unwrapped.scenario
    ours = compute_metrics(logged, R=sc.outer.R, l=sc.outer.l, d=sc.outer.d, order=sc.outer.ring_order,
                           ctrlrange=sc.ctrlrange, dt=sc.control_dt, duration=sc.duration, diverged=False,
                           tolerances=sc.success, robot_radius=sc.robot_radius,
                           obstacle_radii=[o.radius for o in sc.obstacles])
    assert_same_metrics(ours, run_scenario(load_scenario("paper_case2_3d", overrides), "rpd_smc", seed=2).metrics)


def test_policy_kinds_match_the_action_mode():
    with pytest.raises(ScenarioError, match="action_mode='velocity'"):
        policies.make("nsb", make())
    with pytest.raises(ScenarioError, match="action_mode='force'"):
        policies.make("irpd_smc", make(action_mode="velocity"))
    with pytest.raises(ScenarioError, match="lqr"):
        policies.make("lqr", make())


def test_a_batched_policy_resets_only_the_rows_that_start_over():
    env = make("nsb_mujoco/EscortPaper-v0", scenario="paper_case2_3d")
    obs0, _ = env.reset(seed=0)
    later = obs0.copy()
    for _ in range(5):
        later, *_ = env.step(policies.make("irpd_smc", env)(later))
    single, batched = policies.make("irpd_smc", env), policies.make("irpd_smc", env)
    batched(np.stack([obs0, obs0]))
    single(obs0)
    out = batched(np.stack([later, obs0]))  # row 1 starts a new episode, row 0 goes on
    np.testing.assert_array_equal(out[0], single(later))
    np.testing.assert_array_equal(out[1], policies.make("irpd_smc", env)(obs0))


# ---------------------------------------------------------------- vector envs

@pytest.mark.parametrize("mode", ["sync", "async"])
def test_make_vec_sync_and_async(mode):
    venv = gym.make_vec("nsb_mujoco/EscortPaper3D-v0", num_envs=2, vectorization_mode=mode, overrides=["duration=0.01"])
    obs, info = venv.reset(seed=5)
    assert obs.shape == (2, 1 + 5 * 18 + 3 + 3 + 3 + 6 + 6 + 6) and info["q"].shape == (2, 6, 3)
    actions = np.random.default_rng(0).uniform(-1, 1, (10, 2, 18))
    for a in actions:
        obs, reward, terminated, truncated, info = venv.step(a)
    assert truncated.all() and not terminated.any()
    venv.close()
    single = gym.make("nsb_mujoco/EscortPaper3D-v0", overrides=["duration=0.01"])
    single.reset(seed=6)  # sub-env i is seeded with seed + i
    for a in actions:
        last = single.step(a[1])[0]
    np.testing.assert_array_equal(obs[1], last)


def test_batched_vector_env_rows_equal_single_envs():
    kw = dict(scenario="paper_case2_3d", overrides=["duration=0.02"], reset_noise_scale=0.2)
    venv = EscortVectorEnv(3, **kw)
    assert venv.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP
    actions = np.random.default_rng(1).uniform(-1, 1, (20, 3, 18))
    for seed in (7, None):  # a seeded episode, then an unseeded one
        obs, _ = venv.reset(seed=seed)
        batch = [obs]
        for a in actions:
            obs, reward, terminated, truncated, info = venv.step(a)
            batch.append(obs)
        assert truncated.all() and info["_tracking_error"].all() and info["tracking_error"].shape == (3, 6)
        if seed is not None:
            first = np.array(batch)
    for i in range(3):
        env = EscortEnv(**kw)
        seq = [env.reset(seed=7 + i)[0]]
        for a in actions:
            seq.append(env.step(a[i])[0])
        np.testing.assert_array_equal(np.array(seq), first[:, i])
    with pytest.raises(ScenarioError, match="reset_mask"):
        venv.reset(options={"reset_mask": np.array([True, False, False])})


def test_batched_vector_env_autoresets_a_finished_row():
    venv = EscortVectorEnv(2, "obstacle_path_2d", overrides=["duration=0.02"])
    sc = venv.scenario
    q0 = np.stack([sc.initial_positions] * 2)
    q0[1, 0] = sc.obstacle_positions(0.0)[0] + [0.2, 0.0]  # row 1 collides at once
    venv.reset(seed=0, options={"initial_positions": q0})
    obs, reward, terminated, truncated, _ = venv.step(np.zeros((2, 10)))
    assert terminated.tolist() == [False, True] and reward[1] < -100
    # the next step starts row 1 again (from the scenario's positions: reset options are not reused)
    obs, reward, terminated, truncated, info = venv.step(np.ones((2, 10)))
    parts = venv.split_observation(obs)
    assert parts["time"][:, 0].tolist() == [0.002, 0.0] and reward[1] == 0.0
    assert not terminated.any() and not truncated.any() and not info["collision"][1]
    np.testing.assert_array_equal(info["q"][1], sc.initial_positions)
    assert np.all(info["tau_cmd"][1] == 0.0) and np.all(info["tau_cmd"][0] == 100.0)
    for _ in range(18):
        obs, reward, terminated, truncated, _ = venv.step(np.zeros((2, 10)))
    assert truncated.tolist() == [True, False]
    for _ in range(2):
        obs, reward, terminated, truncated, _ = venv.step(np.zeros((2, 10)))
    assert truncated.tolist() == [False, True] and venv.split_observation(obs)["time"][0, 0] == 0.001


# ---------------------------------------------------------------- PettingZoo

def test_pettingzoo_parallel_api_and_seed_tests():
    pytest.importorskip("pettingzoo")
    from pettingzoo.test import parallel_api_test, parallel_seed_test

    from nsb_mujoco.envs.pettingzoo import EscortParallelEnv

    for kw in (dict(scenario="paper_case2_3d", overrides=SHORT),
               dict(scenario="obstacle_path_2d", overrides=SHORT, action_mode="velocity", shared_reward=False)):
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            parallel_api_test(EscortParallelEnv(**kw), num_cycles=100)
            parallel_seed_test(lambda: EscortParallelEnv(**kw))


def test_pettingzoo_agents_see_their_own_part():
    pytest.importorskip("pettingzoo")
    from nsb_mujoco.envs.pettingzoo import EscortParallelEnv

    env = EscortParallelEnv(scenario="paper_case2_3d", overrides=SHORT, shared_reward=False)
    obs, infos = env.reset(seed=0)
    assert env.agents == [f"robot_{i}" for i in range(6)]
    parts = env.env.split_observation(env.state())
    st = env.observation_structure
    for i, agent in enumerate(env.agents):
        o = obs[agent]
        assert o in env.observation_space(agent)
        np.testing.assert_array_equal(o[st["q"]], parts["q"][i])
        np.testing.assert_array_equal(o[st["q_d"]], parts["q_d"][i])
        np.testing.assert_array_equal(o[st["others_q"]].reshape(5, 3), np.delete(parts["q"], i, axis=0))
    # robot 2 pushes along +x alone: only its own action reaches its actuators
    actions = {agent: np.zeros(3) for agent in env.agents}
    actions["robot_2"] = np.array([0.3, 0.0, 0.0])
    obs, rewards, terms, truncs, infos = env.step(actions)
    assert infos["robot_2"]["tau_cmd"] == pytest.approx([30.0, 0.0, 0.0])
    assert np.all(infos["robot_0"]["tau_cmd"] == 0)
    # own rewards (shared_reward=False) differ between robots and average to the team reward
    team = sum(infos["robot_0"][k] for k in ("reward_radius", "reward_spacing", "reward_tracking", "reward_ctrl",
                                            "reward_obstacle", "reward_termination"))
    assert len(set(rewards.values())) == 6 and np.mean(list(rewards.values())) == pytest.approx(team)


def test_pettingzoo_infos_are_the_envs_info_split_per_robot():
    """Each agent's info is the team's entries and its own entries of the env's info, step for step (past an
    info block's end), and what a step returned stays as it was after later steps."""
    pytest.importorskip("pettingzoo")
    from nsb_mujoco.envs.escort import INFO_BLOCK, PER_ROBOT_INFO, EscortEnv
    from nsb_mujoco.envs.pettingzoo import EscortParallelEnv

    pz = EscortParallelEnv(scenario="paper_case2_3d", overrides=["duration=1"])
    twin = EscortEnv(scenario="paper_case2_3d", overrides=["duration=1"])
    _, pz_infos = pz.reset(seed=3)
    _, info = twin.reset(seed=3)
    rng = np.random.default_rng(0)
    held = []
    for step in range(INFO_BLOCK + 5):
        if step:
            action = rng.uniform(-1, 1, (6, 3))
            *_, pz_infos = pz.step(dict(zip(pz.agents, action)))
            *_, info = twin.step(action.reshape(-1))
        for i, agent in enumerate(pz.possible_agents):
            own = pz_infos[agent]
            assert set(own) == set(info)
            for key, value in info.items():
                expected = value[i] if key in PER_ROBOT_INFO else value
                np.testing.assert_array_equal(own[key], expected, err_msg=f"{agent} {key} at step {step}")
        if step in (1, INFO_BLOCK - 1):
            held.append(({agent: {k: np.copy(v) for k, v in own.items()} for agent, own in pz_infos.items()},
                         pz_infos))
    for copied, returned in held:  # later steps (and a new info block) left the returned values alone
        for agent, own in returned.items():
            for key, value in own.items():
                np.testing.assert_array_equal(value, copied[agent][key])


# ---------------------------------------------------------------- rendering

def test_rgb_array_frames_change_between_steps():
    from nsb_mujoco.render import RenderError

    for env_id in ("nsb_mujoco/EscortPaper2D-v0", "nsb_mujoco/EscortPaper3D-v0"):
        env = make(env_id, render_mode="rgb_array", width=96, height=72)
        env.reset(seed=0)
        try:
            first = env.render()
        except RenderError as err:  # no OpenGL on this machine
            pytest.skip(str(err))
        assert first.shape == (72, 96, 3) and first.dtype == np.uint8
        for _ in range(40):
            env.step(env.action_space.high)
        second = env.render()
        assert second.shape == first.shape and (second != first).any()
        env.close()
    # a free camera set by default_camera_config
    env = make(render_mode="rgb_array", width=64, height=48, default_camera_config={"distance": 60.0})
    env.reset(seed=0)
    assert env.render().shape == (48, 64, 3)
    assert env.unwrapped.frames.renderer().camera.distance == 60.0
    env.close()


def test_pettingzoo_aec_entry_points_max_cycles_and_render_tests_pass():
    """env() / raw_env() (the AEC form), max_cycles as PettingZoo's convention, render_test headless (human
    is listed only where a window can open)."""
    pytest.importorskip("pettingzoo")
    from pettingzoo.test import api_test, max_cycles_test, render_test, seed_test

    from nsb_mujoco.envs import pettingzoo as pz

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        api_test(pz.env(scenario="paper_case1_2d", overrides=SHORT), num_cycles=50)
        seed_test(lambda: pz.env(scenario="paper_case2_3d", overrides=SHORT), num_cycles=20)
    max_cycles_test(pz)
    assert pz.parallel_env(max_cycles=7).max_cycles == 7
    kw = dict(scenario="paper_case1_2d", overrides=["duration=0.05"], width=64, height=48)
    if not pz.human_possible():
        with pytest.warns(UserWarning, match="render_mode='human' without a display"):
            assert pz.parallel_env(render_mode="human", **kw).render() is None
        assert pz.parallel_env(**kw).metadata["render_modes"] == ["rgb_array"]
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*render_mode='human' without a display")
        render_test(lambda render_mode=None: pz.env(render_mode=render_mode, **kw))
    assert pz.raw_env(overrides=SHORT).unwrapped.possible_agents == [f"robot_{i}" for i in range(5)]


def test_pettingzoo_refuses_a_partial_action_dict_and_a_step_after_the_end():
    pytest.importorskip("pettingzoo")
    from nsb_mujoco.envs.pettingzoo import parallel_env

    env = parallel_env(max_cycles=2)
    with pytest.raises(ScenarioError, match=r"step\(\): the episode has ended \(or never began\)"):
        env.step({})
    env.reset(seed=0)
    act = {agent: np.zeros(2) for agent in env.agents}
    with pytest.raises(ScenarioError, match="actions: no action for robot_4"):
        env.step({a: v for a, v in act.items() if a != "robot_4"})
    with pytest.raises(ScenarioError, match=r"actions\['robot_0'\]: expected 2 real numbers"):
        env.step({**act, "robot_0": np.zeros(3)})
    env.step(act)
    *_, truncations, _ = env.step(act)
    assert all(truncations.values()) and env.agents == []
    with pytest.raises(ScenarioError, match="the episode has ended"):
        env.step(act)


def test_record_episodes_streams_frames_at_its_fps_into_one_video(tmp_path):
    import imageio.v3 as iio

    from nsb_mujoco.envs import RecordEpisodes

    env = RecordEpisodes(gym.make("nsb_mujoco/EscortPaper2D-v0", overrides=["duration=0.5"], render_mode="rgb_array",
                                  width=64, height=48), tmp_path / "ep.mp4", fps=20)
    for seed in (0, 1):  # two episodes of 0.5 s at 20 frames per simulated second: 11 frames each
        env.reset(seed=seed)
        done = False
        while not done:
            *_, terminated, truncated, _ = env.step(np.zeros(10))
            done = terminated or truncated
    assert env.frames_written == 22 and not (tmp_path / "ep.mp4").exists()  # a partial file until close
    env.close()
    frames = np.stack(list(iio.imiter(tmp_path / "ep.mp4")))
    assert frames.shape == (22, 48, 64, 3) and frames.std() > 0
    assert not list(tmp_path.glob(".*"))
    with pytest.raises(ScenarioError, match="render_mode must be 'rgb_array'"):
        RecordEpisodes(gym.make("nsb_mujoco/EscortPaper2D-v0"), tmp_path / "x.mp4")


def test_residual_mode_adds_the_scaled_action_to_the_classical_force():
    """A zero residual is the classical run (IRPD-SMC through the env = simulate); a residual of a = 1 on one
    axis adds residual_scale × 100 N to that axis's command at that step."""
    from nsb_mujoco.scenario import load_scenario
    from nsb_mujoco.sim import simulate

    env = gym.make("nsb_mujoco/EscortPaper2D-v0", action_mode="residual", overrides=["duration=0.2"]).unwrapped
    env.reset(seed=0)
    taus = [env.step(np.zeros(10))[4]["tau_cmd"].copy() for _ in range(200)]
    classical = simulate(load_scenario("paper_case1_2d"), "irpd_smc", duration=0.2)
    np.testing.assert_array_equal(np.array(taus), classical.tau_cmd[0])
    env.reset(seed=0)
    push = np.zeros(10)
    push[3] = 1.0  # robot 1, y
    tau = env.step(push)[4]["tau_cmd"]
    expected = classical.tau_cmd[0, 0].copy()
    expected[1, 1] += 0.2 * 100.0
    np.testing.assert_allclose(tau, expected, rtol=0, atol=1e-12)
    assert env.action_space.shape == (10,) and env.core.physical_action(np.ones(10)).max() == 20.0
    with pytest.raises(ScenarioError, match="residual_scale"):
        gym.make("nsb_mujoco/EscortPaper2D-v0", action_mode="residual", residual_scale=0)


def test_run_stages_gives_the_drivers_entry_point_its_own_types_whatever_it_is_given():
    """A loop calls its driver's compiled entry point without numba's dispatch (sim.drive.driver), which would
    misread an action or rows of another dtype or layout: run_stages converts them first. An env's loop, where
    the action is the step's forces: each kind of input commands the same forces as the float64 vector."""
    from nsb_mujoco.sim import stages

    env = make(overrides=SHORT).unwrapped
    core = env.core
    size = core.n * core.p
    action = (np.arange(size) - size // 2) / 16.0  # exact in float32 too

    def commanded(rows, given):
        env.reset(seed=0)
        core.loop.run_stages(stages.COMMAND_STAGE, stages.STAGES - stages.COMMAND_STAGE, rows=rows, action=given)
        return core.loop.state.axes["tau"][0].copy()

    expected = core.physical_action(action)[0]
    assert np.abs(expected).max() > 0 and np.allclose(commanded(None, action), expected)
    for rows, given in [(None, action.astype(np.float32)), (None, list(action)), (None, np.repeat(action, 2)[::2]),
                        (None, action.reshape(1, size)), ([0], action), (np.zeros(1, dtype=np.int32), action),
                        (np.zeros(2, dtype=np.int64)[::2], action)]:
        assert np.array_equal(commanded(rows, given), commanded(None, action)), (rows, type(given))


def test_observe_writes_the_parts_of_the_layout_table_in_its_order():
    """core.tasks.escort.OBSERVATION is the layout: observe() (compiled) writes each part where the table puts it, a
    position part relative to the target exactly when the table says so, each part in its units; the reference is
    the step's, or in velocity mode what the NSB layer would command from here."""
    from nsb_mujoco.core.outer import Ring, TaskErrors
    from nsb_mujoco.core.records import records
    from nsb_mujoco.core.tasks import TASK_PARAMS, part_shape
    from nsb_mujoco.core.tasks.base import Command, RowStep
    from nsb_mujoco.core.tasks.escort import OBSERVATION, observe

    n, p, m = 3, 2, 2
    value = {part.name: 10.0 * (k + 1) for k, part in enumerate(OBSERVATION)}  # each part its own constant
    full = {part.name: np.full(part_shape(part, n, p, m), value[part.name]) for part in OBSERVATION}
    other = np.full((n, p), -7.0)  # what the other mode's reference holds
    errors = TaskErrors(full["obstacle_error"], full["ring_error"], full["radius_error"])
    size = sum(int(np.prod(part_shape(part, n, p, m))) for part in OBSERVATION)
    low, high = np.full(size, -1e9), np.full(size, 1e9)
    for relative in (0, 1):
        for velocity in (0, 1):
            references = [full["q_d"], full["qdot_d"], full["qddot_d"]]
            given, nsb = (references, [other] * 3) if not velocity else ([other] * 3, references)
            step = RowStep(0, value["time"], 0.02, other, other, full["q"], full["qdot"], *given, *nsb, other,
                           Command(other, other, other), other, other, np.zeros(n), full["target"], full["target_velocity"], full["obstacles"],
                           Ring(np.arange(n), np.ones(n), 1.0), 1.0, errors, False)
            params = records(TASK_PARAMS, length_unit=2.0, time_unit=3.0, relative=relative, velocity_mode=velocity)[0]
            obs = np.zeros(size)
            observe(obs, params, step, low, high)
            at = 0
            for part in OBSERVATION:
                width = int(np.prod(part_shape(part, n, p, m)))
                shift = value["target"] if relative and part.relative else 0.0
                scale = {"s": 3.0, "m²": 4.0}.get(part.unit, 2.0)  # time in time_unit, squared lengths in length_unit²
                np.testing.assert_allclose(obs[at:at + width], (value[part.name] - shift) / scale,
                                           err_msg=f"{part.name}, velocity mode {velocity}")
                at += width
            assert at == size
