"""The scenario schema: one :class:`Key` per scenario key (path, kind, bounds, default, unit, doc).

It drives the validation in :mod:`nsb_mujoco.scenario` (the allowed and required keys of each section, the
defaults, the number, choice and boolean checks of plain values), the key tables of ``docs/scenarios.md``
(:func:`render_docs` writes them between ``<!-- scenario keys: … -->`` markers; ``tests/write_scenario_docs.py``
rewrites the file, a test checks it is up to date) and the fuzzer's key names. Choices come from where the
words are used (``core``, ``schedules``), never copies.

A path is dotted (``outer.chi.mode``); ``[k]`` stands for a list index (``obstacles[k].radius``). A key of a
plain kind (float, int, bool, str with or without choices, ``per_robot``) is read and checked by
``scenario/checker.py: Checker.setting``; a key of kind ``dict`` is a section whose keys are the keys below it; a
key of kind ``structure`` is checked by its own code in the scenario package (``scenario/validation.py``,
``scenario/schedule_sections.py``: lists of obstacles, disturbance pieces, faults, motions, ranges) and is listed
here for its allowed name, default and doc. A plain key that the package's code does not read itself is still
validated, defaulted and kept in ``Scenario.settings`` (its value by path).
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from typing import Any

from .core.metrics import COLLISION_RULES
from .core.outer import CHI_MODES, EVALUATE_ON, FEEDFORWARDS, RING_JACOBIANS

__all__ = ["Key", "Relative", "REQUIRED", "SCHEMA", "key", "keys_of", "required_of", "default_of", "key_names",
           "plain_keys", "render_docs", "undocumented"]

MAX_MAGNITUDE = 1e10  # MuJoCo's mjMAXVAL: a larger position, velocity or acceleration is "bad" to MuJoCo


class _Required:
    def __repr__(self) -> str:
        return "REQUIRED"


REQUIRED = _Required()  # a key's default when it must be given


@dataclass(frozen=True)
class Relative:
    """A default that is ``factor`` times another value of the scenario (``of``: ``R``, ``l``, ``d``, ``d_r``,
    or a key path): ``success.tracking`` defaults to 0.02 R."""

    factor: float
    of: str

    def text(self) -> str:
        return f"= {self.of}" if self.factor == 1.0 else f"{self.factor:g} {self.of}"


PLAIN_KINDS = (float, int, bool, str, "per_robot")


@dataclass(frozen=True)
class Key:
    """One scenario key. ``default``: the value when absent (REQUIRED: it must be given; None: absent means
    off); ``nullable``: an explicit null also means the default. ``positive``/``nonnegative``/``limit`` bound a
    number (``limit``: the largest magnitude, None: any); ``choices`` the words of a str. ``type_text`` and
    ``default_text`` replace the docs' generated type and default where a kind does not say it all."""

    path: str
    kind: Any
    doc: str
    default: Any = REQUIRED
    unit: str = ""
    positive: bool = False
    nonnegative: bool = False
    limit: float | None = MAX_MAGNITUDE
    choices: tuple = ()
    nullable: bool = False
    type_text: str = ""
    default_text: str = ""

    @property
    def section(self) -> str:
        return self.path.rpartition(".")[0]

    @property
    def name(self) -> str:
        return self.path.rpartition(".")[2]

    @property
    def plain(self) -> bool:
        return self.kind in PLAIN_KINDS

    def number_bounds(self) -> dict:
        return {"positive": self.positive, "nonnegative": self.nonnegative, "integer": self.kind is int,
                "limit": self.limit}

    def type_words(self) -> str:
        if self.type_text:
            return self.type_text
        if self.kind is dict:
            return "mapping"
        if self.kind is bool:
            return "boolean"
        if self.choices:
            words = [f"`{c}`" for c in self.choices]
            return " or ".join(words) if len(words) == 2 else ", ".join(words[:-1]) + ", or " + words[-1]
        if self.kind is str:
            return "string"
        noun = {float: "number", int: "integer", "per_robot": "per-robot number"}[self.kind]
        bound = " > 0" if self.positive else " ≥ 0" if self.nonnegative else ""
        return noun + bound + (" or null" if self.nullable else "")

    def default_words(self) -> str:
        if self.default_text:
            return self.default_text
        if self.default is REQUIRED:
            return "**required**"
        if isinstance(self.default, Relative):
            return f"`{self.default.text()}`"
        shown = self.default if isinstance(self.default, str) and self.default else json.dumps(self.default)
        return f"`{shown}`"


