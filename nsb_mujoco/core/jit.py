"""How the package compiles: ``jit`` is numba's ``njit`` with the disk cache in nsb-mujoco's own directory.

Every compiled function of the package is a module-level ``@jit`` function, so numba's disk
cache holds it and a second process loads it instead of compiling. The cache lives in
``$XDG_CACHE_HOME/nsb-mujoco/numba-<digest>`` (``~/.cache`` by default), the digest taken over
the sources of every module of ``core/`` and ``sim/`` that defines compiled code or the record
types it takes (:data:`COMPILED_MARKERS`): numba keys a cached function to its own file only, so a
change to a row function it inlines from another file would otherwise load stale code; a new
digest is a new directory. A module without compiled code (``sim/loop.py``, the Python side of
the loop) is not in the digest, so editing it keeps the cache. The directory is given to
numba through its documented setting ``numba.config.CACHE_DIR`` (``NUMBA_CACHE_DIR``) only while
the package's functions are decorated, so a cache directory the user set for their own numba
code is neither used nor written. Where the user's cache location cannot be written, a folder
under the system's temporary directory is used instead.

``NUMBA_DISABLE_JIT=1`` runs the same functions as plain Python (slow, but pdb steps through
them); the record arrays of :mod:`nsb_mujoco.core.records` then become ``np.recarray`` views so
that attribute access (``outer.R``) works the same way.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import tempfile
from pathlib import Path

import numba

PACKAGE = Path(__file__).resolve().parent.parent
# the folders whose sources compiled functions are made of, and what marks a module that defines compiled code
# (a compiled function, numba's extensions) or the record types compiled code takes: the digest covers those
COMPILED_SOURCES = ("core", "sim")
COMPILED_MARKERS = (b"@jit", b"@intrinsic", b"@overload", b"record_type(")
DISABLED = bool(numba.config.DISABLE_JIT)


def compiled_modules(root: Path = PACKAGE, folders=COMPILED_SOURCES) -> list[Path]:
    """The .py files under ``folders`` that define compiled code or record types (COMPILED_MARKERS), sorted."""
    return [path for folder in folders for path in sorted((root / folder).rglob("*.py"))
            if any(mark in path.read_bytes() for mark in COMPILED_MARKERS)]


def source_digest(root: Path = PACKAGE, folders=COMPILED_SOURCES) -> str:
    """SHA-256 (16 hex digits) over the names and contents of the compiled modules under ``folders``."""
    digest = hashlib.sha256()
    for path in compiled_modules(root, folders):
        digest.update(str(path.relative_to(root)).encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def _writable(folder: Path) -> bool:
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = folder / f".write-test-{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
        return True
    except OSError:
        return False


# LLVM's optimisation level for the package's own compiles: 1 (numba's default, 3, for everything else). Measured
# (BENCHMARKS.md, "One driver"): the driver's compile −17 % CPU, warm steps within noise; 0 is 8x slower warm.
# A NUMBA_OPT the user set applies to the package too (its cache directory then says that level).
PACKAGE_OPT = 1
USER_OPT = "NUMBA_OPT" in os.environ


def cache_directory() -> Path:
    """The package's numba cache directory for the sources as they are now and the optimisation level (created if
    needed)."""
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "nsb-mujoco"
    level = f"O{getattr(numba.config.OPT, '_raw_value', numba.config.OPT) if USER_OPT else PACKAGE_OPT}"
    name = f"numba-{numba.__version__}-{source_digest()}-{level}"
    folder = base / name
    if not _writable(folder):
        folder = Path(tempfile.gettempdir()) / f"nsb-mujoco-{os.getuid() if hasattr(os, 'getuid') else 0}" / name
        folder.mkdir(parents=True, exist_ok=True)
    return folder


CACHE_DIR = None if DISABLED else str(cache_directory())


def jit(fn=None, nrt: bool = False, cache: bool = True, **options):
    """``numba.njit(cache=True, nogil=True)`` with the cache in CACHE_DIR; ``@jit``, ``@jit(inline=...)``;
    ``cache=False`` for a function whose type holds another function (numba names it by its address: a disk cache
    would gain an entry per process).

    The function borrows every array it is given and compiles without numba's reference counting (NRT):
    with it, numba calls out of line to count a reference at every view taken and every tuple of arrays
    passed on, even for views that carry no count (all the loop's arrays are borrowed views), and those
    calls also keep LLVM from optimising across them. A function that allocates (np.empty, ...) says
    ``@jit(nrt=True)``; numba refuses an allocation in the others at compile time, and refuses a borrowing
    function that returns an array it did not take as an argument (return a tuple, or a view made by
    :func:`matrix_at`). A counting function must not take arrays back from a borrowing one: it would
    release a reference it was never given."""
    if fn is None:
        return lambda f: jit(f, nrt=nrt, cache=cache, **options)
    if DISABLED:
        return fn
    saved = numba.config.CACHE_DIR
    numba.config.CACHE_DIR = CACHE_DIR  # read when the dispatcher makes its cache locator, right here
    try:
        return numba.njit(cache=cache, nogil=True, error_model="numpy", _nrt=nrt, **options)(fn)
    finally:
        numba.config.CACHE_DIR = saved


def watch_compiles(on_start, on_end=None):
    """Call ``on_start(name)`` when this process starts compiling one of the package's functions outside any other
    compile (a disk-cache miss: loading from the cache is no compile), and ``on_end(name, seconds)`` when that
    compile ends, its callees' compiles included. Returns a function that stops watching. numba's event API."""
    import time

    from numba.core import event

    class Watch(event.Listener):
        depth = 0
        started = 0.0

        def on_start(self, e):
            if _ours(e):
                self.depth += 1
                if self.depth == 1:
                    self.started = time.perf_counter()
                    on_start(_qualname(e))

        def on_end(self, e):
            if _ours(e):
                self.depth -= 1
                if self.depth == 0 and on_end is not None:
                    on_end(_qualname(e), time.perf_counter() - self.started)

    watch = Watch()
    event.register("numba:compile", watch)
    return lambda: event.unregister("numba:compile", watch)


def _ours(e) -> bool:
    return e.data["dispatcher"].py_func.__module__.startswith("nsb_mujoco.")


def _qualname(e) -> str:
    fn = e.data["dispatcher"].py_func
    return f"{fn.__module__}.{fn.__qualname__}"


class _PackageOptLevel:
    """numba.config.OPT = PACKAGE_OPT while numba compiles one of the package's functions, the user's level while it
    compiles anything else (a plug-in's law compiled inside the package's batch function included). numba fires
    its compile event inside its global compiler lock, after a cache miss, so no other compile sees the package's
    level; the level of machine-code emission (LLVM's target machine, made once per process) stays the user's."""

    def __init__(self):
        from numba.core import event

        self.levels = []

        class Listener(event.Listener):
            def on_start(_, e):
                self.levels.append(numba.config.OPT)
                numba.config.OPT = _opt_level(PACKAGE_OPT) if _ours(e) else self.levels[0]

            def on_end(_, e):
                numba.config.OPT = self.levels.pop()

        event.register("numba:compile", Listener())


def _opt_level(level: int):
    from numba.core.config import _OptLevel

    return _OptLevel(level)


if not DISABLED and not USER_OPT:
    _PackageOptLevel()


# ---------------------------------------------------------------- bundles: many arrays as one argument

from numba import types  # noqa: E402
from numba.extending import intrinsic, overload  # noqa: E402

_BUNDLES = {}  # numba record type of a bundle → its spec


def bundle_type(spec):
    """The record type of a bundle of arrays ``spec`` [(name, dtype, ndim), ...]: each array's address and
    shape as integer fields. Handing compiled code one such record instead of the arrays costs one
    argument's dispatch instead of one per array, and the arrays it unpacks are borrowed."""
    import numpy as np

    fields = []
    for name, _, ndim in spec:
        fields.append((name, "i8"))
        fields += [(f"{name}_shape{d}", "i8") for d in range(ndim)]
    kind = np.dtype(fields, align=True)
    if not DISABLED:
        _BUNDLES[numba.from_dtype(kind)] = [(name, np.zeros(0, dtype), ndim) for name, dtype, ndim in spec]
    return kind


def view_types(spec):
    """The numba types of a bundle's arrays as compiled code unbundles them: writable, C-contiguous."""
    import numpy as np

    return [types.Array(numba.from_dtype(np.dtype(dtype)), ndim, "C") for _, dtype, ndim in spec]


def bundle(kind, spec, arrays):
    """The bundle record (1,) of ``arrays`` (in spec order; each C-contiguous, of its spec's dtype and ndim),
    or, under NUMBA_DISABLE_JIT, [the tuple of arrays]. The caller keeps the arrays alive, unchanged in
    place, while compiled code uses the bundle."""
    import numpy as np

    arrays = tuple(arrays)
    if len(arrays) != len(spec):
        raise ValueError(f"bundle: expected {len(spec)} arrays, got {len(arrays)}")
    if DISABLED:
        return [arrays]  # bundle[0] is then the arrays, as unbundle(bundle[0]) gives them in compiled code
    for (name, dtype, ndim), a in zip(spec, arrays):
        if a.ndim != ndim or a.dtype != np.dtype(dtype) or not a.flags.c_contiguous:
            raise ValueError(f"bundle: {name}: expected a C-contiguous {ndim}-d array of {np.dtype(dtype)}, got "
                             f"{a.ndim}-d {a.dtype} (contiguous: {a.flags.c_contiguous})")
    values = []
    for a in arrays:  # the record's fields in order: each array's address, then its shape
        values.append(_address(a))
        values += a.shape
    return np.array([tuple(values)], dtype=kind)


def _address(a) -> int:
    """The address of an array's data (0 for an empty array: it has no byte to point at) through ctypes' view of
    its writable buffer, about twice as fast as numpy's ``a.ctypes.data`` (which makes a helper object each
    time, and is used for a read-only array)."""
    if a.size == 0:
        return 0
    try:
        return ctypes.addressof(ctypes.c_char.from_buffer(a))
    except TypeError:  # read-only
        return a.ctypes.data


def unbundle(record):
    """The arrays of a bundle record, borrowed (compiled code; in plain Python the bundle is the arrays)."""
    return record


def _borrowed_view(context, builder, kind, address, shape, itemsize):
    """LLVM IR of a C-contiguous array of numba type ``kind`` at the i64 ``address``, of ``shape`` (i64 values),
    borrowed: no reference count (meminfo null), its memory owned elsewhere."""
    from llvmlite import ir
    from numba.np.arrayobj import make_array, populate_array

    i64 = ir.IntType(64)
    strides, step = [], i64(itemsize)
    for size in reversed(shape):
        strides.insert(0, step)
        step = builder.mul(step, size)
    view = make_array(kind)(context, builder)
    populate_array(view, data=builder.inttoptr(address, view.data.type), shape=shape, strides=strides,
                   itemsize=i64(itemsize), meminfo=None)
    return view._getvalue()


def matrix_at(dtype):
    """An intrinsic (address, rows, cols) → the borrowed (rows, cols) C-contiguous array of ``dtype`` at the int64
    address (memory that the caller keeps alive, such as an MjData field)."""
    import numpy as np

    element = numba.from_dtype(np.dtype(dtype))
    kind = types.Array(element, 2, "C")

    @intrinsic
    def view(typingctx, address, rows, cols):
        def codegen(context, builder, signature, args):
            shape = [context.cast(builder, v, t, types.int64) for v, t in zip(args[1:], signature.args[1:])]
            return _borrowed_view(context, builder, kind, args[0], shape, np.dtype(dtype).itemsize)
        return kind(types.int64, rows, cols), codegen
    return view


@intrinsic
def _views(typingctx, record):
    """The arrays of a bundle record as borrowed C-contiguous views, built directly in LLVM IR (each view's data
    pointer, shape and strides from the record's fields): far less code to compile than a carray call per array."""
    spec = _BUNDLES.get(record)
    if spec is None:
        return None
    import numpy as np

    kinds = view_types([(name, template.dtype, ndim) for name, template, ndim in spec])

    def codegen(context, builder, signature, args):
        from llvmlite import ir

        i64 = ir.IntType(64)
        base = builder.ptrtoint(args[0], i64)

        def field(name):
            at = builder.add(base, i64(record.offset(name)))
            return builder.load(builder.inttoptr(at, i64.as_pointer()))

        views = [_borrowed_view(context, builder, kind, field(name),
                                [field(f"{name}_shape{d}") for d in range(ndim)], np.dtype(template.dtype).itemsize)
                 for (name, template, ndim), kind in zip(spec, kinds)]
        return context.make_tuple(builder, signature.return_type, views)

    return types.Tuple(kinds)(record), codegen


@overload(unbundle)
def _unbundle(record):
    if record not in _BUNDLES:
        return None
    return lambda record: _views(record)
