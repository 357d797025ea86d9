"""Output files that survive interruption: atomic writes and an early check of the output directory."""

from __future__ import annotations

import json
import math
import os
import tempfile
from pathlib import Path

from .errors import OutputError, ScenarioError


def atomic_write(path, write) -> None:
    """Write a file through ``write(binary_file)`` to a temporary file, then rename it over ``path``:
    readers see the old file or the whole new one, never a part. An OSError on the way (a full disk) is an
    OutputError naming the file."""
    path = Path(path)
    try:
        _atomic_write(path, write)
    except OSError as err:
        raise OutputError(f"cannot write {path}: {err.strerror or err}") from None


def _atomic_write(path: Path, write) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; give the file the usual mode
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def ensure_writable_dir(path, flag: str = "--out") -> Path:
    """Create ``path`` if needed and check a file can be written there; ScenarioError naming ``flag`` if not."""
    if not str(path).strip():
        raise ScenarioError(f"{flag}: expected a directory, got {str(path)!r}")
    out = Path(path)
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".nsb-mujoco-write-test"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as err:
        raise ScenarioError(f"{flag} {path}: not a writable directory ({err.strerror or err})") from None
    return out


def process_alive(pid: int) -> bool:
    """Whether a process of this machine with this id exists (a lock's or a trial's owner)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def json_text(value, indent=2) -> bytes:
    """``value`` as strict JSON (no NaN or Infinity, which strict parsers refuse), UTF-8, newline-terminated: a
    non-finite number becomes null, and the dict that held it says why under ``null_because`` (its key →
    "NaN: not a finite number"; for a list's entry, the list's key)."""
    return (json.dumps(finite(value), indent=indent, allow_nan=False) + "\n").encode()


def finite(value):
    """``value`` with every non-finite float null, and the reason in ``null_because`` of the dict holding it."""
    if isinstance(value, dict):
        out, why = {}, {}
        for key, item in value.items():
            bad = _non_finite(item)
            if bad:
                why[key] = f"{bad}: not a finite number"
            out[key] = finite(item)
        if why:
            out["null_because"] = {**(out.get("null_because") or {}), **why}
        return out
    if isinstance(value, (list, tuple)):
        return [finite(item) for item in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _non_finite(item) -> str | None:
    """'NaN' / 'Infinity' / '-Infinity' for a non-finite float, or a list (not a dict) holding one; else None."""
    if isinstance(item, float) and not math.isfinite(item):
        return "NaN" if item != item else ("Infinity" if item > 0 else "-Infinity")
    if isinstance(item, (list, tuple)):
        for x in item:
            bad = _non_finite(x)
            if bad:
                return bad
    return None
