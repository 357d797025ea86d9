"""Scenarios: YAML files validated into a :class:`Scenario`.

The schema, with every key, unit and default, is one table (``nsb_mujoco/scenario_schema.py: SCHEMA``), documented
in ``docs/scenarios.md``. Every error is a :class:`ScenarioError` whose message is one line naming the file, the
key path and what was expected. :func:`load_scenario` reads, overrides and validates; the parts, each importable
from here:

- ``config.py``: the dataclasses (:class:`Scenario`, ``OuterConfig``, ``ChiConfig``, ``SuccessTolerances``,
  ``Obstacle``);
- ``reading.py``: shipped names and paths, YAML read safely (also the variants and suites files);
- ``overrides.py``: ``key=value`` overrides and errors that blame them;
- ``validation.py``: :func:`validate`, the top level, robots, target, obstacles, ``outer`` and ``success``;
  ``schedule_sections.py``: motion, disturbance, faults and randomize; ``checker.py``: the typed checks;
- ``formation.py``: ring order and spacing of ``auto``, robots that start at one point.
"""

from __future__ import annotations

from ..errors import ScenarioError
from .checker import MAX_CONTROL_STEPS, MAX_OBSTACLES, MAX_ROBOTS, MIN_MASS
from .config import ChiConfig, Obstacle, OuterConfig, Scenario, SuccessTolerances
from .formation import auto_ring_order, auto_spacing, same_start
from .overrides import Override, apply_override, blamed, override_origin, parse_override, validate_with_overrides
from .reading import (ENTRY_NAME, MAX_YAML_BYTES, MAX_YAML_NODES, read_named_entries, read_raw, read_yaml,
                      resolve_path, scenario_dir, scenario_label, shipped_scenarios)
from .schedule_sections import MOTION_KEYS, PIECE_KEYS
from .validation import TOP_KEYS, validate

__all__ = ["Scenario", "ScenarioError", "load_scenario", "validate", "shipped_scenarios"]


def load_scenario(name_or_path: str, overrides=()) -> Scenario:
    """Read, override (``key=value`` strings) and validate a scenario."""
    raw, source = read_raw(name_or_path)
    return validate_with_overrides(raw, source, overrides)
