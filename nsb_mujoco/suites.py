"""Suites: named sets of scenarios, run by ``nsb-mujoco bench --suite NAME``.

A suites file is YAML, a mapping from a name (``[a-z0-9_]+``) to an entry::

    stress:
      description: where the printed laws fail    # one line, shown by `nsb-mujoco list`
      scenarios: [saturated_case1_2d, heavy_robot_2d]   # shipped names or YAML paths (required)
      controllers: [all, irpd_smc_aw]   # what the suite runs when --controllers is not given (default: all)

A path (a name with ``/`` or ending in ``.yaml``/``.yml``) is relative to the suites file's folder.
The shipped suites (``scenarios/sets/suites.yaml``) are ``paper`` (the default bench) and ``stress``;
``--suites FILE`` reads another file instead. A suite bench ends with a leaderboard
(nsb_mujoco.bench.leaderboard).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from .errors import ScenarioError
from .scenario import read_named_entries, scenario_dir

DEFAULT_SUITE = "paper"
ENTRY_KEYS = {"scenarios", "description", "controllers"}


@dataclass(frozen=True)
class Suite:
    name: str
    description: str
    scenarios: tuple[str, ...]
    controllers: str = "all"  # --controllers' default for this suite (a comma-separated list, as --controllers)


def shipped_suites_path() -> Path:
    return scenario_dir() / "sets" / "suites.yaml"


def load_suites(path=None) -> dict[str, Suite]:
    """The suites of a suites file (default: the shipped one), each checked; ScenarioError naming file and
    key. A scenario name is checked when the bench plans it."""
    path = Path(path) if path is not None else shipped_suites_path()
    entries = read_named_entries(path, "suite", ENTRY_KEYS, "scenarios, description and controllers")
    if not entries:
        raise ScenarioError(f"{path}: expected a mapping from suite names to entries")
    out = {}
    for name, where, entry in entries:
        scenarios = entry.get("scenarios")
        if not isinstance(scenarios, list) or not scenarios or not all(isinstance(s, str) and s for s in scenarios):
            raise ScenarioError(f"{where}.scenarios: expected a non-empty list of scenario names or paths")
        if len(set(scenarios)) != len(scenarios):
            twice = next(s for s in scenarios if scenarios.count(s) > 1)
            raise ScenarioError(f"{where}.scenarios: {twice!r} is listed twice")
        description = entry.get("description", "")
        if not isinstance(description, str):
            raise ScenarioError(f"{where}.description: expected a string")
        controllers = entry.get("controllers", ["all"])
        if (not isinstance(controllers, list) or not controllers
                or not all(isinstance(c, str) and c and "," not in c for c in controllers)):
            raise ScenarioError(f"{where}.controllers: expected a non-empty list of controller or variant names")
        out[name] = Suite(name, description, tuple(_beside(path, s) for s in scenarios), ",".join(controllers))
    return out


def _beside(path: Path, scenario: str) -> str:
    """A scenario path relative to the suites file's folder; a shipped name as it is."""
    if "/" not in scenario and not scenario.endswith((".yaml", ".yml")):
        return scenario
    return str(Path(path).parent / scenario) if not Path(scenario).is_absolute() else scenario


def suite(name: str, path=None) -> Suite:
    """A suite by name from a suites file (default: the shipped one); an unknown name is a ScenarioError
    listing the suites."""
    suites = load_suites(path)
    if name not in suites:
        raise ScenarioError(f"--suite: unknown suite {name!r} (valid: {', '.join(suites)})")
    return suites[name]
