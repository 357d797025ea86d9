"""The Gymnasium ids renamed so that no version of another task supersedes them (``nsb_mujoco.RENAMED_IDS``):
each old id still makes its replacement's env (and vector env), after one ``DeprecationWarning`` that names the
replacement. Kept for one release."""

from __future__ import annotations

import sys
import warnings

from .. import RENAMED_IDS


def warn_renamed(old_id: str) -> None:
    """The one warning of an old id, attributed to the first caller outside nsb_mujoco and Gymnasium (the line
    that made the env), so that Python's filters show it once per place."""
    level, frame = 1, sys._getframe(0)
    while frame is not None and frame.f_globals.get("__name__", "").split(".")[0] in ("nsb_mujoco", "gymnasium"):
        level, frame = level + 1, frame.f_back
    new_id = RENAMED_IDS[old_id]
    warnings.warn(f"{old_id} is deprecated: use {new_id}, the same episode under the name of its own task "
                  f"(Gymnasium read the old id as an out-of-date version of the learning task "
                  f"{old_id.replace('-v0', '-v1')}); the old id is kept for one release", DeprecationWarning,
                  stacklevel=level)


def _renamed(old_id: str):
    """The env and the vector env entry points of an old id."""
    def env(**kwargs):
        from .escort import EscortEnv

        warn_renamed(old_id)
        return EscortEnv(**kwargs)

    def vector(**kwargs):
        from .vector import EscortVectorEnv

        warn_renamed(old_id)
        return EscortVectorEnv(**kwargs)

    return env, vector


# the entry points the registry names (nsb_mujoco/__init__.py: the id's name with "-" as "_")
Escort2D_v0, Escort2D_v0_vector = _renamed("nsb_mujoco/Escort2D-v0")
Escort3D_v0, Escort3D_v0_vector = _renamed("nsb_mujoco/Escort3D-v0")
Escort_v0, Escort_v0_vector = _renamed("nsb_mujoco/Escort-v0")
