"""Classical policies for the Gymnasium env: the paper's controllers as callables obs → action.

``make("irpd_smc", env)`` (or ``rpd_smc``, ``pd_smc``, ``apd_smc``, ``asmc``, ``module:Class``)
is a force-mode policy: the inner controller, with the scenario's controller options and its
own state, computes the forces from what the observation holds (measured ``q, qdot`` and the
NSB reference ``q_d, qdot_d, qddot_d`` of this step). Rolled in the env it reproduces
``nsb-mujoco run`` on the same scenario and seed. ``make("nsb", env)`` is a velocity-mode
policy: the NSB layer's velocity, which the observation carries, so that velocity mode with
this policy is the classical closed loop again.

A policy resets its controller state at the start of an episode (an observation with
``time == 0``) and on ``policy.reset(rows=None)`` (None: every row); it takes one observation (D,)
or a batch (B, D). In a batch, rows whose ``time`` is 0 start over and the others keep their
state (the controller's ``reset(rows)``), so that one policy drives a vector env with per-env
autoreset: each env's episodes are those of a single env with the same seeds.
"""

from __future__ import annotations

import numpy as np

from ..core.controllers import CONTROLLERS, CompiledController, ControlInput, make_scenario_controller
from ..core.controllers.base import read_only, step_time
from ..errors import ScenarioError
from .core import physical_parts, split_observation

POLICIES = (*CONTROLLERS, "nsb")


def _env_description(env) -> dict:
    """What a policy needs from the env's definition (not its state): scenario, spaces, units."""
    from .core import EscortCore
    from .escort import EscortEnv

    base = getattr(env, "unwrapped", env)
    if isinstance(base, EscortEnv):
        base = base.core
    if not isinstance(base, EscortCore):
        core = getattr(base, "core", None)
        if isinstance(core, EscortCore):  # EscortVectorEnv, EscortParallelEnv
            base = core
        elif hasattr(env, "get_attr"):  # gymnasium's SyncVectorEnv / AsyncVectorEnv of EscortEnv
            (base,) = env.get_attr("core")[:1]
        else:
            raise ScenarioError(f"policy: expected an nsb_mujoco escort env, got {type(env).__name__}")
    return {"scenario": base.scenario, "structure": base.observation_structure, "shapes": base.observation_shapes,
            "action_mode": base.action_mode, "scale": base.action_scale, "offset": base.action_offset,
            "dt": base.dt, "n": base.n, "p": base.p, "units": base.observation_units,
            "layout": base.task.observation}


def make(name: str, env, **options):
    """A classical policy for ``env``; ``options`` override the scenario's controller options."""
    if not isinstance(name, str):
        raise ScenarioError(f"policy: expected a name ({', '.join(POLICIES)}) or module:Class, got {name!r}")
    desc = _env_description(env)
    if name == "nsb":
        if desc["action_mode"] != "velocity":
            raise ScenarioError("policy 'nsb' gives desired velocities: make the env with action_mode='velocity'")
        return NSBPolicy(desc)
    if desc["action_mode"] != "force":
        raise ScenarioError(f"policy {name!r} gives forces: make the env with action_mode='force' "
                            "(in velocity mode the inner controller is the env's inner_controller; use 'nsb')")
    return ControllerPolicy(name, desc, options)


class _Policy:
    def __init__(self, desc: dict):
        self.desc = desc
        self.structure, self.shapes = desc["structure"], desc["shapes"]
        self.scale, self.offset = desc["scale"], desc["offset"]

    def _parts(self, obs):
        """Whether obs is a batch, its rows, and the named parts in physical units (the observation's own
        units undone: a normalised observation gives the same numbers)."""
        obs = np.asarray(obs, dtype=np.float64)
        batched = obs.ndim == 2
        obs = obs if batched else obs[None]
        parts = physical_parts(split_observation(obs, self.structure, self.shapes), self.desc["units"],
                               self.desc["layout"])
        return batched, obs.shape[0], parts.__getitem__

    def _action(self, physical, batched):
        a = (physical.reshape(physical.shape[0], -1) - self.offset) / self.scale
        return a if batched else a[0]

    def reset(self, rows=None) -> None:
        """Batch rows ``rows`` (None: every row) start over: a policy without state has nothing to do."""


class NSBPolicy(_Policy):
    """Velocity mode: the NSB layer's desired velocity from the observation."""

    name = "nsb"

    def __call__(self, obs):
        batched, _, get = self._parts(obs)
        return self._action(get("qdot_d"), batched)


class ControllerPolicy(_Policy):
    """Force mode: an inner controller (own state, B rows) on the observation's measurements and reference."""

    def __init__(self, name: str, desc: dict, options: dict):
        super().__init__(desc)
        sc = desc["scenario"]
        self.controller = make_scenario_controller(name, sc.controller, sc.source, options or None)
        if isinstance(self.controller, CompiledController):
            self.controller.set_actuator_range(sc.ctrlrange)  # for anti_windup: conditional
        self.name = getattr(self.controller, "name", name)
        self._B = None

    def reset(self, rows=None) -> None:
        """Batch rows ``rows`` (None: every row, and the batch's size is taken again from the next observation)
        start over: the controller's ``reset(rows)``."""
        if rows is None or self._B is None:
            self._B = None
        else:
            self.controller.reset(rows)

    def __call__(self, obs):
        batched, B, get = self._parts(obs)
        t = get("time")[:, 0]
        start = t == 0.0
        if self._B != B:
            self.controller.setup(B, self.desc["n"], self.desc["p"], self.desc["dt"])
            self._B = B
        elif start.all():
            self.controller.reset()
        elif start.any():  # e.g. the envs of a vector env that autoreset at this step
            self.controller.reset(np.flatnonzero(start))
        x = read_only(ControlInput(step_time(t), get("q"), get("qdot"), get("q_d"), get("qdot_d"), get("qddot_d"),
                                   get("target"), get("target_velocity")))
        return self._action(np.asarray(self.controller(x), dtype=np.float64), batched)

