"""Fuzzed scenarios: mutate valid scenario files (drop keys, wrong types, extreme and non-finite
numbers, wrong shapes, huge sizes) and check that loading either succeeds and the run starts
(a few control steps of ``ClosedLoop.run``), or fails with a one-line ScenarioError that names
the file and a key path; never another exception (RuntimeWarnings are errors under pytest too).

The examples are derandomized, so CI sees the same ones every time; set NSB_FUZZ_EXAMPLES to
explore more (``NSB_FUZZ_EXAMPLES=20000 pytest tests/test_fuzz.py``).
"""

from __future__ import annotations

import copy
import math
import os
import re
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from nsb_mujoco.core.controllers import CONTROLLERS
from nsb_mujoco.errors import ScenarioError
from nsb_mujoco.scenario import (MOTION_KEYS, PIECE_KEYS, TOP_KEYS, apply_override, load_scenario, parse_override,
                                 validate)
from nsb_mujoco.scenario_schema import choice_words, key_names
from nsb_mujoco.schedules.disturbance import DISTURBANCE_KINDS
from nsb_mujoco.schedules.faults import FAULT_KINDS
from nsb_mujoco.sim import ClosedLoop

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"
SOURCE = "fuzz.yaml"
EXAMPLES = int(os.environ.get("NSB_FUZZ_EXAMPLES", "800"))

# every optional feature, so that mutations reach faults, waypoints, gaussian pieces, noise, physics, ...
FEATURES = {
    "name": "fuzz", "description": "all features", "dim": 2, "duration": 1.0, "timestep": 0.002,
    "control_decimation": 2, "seed": 3,
    "robots": {"initial_positions": [[5, 10], [-5, 5], [-5, -5], [5, -10], [5, 0]], "mass": [1, 1, 2, 1, 1],
               "damping": 0.1, "radius": 0.3, "ctrlrange": [-20, 20]},
    "target": {"motion": {"start": [3, 0], "velocity": [0.1, 0], "amplitude": 0.5, "omega": [0.2, 0.1],
                          "phase": 0.3}},
    "obstacles": [{"motion": {"waypoints": [{"t": 0, "pos": [8, 0]}, {"t": 20, "pos": [8, 4]}]}, "radius": 0.4},
                  {"motion": {"start": [5, 8]}}],
    "outer": {"R": 5.0, "d": 2.0, "l": "auto", "ring_order": [2, 3, 4, 0, 1], "ring_jacobian": "gradient",
              "gains": {"ring": [2, 2, 2, 2, 2], "radius": 2.0}, "evaluate_on": "reference",
              "target_feedforward": "translation",
              "chi": {"mode": "adaptive", "value": 1.0, "rho": 0.1, "r": 4, "gamma": 4, "min": 1, "max": 50}},
    "controller": {"switch": "tanh", "irpd_smc": {"k_a": 4}, "pd_smc": {"k_p": 6}},
    "disturbance": [{"kind": "sine", "amplitude": [0.5, 0.5], "omega": [0.5, 0.7], "until": 0.5},
                    {"kind": "step", "value": 1, "at": 0.2, "robots": [0, 2]},
                    {"kind": "gaussian", "mean": 0, "std": 0.3, "start": 0.1}],
    "noise": {"position_std": 0.01, "velocity_std": 0.02},
    "divergence": {"distance": 1000, "velocity": 1000},
    "physics": {"gravity": False, "contacts": True},
    "faults": [{"kind": "actuator_failure", "robots": [0], "start": 0.002, "scale": [0.5, 0]},
               {"kind": "actuator_bias", "robots": "all", "start": 0.004, "until": 0.008, "value": 2},
               {"kind": "sensor_dropout", "robots": [1, 3], "start": 0.0, "until": 0.006},
               {"kind": "robot_lost", "robots": [4], "start": 0.006}],
}


