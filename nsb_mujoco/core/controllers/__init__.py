"""Inner-layer controllers (the paper's IRPD-SMC and its baselines), by name, and the protocol for your own.

``make_controller("irpd_smc", {"k_a": 4})`` builds a registered controller with option overrides;
``make_controller("mypkg.mymodule:MyController", {...})`` imports a class implementing
:class:`~nsb_mujoco.core.controllers.base.Controller`. The built-ins are registered the same way,
by ``module:Class`` in :data:`CONTROLLERS`: a new one is a file in this folder and a line here.
"""

from __future__ import annotations

import importlib

from ...errors import ScenarioError
from . import laws  # noqa: F401 (registers the built-in laws' record type and batch function: base.BUILT_IN_LAWS)
from .base import NEW_METHODS, CompiledController, ControlInput, Controller, GainsController, as_controller, configure

# name → module:Class, in the order tables and figures list them
CONTROLLERS = {
    "irpd_smc": "nsb_mujoco.core.controllers.irpd_smc:IRPDSMC",
    "rpd_smc": "nsb_mujoco.core.controllers.rpd_smc:RPDSMC",
    "pd_smc": "nsb_mujoco.core.controllers.pd_smc:PDSMC",
    "apd_smc": "nsb_mujoco.core.controllers.apd_smc:APDSMC",
    "asmc": "nsb_mujoco.core.controllers.asmc:ASMC",
}

__all__ = ["CONTROLLERS", "CompiledController", "ControlInput", "Controller", "GainsController",
           "controller_class", "controller_names", "make_controller", "make_scenario_controller",
           "controller_overrides"]


def controller_names() -> list[str]:
    return list(CONTROLLERS)


def import_class(spec: str):
    """The class named by ``module:Class``; ScenarioError if it cannot be imported."""
    module_name, _, attr = spec.partition(":")
    try:
        module = importlib.import_module(module_name)
        cls = getattr(module, attr)
    except (ImportError, AttributeError, ValueError) as err:
        raise ScenarioError(f"controller {spec!r}: cannot import ({err})") from None
    if not isinstance(cls, type):
        raise ScenarioError(f"controller {spec!r}: {attr} is a {type(cls).__name__}, not a class")
    return cls


def controller_class(name: str):
    """The class of a registered controller name or a ``module:Class``."""
    if ":" in name:
        return import_class(name)
    if name not in CONTROLLERS:
        raise ScenarioError(f"unknown controller {name!r} (valid: {', '.join(CONTROLLERS)}, or module:Class)")
    return import_class(CONTROLLERS[name])


def controller_overrides(name: str, section: dict) -> dict:
    """The options that apply to controller ``name`` from a scenario's ``controller`` section.

    Flat keys apply to whichever controller runs; a key named after a controller
    (``irpd_smc: {k_a: 4}``) applies to that one only and wins over flat keys.
    Every registered controller's own section is checked, so that a typo under a
    controller that is not running does not pass silently.
    """
    for other in CONTROLLERS:
        nested = section.get(other)
        if nested is None:
            continue
        if not isinstance(nested, dict):
            raise ScenarioError(f"controller.{other}: expected a mapping of options, got {nested!r}")
        configure(controller_class(other).Gains, nested, other, {k: f"controller.{other}.{k}" for k in nested})
    flat = {k: v for k, v in section.items() if k not in CONTROLLERS}
    return {**flat, **(section.get(name) or {})}


def option_paths(name: str, section: dict) -> dict:
    """Where each option of controller ``name`` came from, for error messages."""
    return {k: f"controller.{name}.{k}" if k in (section.get(name) or {}) else f"controller.{k}"
            for k in controller_overrides(name, section)}


def make_scenario_controller(name: str, section: dict, source: str, options: dict | None = None):
    """Controller ``name`` with the options of a scenario's ``controller`` section (or ``options``
    instead); a bad option's error names the scenario file ``source``."""
    try:
        if options is not None:
            return make_controller(name, options)
        return make_controller(name, controller_overrides(name, section), option_paths(name, section))
    except ScenarioError as err:
        raise ScenarioError(f"{source}: {err}") from None


def make_controller(name: str, options: dict | None = None, paths: dict | None = None):
    """A controller by registered name or ``module:Class``, with options (gains).

    ``paths`` names where each option came from (``controller.irpd_smc.k_a``) in errors.
    """
    options = dict(options or {})
    cls = controller_class(name)
    if issubclass(cls, GainsController):
        controller = cls(_paths=paths, **options)
    else:
        try:
            controller = cls(**options)
        except TypeError as err:
            raise ScenarioError(f"controller {name!r}: bad options ({err})") from None
    if not hasattr(controller, "name"):
        raise ScenarioError(f"controller {name!r}: does not implement the controller protocol (name, {NEW_METHODS}, "
                            "__call__(ControlInput))")
    try:
        return as_controller(controller)  # one of earlier releases: through DeprecatedProtocol, with a warning
    except TypeError:
        raise ScenarioError(f"controller {name!r}: does not implement the controller protocol (name, {NEW_METHODS}, "
                            "__call__(ControlInput))") from None
