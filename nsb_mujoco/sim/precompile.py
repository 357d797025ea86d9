"""The first compile of the loop's driver, shared among the machine's cores.

numba compiles the callees of a function one after another, in the process that first calls it: the
driver (:func:`nsb_mujoco.sim.stages.advance`) spends nearly all of its first compile (~50 s on a slow
2-core machine) in its stage functions, of which the NSB layer alone takes ~40 %. Every stage is a
cached function of its own: compiled in any process, numba's disk cache hands it to every later one,
the driver's own compile included. So the first time a loop needs a driver that neither this process
nor the disk cache holds, :func:`prepare` compiles the driver's stages by their signatures, shared
among worker processes (fresh interpreters of this package, :func:`_work`) and this
one by their measured compile times, and then the driver, which loads its stages from the cache.

Only the stages that are the same for every controller compile in workers; those whose types hold a
controller's gains (``command``) and the drivers compile in the calling process.
numba names compiled code by process-local counters (a function's compile number, a record type's
code), so code compiled in different processes can carry one name for two different functions, and a
process that loads both runs one of them for the other. Code that is the same for
every controller is the same under either name; a law compiled in a worker could be taken for another
controller's. A marker file per driver signature in the package's cache directory records a driver
compiled, so that a later process goes straight to numba's cache. A worker that fails or is missing
costs only time: the driver compiles what it does not find.
"""

from __future__ import annotations

import hashlib
import os
import pickle
import subprocess
import sys
from pathlib import Path

import numba
from numba import types

from ..core.jit import CACHE_DIR, DISABLED, view_types
from . import stages
from .state import Control, Env, loop_parts

# unpack's tuples, in bundle order: (namedtuple class, or None for a lone array; arrays of the bundle it takes)
LOOP_TUPLES = tuple((part, len(part._fields) if part is not None else 1) for _, part in loop_parts())

# seconds each stage took to compile (callees included, compiled one after another in this order in one process,
# an empty cache, an env's driver signature, IRPD-SMC) on a 2-core AMD EPYC machine (2026-12-22, the NSB stage
# without the optional tasks): only used to share the stages among the processes
COMPILE_SECONDS = {"outer_layer": 8.8, "record": 4.1, "unpack": 2.6, "actuate": 2.7, "command": 0.5, "sense": 1.5,
                   "check": 1.2, "advance_reference": 0.2, "env_outputs": 4.7, "take_action": 0.5}
MAX_PROCESSES = 4
LAW_STAGES = {"command"}  # the stages whose types hold a controller's gains: compiled in the calling process only


def loop_types(gains):
    """The numba types of the tuples the driver takes from its bundle (``unpack``) and the controller's ``gains``
    type: Setup, Control, State, Window, the plant's rows, Record, Workspace, the law's scratch, Env."""
    views = view_types(stages.LOOP_SPEC)
    out, at = [], 0
    for kind, count in LOOP_TUPLES:
        members = views[at:at + count]
        at += count
        out.append(members[0] if kind is None else types.BaseTuple.from_types(members, kind))
    assert at == len(views), "LOOP_TUPLES does not cover the loop's bundle"
    setup, table, memory, *rest = out
    return (setup, types.BaseTuple.from_types([gains, table, memory], Control), *rest)


def stage_signatures(driver):
    """{stage function name: its signature} as the driver of signature ``driver`` (the types of advance's
    arguments) calls them; the env's stages only in a driver that takes an action."""
    gains, bundle, action, optional_tasks = driver[5], driver[6], driver[7], driver[8]
    setup, control, state, window, plant, rec, work, scratch, env = loop_types(gains)
    i8 = types.int64
    calls = {"unpack": (bundle,), "sense": (i8, i8, setup, state, window, plant),
             "outer_layer": (i8, i8, setup, state, window, work, optional_tasks),
             "advance_reference": (i8, setup, state),
             "command": (i8, i8, control, state, window, scratch), "check": (i8, i8, setup, state, window),
             "actuate": (i8, i8, setup, state, window, plant), "record": (i8, i8, setup, state, window, rec, work, env.types[Env._fields.index("collide_at")])}
    if not isinstance(action, types.NoneType):
        calls["take_action"] = (i8, action, state, env)
        calls["env_outputs"] = (i8, i8, i8, setup, state, window, env)
    return calls


def _markers(cache_dir) -> Path:
    """The folder of this package's driver markers in ``cache_dir``: one per package path (numba files its cache by
    the absolute path of each source folder, so another checkout or install of the same sources compiles its own)."""
    package = hashlib.sha256(str(Path(stages.__file__).resolve()).encode()).hexdigest()[:24]
    return Path(cache_dir or CACHE_DIR) / "drivers" / package