def _bases() -> list[dict]:
    out = [FEATURES]
    for path in sorted(SCENARIOS.glob("*.yaml")):
        out.append(yaml.safe_load(path.read_text()))
    three_d = yaml.safe_load((SCENARIOS / "paper_case2_3d.yaml").read_text())
    three_d["faults"] = [{"kind": "robot_lost", "robots": [5, 4], "start": 0.001},
                         {"kind": "sensor_dropout", "robots": "all", "until": 0.002}]
    out.append(three_d)
    return out


BASES = _bases()
# the schema's key names (scenario_schema.SCHEMA), the structures' own (motion, waypoints, pieces, faults), a
# refused old key and some controller options
KEY_NAMES = sorted(key_names() | MOTION_KEYS | {"t", "pos"} | PIECE_KEYS | {"scale", "position"}
                   | {"k_a", "k_p", "switch", "irpd_smc", "sigma", "centres"})
WORDS = sorted(choice_words() | set(DISTURBANCE_KINDS) | set(FAULT_KINDS) | {"auto", "all", "tanh", "sign"}) + [
    "", "2", "1e3", ".nan"]
EXTREMES = [0, -1, 1, 2, 3, 4, 6, 255, 256, 257, 10 ** 6, 10 ** 9, 10 ** 12, 10 ** 400, -10 ** 400,
            0.0, -0.0, 1e-300, -1e-300, 5e-324, 1e-12, 1e10, 1e12, 1e300, -1e300, 1.7976931348623157e308,
            math.inf, -math.inf, math.nan]

scalars = st.one_of(
    st.none(), st.booleans(), st.integers(-10, 10), st.sampled_from(EXTREMES),
    st.floats(allow_nan=True, allow_infinity=True), st.floats(-20, 20),
    st.sampled_from(WORDS), st.text(max_size=4))
values = st.recursive(
    scalars,
    lambda inner: st.one_of(st.lists(inner, max_size=6),
                            st.dictionaries(st.one_of(st.sampled_from(KEY_NAMES), st.integers(0, 3)), inner,
                                            max_size=3)),
    max_leaves=10)


def _paths(node, prefix=()):
    """Every path (tuple of keys and indices) to a node of the mapping, the root excluded."""
    items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else ()
    for key, child in items:
        yield prefix + (key,)
        yield from _paths(child, prefix + (key,))


def _is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _parent(raw, path):
    for key in path[:-1]:
        raw = raw[key]
    return raw


@st.composite
def mutated(draw):
    raw = copy.deepcopy(draw(st.sampled_from(BASES)))
    for _ in range(draw(st.integers(1, 3))):
        paths = list(_paths(raw))
        op = draw(st.sampled_from(["drop", "set", "set", "number", "number", "number", "number", "add", "resize",
                                   "scale", "scale"]))
        if op in ("number", "scale"):  # mostly numbers, so that extreme values reach the physics and the maths
            paths = [p for p in paths if _is_number(_parent(raw, p)[p[-1]])] or paths
        if op == "add" or not paths:  # a key that may be absent: a new optional section or value
            mappings = [()] + [p for p in paths if isinstance(_parent(raw, p + (None,)), dict)]
            target = draw(st.sampled_from(mappings))
            _parent(raw, target + (None,))[draw(st.sampled_from(KEY_NAMES))] = draw(values)
            continue
        path = draw(st.sampled_from(paths))
        parent = _parent(raw, path)
        if op == "drop":
            del parent[path[-1]]
        elif op == "set":
            parent[path[-1]] = draw(values)
        elif op == "number":
            parent[path[-1]] = draw(st.one_of(st.sampled_from(EXTREMES), st.floats(allow_nan=True, allow_infinity=True),
                                              st.floats(-1e3, 1e3), st.integers(-300, 300)))
        elif op == "resize" and isinstance(parent[path[-1]], list):
            items = parent[path[-1]] or [draw(values)]
            size = draw(st.sampled_from([0, 1, 2, 3, 4, 7, 257, 3000]))
            parent[path[-1]] = [copy.deepcopy(items[i % len(items)]) for i in range(size)]
        elif op == "scale" and _is_number(parent[path[-1]]):
            factor = draw(st.sampled_from([0, -1, 1e-300, 1e-9, 1e9, 1e300, 10 ** 400]))
            try:
                parent[path[-1]] = parent[path[-1]] * factor
            except OverflowError:
                parent[path[-1]] = math.inf
    return raw


