"""The inner-layer controller protocol and what every controller shares.

A controller turns the tracking error into commanded actuator forces, for a whole
batch at once. Any object with these two methods is a controller:

    class MyController:
        name = "my_controller"
        def reset(self, batch: int, n: int, p: int, dt: float) -> None:
            ...  # allocate state (B, n, ...) ; dt is the control period (s)
        def __call__(self, x: ControlInput) -> np.ndarray:
            ...  # return the commanded force (B, n, p); may advance internal state by dt

``ControlInput`` holds the measured (possibly noisy) state and the NSB reference,
each ``(B, n, p)``. Optionally, ``reset_rows(ids)`` puts the state of some batch rows
back to its initial value, which a vector env with per-env reset needs. The controllers are model-free: they never read masses or
damping. A class with a ``Gains`` dataclass gets its keyword options checked by
:func:`configure` (``controller.k_a=4`` on the command line).
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np

from ..errors import ScenarioError

SWITCH_FUNCTIONS = ("tanh", "sign")


class ControlInput(NamedTuple):
    t: float
    q: np.ndarray  # measured positions (B, n, p)
    qdot: np.ndarray  # measured velocities
    q_d: np.ndarray  # reference from the outer layer
    qdot_d: np.ndarray
    qddot_d: np.ndarray

    @property
    def e(self) -> np.ndarray:
        """e = q_d − q̂."""
        return self.q_d - self.q

    @property
    def edot(self) -> np.ndarray:
        """ė = q̇_d − q̂̇."""
        return self.qdot_d - self.qdot


class KernelSpec(NamedTuple):
    """A built-in controller as the compiled closed loop (:mod:`nsb_mujoco.fused`) runs it.

    family 0: RBF network + robust terms (kernels.rbf_controller_row), 1: switching
    (kernels.switching_controller_row); ``law``, ``g0``–``g2`` as those kernels take them.
    ``W`` (B, n, v, p) and ``rho`` (B, n, p) are the controller's own state, advanced in place.
    """

    family: int
    law: int
    g0: float
    g1: float
    g2: float
    k: float
    r: float
    mu: float
    sigma: float
    use_sign: bool
    adaptive: bool
    dt: float
    centres: np.ndarray
    W: np.ndarray
    rho: np.ndarray


@runtime_checkable
class Controller(Protocol):
    name: str

    def reset(self, batch: int, n: int, p: int, dt: float) -> None: ...

    def __call__(self, x: ControlInput) -> np.ndarray: ...


def sliding_surface(e: np.ndarray, edot: np.ndarray, r: float) -> np.ndarray:
    """s = ė + r e (eq. 6)."""
    return edot + r * e


def switch(s: np.ndarray, kind: str) -> np.ndarray:
    """sgn(s) or its chatter-free replacement tanh(s) (Remark 4.1)."""
    return np.tanh(s) if kind == "tanh" else np.sign(s)


def configure(gains_cls, overrides: dict, controller: str, paths: dict | None = None):
    """Build ``gains_cls`` from defaults and overrides; a bad key is named by ``paths[key]``
    (default ``controller.key``)."""
    fields = {f.name: f for f in dataclasses.fields(gains_cls)}
    values = {}
    paths = paths or {}
    for key, value in overrides.items():
        path = paths.get(key, f"controller.{key}")
        if key not in fields:
            raise ScenarioError(f"{path}: not an option of {controller} "
                                f"(options: {', '.join(fields)})")
        default = fields[key].default
        if isinstance(default, str):
            if value not in SWITCH_FUNCTIONS:
                raise ScenarioError(f"{path}: expected one of {', '.join(SWITCH_FUNCTIONS)}, got {value!r}")
        elif isinstance(default, tuple):
            if (not isinstance(value, (list, tuple)) or not value
                    or not all(_is_number(v) and _finite(v) for v in value)):
                raise ScenarioError(f"{path}: expected a non-empty list of finite numbers (each of magnitude at most "
                                    f"{MAX_OPTION:g}), got {_text(value)}")
            value = tuple(float(v) for v in value)
        else:
            if not _is_number(value):
                raise ScenarioError(f"{path}: expected a number, got {value!r}")
            if not _finite(value) or value < 0 or (value == 0 and key in _POSITIVE):
                raise ScenarioError(f"{path}: expected a {'positive' if key in _POSITIVE else 'non-negative'} "
                                    f"finite number (at most {MAX_OPTION:g}), got {_text(value)}")
            value = float(value)
        values[key] = value
    return gains_cls(**values)


# gains that divide or set a scale, so zero is meaningless
_POSITIVE = {"sigma", "kappa", "lam"}


MAX_OPTION = 1e10  # as for scenario numbers: larger gains only overflow


def _finite(value) -> bool:
    """A finite number of magnitude at most MAX_OPTION; an integer too large for a float is not."""
    try:
        return abs(float(value)) <= MAX_OPTION
    except OverflowError:
        return False


def _text(value) -> str:
    """repr of an option's value, cut to 60 characters (a huge integer is hundreds of digits)."""
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


class GainsController:
    """Base for the built-in controllers: gains as a frozen dataclass ``Gains``."""

    name = ""
    Gains = None

    def __init__(self, _paths=None, **gains):
        self.gains = configure(self.Gains, gains, self.name, _paths)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.gains})"
