"""The checks every scenario key goes through: :class:`Checker`'s typed accessors, each raising a
:class:`~nsb_mujoco.errors.ScenarioError` of one line that names the file, the key path and what was expected;
a plain key is checked as its entry of the schema (``scenario_schema.SCHEMA``) says."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .. import scenario_schema as schema
from ..errors import ScenarioError
from ..scenario_schema import MAX_MAGNITUDE, REQUIRED, Relative, keys_of, required_of

# the limits a scenario is held to besides its keys' own bounds
MIN_MASS = 1e-15  # MuJoCo's mjMINVAL: a lighter moving body does not compile
MAX_ROBOTS = 256
MAX_OBSTACLES = 256  # thousands of bodies overflow MuJoCo's collision stack
MAX_CONTROL_STEPS = 10 ** 9  # a longer run cannot finish on a laptop (hours at ~10⁵ steps/s)


class Checker:
    """Small typed accessors that raise ScenarioError naming the file and key path."""

    def __init__(self, source: str):
        self.source = source
        self.values: dict[str, Any] = {}  # the plain keys read so far, by path

    def keep(self, path: str, value):
        """Record the value of plain key ``path`` that its own code checked; return it."""
        self.values[path] = value
        return value

    def section(self, value, path: str, where: str | None = None) -> dict:
        """Section ``path`` of the schema (``obstacles[k]``; at ``where``, ``obstacles[2]``): a mapping of its
        keys, the required ones given."""
        return self.mapping(path if where is None else where, value, keys_of(path), required_of(path))

    def setting(self, section: dict, path: str, *, where: str | None = None, n: int | None = None,
                relative: dict | None = None):
        """The value of plain key ``path`` in ``section`` (its mapping), checked as the schema says, its default
        where absent (a :class:`Relative` default from ``relative`` or a key read before); kept by path."""
        key = schema.key(path)
        where = path if where is None else where
        value = section.get(key.name, REQUIRED)
        if value is REQUIRED or (value is None and key.nullable):
            value = key.default
            if isinstance(value, Relative):
                base = (relative or {}).get(value.of, self.values.get(value.of))
                value = base if value.factor == 1.0 else value.factor * base
        if value is REQUIRED:
            self.fail(where, "missing required key")
        if key.kind is bool:
            value = self.boolean(where, value)
        elif key.choices:
            value = self.choice(where, value, key.choices)
        elif key.kind == "per_robot":
            value = self.per_robot(where, value, n, positive=key.positive, nonnegative=key.nonnegative,
                                   limit=key.limit)
        elif key.kind in (float, int):
            value = self.number(where, value, **key.number_bounds())
        elif key.kind is str and not isinstance(value, str):
            self.fail(where, f"expected a string, got {describe(value)}")
        if "[" not in path:
            self.values[path] = value
        return value

    def fail(self, path: str, message: str) -> None:
        raise ScenarioError(f"{self.source}: {path}: {message}")

    def mapping(self, path: str, value, allowed: set[str], required: set[str] = frozenset()) -> dict:
        if value is None:
            value = {}
        if not isinstance(value, dict):
            self.fail(path, f"expected a mapping, got {describe(value)}")
        for key in value:
            if not isinstance(key, str):
                self.fail(path or "(top level)", f"keys must be strings, got {key!r}")
            if key not in allowed:
                self.fail(join_key(path, key), "unknown key (allowed: " + ", ".join(sorted(allowed)) + ")")
        for key in sorted(required):
            if key not in value:
                self.fail(join_key(path, key), "missing required key")
        return value

    def number(self, path: str, value, *, positive=False, nonnegative=False, integer=False,
               limit: float | None = MAX_MAGNITUDE) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            self.fail(path, f"expected a number, got {describe(value)}")
        if isinstance(value, int) and abs(value) > 1e300:
            self.fail(path, f"expected a number of sensible size, got an integer of {len(str(abs(value)))} digits")
        if not math.isfinite(value):
            self.fail(path, f"expected a finite number, got {value}")
        if limit is not None and abs(value) > limit:
            self.fail(path, f"expected a number of magnitude at most {limit:g} (MuJoCo treats larger values as "
                      f"bad), got {value:g}")
        if integer and int(value) != value:
            self.fail(path, f"expected a whole number, got {value}")
        if positive and value <= 0:
            self.fail(path, f"expected a positive number, got {value}")
        if nonnegative and value < 0:
            self.fail(path, f"expected a non-negative number, got {value}")
        return int(value) if integer else float(value)

    def boolean(self, path: str, value) -> bool:
        if not isinstance(value, bool):
            self.fail(path, f"expected true or false, got {describe(value)}")
        return value

    def choice(self, path: str, value, options) -> str:
        if value not in options:
            self.fail(path, "expected one of " + ", ".join(map(str, options)) + f", got {value!r}")
        return value

    def vector(self, path: str, value, length: int, **number_kw) -> np.ndarray:
        if not isinstance(value, (list, tuple)):
            self.fail(path, f"expected a list of {length} numbers, got {describe(value)}")
        if len(value) != length:
            self.fail(path, f"expected a list of {length} numbers, got {len(value)}")
        return np.array([self.number(f"{path}[{i}]", v, **number_kw) for i, v in enumerate(value)])

    def per_robot(self, path: str, value, n: int, **number_kw) -> np.ndarray:
        """A scalar for all robots or a list of n numbers."""
        if isinstance(value, (list, tuple)):
            return self.vector(path, value, n, **number_kw)
        return np.full(n, self.number(path, value, **number_kw))

    def axis_vector(self, path: str, value, p: int, **number_kw) -> np.ndarray:
        """A scalar for every axis or a list of p numbers."""
        if isinstance(value, (list, tuple)):
            return self.vector(path, value, p, **number_kw)
        return np.full(p, self.number(path, value, **number_kw))


def describe(value) -> str:
    """A value as an error message names what it got: ``a list of 3``, ``str 'x'``."""
    if value is None:
        return "nothing (null)"
    if isinstance(value, bool):
        return f"a boolean ({value})"
    if isinstance(value, (list, tuple)):
        return f"a list of {len(value)}"
    if isinstance(value, dict):
        return "a mapping"
    return f"{type(value).__name__} {value!r}"


def join_key(path: str, key) -> str:
    """The path of ``key`` inside section ``path`` (``outer`` and ``R``: ``outer.R``; at the top level: ``R``)."""
    return f"{path}.{key}" if path else str(key)