def _section(path: str, doc: str, default: Any = None, **kw) -> Key:
    return Key(path, dict, doc, default={} if default is None else default, **kw)


_m, _mps = "m", "m/s"

SCHEMA: tuple[Key, ...] = (
    # ---- top level
    Key("name", str, "label in metrics and summaries; a non-string or a name with a line break is refused",
        default=None, type_text="string (one line)", default_text="file stem"),
    Key("description", str, "one-line description (shown by `nsb-mujoco list`)", default=""),
    Key("dim", int, "`p`, the dimension of the workspace", type_text="integer, 2 or 3"),
    Key("duration", float, "simulated time; at least one control period (`timestep · control_decimation`)",
        default=10.0, unit="s", positive=True),
    Key("timestep", float, "MuJoCo physics step `h`", default=0.001, unit="s", positive=True),
    Key("control_decimation", int, "the controller and NSB layer run every this many physics steps", default=1,
        unit="steps", positive=True),
    Key("seed", int, "seed of measurement noise and gaussian disturbances (`--seed` overrides)", default=0,
        nonnegative=True, limit=None),
    _section("robots", "[robots](#robots)", default=REQUIRED),
    _section("target", "`{motion: …}`, the target's [motion](#motion)", default=REQUIRED),
    Key("obstacles", "structure", "[obstacles](#obstacles)", default=[], type_text="list"),
    _section("outer", "[NSB outer layer](#outer)", default=REQUIRED),
    Key("controller", "structure", "[inner-controller options](#controller)", default={}, type_text="mapping"),
    Key("disturbance", "structure", "[disturbance pieces](#disturbance)", default=[], type_text="list"),
    _section("noise", "[measurement noise](#noise-divergence-physics)"),
    _section("divergence", "[divergence bounds](#noise-divergence-physics)"),
    _section("physics", "[gravity and contacts](#noise-divergence-physics)"),
    Key("faults", "structure", "[fault pieces](#faults): actuator failure and bias, sensor dropout, a robot lost",
        default=[], type_text="list"),
    _section("success", "[when the task counts as done](#success)"),
    Key("randomize", dict, "[per-seed draws](#randomize): starts, masses, disturbance amplitude, an obstacle on a "
        "path", default=None, default_text="absent"),
    # ---- robots
    Key("robots.initial_positions", "structure", "`q_i(0)`, one per robot (`n` = its length); robots start at "
        "rest; no two may coincide; each within `divergence.distance` of the target at t = 0", unit=_m,
        type_text="list of 3 to 256 p-vectors"),
    Key("robots.mass", "per_robot", "body mass (model uncertainty; controllers never read it); 1e-15 is MuJoCo's "
        "smallest mass of a moving body", default=1.0, unit="kg", positive=True,
        type_text="per-robot number ≥ 1e-15"),
    Key("robots.damping", "per_robot", "linear damping of each slide joint", default=0.0, unit="N·s/m",
        nonnegative=True),
    Key("robots.radius", float, "radius of the sphere geom (drawing; collisions if `physics.contacts`)",
        default=0.3, unit=_m, positive=True),
    Key("robots.ctrlrange", "structure", "range of every actuator; MuJoCo clips the command to it",
        default=[-100.0, 100.0], unit="N", type_text="`[lower, upper]`, lower < upper"),
    Key("target.motion", "structure", "the target's position over time", unit=_m, type_text="[motion](#motion)"),
    # ---- obstacles
    Key("obstacles[k].motion", "structure", "centre `q_o(t)`; a motion that moves makes it a mocap body",
        type_text="[motion](#motion)"),
    Key("obstacles[k].radius", float, "radius of the sphere geom (the avoidance task uses `outer.d`, centre to "
        "centre); a robot whose body overlaps it (centres closer than this plus `robots.radius`) fails the task "
        "([success](#success))", default=0.5, unit=_m, positive=True),
    # ---- outer
    Key("outer.R", float, "distance to the target (task 3)", unit=_m, positive=True),
    Key("outer.d", float, "safety distance to an obstacle centre (task 1 active while ‖q_i − q_o‖ < d); at least "
        "every obstacle's radius plus `robots.radius` (a smaller `d` would let a robot's body into an obstacle's, "
        "and is refused)", unit=_m, positive=True),
    Key("outer.l", "structure", "ring spacing (task 2); `auto` = `2R sin(π/n)` in 2D; in 3D `√2 R` for n = 6, "
        "`√(8/3) R` for n = 4, any other n is an error", default="auto", unit=_m, type_text="`auto` or number > 0"),
    Key("outer.ring_order", "structure", "ring order `k_1…k_n`; `auto` sorts the robots by their angle around the "
        "target at t = 0 in 2D, index order in 3D — per run, from that run's own starts (those `randomize:` drew, "
        "or `reset(initial_positions=…)`'s), taken again at every reset; a list stays as given. `trajectory.npz` "
        "holds the run's `ring_order`", default="auto", type_text="`auto` or a permutation of `0..n−1`"),
    Key("outer.ring_jacobian", str, "`gradient`: the true Jacobian of f₂ (δ_jᵀ in block k_j and −δ_jᵀ in block "
        "k_{j−1}) with its Moore–Penrose pseudoinverse (the paper prints a block-diagonal form, which is not the "
        "gradient); `paper`: the printed block-diagonal form and its printed pseudoinverse", default="gradient",
        choices=RING_JACOBIANS),
    Key("outer.gains.ring", "per_robot", "diagonal of Λ₂: entry j is the gain of ring row j (the edge from "
        "`k_{j−1}` to `k_j`), by ring position, not by robot", default=2.0, unit="1/s", positive=True,
        type_text="per-position number > 0"),
    Key("outer.gains.radius", "per_robot", "diagonal of Λ₃", default=2.0, unit="1/s", positive=True),
    Key("outer.evaluate_on", str, "tasks evaluated on the integrated reference `q_d` or on the measured positions",
        default="reference", choices=EVALUATE_ON),
    Key("outer.target_feedforward", str, "target-velocity feedforward in task 3: `none` (the paper), `radial` adds "
        "`J₃⁺J₃(1⊗q̇_t)` (`true` means `radial`; the ring task's projection undoes part of it, so it roughly halves "
        "the radial lag in Case 1), `translation` adds `1⊗q̇_t`, which lies in the null space of J₂ and removes the "
        "lag", default="none", choices=FEEDFORWARDS, type_text="`none`, `radial`, `translation`, or a boolean",
        default_text="`false` (= `none`)"),
    _section("outer.chi", "obstacle gain χ, below"),
    Key("outer.robot_avoidance", dict, "keep robots `d_r` apart (centre to centre): a task-1 row for every pair "
        "closer than `d_r` ([math](math.md#the-outer-layer-three-tasks-and-their-composition)); the verdict then "
        "also asks `robot_separation_min ≥ d_r − success.separation_margin`; null or `false`: off", default=None,
        type_text="`{distance: d_r}`", default_text="off"),
    Key("outer.robot_avoidance.distance", float, "`d_r`", unit=_m, positive=True),
    Key("outer.centroid_task", dict, "task 4, lowest priority: the formation's centroid to the target; null or "
        "`false`: off", default=None, type_text="`{gain: Λ₄}`", default_text="off"),
    Key("outer.centroid_task.gain", float, "`Λ₄`", default=2.0, unit="1/s", positive=True),
    Key("outer.max_reference_speed", float, "each robot's composed `q̇_d` is scaled down to this speed where it is "
        "faster (a singular task: a robot on the target, two robots at one point); the run counts those steps "
        "(`reference_capped_steps`) and fails the task. The paper cases' start-up reference speeds reach about "
        "11 m/s", default=50.0, unit=_mps, positive=True),
    Key("outer.chi.mode", str, "eq. (26) or a fixed gain", default="adaptive", choices=CHI_MODES),
    Key("outer.chi.value", float, "χ in `constant` mode", default=1.0, positive=True),
    Key("outer.chi.rho", float, "ϱ, added to χ*", default=0.1, nonnegative=True),
    Key("outer.chi.r", float, "the sliding constant `r` in eq. (26) (separate from the controller's `r`)",
        default=4.0, positive=True),
    Key("outer.chi.gamma", float, "γ in eq. (26)", default=Relative(1.0, "outer.chi.r"), positive=True,
        nullable=True),
    Key("outer.chi.min", float, "χ_min, also used where eq. (26) has no real solution", default=1.0, positive=True,
        type_text="number > 0, ≤ `max`"),
    Key("outer.chi.max", float, "χ_max cap", default=50.0, positive=True),
    # ---- noise, divergence, physics
    Key("noise.position_std", float, "std of zero-mean Gaussian noise on measured positions, per axis and control "
        "step, seeded", default=0.0, unit=_m, nonnegative=True),
    Key("noise.velocity_std", float, "the same on measured velocities", default=0.0, unit=_mps, nonnegative=True),
    Key("divergence.distance", float, "a run is marked diverged when a robot gets farther than this from the "
        "**target** (or any state or command is non-finite, or MuJoCo warns: see below); the bound moves with the "
        "target, so a formation far from the origin is not diverged. Robots that were lost or whose actuators all "
        "failed (gain 0) are not looked at. Replaces `divergence.position` (a box around the origin), which is "
        "refused", default=1000.0, unit=_m, positive=True),
    Key("divergence.velocity", float, "a robot faster than this (its speed ‖q̇_i‖; the same robots looked at)",
        default=1000.0, unit=_mps, positive=True),
    Key("physics.gravity", bool, "gravity (0, 0, −9.81) on", default=False),
    Key("physics.contacts", bool, "collisions between the robot and obstacle spheres (robot–robot too)",
        default=False),
    # ---- success: the task is done only if ...
    Key("success.tracking", float, "every robot's final-window mean of ‖q_d,i − q_i‖ is at most this",
        default=Relative(0.02, "R"), unit=_m, nonnegative=True),
    Key("success.radius", float, "every robot's final-window mean of \\|‖q_i − q_t‖ − R\\| is at most this",
        default=Relative(0.05, "R"), unit=_m, nonnegative=True),
    Key("success.spacing", float, "every ring edge's final-window mean of \\|‖q_{k_j} − q_{k_{j−1}}‖ − l\\| is at "
        "most this", default=Relative(0.05, "l"), unit=_m, nonnegative=True),
    Key("success.clearance_margin", float, "no robot ever comes closer to an obstacle's centre than `d −` this "
        "(scenarios with obstacles)", default=Relative(0.25, "d"), unit=_m, nonnegative=True),
    Key("success.separation_margin", float, "no two robots ever come closer than `d_r −` this (only with "
        "`outer.robot_avoidance`; below `d_r`)", default=Relative(0.25, "d_r"), unit=_m, nonnegative=True),
    Key("success.collisions", str, "`forbid`: no two working robots' bodies ever overlap (centres closer than "
        "`2 × robots.radius`: `collision_time`), and no working robot's body ever overlaps an obstacle's (centres "
        "closer than the two radii: `obstacle_collision_time`), whatever `outer.d` says; `allow`: robots are points "
        "to the verdict (the collision metrics are still measured)", default="forbid", choices=COLLISION_RULES),
    Key("success.final_separation", float, "no two robots come closer than this in the final window "
        "(`robot_separation_final`): an optional stricter bound than the collision criterion, on the final window "
        "alone (e.g. `1.0` for robots that must end a metre apart); 0: not judged", default=0.0, unit=_m,
        nonnegative=True),
    # ---- randomize
    Key("randomize.jitter", float, "add a uniform offset in `[−jitter, jitter]` per robot and axis to "
        "`robots.initial_positions`; refused if it could start a robot beyond `divergence.distance` from the "
        "target", default=0.0, unit=_m, nonnegative=True),
    Key("randomize.annulus", "structure", "instead: each robot at a uniform distance in this range from the "
        "target's start, in a uniform direction (circle in 2D, sphere in 3D); `r_max` beyond `divergence.distance` "
        "is refused", default=None, unit=_m, type_text="`[r_min, r_max]`, ≥ 0", default_text="absent"),
    Key("randomize.mass", "structure", "a uniform multiplier of each robot's `robots.mass` (model uncertainty: no "
        "controller reads the mass); refused if it could draw a mass below MuJoCo's smallest (1e-15 kg)",
        default=None, type_text="`[lo, hi]`, > 0", default_text="absent"),
    Key("randomize.disturbance", "structure", "one uniform multiplier of the whole `disturbance`", default=None,
        type_text="`[lo, hi]`, ≥ 0", default_text="absent"),
    Key("randomize.obstacle", dict, "move obstacle `obstacle` (its whole motion) onto robot `robot`'s straight "
        "path from its drawn start to its place on the ring, `fraction` of the way; the place is at distance `R` "
        "from the target's position at time `at`, in the direction of the start from the target's start",
        default=None, default_text="absent"),
    Key("randomize.obstacle.robot", int, "the robot whose path it is on (an index below n)", nonnegative=True),
    Key("randomize.obstacle.obstacle", int, "the obstacle moved (an index below the obstacles listed)", default=0,
        nonnegative=True),
    Key("randomize.obstacle.fraction", float, "how far along the path, in [0, 1]", default=0.5, nonnegative=True),
    Key("randomize.obstacle.at", float, "the time of the target's position that places the ring", default=0.0,
        unit="s", nonnegative=True),
)


