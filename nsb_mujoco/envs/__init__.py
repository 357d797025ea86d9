"""The Gymnasium and PettingZoo faces: the escort env (``EscortEnv``), its batched vector env, the classical
controllers as policies. ``import nsb_mujoco`` registers the ids; PettingZoo is an optional extra
(``nsb_mujoco.envs.pettingzoo``)."""

from . import policies
from .escort import EscortCore, EscortEnv
from .vector import EscortVectorEnv

__all__ = ["EscortCore", "EscortEnv", "EscortVectorEnv", "policies"]