KEY_PATH = re.compile(r"^(\(top level\)|[A-Za-z_]\w*(\[\d+\])*(\.[^\s.:]+)*)$")


def assert_names_file_and_key(err: ScenarioError, source: str, overrides=()) -> None:
    """One line: the file, then the key; or, for a key an override set, the override (``--set TEXT``), the key,
    and the file at the end."""
    message = str(err)
    assert "\n" not in message, message
    blamed = [o for o in overrides if message.startswith(f"--set {o}: ")]
    if blamed:
        assert message.endswith(f"(scenario {source})"), message
        key = message[len(f"--set {blamed[-1]}: "):].split(": ")[0]
    else:
        assert message.startswith(f"{source}: "), message
        key = message[len(source) + 2:].split(": ")[0]
    assert KEY_PATH.match(key), message
    top = re.split(r"[.\[]", key)[0]
    assert top in TOP_KEYS or top == "(top level)" or "unknown key" in message, message


def run_a_few_steps(sc, controller: str, steps: int) -> None:
    try:
        loop = ClosedLoop(sc, controller, duration=steps * sc.control_dt)
    except ScenarioError as err:  # a controller option, checked when the controller is built
        assert_names_file_and_key(err, sc.source)
        return
    traj = loop.run()
    assert traj.steps == steps
    for b in range(loop.B):
        if traj.diverged_step[b] >= 0:  # stopped at a step, with a reason
            assert 0 <= traj.diverged_step[b] < steps and traj.diverged_reason[b]
        else:  # it ran: finite log, no MuJoCo warning ignored
            row = traj.row(b)
            assert np.isfinite(row["q"]).all() and np.isfinite(row["tau_cmd"]).all()
            assert not loop.mujoco_warnings()[b].any()
    assert set(traj.metrics[0]) >= {"tracking_rms", "diverged"}


@pytest.fixture(scope="module")
def fuzz_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("fuzz")


FUZZ = settings(max_examples=EXAMPLES, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                       HealthCheck.function_scoped_fixture])


@FUZZ
@given(raw=mutated(), controller=st.sampled_from(list(CONTROLLERS)), steps=st.integers(1, 4),
       through_file=st.booleans())
def test_fuzzed_scenario_runs_or_names_the_key(raw, controller, steps, through_file, fuzz_dir, monkeypatch):
    monkeypatch.chdir(fuzz_dir)  # MuJoCo writes MUJOCO_LOG.TXT into the working directory on a warning
    if through_file:  # the YAML round trip too (.nan, .inf, huge integers)
        path = fuzz_dir / SOURCE
        path.write_text(yaml.safe_dump(raw, sort_keys=False))
        source = str(path)
        load = lambda: load_scenario(source)  # noqa: E731
    else:
        source = SOURCE
        load = lambda: validate(raw, source)  # noqa: E731
    try:
        sc = load()
    except ScenarioError as err:
        assert_names_file_and_key(err, source)
        return
    run_a_few_steps(sc, controller, steps)


@FUZZ
@given(key=st.lists(st.sampled_from(KEY_NAMES + ["0", "1", "7", "-1", ""]), min_size=1, max_size=4),
       value=values)
def test_fuzzed_set_override_runs_or_is_refused(key, value):
    """``--set KEY=VALUE`` with random paths and YAML values: a ScenarioError naming the file, never a crash."""
    text = ".".join(key) + "=" + yaml.safe_dump(value, default_flow_style=True).strip().removesuffix("...").strip()
    raw = copy.deepcopy(FEATURES)
    try:
        parts, parsed = parse_override(text)
        apply_override(raw, parts, parsed, text)
        sc = validate(raw, SOURCE)
    except ScenarioError as err:
        assert "\n" not in str(err)
        return
    run_a_few_steps(sc, "pd_smc", 2)


