"""Output files that survive interruption: atomic writes and an early check of the output directory."""

from __future__ import annotations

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
