"""The search space of a controller's gains: from its ``Gains`` dataclass, overridden by a ``--space`` file.

Each float field of ``Gains`` with a positive finite default is searched in [default/10, 10·default] on a log
scale, unless its metadata says otherwise (``core.controllers.base.tunable(default, range=(lo, hi), log=...)``,
``fixed(default)``). A space file is YAML, a mapping from gain names to ``{range: [lo, hi], log: true|false}``
or ``false`` (not searched)::

    k_p: {range: [1, 50]}
    k_d: {range: [0.5, 30], log: false}
    k: false
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

from ..core.controllers import controller_class
from ..core.controllers.base import GainsController
from ..errors import ScenarioError


@dataclass(frozen=True)
class GainRange:
    name: str
    low: float
    high: float
    log: bool = True
    default: float = 1.0


def gains_class(controller: str):
    """The ``Gains`` dataclass of a built-in or plug-in controller (ScenarioError when it has none)."""
    cls = controller_class(controller)
    gains = getattr(cls, "Gains", None)
    if not (isinstance(cls, type) and issubclass(cls, GainsController)) or not dataclasses.is_dataclass(gains):
        raise ScenarioError(f"controller {controller!r}: declares no Gains dataclass, so it has no gains to tune")
    return gains


def default_space(controller: str) -> dict[str, GainRange]:
    """The searched gains of a controller and their ranges, in field order."""
    out = {}
    for f in dataclasses.fields(gains_class(controller)):
        default = f.default
        if f.metadata.get("tune") is False or isinstance(default, bool) or not isinstance(default, (int, float)):
            continue
        given = f.metadata.get("range")
        if given is None:
            if not (math.isfinite(default) and default > 0):
                continue  # zero (an option switched off), infinite (a bound left open): not searched
            given = (default / 10.0, default * 10.0)
        out[f.name] = GainRange(f.name, float(given[0]), float(given[1]), bool(f.metadata.get("log", True)),
                                float(default))
    if not out:
        raise ScenarioError(f"controller {controller!r}: none of its gains is searched (give a range with "
                            "core.controllers.base.tunable or --space)")
    return out


def read_space(path, controller: str) -> dict[str, GainRange]:
    """The default space with a space file's entries applied; ScenarioError naming the file and the entry."""
    from ..scenario import read_yaml

    space = default_space(controller)
    gains = {f.name: f for f in dataclasses.fields(gains_class(controller))}
    raw = read_yaml(Path(path))
    if not isinstance(raw, dict) or not raw:
        raise ScenarioError(f"{path}: expected a mapping from gain names to {{range: [lo, hi], log: ...}} or false")
    for name, entry in raw.items():
        where = f"{path}: {name}"
        f = gains.get(name)
        if f is None or isinstance(f.default, (bool, str)) or not isinstance(f.default, (int, float)):
            numeric = [g for g, fl in gains.items() if isinstance(fl.default, (int, float))
                       and not isinstance(fl.default, bool)]
            raise ScenarioError(f"{where}: not a numeric gain of {controller} (gains: {', '.join(numeric)})")
        if entry is False:
            space.pop(name, None)
            continue
        if not isinstance(entry, dict) or set(entry) - {"range", "log"} or "range" not in entry:
            raise ScenarioError(f"{where}: expected {{range: [lo, hi]}} with optional log: true|false, or false")
        bounds, log = entry["range"], entry.get("log", True)
        if (not isinstance(bounds, list) or len(bounds) != 2
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in bounds)
                or not all(math.isfinite(v) for v in bounds) or not bounds[0] < bounds[1]):
            raise ScenarioError(f"{where}.range: expected [lo, hi] with finite lo < hi, got {bounds!r}")
        if not isinstance(log, bool):
            raise ScenarioError(f"{where}.log: expected true or false, got {log!r}")
        if log and bounds[0] <= 0:
            raise ScenarioError(f"{where}.range: a log scale needs lo > 0, got {bounds[0]!r} (or log: false)")
        space[name] = GainRange(name, float(bounds[0]), float(bounds[1]), log, float(f.default))
    if not space:
        raise ScenarioError(f"{path}: leaves no gain to search")
    return space