def key(path: str) -> Key:
    """The schema's key at ``path`` (KeyError if none)."""
    for k in SCHEMA:
        if k.path == path:
            return k
    raise KeyError(path)


def default_of(path: str):
    """The default of the key at ``path`` (the one place it is written)."""
    return key(path).default


def _under(section: str) -> list[Key]:
    prefix = section + "." if section else ""
    return [k for k in SCHEMA if k.path.startswith(prefix)]


def keys_of(section: str) -> set[str]:
    """The key names a section (``""``: the top level, ``outer.chi``, ``obstacles[k]``) allows: each key's name
    directly below it, and the first name of every deeper key (``outer.gains`` for ``outer.gains.ring``)."""
    prefix = section + "." if section else ""
    return {k.path[len(prefix):].split(".")[0].removesuffix("[k]") for k in _under(section)}


def required_of(section: str) -> set[str]:
    return {k.name for k in SCHEMA if k.section == section and k.default is REQUIRED}


def plain_keys() -> list[Key]:
    """The keys the scenario package checks as plain values (none inside a list: their section is one mapping)."""
    return [k for k in SCHEMA if k.plain and "[" not in k.path]


def key_names() -> set[str]:
    """Every name a key path of the schema is made of (``outer.chi.mode``: outer, chi, mode)."""
    return {part for k in SCHEMA for part in re.sub(r"\[k\]", "", k.path).split(".")}