def test_the_fuzzer_reaches_every_base_and_the_faults():
    """The bases load as they are (the fuzzer mutates valid files) and exercise every fault kind."""
    kinds = set()
    for raw in BASES:
        sc = validate(copy.deepcopy(raw), SOURCE)
        kinds |= {f.kind for f in sc.faults}
    assert kinds == {"actuator_failure", "actuator_bias", "sensor_dropout", "robot_lost"}


# ---------------------------------------------------------------- what the fuzzer found, pinned

FOUND = [  # (--set texts applied to FEATURES, fragment of the message)
    # found by the fuzzer: a 1.8e308 coordinate overflowed the coincidence test of the initial positions
    pytest.param(["robots.initial_positions.0.1=1.7976931348623157e308"],
                 "robots.initial_positions[0][1]: expected a number of magnitude at most 1e+10", id="huge_position"),
    # refused by design, with that fix: a robot that starts outside the bounds would diverge at once
    # (5000, 10) against the target's start (3 + 0.5 sin 0.3, 0.5 sin 0.3): √(4996.852² + 9.852²) = 4996.86 m
    pytest.param(["robots.initial_positions.0.0=5000"], "robots.initial_positions[0]: starts 4996.86 m from the "
                 "target, beyond divergence.distance (1000 m)", id="position_beyond_bound"),
    # found by the fuzzer: MuJoCo refused to compile a 1e-33 kg body (ValueError from MjSpec.compile)
    pytest.param(["robots.mass=[1, 1.3e-33, 2, 1, 1]"], "robots.mass[1]: expected at least 1e-15 kg", id="tiny_mass"),
    # found by the fuzzer: an 80-digit integer gain reached np.isfinite (TypeError); centres had the same bug
    pytest.param(["controller.irpd_smc.k_a=4" + "0" * 79], "controller.irpd_smc.k_a: expected a non-negative finite "
                 "number (at most 1e+10)", id="huge_integer_gain"),
    pytest.param(["controller.centres=[1, 1" + "0" * 400 + "]"], "controller.centres: expected a non-empty list of "
                 "finite numbers", id="huge_integer_centre"),
    # found by the fuzzer: 3000 obstacles overflowed MuJoCo's collision stack at reset (SimulationError;
    # a MuJoCo error in a run now also marks that run diverged rather than raising)
    pytest.param(["obstacles=[" + ", ".join(f"{{motion: {{start: [20, {i}]}}}}" for i in range(300)) + "]"],
                 "obstacles: expected at most 256 obstacles, got 300", id="too_many_obstacles"),
    # refused by design: a run of 10^12 steps would never end (and 1e10 s / 1e-300 s is not an int)
    pytest.param(["duration=1e10"], "duration: 1e+10 s is 2.5e+12 control steps of 0.004 s (limit 1e+09)",
                 id="endless_duration"),
    # refused by design: forces beyond MuJoCo's mjMAXVAL only make it reset the simulation
    pytest.param(["disturbance.0.amplitude=1e308"], "disturbance[0].amplitude: expected a number of magnitude",
                 id="huge_force"),
]


@pytest.mark.parametrize("overrides, fragment", FOUND)
def test_found_cases_are_refused_with_the_key(overrides, fragment, tmp_path):
    path = tmp_path / "case.yaml"
    path.write_text(yaml.safe_dump(FEATURES, sort_keys=False))
    with pytest.raises(ScenarioError) as info:
        sc = load_scenario(str(path), overrides)
        ClosedLoop(sc, "irpd_smc", duration=2 * sc.control_dt).run()
    assert_names_file_and_key(info.value, str(path), overrides)
    assert fragment in str(info.value)
