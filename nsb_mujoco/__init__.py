"""nsb-mujoco: coordinated multi-robot tracking (NSB outer layer + IRPD-SMC and baselines) on MuJoCo."""

__version__ = "0.1.0"

from .errors import ScenarioError  # noqa: E402
from .scenario import load_scenario  # noqa: E402

__all__ = ["ScenarioError", "load_scenario", "__version__"]

# Gymnasium ids (nsb_mujoco/envs/escort.py); max_episode_steps = duration / control period of the
# default scenario (tests/test_env.py checks them against the scenario files). Each id's
# vector_entry_point is the batched EscortVectorEnv (nsb_mujoco/envs/vector.py, per-env autoreset):
# gym.make_vec(id, num_envs, vectorization_mode="vector_entry_point")
# v1: the learner's defaults (20 ms control, 1,000-step episodes, drawn starts, normalised float32
# observations, a reward in [-10, 0]); EscortEnv's docstring gives the version history.
V1 = {"normalize_observation": True, "reward_bound": 10.0, "dtype": "float32", "terminate_on_collision": False,
      "absorb_divergence": True}
ENV_IDS = {
    "nsb_mujoco/Escort2D-v0": ({"scenario": "paper_case1_2d"}, 80_000),
    "nsb_mujoco/Escort3D-v0": ({"scenario": "paper_case2_3d"}, 200_000),
    "nsb_mujoco/Escort-v0": ({}, None),  # takes scenario=; the env truncates at its duration itself
    "nsb_mujoco/Escort2D-v1": ({"scenario": "escort_2d_v1", **V1}, 1_000),
    "nsb_mujoco/Escort3D-v1": ({"scenario": "escort_3d_v1", **V1}, 1_000),
    "nsb_mujoco/Escort-v1": ({"scenario": "escort_obstacle_v1", **V1}, 1_000),  # takes scenario=
}


def _register_envs() -> None:
    try:
        from gymnasium.envs.registration import register, registry
    except ImportError:  # pragma: no cover - gymnasium is a dependency
        return
    for env_id, (kwargs, steps) in ENV_IDS.items():
        if env_id not in registry:
            register(id=env_id, entry_point="nsb_mujoco.envs.escort:EscortEnv",
                     vector_entry_point="nsb_mujoco.envs.vector:EscortVectorEnv", kwargs=kwargs,
                     max_episode_steps=steps)


_register_envs()
