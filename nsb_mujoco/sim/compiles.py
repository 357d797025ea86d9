"""The closed loop's compile as its user sees it: this installation's earlier compile times, and one message.

The loop's one driver (``stages.advance``) is compiled on its first call in an installation (or after an
update of the compiled sources) and loaded from numba's disk cache afterwards. A compile takes tens of
seconds, so a process that compiles says so once: :func:`announced` logs a warning on the logger
``nsb_mujoco`` when the compile starts (a load from the cache logs nothing), silenced by the standard means
(``logging.getLogger("nsb_mujoco").setLevel(logging.ERROR)``, a filter, ``logging.disable``). Its seconds are
kept beside the cache (:func:`times_path`), so that the next compile here, after an update, can say how long
the last one took; the first compile in an installation gives no estimate, having none of its own.
"""

from __future__ import annotations

import json
import logging
import math
from contextlib import contextmanager
from pathlib import Path

from ..core import jit
from ..errors import OutputError
from ..files import atomic_write

LOGGER = logging.getLogger("nsb_mujoco")
DRIVER = "nsb_mujoco.sim.stages.advance"  # the loop's one driver: nearly all of a first compile's time
TIMES = "compile-seconds.json"  # beside the cache directories: {function's qualified name: seconds}
COMPILE_RECORD = "nsb_mujoco_compile"  # the attribute (the name compiled) of the log record announced() makes


def times_path() -> Path | None:
    """The file of this installation's measured compile times: beside the numba cache directories (in the
    folder that holds core.jit.CACHE_DIR), so that it outlives an update of the sources; None without numba."""
    return None if jit.CACHE_DIR is None else Path(jit.CACHE_DIR).parent / TIMES


def _times() -> dict:
    path = times_path()
    try:
        body = json.loads(path.read_text()) if path is not None else {}
    except (OSError, ValueError):
        return {}
    return body if isinstance(body, dict) else {}


def earlier_seconds(name: str) -> float | None:
    """The seconds the last compile of ``name`` took in this installation, or None: none measured here yet."""
    value = _times().get(name)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
        return None
    return float(value)


def record_seconds(name: str, seconds: float) -> None:
    """Keep the seconds a compile of ``name`` took (times_path); a cache folder that cannot be written keeps
    nothing, and the run goes on."""
    path = times_path()
    if path is None:
        return
    body = {**_times(), name: round(float(seconds), 3)}
    try:
        atomic_write(path, lambda f: f.write(json.dumps(body, indent=1, sort_keys=True).encode() + b"\n"))
    except (OSError, OutputError):
        pass


def compile_words(name: str) -> str:
    """What a compile of the package's function ``name`` is, in words: the loop's driver is the closed loop."""
    short = name.removeprefix("nsb_mujoco.")
    return f"the closed loop ({short})" if name == DRIVER else short


def compile_message(words: str, seconds: float | None) -> str:
    """The message of a first compile of what ``words`` name (compile_words), with this installation's last
    compile time of it if known."""
    known = f"; its last compile here took {seconds:.0f} s" if seconds is not None else ""
    return f"compiling {words} for first use in this installation (once: later runs load it from the cache{known})…"


@contextmanager
def announced():
    """While the block runs: a compile of one of the package's functions (not a load from the cache) logs one
    warning as it starts (compile_message, with the record attribute COMPILE_RECORD naming it), and its
    seconds are kept for the next compile's message (record_seconds)."""

    def started(name):
        LOGGER.warning(compile_message(compile_words(name), earlier_seconds(name)), extra={COMPILE_RECORD: name})

    stop = jit.watch_compiles(started, record_seconds)
    try:
        yield
    finally:
        stop()
