"""The inner-layer controller protocol, the compiled controllers' base, and what every controller shares.

A controller turns the tracking error into commanded actuator forces, for a whole batch at once.
Any object with these methods is a controller (your own, in Python, runs as it is):

    class MyController:
        name = "my_controller"
        def setup(self, batch: int, n: int, p: int, dt: float) -> None:
            ...  # allocate the state of batch rows, each at its start; dt is the control period (s)
        def reset(self, rows=None) -> None:
            ...  # put batch rows ``rows`` (an int array; None: every row) back to their start
        @property
        def state(self) -> dict:
            ...  # the per-row state reset puts back, by name: arrays with the batch axis first ({}: none)
        def __call__(self, x: ControlInput) -> np.ndarray:
            ...  # return the commanded force (B, n, p); may advance the state by dt

The loop calls ``setup`` once for its batch and ``reset(rows)`` whenever rows start over (``reset()``:
all of them; a vector env's autoreset: the rows whose episodes ended); a controller object serves one loop
or policy at a time (``setup`` sizes its state for that batch). The protocol of earlier releases,
``reset(batch, n, p, dt)`` allocating and an optional ``reset_rows(ids)``, still works for this release
through :class:`DeprecatedProtocol` (a DeprecationWarning names the class and the methods to write).

A built-in controller is a :class:`CompiledController`: a frozen dataclass ``Gains`` of its options
(checked by :func:`configure`) and a law, a compiled row function

    law(gains, table, memory, x, tau, scratch)

on one batch row: ``gains`` the record (options as scalar fields, a word option as its index, and
``dt``), ``table`` the option vectors (the RBF centres), ``memory`` the controller's state of the
row (n, k, p) (its adaptive weights or gains, advanced in place), ``x`` a :class:`TrackingRow`, ``tau``
(n, p) the commanded force to write, ``scratch`` (at least len(table), and 1) workspace. The built-in
laws share one gains record type, which holds every built-in's fields and the law's code (``LAWS``),
and one compiled chain that picks the law by that code (:mod:`nsb_mujoco.core.controllers.laws`): the
closed loop's driver is then one compiled function for every built-in controller and option. A
plug-in's compiled law (``law = my_row_function``) keeps a record type of its own and runs through
the Python-controller path (``__call__``, once per step for the whole batch).
"""

from __future__ import annotations

import dataclasses
import warnings
from dataclasses import dataclass
from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np

from ...checks import finite, is_number, number, text
from ...errors import ScenarioError
from ..jit import jit
from ..records import records

SWITCH_FUNCTIONS = ("tanh", "sign")
ANTI_WINDUP = ("none", "conditional")
RBF_INPUTS = ("absolute", "relative")  # the network sees q_d, q̇_d | q_d − q_t, q̇_d − q̇_t
# the codes compiled code compares with (a gains record holds the index of the option's word)
SIGN = SWITCH_FUNCTIONS.index("sign")
NO_ANTI_WINDUP = ANTI_WINDUP.index("none")
RELATIVE_INPUT = RBF_INPUTS.index("relative")
# the built-in laws, chosen at run time by the ``law`` field of their one gains record (core.controllers.laws):
# the forces given from outside (a controller in Python, a policy), then each registered controller's
LAWS = ("given_forces", "irpd_smc", "rpd_smc", "pd_smc", "apd_smc", "asmc")
GIVEN_FORCES, IRPD_SMC, RPD_SMC, PD_SMC, APD_SMC, ASMC = range(len(LAWS))
# the built-in laws' one gains record type ("record") and compiled batch function ("apply"): registered by
# core.controllers.laws when it is imported (core.controllers imports it, and so does any controller's import)
BUILT_IN_LAWS = {}


class ControlInput(NamedTuple):
    """What a controller sees at a control step, each (B, n, p): the measured (possibly noisy) state and
    the NSB reference; ``t`` the time (s), a float while the rows share one clock (a run's rows always do),
    one per row (B,) after rows restarted on their own (a vector env's autoreset)."""

    t: float
    q: np.ndarray  # measured positions (B, n, p)
    qdot: np.ndarray  # measured velocities
    q_d: np.ndarray  # reference from the outer layer
    qdot_d: np.ndarray
    qddot_d: np.ndarray
    target: np.ndarray | None = None  # the target's position (B, p), as the outer layer sees it
    target_velocity: np.ndarray | None = None  # (B, p)
    ctrlrange: np.ndarray | None = None  # each row's actuator range [lower, upper] (B, 2), N: MuJoCo clips to it

    @property
    def e(self) -> np.ndarray:
        """e = q_d − q̂."""
        return self.q_d - self.q

    @property
    def edot(self) -> np.ndarray:
        """ė = q̇_d − q̂̇."""
        return self.qdot_d - self.qdot