def choice_words() -> set[str]:
    """Every word a choice of the schema accepts."""
    return {str(c) for k in SCHEMA for c in k.choices}


# ---------------------------------------------------------------- docs/scenarios.md's tables

MARKER = re.compile(r"^<!-- scenario keys: (?P<sections>[^>]*?) -->\n(?P<table>.*?)^<!-- end of scenario keys -->$",
                    re.M | re.S)
TOP_LEVEL = "(top level)"


def _table_keys(sections: list[str], own: set[str]) -> list[Key]:
    """The keys of a table that lists ``sections``: each key under one of them, unless a deeper section it is in
    has a table of its own (``own``)."""
    out = []
    for k in SCHEMA:
        for section in sections:
            if section == TOP_LEVEL:
                hit = not k.section
            else:
                hit = k.path.startswith((section + ".", section + "[k]."))
                owner = max((s for s in own if k.path.startswith((s + ".", s + "[k]."))), key=len, default=section)
                hit = hit and owner == section
            if hit:
                out.append(k)
                break
    return out


def table(keys: list[Key]) -> str:
    rows = ["| key | type | unit | default | meaning |", "|---|---|---|---|---|"]
    for k in keys:
        cells = (f"`{k.path}`", k.type_words(), k.unit, k.default_words(), k.doc)
        rows.append("|" + "|".join(f" {cell} " if cell else " " for cell in cells) + "|")
    return "\n".join(rows) + "\n"


def _blocks(text: str):
    found = [(m, [s.strip() for s in m["sections"].split(",")]) for m in MARKER.finditer(text)]
    own = {s for _, sections in found for s in sections}
    return [(m, _table_keys(sections, own)) for m, sections in found]


def render_docs(text: str) -> str:
    """``text`` (docs/scenarios.md) with every ``<!-- scenario keys: SECTION[, SECTION…] -->`` … ``<!-- end of
    scenario keys -->`` block's table written from the schema."""
    out, end = [], 0
    for m, keys in _blocks(text):
        out += [text[end:m.start("table")], table(keys)]
        end = m.end("table")
    return "".join(out) + text[end:]


def undocumented(text: str) -> list[str]:
    """The paths of the schema no table of ``text`` lists (a key in a section without a marker)."""
    listed = {k.path for _, keys in _blocks(text) for k in keys}
    return [k.path for k in SCHEMA if k.path not in listed]
