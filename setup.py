"""The packages of nsb-mujoco (pyproject.toml has everything else): nsb_mujoco and every subpackage by
discovery, and the top-level folders assets/ (MJCF) and scenarios/ (YAML) installed as the data packages
nsb_mujoco.assets and nsb_mujoco.scenarios."""

from setuptools import find_packages, setup

DATA_PACKAGES = {"nsb_mujoco.assets": "assets", "nsb_mujoco.scenarios": "scenarios"}

setup(packages=find_packages(include=["nsb_mujoco", "nsb_mujoco.*"]) + list(DATA_PACKAGES), package_dir=DATA_PACKAGES)