def read_only(x: ControlInput) -> ControlInput:
    """x with every array a read-only copy, as a Python controller receives it: one that writes into its
    inputs raises instead of corrupting the loop's state."""
    def frozen(a):
        if not isinstance(a, np.ndarray):
            return a
        a = a.copy()
        a.flags.writeable = False
        return a

    return ControlInput(*(frozen(v) for v in x))


def step_time(t: np.ndarray):
    """ControlInput.t from the rows' times (B,): a float while they agree, else the array."""
    t = np.asarray(t, dtype=float)
    return float(t[0]) if (t == t[0]).all() else t


class TrackingRow(NamedTuple):
    """A law's input for one batch row: the errors and the reference, each (n, p), and the target (p,)."""

    e: np.ndarray
    edot: np.ndarray
    q_d: np.ndarray
    qdot_d: np.ndarray
    qddot_d: np.ndarray
    target: np.ndarray  # (p,) position
    target_velocity: np.ndarray  # (p,)
    lower: float  # the row's actuator range (N)
    upper: float


@runtime_checkable
class Controller(Protocol):
    """The controller protocol (the module docstring): ``setup`` allocates, ``reset(rows=None)`` puts rows back,
    ``state`` declares what it puts back."""

    name: str

    def setup(self, batch: int, n: int, p: int, dt: float) -> None: ...

    def reset(self, rows=None) -> None: ...

    @property
    def state(self) -> dict: ...

    def __call__(self, x: ControlInput) -> np.ndarray: ...


NEW_METHODS = "setup(batch, n, p, dt) and reset(rows=None)"


def as_controller(controller):
    """``controller`` as the loop and the policies drive it: itself if it has ``setup`` (the protocol), else an
    object of the protocol of earlier releases (``reset(batch, n, p, dt)``, optionally ``reset_rows(ids)``) seen
    through :class:`DeprecatedProtocol`, with one DeprecationWarning naming its class and the methods to write.
    TypeError for an object of neither (no ``reset`` or not callable)."""
    if isinstance(controller, DeprecatedProtocol) or callable(getattr(controller, "setup", None)):
        return controller
    cls = type(controller).__name__
    if not callable(getattr(controller, "reset", None)) or not callable(controller):
        raise TypeError(f"{cls} does not implement the controller protocol (name, {NEW_METHODS}, "
                        "__call__(ControlInput))")
    warnings.warn(f"controller {cls}: reset(batch, n, p, dt) and reset_rows(ids) are the controller protocol of "
                  f"earlier releases and stop working in the next one; write {NEW_METHODS} instead "
                  "(docs/developing.md, \"A controller of your own\")", DeprecationWarning, stacklevel=3)
    return DeprecatedProtocol(controller)


def resets_single_rows(controller) -> bool:
    """Whether ``reset(rows)`` of a controller (as_controller's) can put some rows back while the others go on:
    always in the protocol; for one of earlier releases, if it has ``reset_rows(ids)``."""
    return not isinstance(controller, DeprecatedProtocol) or hasattr(controller.controller, "reset_rows")


