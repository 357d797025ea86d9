"""Typed parameters and state as numpy record arrays, read by attribute in compiled code.

A record type is a numpy structured dtype with scalar fields only (``align=True``), so that its
numba type does not change with the robot count. Compiled code reads an element's fields by
attribute (``outer = params[0]; outer.R``) and an array's field by attribute too
(``axes.q`` is the (…, n, p) view of field ``q``); Python code reads fields by key
(``axes["q"]``), which works on both array kinds. Under ``NUMBA_DISABLE_JIT=1`` the arrays are
``np.recarray`` views, whose elements are ``np.record`` and so have attributes in plain Python too.
"""

from __future__ import annotations

import numpy as np

from .jit import DISABLED


def record_type(fields) -> np.dtype:
    """An aligned structured dtype from (name, scalar type) pairs or a {name: type} mapping."""
    items = fields.items() if isinstance(fields, dict) else fields
    return np.dtype([(name, kind) for name, kind in items], align=True)


def records(dtype: np.dtype, shape=1, **values) -> np.ndarray:
    """A zeroed array of records of ``dtype`` (shape ``shape``) with the given fields set in every element."""
    out = np.zeros(shape, dtype=dtype)
    for name, value in values.items():
        if name not in dtype.names:
            raise KeyError(f"{name!r} is not a field of this record type (fields: {', '.join(dtype.names)})")
        out[name] = value
    return out.view(np.recarray) if DISABLED else out


def as_records(array: np.ndarray) -> np.ndarray:
    """``array`` as compiled code takes it: a plain ndarray (a recarray view under NUMBA_DISABLE_JIT)."""
    return array.view(np.recarray) if DISABLED else array.view(np.ndarray)
