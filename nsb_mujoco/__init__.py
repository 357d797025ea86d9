"""nsb-mujoco: coordinated multi-robot tracking (NSB outer layer + IRPD-SMC and baselines) on MuJoCo."""

__version__ = "0.1.0"

from .errors import ScenarioError  # noqa: E402
from .scenario import load_scenario  # noqa: E402

__all__ = ["ScenarioError", "load_scenario", "__version__"]