class DeprecatedProtocol:
    """A controller of earlier releases (``reset(batch, n, p, dt)`` allocating, optionally ``reset_rows(ids)``)
    seen through the protocol, for this release: ``setup`` calls its ``reset(batch, n, p, dt)``, ``reset()``
    calls it again, ``reset(rows)`` its ``reset_rows(rows)``. A policy (envs.policies) may restart single rows of
    one without ``reset_rows``: then the arrays of its attributes shaped (batch, n, ...) are taken as its state (the
    guess of earlier releases, which the protocol's declared ``state`` replaces). Its other attributes are the
    controller's."""

    def __init__(self, controller):
        self.controller = controller
        self.name = getattr(controller, "name", type(controller).__name__)
        self._shape = None

    def __getattr__(self, key):
        if key == "controller":  # not yet set (copy, pickle)
            raise AttributeError(key)
        return getattr(self.controller, key)

    def setup(self, batch: int, n: int, p: int, dt: float) -> None:
        self._shape = (int(batch), int(n), int(p), float(dt))
        self.controller.reset(*self._shape)

    def reset(self, rows=None) -> None:
        if rows is None:
            self.controller.reset(*self._shape)
        elif hasattr(self.controller, "reset_rows"):
            self.controller.reset_rows(np.atleast_1d(np.asarray(rows, dtype=np.int64)))
        else:
            self._reset_found_state(np.atleast_1d(np.asarray(rows, dtype=np.int64)))

    @property
    def state(self) -> dict:
        """The arrays of the controller's attributes shaped (batch, n, ...), by attribute path."""
        return {".".join(path): _attribute(self.controller, path) for path in self._state_paths(self.controller)}

    def _state_paths(self, obj, depth: int = 2, prefix=()) -> list:
        batch, n = self._shape[:2]
        found = []
        for key, value in vars(obj).items():
            if isinstance(value, np.ndarray):
                if value.ndim >= 2 and value.shape[:2] == (batch, n):
                    found.append(prefix + (key,))
            elif depth > 0 and hasattr(value, "__dict__") and not isinstance(value, type):
                found.extend(self._state_paths(value, depth - 1, prefix + (key,)))
        return found

    def _reset_found_state(self, rows) -> None:
        """Reset all, then give the other rows back their state (found again after the reset, which may replace
        the objects that hold it)."""
        saved = [(path, _attribute(self.controller, path).copy()) for path in self._state_paths(self.controller)]
        self.controller.reset(*self._shape)
        keep = np.ones(self._shape[0], dtype=bool)
        keep[rows] = False
        for path, old in saved:
            _attribute(self.controller, path)[keep] = old[keep]

    def __call__(self, x: ControlInput) -> np.ndarray:
        return self.controller(x)

    def __repr__(self) -> str:
        return repr(self.controller)


def _attribute(obj, path):
    for key in path:
        obj = getattr(obj, key)
    return obj


# ---------------------------------------------------------------- a Gains field's rules: values, search ranges

def tunable(default: float, range=None, log: bool = True, positive: bool = False):
    """A number field of a ``Gains`` dataclass with the range ``nsb-mujoco tune`` searches: ``range=(lo, hi)``
    on a log scale (or linear with ``log=False``). Without this metadata a float gain with a positive finite
    default is searched in [default/10, 10·default], log scale; ``fixed(default)`` keeps a gain out of the
    search. ``positive``: zero is refused too (a gain that divides or sets a scale); any number option must be
    finite and non-negative. Built-in and plug-in controllers declare these rules this one way."""
    return dataclasses.field(default=default, metadata={"range": None if range is None else tuple(range),
                                                        "log": bool(log), "positive": bool(positive)})


def fixed(default, positive: bool = False):
    """A ``Gains`` field that ``nsb-mujoco tune`` leaves at its value (not searched)."""
    return dataclasses.field(default=default, metadata={"tune": False, "positive": bool(positive)})


def choice(default: str, words):
    """A word option of a ``Gains`` dataclass: one of ``words`` (the gains record holds the word's index, so the
    law compares it with a code, e.g. ``SIGN = SWITCH_FUNCTIONS.index("sign")``)."""
    words = tuple(words)
    if default not in words:
        raise ValueError(f"choice: the default {default!r} is not one of {words}")
    return dataclasses.field(default=default, metadata={"choices": words})


def option_words(f: dataclasses.Field) -> tuple:
    """The words of a word option (a ``choice`` field); TypeError naming the field if it has none."""
    words = f.metadata.get("choices")
    if words is None:
        raise TypeError(f"Gains field {f.name!r}: a word option is declared with choice(default, words)")
    return words


# ---------------------------------------------------------------- shared pieces of the laws

@dataclass(frozen=True)
class SlidingGains:
    """The options every built-in law has (each controller's Gains adds its own)."""

    k: float = 1.0  # the robust (switching) gain
    r: float = 4.0  # the sliding constant of s = ė + r e
    switch: str = choice("tanh", SWITCH_FUNCTIONS)  # sgn(s) or tanh(s)


