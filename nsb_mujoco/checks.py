"""Checks of a value given from outside (a keyword argument, a controller option, an env setting): each fails
with one ScenarioError line naming where the value came from and what was expected. Pure Python.

(A scenario file's keys are checked by the ``scenario`` package against its schema, which names the file and the key path.)
"""

from __future__ import annotations

import math
import numbers

from .errors import ScenarioError


def is_number(value) -> bool:
    """A real number (int, float, numpy's integers and floats), not a bool."""
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def text(value, limit: int = 60) -> str:
    """repr of a value, cut to ``limit`` characters (a huge integer is hundreds of digits)."""
    shown = repr(value)
    return shown if len(shown) <= limit else shown[:limit - 3] + "..."


def finite(value, limit: float | None = None) -> bool:
    """Whether a number is finite (and of magnitude at most ``limit``); an integer too large for a float is not."""
    try:
        x = float(value)
    except OverflowError:
        return False
    return math.isfinite(x) and (limit is None or abs(x) <= limit)


def number(where: str, value, *, positive: bool = False, limit: float | None = None) -> float:
    """``value`` as a float if it is a finite, non-negative number (positive: above zero; at most ``limit``);
    else ScenarioError ``"{where}: expected ..."``."""
    if not is_number(value):
        raise ScenarioError(f"{where}: expected a number, got {text(value)}")
    if not finite(value, limit) or value < 0 or (positive and value == 0):
        bound = "" if limit is None else f" (at most {limit:g})"
        raise ScenarioError(f"{where}: expected a {'positive' if positive else 'non-negative'} finite number{bound}, "
                            f"got {text(value)}")
    return float(value)