def marker(driver, cache_dir=None) -> Path:
    """The file that records the driver of signature ``driver`` compiled into the package's cache directory
    (``cache_dir``, default CACHE_DIR)."""
    return _markers(cache_dir) / hashlib.sha256(str(driver).encode()).hexdigest()[:24]


def any_driver(cache_dir=None) -> bool:
    """Whether this package (at its path) has compiled a loop driver into ``cache_dir`` (default CACHE_DIR)."""
    folder = _markers(cache_dir)
    return folder.is_dir() and any(folder.iterdir())


def signature(args) -> tuple:
    """The driver's signature for advance's arguments ``args``: their numba types."""
    return tuple(numba.typeof(a) for a in args)


def entry_point(args):
    """The driver for advance's arguments ``args``, compiled (loaded from the disk cache, or compiled here if
    prepare did not), as its compiled function's entry point: a call of it skips numba's dispatch (the types of
    the arguments it is given must be those of ``args``). stages.advance itself under NUMBA_DISABLE_JIT."""
    if DISABLED:
        return stages.advance
    return stages.advance.compile(signature(args))


def prepare(drivers) -> None:
    """Have the driver for each of ``drivers`` (advance's arguments, one tuple per driver) compiled in this
    process or cached on disk: those that are neither have their stages compiled on the machine's cores (share),
    then the drivers here, one after another."""
    if DISABLED:
        return
    todo, calls = [], []
    for args in drivers:
        driver = signature(args)
        if driver in stages.advance.signatures or driver in todo or marker(driver).exists():
            continue
        todo.append(driver)
        calls += [call for call in stage_signatures(driver).items() if call not in calls]
    if not todo:
        return
    share(calls)
    for driver in todo:
        stages.advance.compile(driver)
        done = marker(driver)
        try:
            done.parent.mkdir(parents=True, exist_ok=True)
            done.touch()
        except OSError:
            pass  # no marker: a later process only looks into numba's cache again


def share(calls, processes: int | None = None) -> None:
    """Compile stages.<name> for each signature of ``calls`` [(name, signature), ...], shared among up to
    ``processes`` processes (default: the machine's cores, at most MAX_PROCESSES), this one among them (the
    first share of :func:`partition`)."""
    parts = partition(calls, min(processes or os.cpu_count() or 1, MAX_PROCESSES))
    if not parts:
        return
    workers = [_spawn(part) for part in parts[1:]]
    try:
        _compile(parts[0])
    finally:
        for worker in workers:
            if worker is not None:
                worker.wait()


def partition(calls, processes: int) -> list[list]:
    """``calls`` [(name, signature), ...] in at most ``processes`` non-empty shares of about equal compile time
    (COMPILE_SECONDS; the LAW_STAGES into the first share, this process's, then the longest first, each into
    the least loaded share), every signature of one function in one share."""
    by_name = {}
    for name, sig in calls:
        by_name.setdefault(name, []).append(sig)
    parts = [[] for _ in range(max(1, min(processes, len(by_name))))]
    loads = [0.0] * len(parts)
    # the law stages first (they must go to this process), then the longest first
    for name in sorted(by_name, key=lambda n: (n not in LAW_STAGES, -COMPILE_SECONDS.get(n, 1.0) * len(by_name[n]))):
        at = 0 if name in LAW_STAGES else loads.index(min(loads))
        parts[at] += [(name, sig) for sig in by_name[name]]
        loads[at] += COMPILE_SECONDS.get(name, 1.0) * len(by_name[name])
    return [part for part in parts if part]


def _spawn(calls):
    """A worker process compiling ``calls`` (None if none could be started: this process compiles them). It
    imports this very package (its folder put first on sys.path unless there already), whose cache numba files
    by its path."""
    root = str(Path(stages.__file__).resolve().parents[2])
    code = (f"import sys; root = {root!r}; sys.path[:0] = [] if root in sys.path else [root]; "
            f"from {__name__} import _work; _work()")
    try:
        worker = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE, stdout=subprocess.DEVNULL,
                                  stderr=subprocess.DEVNULL)
    except OSError:
        _compile(calls)
        return None
    try:
        worker.stdin.write(pickle.dumps(calls))
        worker.stdin.close()
    except OSError:
        pass  # the worker died at its start: the driver compiles its share
    return worker


def _compile(calls) -> None:
    for name, sig in calls:
        getattr(stages, name).compile(sig)


def _work() -> None:
    """A worker: [(name, signature), ...] pickled on stdin."""
    for call in pickle.loads(sys.stdin.buffer.read()):
        try:
            _compile([call])
        except Exception:  # noqa: BLE001 (a worker's failure costs time only: the driver compiles what is missing)
            pass