@dataclass(frozen=True)
class AdaptationOptions:
    """How an adaptive law learns (default: as printed). ``anti_windup: conditional`` makes no update on an
    axis whose command lies outside the actuators' ctrlrange at that step; ``leakage`` σ_m > 0 adds the
    σ-modification −σ_m (estimate − its start) to the update."""

    anti_windup: str = choice("none", ANTI_WINDUP)
    leakage: float = 0.0


@dataclass(frozen=True)
class AdaptiveGains(AdaptationOptions, SlidingGains):
    """The options of an adaptive switching gain ρ̂: ρ̂̇ = μ (|s| − σ_m (ρ̂ − ρ̂_0)) per axis, ρ̂(0) = ρ̂_0,
    kept ≤ rho_max."""

    mu: float = 2.0
    rho0: float = 0.1  # ρ̂(0)
    rho_max: float = float("inf")  # projection: ρ̂ never above this


@jit
def sliding_surface(e, edot, r):
    """s = ė + r e (eq. 6)."""
    return edot + r * e


@jit
def switch(s, use_sign):
    """sgn(s), or its chatter-free replacement tanh(s) (Remark 4.1)."""
    return np.sign(s) if use_sign else np.tanh(s)


@jit
def learns(gains, x, command):
    """Whether an adaptive law updates its estimate on an axis that commanded ``command`` (AdaptationOptions:
    not while the command lies outside the row's actuator range, x.lower..x.upper, under anti_windup
    conditional)."""
    return gains.anti_windup == NO_ANTI_WINDUP or (x.lower <= command and command <= x.upper)


@jit
def adapt_gain(gains, rho, x, i, a, s, command):
    """ρ̂ ← min(ρ̂ + dt μ (|s| − σ_m (ρ̂ − ρ̂_0)), rho_max) for robot i, axis a (explicit Euler), unless the
    axis does not learn at this command (learns(): x the row's TrackingRow); rho (n, 1, p)."""
    if learns(gains, x, command):
        r = rho[i, 0, a]
        rho[i, 0, a] = min(r + gains.dt * gains.mu * (abs(s) - gains.leakage * (r - gains.rho0)), gains.rho_max)


# ---------------------------------------------------------------- the per-axis laws' loop

@jit
def keep_state(gains, memory, x, i, a, s, command):
    """The state update of a per-axis law without state."""


@jit(inline="always")  # its callers pass their functions: inlined, those calls are static
def per_axis_law(gains, memory, x, tau, axis, update):
    """The law of a controller whose command is per robot and axis, on one batch row: tau[i, a] = axis(gains, memory,
    i, a, e, ė, s) with the state at step k, then update(gains, memory, x, i, a, s, tau[i, a]) (keep_state, or
    adapt_gain); s = ė + r e."""
    n, p = x.e.shape
    for i in range(n):
        for a in range(p):
            e, edot = x.e[i, a], x.edot[i, a]
            s = sliding_surface(e, edot, gains.r)
            tau[i, a] = axis(gains, memory, i, a, e, edot, s)
            update(gains, memory, x, i, a, s, tau[i, a])


@jit(nrt=True, inline="always", cache=False)
def apply_rows(law, gains, table, memory, e, edot, q_d, qdot_d, qddot_d, target, target_velocity, ctrlrange, tau):
    """``law`` (a compiled row function) for every batch row: gains (1,) records, memory (B, n, k, p), the target
    (B, p), the actuator ranges (B, 2), the rest (B, n, p). Inlined into its callers (core.controllers.laws.apply_law
    for the built-ins): its type holds the law's function, which compiled code passed on would hold by its address
    in this process, and numba caches no such code (a plug-in's law called from Python: not cached either)."""
    g = gains[0]
    scratch = np.empty(max(table.shape[0], 1))
    for b in range(e.shape[0]):
        law(g, table, memory[b], TrackingRow(e[b], edot[b], q_d[b], qdot_d[b], qddot_d[b], target[b],
                                             target_velocity[b], ctrlrange[b, 0], ctrlrange[b, 1]), tau[b], scratch)


# ---------------------------------------------------------------- options

