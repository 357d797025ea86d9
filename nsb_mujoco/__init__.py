"""nsb-mujoco: coordinated multi-robot tracking (NSB outer layer + IRPD-SMC and baselines) on MuJoCo."""

__version__ = "0.1.0"

import sys  # noqa: E402

from .errors import ScenarioError  # noqa: E402

__all__ = ["ScenarioError", "load_scenario", "__version__"]


def __getattr__(name):
    """``nsb_mujoco.load_scenario``, imported on first use: importing the package (and ``nsb-mujoco --version``)
    loads none of numpy, numba, MuJoCo or Gymnasium."""
    if name == "load_scenario":
        from .scenario import load_scenario

        return load_scenario
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

# Gymnasium ids (nsb_mujoco/envs/escort.py); max_episode_steps = duration / control period of the
# default scenario (tests/test_env.py checks them against the scenario files). Each id's
# vector_entry_point is the batched EscortVectorEnv (nsb_mujoco/envs/vector.py, per-env autoreset):
# gym.make_vec(id, num_envs, vectorization_mode="vector_entry_point")
# An env's name is its task and its version that task's revision (Gymnasium reads a higher version of a name as
# the newer form of the same task): EscortPaper* is the paper's episode (control research), Escort* the learning
# task; a change that can move results makes the next version of the same name, a new task a new name.
# v1 of the learning task: 20 ms control, 1,000-step episodes, drawn starts, normalised float32 observations, a
# reward in [-10, 0]; EscortEnv's docstring gives the version history.
V1 = {"normalize_observation": True, "reward_bound": 10.0, "dtype": "float32", "terminate_on_collision": False,
      "absorb_divergence": True}
ENV_IDS = {
    "nsb_mujoco/EscortPaper2D-v0": ({"scenario": "paper_case1_2d"}, 80_000),
    "nsb_mujoco/EscortPaper3D-v0": ({"scenario": "paper_case2_3d"}, 200_000),
    "nsb_mujoco/EscortPaper-v0": ({}, None),  # takes scenario=; the env truncates at its duration itself
    "nsb_mujoco/Escort2D-v1": ({"scenario": "escort_2d_v1", **V1}, 1_000),
    "nsb_mujoco/Escort3D-v1": ({"scenario": "escort_3d_v1", **V1}, 1_000),
    "nsb_mujoco/Escort-v1": ({"scenario": "escort_obstacle_v1", **V1}, 1_000),  # takes scenario=
    # the tracking task (nsb_mujoco/core/tasks/tracking.py): follow the NSB reference, on v1's episodes
    "nsb_mujoco/EscortTracking2D-v0": ({"scenario": "escort_2d_v1", "task": "tracking", **V1}, 1_000),
    # the follow task (nsb_mujoco/core/tasks/follow.py): the inner layer's job posed for a learner in force mode;
    # its reward is positive, so an episode ends where it fails (no absorbed divergence)
    "nsb_mujoco/EscortFollow2D-v0": ({"scenario": "escort_2d_v1", "task": "follow", "normalize_observation": True,
                                      "dtype": "float32", "terminate_on_collision": False}, 1_000),
}
# the ids of the paper's episodes before they had a name of their own (Gymnasium took each for an out-of-date v1):
# kept for one release, each makes its replacement's env after one DeprecationWarning (nsb_mujoco/envs/renamed.py)
RENAMED_IDS = {
    "nsb_mujoco/Escort2D-v0": "nsb_mujoco/EscortPaper2D-v0",
    "nsb_mujoco/Escort3D-v0": "nsb_mujoco/EscortPaper3D-v0",
    "nsb_mujoco/Escort-v0": "nsb_mujoco/EscortPaper-v0",
}


def _register_envs() -> None:
    try:
        from gymnasium.envs.registration import register, registry
    except ImportError:  # pragma: no cover - gymnasium is a dependency
        return
    import re
    import sys
    import warnings

    for env_id, (kwargs, steps) in ENV_IDS.items():
        if env_id not in registry:
            register(id=env_id, entry_point="nsb_mujoco.envs.escort:EscortEnv",
                     vector_entry_point="nsb_mujoco.envs.vector:EscortVectorEnv", kwargs=kwargs,
                     max_episode_steps=steps)
    for old, new in RENAMED_IDS.items():
        if old not in registry:
            attr = old.split("/")[1].replace("-", "_")  # nsb_mujoco/Escort2D-v0 -> Escort2D_v0
            register(id=old, entry_point=f"nsb_mujoco.envs.renamed:{attr}",
                     vector_entry_point=f"nsb_mujoco.envs.renamed:{attr}_vector", kwargs=ENV_IDS[new][0],
                     max_episode_steps=ENV_IDS[new][1])
        # Gymnasium's own note on an old id ("out of date, consider upgrading to v1") names the learning task,
        # another task: the one warning an old id gives is ours, naming its replacement
        warnings.filterwarnings("ignore", message=rf".*The environment {re.escape(old)} is out of date",
                                category=DeprecationWarning)
    if not sys.warnoptions:  # shown by default (Python hides a DeprecationWarning raised outside __main__), once
        warnings.filterwarnings("default", message=r"nsb_mujoco/\S+ is deprecated", category=DeprecationWarning)


class _RegisterAfterGymnasium:
    """A finder on ``sys.meta_path`` that waits for ``import gymnasium`` and registers the ids once Gymnasium has
    loaded (then leaves ``sys.meta_path``): ``import nsb_mujoco`` registers them whichever of the two a program
    imports first, without importing Gymnasium itself (the command line does not need it)."""

    def find_spec(self, name, path=None, target=None):
        if name != "gymnasium":
            return None
        import importlib.util

        sys.meta_path.remove(self)
        spec = importlib.util.find_spec(name)
        if spec is not None and spec.loader is not None and hasattr(spec.loader, "exec_module"):
            spec.loader = _ThenRegister(spec.loader)
        return spec


class _ThenRegister:
    """Gymnasium's own loader, then the ids registered."""

    def __init__(self, loader):
        self.loader = loader

    def create_module(self, spec):
        return self.loader.create_module(spec)

    def exec_module(self, module):
        self.loader.exec_module(module)
        _register_envs()

    def __getattr__(self, name):  # the rest of the loader's interface (get_resource_reader, is_package, ...)
        return getattr(self.loader, name)


if "gymnasium" in sys.modules:
    _register_envs()
elif not any(isinstance(finder, _RegisterAfterGymnasium) for finder in sys.meta_path):
    sys.meta_path.insert(0, _RegisterAfterGymnasium())
