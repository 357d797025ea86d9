"""The Gymnasium and PettingZoo faces: the escort env (``EscortEnv``), its batched vector env, the classical
controllers as policies, and ``RecordEpisodes`` (an env's episodes to a video file, frames streamed).
``import nsb_mujoco`` registers the ids; PettingZoo is an optional extra (``nsb_mujoco.envs.pettingzoo``)."""

from . import policies
from .core import EscortCore
from .escort import EscortEnv
from .vector import EscortVectorEnv
from .video import RecordEpisodes

__all__ = ["EscortCore", "EscortEnv", "EscortVectorEnv", "RecordEpisodes", "policies"]