def gains_record_type(gains_cls) -> np.dtype:
    """The record type of a Gains dataclass: a float field per number, a word option (OPTION_CHOICES) as the
    index of its word, tuples left to the table; then ``dt``, the control period."""
    fields = []
    for f in dataclasses.fields(gains_cls):
        if isinstance(f.default, str):
            option_words(f)
            fields.append((f.name, "i8"))
        elif not isinstance(f.default, tuple):
            fields.append((f.name, "f8"))
    fields.append(("dt", "f8"))
    return np.dtype(fields, align=True)


def configure(gains_cls, overrides: dict, controller: str, paths: dict | None = None):
    """Build ``gains_cls`` from defaults and overrides; a bad key is named by ``paths[key]``
    (default ``controller.key``)."""
    fields = {f.name: f for f in dataclasses.fields(gains_cls)}
    values = {}
    paths = paths or {}
    for key, value in overrides.items():
        path = paths.get(key, f"controller.{key}")
        if key not in fields:
            inherited = {f.name for base in gains_cls.__mro__[1:] if dataclasses.is_dataclass(base)
                         for f in dataclasses.fields(base)}
            listed = [name for name in fields if name not in inherited] + [name for name in fields if name in inherited]
            raise ScenarioError(f"{path}: not an option of {controller} (options: {', '.join(listed)})")
        default = fields[key].default
        positive = fields[key].metadata.get("positive", False)
        if isinstance(default, str):
            words = option_words(fields[key])
            if value not in words:
                raise ScenarioError(f"{path}: expected one of {', '.join(words)}, got {value!r}")
        elif isinstance(default, tuple):
            if (not isinstance(value, (list, tuple)) or not value
                    or not all(is_number(v) and finite(v, MAX_OPTION) for v in value)):
                raise ScenarioError(f"{path}: expected a non-empty list of finite numbers (each of magnitude at most "
                                    f"{MAX_OPTION:g}), got {text(value)}")
            value = tuple(float(v) for v in value)
        else:
            value = number(path, value, positive=positive, limit=MAX_OPTION)
        values[key] = value
    return gains_cls(**values)


MAX_OPTION = 1e10  # as for scenario numbers: larger gains only overflow


# ---------------------------------------------------------------- the built-in controllers' base

class GainsController:
    """A controller whose keyword options are a frozen dataclass ``Gains``, checked by configure()."""

    name = ""
    Gains = None

    def __init__(self, _paths=None, **gains):
        self.gains = configure(self.Gains, gains, self.name, _paths)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.gains})"


