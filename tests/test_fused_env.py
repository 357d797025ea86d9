"""The compiled env step (nsb_mujoco.fused_env) returns what the step-by-step EscortCore.step returns."""

import numpy as np
import pytest

from nsb_mujoco import fused_env, kernels
from nsb_mujoco.env import EscortEnv
from nsb_mujoco.vector_env import EscortVectorEnv

pytestmark = pytest.mark.skipif(not kernels.AVAILABLE, reason="numba not installed")


def pair(cls, *args, **kw):
    fast, slow = cls(*args, **kw), cls(*args, **kw)
    assert fast.core._compiled is not None
    slow.core._compiled = None  # the step-by-step path
    return fast, slow


def assert_same(a, b, where):
    if isinstance(b, tuple):
        assert isinstance(a, tuple) and len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            assert_same(x, y, f"{where} [{i}]")
    elif isinstance(b, dict):
        assert a.keys() == b.keys(), where
        for key in b:
            assert_same(a[key], b[key], f"{where} {key}")
    elif isinstance(b, np.ndarray):
        assert isinstance(a, np.ndarray) and a.dtype == b.dtype, where
        np.testing.assert_array_equal(a, b, err_msg=where)
    else:
        assert type(a) is type(b) and a == b, where


def run_both(fast, slow, steps, seed, scale=0.3):
    assert_same(fast.reset(seed=seed), slow.reset(seed=seed), "reset")
    rng = np.random.default_rng(seed)
    for k in range(steps):
        action = rng.uniform(-1, 1, fast.action_space.shape) * scale
        assert_same(fast.step(action), slow.step(action), f"step {k}")


@pytest.mark.parametrize("scenario, frame_skip, overrides", [
    ("paper_case1_2d", None, []),
    ("paper_case2_3d", None, []),  # 3D, position noise, an obstacle
    ("obstacle_path_2d", 5, ["disturbance=[{kind: gaussian, mean: 0.1, std: 0.5}]"]),  # decimation, gaussian τ^d
])
def test_the_compiled_env_step_is_the_step_by_step_one(scenario, frame_skip, overrides):
    """Through truncation at 0.05 s and the frozen steps after it."""
    fast, slow = pair(EscortEnv, scenario=scenario, frame_skip=frame_skip, overrides=["duration=0.05"] + overrides)
    run_both(fast, slow, 60 if frame_skip is None else 15, seed=3)
    assert fast.core.truncated.all()


def test_divergence_and_collision_end_episodes_as_step_by_step():
    fast, slow = pair(EscortEnv, scenario="paper_case1_2d", overrides=["divergence.velocity=0.4"])
    run_both(fast, slow, 40, seed=1, scale=1.0)
    assert fast.core.terminated.all() and fast.core.loop.diverged_reason[0].startswith("velocity of robot")
    # robot 0 starts 0.5 m from an obstacle's centre: inside its radius plus the robot's
    fast, slow = pair(EscortEnv, scenario="obstacle_path_2d", overrides=["obstacles.0.motion.start=[5, 9.6]"])
    run_both(fast, slow, 5, seed=2)
    assert fast.core.terminated.all() and not fast.core.loop.diverged_step[0] >= 0


def test_the_vector_env_leaves_the_compiled_step_for_a_restart_and_comes_back():
    """The autoreset steps go step by step (a row restart), the others compiled: the random streams and
    the state pass between the two paths as one."""
    fast, slow = pair(EscortVectorEnv, 3, scenario="paper_case2_3d", overrides=["duration=0.02"],
                      reset_noise_scale=0.1)
    calls = []
    kernel = fused_env._env_step
    fused_env._env_step = lambda *args: (calls.append(1), kernel(*args))[1]
    try:
        run_both(fast, slow, 50, seed=4)
    finally:
        fused_env._env_step = kernel
    assert 0 < len(calls) < 50  # both paths ran


def test_a_row_restart_right_after_a_compiled_step():
    """EscortCore.step with a restart right after a compiled step (nothing asked for core.s between)."""
    from nsb_mujoco.env import EscortCore

    cores = [EscortCore(2, "paper_case2_3d", overrides=["duration=0.05"]) for _ in range(2)]
    cores[1]._compiled = None
    rng = np.random.default_rng(0)
    outs = [[], []]
    actions = rng.uniform(-0.3, 0.3, (8, 2, 18))
    for core, out in zip(cores, outs):
        out.append(core.reset([1, 2]))
        for k, a in enumerate(actions):
            out.append(core.step(a, restart=([0], [5], None) if k == 3 else None))
    assert_same(tuple(outs[0]), tuple(outs[1]), "core")


def test_what_the_compiled_env_step_does_not_cover():
    assert fused_env.unsupported(EscortEnv(action_mode="velocity").core) == "velocity mode"
    faulty = EscortEnv(overrides=["faults=[{kind: actuator_failure, robots: [0], start: 0.01}]"])
    assert faulty.core._compiled is None
