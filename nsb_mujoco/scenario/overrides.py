"""``key=value`` overrides of a scenario (``--set outer.R=6``, and the flags that stand for one, ``--duration
5``): parsed as YAML, applied to the raw mapping before it is validated, and an error about a key an override
set blamed on that override rather than on the file."""

from __future__ import annotations

import re
from dataclasses import replace
from typing import Any

import yaml

from ..errors import ScenarioError
from .config import Scenario
from .reading import parse_yaml, scenario_label
from .validation import validate


class Override(str):
    """A ``key=value`` override that remembers the command-line flag it came from and what was typed there
    (``--duration 5`` sets ``duration=5.0``), for error messages; a plain string is a ``--set``."""

    def __new__(cls, text: str, flag: str = "--set", shown: str | None = None):
        self = super().__new__(cls, text)
        self.flag, self.shown = flag, text if shown is None else shown
        return self


def override_origin(text: str) -> str:
    """Where an override came from, as a message names it: ``--set outer.R=-5``, ``--duration 5``."""
    return f"{getattr(text, 'flag', '--set')} {getattr(text, 'shown', text)}"



def parse_override(text: str, source: str = "--set") -> tuple[list[str], Any]:
    """``'a.b.0=3'`` → (['a', 'b', '0'], 3); the value is parsed as YAML (numbers, lists, ...)."""
    if "=" not in text:
        raise ScenarioError(f"{source} {text!r}: expected key=value, e.g. controller.k_a=4")
    key, _, value = text.partition("=")
    parts = key.strip().split(".")
    if not key.strip() or any(not part for part in parts):
        raise ScenarioError(f"{source} {text!r}: expected a dotted key path before '=', e.g. outer.R=6")
    try:
        parsed = parse_yaml(value) if value.strip() else None
    except yaml.YAMLError as err:
        raise ScenarioError(f"{source} {text!r}: value is not valid YAML ({str(err).splitlines()[0]})") from None
    except ScenarioError as err:
        raise ScenarioError(f"{source} {text[:80]!r}: {err}") from None
    if value.strip() == "":
        raise ScenarioError(f"{source} {text!r}: missing value after '='")
    return parts, parsed


def apply_override(raw: dict, parts: list[str], value, text: str) -> None:
    """Set raw[parts...] = value in place; list items are addressed by index."""
    node = raw
    for depth, part in enumerate(parts):
        last = depth == len(parts) - 1
        if isinstance(node, list):
            if not part.isdigit() or int(part) >= len(node):
                raise ScenarioError(f"--set {text!r}: {'.'.join(parts[:depth + 1])}: "
                                    f"expected a list index below {len(node)}")
            part = int(part)
            if last:
                node[part] = value
            else:
                node = node[part]
        elif isinstance(node, dict):
            if last:
                node[part] = value
            else:
                if node.get(part) is None:
                    node[part] = {}
                node = node[part]
        else:
            raise ScenarioError(f"--set {text!r}: {'.'.join(parts[:depth])} is a value, not a mapping or list")



def blamed(err: ScenarioError, source: str, overrides) -> ScenarioError:
    """``err``, a message ``{source}: key: reason``, as it points at the input: when an override set that key (or
    the section holding it, or a key inside it: the last such override), the override's flag and value and the
    key, with the scenario by name (``--set outer.R=-5: outer.R: expected a positive number, got -5 (scenario
    paper_case1_2d)``); otherwise a shipped scenario by its name instead of its file's path."""
    text, prefix = str(err), f"{source}: "
    if not text.startswith(prefix):
        return err
    rest = text[len(prefix):]
    key, sep, reason = rest.partition(": ")
    path = re.sub(r"\[(\d+)\]", r".\1", key).split(".")
    for override in reversed(list(overrides) if sep else []):
        parts = override.partition("=")[0].strip().split(".")
        common = min(len(parts), len(path))
        if parts[:common] == path[:common]:
            return ScenarioError(f"{override_origin(override)}: {key}: {reason} (scenario {scenario_label(source)})")
    label = scenario_label(source)
    return err if label == source else ScenarioError(f"{label}: {rest}")


def validate_with_overrides(raw: dict, source: str, overrides=()) -> Scenario:
    """Apply ``key=value`` overrides to a raw scenario mapping (in place), then validate it. An error about a key
    an override set names the override (its flag and value: :func:`blamed`), not the scenario file."""
    for text in overrides:
        try:
            parts, value = parse_override(text, getattr(text, "flag", "--set"))
            apply_override(raw, parts, value, text)
        except ScenarioError as err:
            raise ScenarioError(f"{err} (scenario {scenario_label(source)})") from None
    try:
        scenario = validate(raw, source)
    except ScenarioError as err:
        raise blamed(err, source, overrides) from None
    return replace(scenario, overrides=tuple(overrides)) if overrides else scenario