class CompiledController(GainsController):
    """A controller with a compiled law (see the module docstring). Subclasses set ``name``, ``Gains``, and either
    ``law_code`` (a built-in: its index in LAWS, the law in core.controllers.laws' chain) or ``law`` (a plug-in's
    row function, on the record type of its Gains); ``memory_slots(p)`` and ``memory_start`` give the per-robot
    state's size and initial value.

    After ``setup``: ``params`` (1,) the gains record (with dt), ``table`` the option vectors,
    ``memory`` (B, n, k, p) the state (``state["memory"]``), which the closed loop advances in place and
    ``reset(rows)`` puts back to ``memory_start``.
    """

    law = None
    law_code = None
    memory_start = 0.0

    def __init_subclass__(cls, **kw):
        super().__init_subclass__(**kw)
        if cls.Gains is None:  # a base of several controllers
            return
        if cls.law is None and cls.law_code is None:
            raise TypeError(f"{cls.__name__}: a compiled controller sets law, its row function")
        cls.record = None if cls.built_in() else gains_record_type(cls.Gains)

    @classmethod
    def built_in(cls) -> bool:
        """Whether the law is a built-in one (law_code), run inside the closed loop's one compiled driver; a
        plug-in's own ``law`` runs through the Python-controller path (``__call__`` once per step)."""
        return cls.law is None

    def __init__(self, _paths=None, **gains):
        super().__init__(_paths, **gains)
        vectors = [getattr(self.gains, f.name) for f in dataclasses.fields(self.Gains)]
        self.table = np.array([v for vector in vectors if isinstance(vector, tuple) for v in vector], dtype=float)
        self.params = self.memory = None
        self.actuator_range = (-np.inf, np.inf)

    def memory_slots(self, p: int) -> int:
        """Per robot, the state's rows of p values (k of memory (B, n, k, p))."""
        return 0

    def set_actuator_range(self, ctrlrange) -> None:
        """The actuators' [lower, upper] (N) that anti_windup conditional compares commands with when a
        ControlInput does not carry its rows' ``ctrlrange`` (default: unbounded). The closed loop gives each
        row its own (the row's plant); an env's policy sets its scenario's here."""
        self.actuator_range = (float(ctrlrange[0]), float(ctrlrange[1]))

    def gains_record(self, dt: float) -> np.ndarray:
        """The gains as the law takes them: a (1,) record of core.controllers.laws.LAW_GAINS with the law's code (a
        built-in), or of the plug-in's own record type; ``dt`` the control period."""
        values = {}
        for f in dataclasses.fields(self.Gains):
            value = getattr(self.gains, f.name)
            if isinstance(value, str):
                values[f.name] = option_words(f).index(value)
            elif not isinstance(value, tuple):
                values[f.name] = value
        if self.built_in():
            return records(BUILT_IN_LAWS["record"], dt=float(dt), law=self.law_code, **values)
        return records(self.record, dt=float(dt), **values)

    def setup(self, batch: int, n: int, p: int, dt: float) -> None:
        """The gains record for the control period ``dt`` and the memory of ``batch`` rows, at its start."""
        self.dt = float(dt)
        self.params = self.gains_record(dt)
        self.memory = np.full((batch, n, self.memory_slots(p), p), float(self.memory_start))

    def reset(self, rows=None, *deprecated) -> None:
        """Batch rows ``rows`` (None: every row) back to the start of their memory. (``reset(batch, n, p, dt)``,
        the protocol of earlier releases, is ``setup``: it still works for this release, with a warning.)"""
        if deprecated:
            warnings.warn(f"{type(self).__name__}.reset(batch, n, p, dt) is the controller protocol of earlier "
                          "releases: call setup(batch, n, p, dt)", DeprecationWarning, stacklevel=2)
            self.setup(rows, *deprecated)
            return
        self.memory[slice(None) if rows is None else rows] = self.memory_start

    def reset_rows(self, ids) -> None:
        """``reset(ids)``, by its name of earlier releases (a warning)."""
        warnings.warn(f"{type(self).__name__}.reset_rows(ids) is the controller protocol of earlier releases: call "
                      "reset(rows)", DeprecationWarning, stacklevel=2)
        self.reset(ids)

    @property
    def state(self) -> dict:
        """The per-row state reset puts back: {"memory": (B, n, k, p)}."""
        return {"memory": self.memory}

    def __call__(self, x: ControlInput) -> np.ndarray:
        q = np.asarray(x.q, dtype=float)
        tau = np.empty(q.shape)
        parts = [_read_only(a) for a in (x.e, x.edot, x.q_d, x.qdot_d, x.qddot_d)]
        if x.target is None or x.target_velocity is None:
            if getattr(self.gains, "rbf_input", "absolute") != "absolute":
                raise ValueError(f"{self.name}: rbf_input {self.gains.rbf_input} needs the target in the "
                                 "ControlInput (target, target_velocity)")
            target = velocity = _read_only(np.zeros((q.shape[0], q.shape[2])))
        else:
            target, velocity = (_read_only(np.broadcast_to(v, (q.shape[0], q.shape[2])))
                                for v in (x.target, x.target_velocity))
        ctrlrange = _read_only(np.broadcast_to(self.actuator_range if x.ctrlrange is None else x.ctrlrange,
                                               (q.shape[0], 2)))
        arrays = (self.params, self.table, self.memory, *parts, target, velocity, ctrlrange, tau)
        if self.built_in():
            BUILT_IN_LAWS["apply"](*arrays)
        else:  # a plug-in's law: compiled once per process for its own record type
            apply_rows(self.law, *arrays)
        return tau


def _read_only(a) -> np.ndarray:
    """A C-contiguous float64 read-only view (a copy only where needed): the law's inputs, so that the batch
    function sees one array type whether a caller passed its own arrays, views or broadcasts (numba types a
    read-only array apart from a writable one, and would compile the law again)."""
    view = np.ascontiguousarray(a, dtype=float).view()
    view.flags.writeable = False
    return view


class AdaptiveController(CompiledController):
    """A per-axis law with an adaptive switching gain ρ̂ (AdaptiveGains, adapt_gain): memory (B, n, 1, p),
    ρ̂(0) = ρ̂_0."""

    def memory_slots(self, p: int) -> int:
        return 1

    @property
    def memory_start(self) -> float:
        return self.gains.rho0
