"""Variants: a controller under a name of its own, with its options and, where a cure lives in the outer
layer, outer-layer keys.

A variants file is YAML, a mapping from a name (``[a-z0-9_]+``) to an entry::

    irpd_smc_aw:
      controller: irpd_smc               # a built-in controller or module:Class (required)
      options: {anti_windup: conditional} # its options (controller section keys)
      outer: {}                           # outer-section keys, e.g. {centroid_task: {gain: 2.0}}
      description: conditional integration of the RBF weights

A variant is an entry of ``--controllers`` like any other: results, tables, figures and file names carry
its name. Its keys override the scenario's (``controller.<controller>.<key>`` and ``outer.<key>``). The
shipped variants (``scenarios/sets/variants.yaml``) are always known; ``--variants FILE`` adds more. A name
that is a built-in controller, or that two variants share, is refused.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

from .core.controllers import CONTROLLERS
from .errors import ScenarioError
from .scenario import Override, read_named_entries, scenario_dir

ENTRY_KEYS = {"controller", "options", "outer", "description"}


@dataclass(frozen=True)
class Variant:
    """A named controller with options and outer-layer keys (one entry of a variants file)."""

    name: str
    controller: str  # the law that runs: a built-in name or module:Class
    options: dict = field(default_factory=dict)
    outer: dict = field(default_factory=dict)
    description: str = ""
    source: str = ""

    def overrides(self) -> tuple[str, ...]:
        """The variant's keys as scenario overrides (``key=value``), applied after the scenario's own."""
        section = f"controller.{self.controller}" if self.controller in CONTROLLERS else "controller"
        origin = f"variant {self.name} ({self.source}):"  # what an error about one of these keys names first
        return (tuple(Override(f"{section}.{key}={json.dumps(value)}", origin, f"options.{key}={json.dumps(value)}")
                      for key, value in self.options.items())
                + tuple(Override(f"outer.{key}={json.dumps(value)}", origin, f"outer.{key}={json.dumps(value)}")
                        for key, value in self.outer.items()))


def shipped_variants_path() -> Path:
    return scenario_dir() / "sets" / "variants.yaml"


def read_variants(path) -> dict[str, Variant]:
    """The variants of one file, each checked (name, keys, types); ScenarioError naming file and key."""
    path = Path(path)
    out = {}
    for name, where, entry in read_named_entries(path, "variant", ENTRY_KEYS,
                                                 "controller, options, outer, description"):
        if name in CONTROLLERS:
            raise ScenarioError(f"{where}: is a built-in controller; give the variant another name")
        controller = entry.get("controller")
        if not isinstance(controller, str) or (controller not in CONTROLLERS and ":" not in controller):
            raise ScenarioError(f"{where}.controller: expected one of {', '.join(CONTROLLERS)} or module:Class, "
                                f"got {controller!r}")
        sections = {}
        for key in ("options", "outer"):
            value = entry.get(key) or {}
            if not isinstance(value, dict) or not all(isinstance(k, str) for k in value):
                raise ScenarioError(f"{where}.{key}: expected a mapping of {key} keys")
            sections[key] = value
        description = entry.get("description", "")
        if not isinstance(description, str):
            raise ScenarioError(f"{where}.description: expected text")
        out[name] = Variant(name, controller, sections["options"], sections["outer"], description, str(path))
    return out


def load_variants(path=None) -> dict[str, Variant]:
    """The shipped variants, and those of the file ``path``; a name in both is refused."""
    variants = read_variants(shipped_variants_path())
    if path is not None:
        for name, variant in read_variants(path).items():
            if name in variants:
                raise ScenarioError(f"{variant.source}: {name}: is already a variant ({variants[name].source})")
            variants[name] = variant
    return variants
