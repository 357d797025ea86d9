"""Bad input: every case gives a one-line ScenarioError naming the file and the key path,
and through the CLI exit status 2 with exactly one line on stderr (no traceback).

Bad scenarios are built from the shipped paper scenarios: load the YAML, mutate the
mapping, write it to tmp_path, then call ``load_scenario`` (or ``run_scenario`` for the
controller options, which are checked when the controller is built) and
``cli.main(["run", path, "--duration", "0.01", "--quiet"])`` in-process.

"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
import pytest
import yaml

from nsb_mujoco import cli
from nsb_mujoco.core.controllers import CONTROLLERS, controller_overrides, make_controller
from nsb_mujoco.schedules.disturbance import Disturbance
from nsb_mujoco.errors import ScenarioError
from nsb_mujoco.run import run_scenario
from nsb_mujoco.scenario import load_scenario

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"
CASE1 = SCENARIOS / "paper_case1_2d.yaml"
CASE2 = SCENARIOS / "paper_case2_3d.yaml"
BASES = {"2d": CASE1, "3d": CASE2}
RUN_ARGS = ["--duration", "0.01", "--quiet"]


# ---------------------------------------------------------------- building bad scenarios

def _node(raw, parts):
    for part in parts:
        raw = raw[int(part)] if isinstance(raw, list) else raw[part]
    return raw


def put(path: str, value):
    """A mutation: set raw[path] = value; list items by index (``robots.initial_positions.2``)."""
    *head, last = path.split(".")

    def mutate(raw):
        parent = _node(raw, head)
        parent[int(last) if isinstance(parent, list) else last] = value
    return mutate


def drop(path: str):
    *head, last = path.split(".")

    def mutate(raw):
        parent = _node(raw, head)
        del parent[int(last) if isinstance(parent, list) else last]
    return mutate


@dataclass(frozen=True)
class Bad:
    id: str
    mutate: Callable | None = None
    base: str = "2d"
    key: str | None = None  # key path named right after the source
    expect: tuple = ()  # further fragments of the message
    overrides: tuple = ()  # --set texts
    set_error: bool = False  # the error comes from a malformed --set (source "--set 'TEXT'")
    controller: str | None = None  # --controller
    stage: str = "load"  # load: load_scenario raises; run: building the controller raises
    text: str | None = None  # raw file text instead of a mutated shipped scenario
    missing: bool = False  # the file does not exist
    name: str | None = None  # a bare name instead of a path


def scenario_arg(case: Bad, tmp_path: Path) -> str:
    if case.name is not None:
        return case.name
    path = tmp_path / "bad.yaml"
    if case.missing:
        return str(tmp_path / "does_not_exist.yaml")
    if case.text is not None:
        path.write_text(case.text)
    else:
        raw = yaml.safe_load(BASES[case.base].read_text())
        if case.mutate is not None:
            case.mutate(raw)
        path.write_text(yaml.safe_dump(raw, sort_keys=False))
    return str(path)


def expected_prefix(case: Bad, source: str) -> str:
    """A bad --set is named first (with the key), the file at the end; anything else: the file, then the key."""
    if case.set_error:
        return f"--set {case.overrides[-1]!r}: " + (f"{case.key}: " if case.key else "")
    if case.overrides:
        return f"--set {case.overrides[-1]}: {case.key}: "
    return f"{source}: " + (f"{case.key}: " if case.key else "")


def check_names_the_input(case: Bad, source: str, message: str) -> None:
    assert message.startswith(expected_prefix(case, source)), message
    if case.overrides:  # the scenario the --set went into, at the end
        assert message.endswith(f"(scenario {source})"), message


def library_error(case: Bad, source: str) -> str:
    with pytest.raises(ScenarioError) as info:
        sc = load_scenario(source, list(case.overrides))
        assert case.stage == "run", "load_scenario accepted the bad scenario"
        run_scenario(sc, case.controller or "irpd_smc", duration=0.01)
    return str(info.value)


def run_cli(args) -> int:
    try:
        return cli.main(args)
    except SystemExit as exc:  # argparse errors exit rather than return
        return exc.code


def cli_args(case: Bad, source: str) -> list[str]:
    # --duration replaces the file's duration (it is validated as it runs), so a bad one in the file shows without it
    args = ["run", source, *(RUN_ARGS if case.key != "duration" else ["--quiet"])]
    for text in case.overrides:
        args += ["--set", text]
    if case.controller:
        args += ["--controller", case.controller]
    return args


# ---------------------------------------------------------------- the cases

B = Bad
CASES = [
    # unknown keys, top level and nested
    B("unknown_key_top", put("colour", "red"), key="colour", expect=("unknown key", "allowed: ")),
    B("unknown_key_robots", put("robots.colour", "red"), key="robots.colour", expect=("unknown key",)),
    B("unknown_key_outer", put("outer.radius", 5), key="outer.radius", expect=("unknown key",)),
    B("unknown_key_outer_chi", put("outer.chi.gain", 1), key="outer.chi.gain", expect=("unknown key",)),
    B("unknown_key_outer_gains", put("outer.gains.obstacle", 1), key="outer.gains.obstacle",
      expect=("unknown key",)),
    B("unknown_key_obstacle_motion", put("obstacles.0.motion.speed", 1), base="3d",
      key="obstacles[0].motion.speed", expect=("unknown key",)),
    B("unknown_key_obstacle", put("obstacles.0.colour", "red"), base="3d", key="obstacles[0].colour",
      expect=("unknown key",)),
    B("unknown_key_disturbance_piece", put("disturbance.0.freq", 1), key="disturbance[0].freq",
      expect=("unknown key",)),
    B("unknown_key_noise", put("noise", {"pos_std": 0.1}), key="noise.pos_std", expect=("unknown key",)),
    B("unknown_key_physics", put("physics", {"friction": 1}), key="physics.friction", expect=("unknown key",)),
    B("unknown_key_divergence", put("divergence", {"torque": 1}), key="divergence.torque",
      expect=("unknown key",)),
    B("divergence_position_replaced", put("divergence", {"position": 1000}), key="divergence.position",
      expect=("replaced by divergence.distance", "from the target")),
    B("unknown_key_waypoint", put("obstacles.0.motion", {"waypoints": [{"t": 0, "pos": [1, 2, 3], "v": 1}]}),
      base="3d", key="obstacles[0].motion.waypoints[0].v", expect=("unknown key",)),
    B("unknown_key_target_motion", put("target.motion.speed", 1), key="target.motion.speed",
                   expect=("unknown key",)),
    B("unknown_key_target", put("target.path", 1), key="target.path", expect=("unknown key",)),
    B("missing_required_top", drop("outer"), key="outer", expect=("missing required key",)),
    B("missing_required_outer_R", drop("outer.R"), key="outer.R", expect=("missing required key",)),

    # wrong types
    B("string_for_number_R", put("outer.R", "five"), key="outer.R", expect=("expected a number", "'five'")),
    B("string_for_number_duration", put("duration", "long"), key="duration", expect=("expected a number",)),
    B("string_for_number_mass", put("robots.mass", "heavy"), key="robots.mass", expect=("expected a number",)),
    B("string_in_position", put("robots.initial_positions.1", [-5, "five"]),
      key="robots.initial_positions[1][1]", expect=("expected a number",)),
    B("string_for_number_disturbance", put("disturbance.1.value", ["two", 2]), key="disturbance[1].value[0]",
      expect=("expected a number",)),
    B("string_for_number_timestep", put("timestep", "1 ms"), key="timestep",
      expect=("expected a number", "'1 ms'")),
    B("boolean_for_number", put("duration", True), key="duration", expect=("expected a number", "boolean")),
    B("number_for_boolean", put("physics", {"gravity": 1}), key="physics.gravity",
      expect=("expected true or false",)),
    B("list_for_mapping", put("outer", [5, 2]), key="outer", expect=("expected a mapping",)),
    B("mapping_for_list", put("disturbance", {"kind": "sine"}), key="disturbance",
      expect=("expected a list of pieces",)),
    B("bad_choice_evaluate_on", put("outer.evaluate_on", "target"), key="outer.evaluate_on",
      expect=("expected one of reference, measured",)),
    B("bad_choice_chi_mode", put("outer.chi.mode", "fixed"), key="outer.chi.mode",
      expect=("expected one of adaptive, constant",)),
    B("controller_section_not_mapping", put("controller", 5), key="controller",
                   expect=("expected a mapping",)),

    # wrong shapes
    B("initial_position_wrong_length", put("robots.initial_positions.2", [-5, -5, 0]),
      key="robots.initial_positions[2]", expect=("expected a list of 2 numbers, got 3",)),
    B("initial_position_wrong_length_3d", put("robots.initial_positions.5", [0, 0]), base="3d",
      key="robots.initial_positions[5]", expect=("expected a list of 3 numbers, got 2",)),
    B("initial_positions_not_list", put("robots.initial_positions", 5), key="robots.initial_positions",
      expect=("expected a list of 2-vectors",)),
    B("ctrlrange_wrong_length", put("robots.ctrlrange", [-100, 0, 100]), key="robots.ctrlrange",
      expect=("expected a list of 2 numbers, got 3",)),
    B("ctrlrange_reversed", put("robots.ctrlrange", [100, -100]), key="robots.ctrlrange",
      expect=("lower < upper",)),
    B("obstacle_start_wrong_length", put("obstacles.0.motion.start", [15, 3]), base="3d",
      key="obstacles[0].motion.start", expect=("expected a list of 3 numbers, got 2",)),
    B("per_robot_gain_wrong_length", put("outer.gains.ring", [2, 2]), key="outer.gains.ring",
      expect=("expected a list of 5 numbers, got 2",)),
    B("per_robot_mass_wrong_length", put("robots.mass", [1, 1, 1, 1, 1, 1]), key="robots.mass",
      expect=("expected a list of 5 numbers, got 6",)),
    B("disturbance_vector_wrong_length", put("disturbance.0.amplitude", [0.5, 0.5, 0.5]),
      key="disturbance[0].amplitude", expect=("expected a list of 2 numbers, got 3",)),
    B("target_velocity_wrong_length", put("target.motion.velocity", [0.1, 0, 0]),
                   key="target.motion.velocity", expect=("expected a list of 2 numbers, got 3",)),

    # non-positive R, d, mass, timestep
    B("R_zero", put("outer.R", 0), key="outer.R", expect=("expected a positive number, got 0",)),
    B("R_negative", put("outer.R", -5), key="outer.R", expect=("expected a positive number",)),
    B("d_zero", put("outer.d", 0.0), key="outer.d", expect=("expected a positive number",)),
    B("d_negative", put("outer.d", -2), key="outer.d", expect=("expected a positive number",)),
    B("mass_zero", put("robots.mass", 0), key="robots.mass", expect=("expected a positive number",)),
    B("mass_negative_one_robot", put("robots.mass", [1, 1, 1, -1, 1]), key="robots.mass[3]",
      expect=("expected a positive number",)),
    B("timestep_zero", put("timestep", 0), key="timestep", expect=("expected a positive number",)),
    B("timestep_negative", put("timestep", -0.001), key="timestep", expect=("expected a positive number",)),
    B("l_zero", put("outer.l", 0), key="outer.l", expect=("expected a positive number",)),
    B("damping_negative", put("robots.damping", -1), key="robots.damping",
      expect=("expected a non-negative number",)),

    # robot count and positions
    B("two_robots", put("robots.initial_positions", [[5, 10], [-5, 5]]), key="robots.initial_positions",
      expect=("expected 3 to 256 robots, got 2",)),
    B("no_robots", put("robots.initial_positions", []), key="robots.initial_positions",
      expect=("got 0",)),
    B("coinciding_initial_positions", put("robots.initial_positions.4", [5, 10]),
      key="robots.initial_positions", expect=("robots 0 and 4 start at the same position",)),
    B("coinciding_initial_positions_3d", put("robots.initial_positions.3", [10, 0, 1]), base="3d",
      key="robots.initial_positions", expect=("robots 2 and 3 start at the same position",)),

    # dim
    B("dim_4", put("dim", 4), key="dim", expect=("expected 2 or 3, got 4",)),
    B("dim_1", put("dim", 1), key="dim", expect=("expected 2 or 3, got 1",)),
    B("dim_fraction", put("dim", 2.5), key="dim", expect=("expected a whole number",)),
    B("dim_string", put("dim", "2D"), key="dim", expect=("expected a number",)),

    # ring order
    B("ring_order_repeated", put("outer.ring_order", [0, 1, 2, 3, 3]), key="outer.ring_order",
      expect=("expected a permutation of 0..4",)),
    B("ring_order_short", put("outer.ring_order", [0, 1, 2]), key="outer.ring_order",
      expect=("expected a permutation of 0..4",)),
    B("ring_order_out_of_range", put("outer.ring_order", [0, 1, 2, 3, 5]), key="outer.ring_order",
      expect=("expected a permutation of 0..4",)),
    B("ring_order_fraction", put("outer.ring_order", [0, 1, 2, 3, 4.5]), key="outer.ring_order[4]",
      expect=("expected a whole number",)),
    B("ring_order_word", put("outer.ring_order", "angle"), key="outer.ring_order",
      expect=("expected 'auto' or a list",)),

    # 3D l: auto with 5 robots
    B("l_auto_3d_five_robots", drop("robots.initial_positions.5"), base="3d", key="outer.l",
      expect=("'auto' in 3D supports 4 or 6 robots, got 5", "give l explicitly")),
    B("l_default_3d_five_robots", lambda raw: (drop("robots.initial_positions.5")(raw),
                                               drop("outer.l")(raw)), base="3d", key="outer.l",
      expect=("got 5",)),

    # malformed --set
    B("set_no_equals", overrides=("outer.R",), set_error=True, expect=("expected key=value",)),
    B("set_empty_key", overrides=("=6",), set_error=True, expect=("expected a dotted key path",)),
    B("set_blank_key", overrides=("  =6",), set_error=True, expect=("expected a dotted key path",)),
    B("set_empty_path_part", overrides=("outer..R=6",), set_error=True, expect=("expected a dotted key path",)),
    B("set_bad_list_index", overrides=("robots.initial_positions.7.0=1",), set_error=True,
      key="robots.initial_positions.7", expect=("expected a list index below 5",)),
    B("set_non_numeric_list_index", overrides=("robots.initial_positions.first=[1, 2]",), set_error=True,
      key="robots.initial_positions.first", expect=("expected a list index below 5",)),
    B("set_negative_list_index", overrides=("disturbance.-1.kind=sine",), set_error=True,
      key="disturbance.-1", expect=("expected a list index below 2",)),
    B("set_missing_value", overrides=("outer.R=",), set_error=True, expect=("missing value after '='",)),
    B("set_blank_value", overrides=("outer.R=   ",), set_error=True, expect=("missing value after '='",)),
    B("set_value_not_yaml", overrides=("outer.R=[1,",), set_error=True, expect=("value is not valid YAML",)),
    B("set_into_a_value", overrides=("outer.R.x=1",), set_error=True, expect=("outer.R is a value",)),
    B("set_value_fails_validation", overrides=("outer.R=-1",), key="outer.R",
      expect=("expected a positive number",)),
    B("set_unknown_key", overrides=("outer.radius=5",), key="outer.radius", expect=("unknown key",)),

    # controllers (checked when the run builds the controller)
    B("unknown_controller", controller="bogus", stage="run",
      expect=("unknown controller 'bogus'", "valid: " + ", ".join(CONTROLLERS))),
    B("unknown_controller_module", controller="no_such_module_xyz:Controller", stage="run",
      expect=("cannot import",)),
    B("unknown_controller_gain", put("controller", {"k_z": 1}), stage="run", key="controller.k_z",
      expect=("not an option of irpd_smc", "options: k_a, k_b")),
    B("unknown_controller_gain_set", overrides=("controller.gain=3",), stage="run", key="controller.gain",
      expect=("not an option of irpd_smc",)),
    B("flat_gain_of_other_controller", put("controller", {"k_a": 4}), controller="pd_smc", stage="run",
      key="controller.k_a", expect=("not an option of pd_smc", "options: k_p")),
    B("unknown_controller_gain_nested", put("controller", {"irpd_smc": {"k_z": 1}}), stage="run",
                   key="controller.irpd_smc.k_z", expect=("not an option of irpd_smc",)),
    B("controller_nested_not_mapping", put("controller", {"irpd_smc": 4}), stage="run",
                   key="controller.irpd_smc", expect=("expected a mapping",)),
    B("controller_gain_string", overrides=("controller.k_a=four",), stage="run", key="controller.k_a",
      expect=("expected a number",)),
    B("controller_gain_negative", overrides=("controller.k_b=-1",), stage="run", key="controller.k_b",
      expect=("non-negative",)),
    B("controller_gain_zero_sigma", overrides=("controller.sigma=0",), stage="run", key="controller.sigma",
      expect=("positive",)),
    B("controller_centres_empty", overrides=("controller.centres=[]",), stage="run", key="controller.centres",
      expect=("non-empty list of finite numbers",)),

    # switch
    B("bad_switch", put("controller", {"switch": "sgn"}), stage="run", key="controller.switch",
      expect=("expected one of tanh, sign", "'sgn'")),
    B("bad_switch_set_asmc", overrides=("controller.switch=sat",), controller="asmc", stage="run",
      key="controller.switch", expect=("expected one of tanh, sign",)),
    B("bad_switch_boolean", overrides=("controller.switch=true",), controller="pd_smc", stage="run",
      key="controller.switch", expect=("expected one of tanh, sign",)),

    # disturbance pieces
    B("disturbance_unknown_kind", put("disturbance.1.kind", "square"), key="disturbance[1].kind",
      expect=("expected one of sine, constant, step, gaussian", "'square'")),
    B("disturbance_param_of_other_kind", put("disturbance.1.amplitude", 1), key="disturbance[1].amplitude",
      expect=("not a parameter of a constant piece", "parameters: value")),
    B("disturbance_value_on_sine", put("disturbance.0.value", 1), key="disturbance[0].value",
      expect=("not a parameter of a sine piece", "parameters: amplitude, omega, phase")),
    B("disturbance_std_on_step", put("disturbance.1", {"kind": "step", "value": 1, "at": 3, "std": 1}),
      key="disturbance[1].std", expect=("not a parameter of a step piece",)),
    B("disturbance_missing_kind", drop("disturbance.0.kind"), key="disturbance[0].kind",
      expect=("missing required key",)),
    B("disturbance_until_not_after_start", put("disturbance.0.start", 50), key="disturbance[0].until",
      expect=("must be after start",)),
    B("disturbance_robot_out_of_range", put("disturbance.0.robots", [0, 5]), key="disturbance[0].robots",
      expect=("robot indices must lie in 0..4",)),
    B("disturbance_gaussian_negative_std", put("disturbance.1", {"kind": "gaussian", "std": -0.1}),
      key="disturbance[1].std", expect=("must be non-negative",)),

    # motion
    B("waypoints_not_increasing",
      put("obstacles.0.motion", {"waypoints": [{"t": 0, "pos": [1, 2, 3]}, {"t": 0, "pos": [1, 2, 4]}]}),
      base="3d", key="obstacles[0].motion.waypoints", expect=("strictly increasing",)),
    B("waypoints_with_start",
      put("obstacles.0.motion", {"start": [1, 2, 3], "waypoints": [{"t": 0, "pos": [1, 2, 3]}]}),
      base="3d", key="obstacles[0].motion.start", expect=("cannot be combined with waypoints",)),
    B("waypoint_missing_pos", put("obstacles.0.motion", {"waypoints": [{"t": 0}]}), base="3d",
      key="obstacles[0].motion.waypoints[0].pos", expect=("missing required key",)),

    # YAML syntax, unreadable or missing files
    B("yaml_unclosed_bracket", text="dim: 2\nrobots:\n  initial_positions: [[5, 10], [-5, 5]\n",
      expect=("not valid YAML at line",)),
    B("yaml_bad_mapping", text="dim: 2\nouter: R: 5\n", expect=("not valid YAML at line 2",)),
    B("yaml_tab_indent", text="dim: 2\nouter:\n\tR: 5\n", expect=("not valid YAML",)),
    B("yaml_top_level_list", text="- dim: 2\n", expect=("expected a mapping of scenario keys",)),
    B("yaml_empty_file", text="", expect=("expected a mapping of scenario keys",)),
    B("file_does_not_exist", missing=True, expect=("no such scenario file",)),
    B("unknown_scenario_name", name="no_such_scenario_xyz",
      expect=("neither a file nor a shipped scenario", "paper_case1_2d")),

    # non-finite numbers
    B("R_nan", put("outer.R", math.nan), key="outer.R", expect=("expected a finite number, got nan",)),
    B("R_inf", put("outer.R", math.inf), key="outer.R", expect=("expected a finite number, got inf",)),
    B("timestep_inf", put("timestep", math.inf), key="timestep", expect=("expected a finite number",)),
    B("position_minus_inf", put("robots.initial_positions.0.1", -math.inf),
      key="robots.initial_positions[0][1]", expect=("expected a finite number",)),
    B("disturbance_omega_nan", put("disturbance.0.omega", [0.5, math.nan]), key="disturbance[0].omega[1]",
      expect=("expected a finite number",)),
    B("disturbance_until_inf", put("disturbance.0.until", math.inf), key="disturbance[0].until",
      expect=("expected a finite number",)),
    B("noise_std_inf", put("noise", {"position_std": math.inf}), base="3d", key="noise.position_std",
      expect=("expected a finite number",)),
    B("set_nan", overrides=("outer.d=.nan",), key="outer.d", expect=("expected a finite number",)),
    # a safety distance that lets a robot's body (radius 0.3 m) into the obstacle's (0.5 m)
    B("d_below_the_bodies", overrides=("outer.d=0.05",), base="3d", key="outer.d",
      expect=("0.05 m is below obstacle 0's radius + robots.radius = 0.8 m",)),
    B("collisions_unknown", overrides=("success.collisions=maybe",), key="success.collisions",
      expect=("expected one of forbid, allow, got 'maybe'",)),
    B("controller_gain_nan", overrides=("controller.k_a=.nan",), stage="run", key="controller.k_a",
      expect=("finite",)),
    B("controller_gain_inf", overrides=("controller.k=.inf",), controller="pd_smc", stage="run",
      key="controller.k", expect=("finite",)),
    B("controller_centres_nan", overrides=("controller.centres=[.nan, 1]",), stage="run",
      key="controller.centres", expect=("finite",)),
    B("huge_integer", text=CASE1.read_text().replace("R: 5.0", "R: 1" + "0" * 400), key="outer.R",
      expect=("expected a number of sensible size",)),
]


def _id(case):
    return (case.values[0] if hasattr(case, "values") else case).id


@pytest.mark.parametrize("case", CASES, ids=_id)
def test_library_error_names_file_and_key(case: Bad, tmp_path):
    source = scenario_arg(case, tmp_path)
    message = library_error(case, source)
    assert "\n" not in message
    check_names_the_input(case, source, message)
    for fragment in case.expect:
        assert fragment in message, message


@pytest.mark.parametrize("case", CASES, ids=_id)
def test_cli_exit_2_one_line(case: Bad, tmp_path, capsys):
    source = scenario_arg(case, tmp_path)
    message = library_error(case, source)
    capsys.readouterr()
    status = run_cli(cli_args(case, source))
    out, err = capsys.readouterr()
    assert status == 2
    assert "Traceback" not in err
    if case.controller and ":" in case.controller:  # the command names its flag, and how to make a module importable
        assert err.splitlines() == [f"nsb-mujoco: error: --controller: {message.split(': ', 1)[1]}; no module "
                                    "no_such_module_xyz on Python's path: install it, or put the folder that holds "
                                    "no_such_module_xyz/ (or no_such_module_xyz.py) on PYTHONPATH, e.g. PYTHONPATH=. "
                                    "nsb-mujoco … from that folder"]
    else:
        assert err.splitlines() == [f"nsb-mujoco: error: {message}"]
    check_names_the_input(case, source, message)
    assert out == ""


# ---------------------------------------------------------------- bad command-line options

@pytest.mark.parametrize("args, fragment", [
    pytest.param(["--duration", "0"], "--duration: expected a positive number", id="duration_zero"),
    pytest.param(["--duration", "nan"], "--duration: expected a positive number", id="duration_nan"),
    pytest.param(["--duration", "abc"], "invalid float value", id="duration_not_a_number"),
    pytest.param(["--seed", "-1"], "--seed: expected a non-negative integer", id="seed_negative"),
    pytest.param(["--set"], "expected one argument", id="set_without_argument"),
    pytest.param(["--duration", "inf"], "--duration", id="duration_inf"),
    pytest.param(["--controller", ":Controller"], "controller", id="controller_empty_module"),
])
def test_cli_bad_option(args, fragment, capsys):
    argv = ["run", str(CASE1), "--quiet", *args]
    if "--duration" not in args:
        argv += ["--duration", "0.01"]
    status = run_cli(argv)
    out, err = capsys.readouterr()
    assert status == 2
    assert "Traceback" not in err
    assert len(err.splitlines()) == 1, err
    assert fragment in err


# ---------------------------------------------------------------- documented odd behaviour

def test_set_error_names_the_file(tmp_path):
    source = scenario_arg(B("x"), tmp_path)
    with pytest.raises(ScenarioError) as info:
        load_scenario(source, ["robots.initial_positions.7.0=1"])
    assert source in str(info.value)


def test_ring_jacobian_is_gradient_or_paper(tmp_path):
    source = scenario_arg(B("x", put("outer.ring_jacobian", True)), tmp_path)
    with pytest.raises(ScenarioError, match="outer.ring_jacobian: expected one of gradient, paper"):
        load_scenario(source)


def test_ring_jacobian_gradient_and_paper():
    assert load_scenario(str(CASE1)).outer.ring_jacobian == "gradient"
    assert load_scenario(str(CASE1), ["outer.ring_jacobian=paper"]).outer.ring_jacobian == "paper"


def test_sections_of_other_controllers_are_checked_too(tmp_path):
    """controller.NAME applies to that controller only, but a typo there is still an error."""
    with pytest.raises(ScenarioError, match=r"controller\.pd_smc\.no_such_gain: not an option of pd_smc"):
        controller_overrides("irpd_smc", {"pd_smc": {"no_such_gain": 1}})
    sc = load_scenario(str(CASE1), ["controller.pd_smc.k_p=7"])
    assert make_controller("irpd_smc", controller_overrides("irpd_smc", sc.controller)).gains.k_a == 5.0
    assert make_controller("pd_smc", controller_overrides("pd_smc", sc.controller)).gains.k_p == 7.0


# ---------------------------------------------------------------- the shipped paper scenarios

def _positions(sc) -> np.ndarray:
    return np.asarray(sc.initial_positions)


@pytest.mark.parametrize("name_or_path", [str(CASE1), "paper_case1_2d"])
def test_paper_case1_loads(name_or_path):
    sc = load_scenario(name_or_path)
    assert (sc.dim, sc.n, sc.duration, sc.timestep, sc.control_decimation) == (2, 5, 80.0, 0.001, 1)
    q0 = np.array([[5, 10], [-5, 5], [-5, -5], [5, -10], [5, 0]], dtype=float)
    np.testing.assert_array_equal(_positions(sc), q0)
    np.testing.assert_array_equal(sc.mass, np.ones(5))
    np.testing.assert_array_equal(sc.ctrlrange, [-100.0, 100.0])
    o = sc.outer
    assert (o.R, o.d) == (5.0, 2.0)
    assert o.l == pytest.approx(2 * 5 * math.sin(math.pi / 5), rel=1e-15)
    np.testing.assert_array_equal(o.ring_gain, np.full(5, 2.0))
    np.testing.assert_array_equal(o.radius_gain, np.full(5, 2.0))
    assert (o.chi.mode, o.chi.rho, o.ring_jacobian, o.evaluate_on) == ("adaptive", 0.1, "gradient", "reference")
    assert o.target_feedforward == "none"  # off, as in the paper
    # ring order auto: sorted by angle around the target at t = 0
    target0 = np.array([3.0, 0.0])
    np.testing.assert_allclose(sc.target.position(0.0), target0)
    angles = [math.atan2(y - target0[1], x - target0[0]) for x, y in q0]
    expected = sorted(range(5), key=lambda i: angles[i])
    assert expected == [2, 3, 4, 0, 1]
    assert sc.outer.ring_order.tolist() == expected
    for t in (0.0, 12.5, 80.0):
        np.testing.assert_allclose(sc.target.position(t), [3 + 0.1 * t, 0.0], atol=1e-12)
        np.testing.assert_allclose(sc.target.velocity_at(t), [0.1, 0.0], atol=1e-12)
    assert sc.obstacles == ()
    assert (sc.position_noise_std, sc.velocity_noise_std) == (0.0, 0.0)


def test_paper_case1_disturbance_switches_at_40():
    sc = load_scenario(str(CASE1))
    dist = Disturbance(sc.disturbance, 1, sc.n, sc.dim, [sc.seed])

    def force(t):
        f = dist.force(t)[0].copy()
        np.testing.assert_array_equal(f, np.broadcast_to(f[0], f.shape))  # every robot alike
        return f[0]

    for t in (0.0, 0.5, 17.3, 39.999, 40.0):  # t ≤ 40: the sine
        np.testing.assert_allclose(force(t), 0.5 * np.array([math.sin(0.5 * t), math.sin(0.7 * t)]),
                                   atol=1e-12, err_msg=f"t = {t}")
    for t in (40.001, 41.0, 80.0):  # t > 40: constant 2 N
        np.testing.assert_allclose(force(t), [2.0, 2.0], atol=1e-12, err_msg=f"t = {t}")


@pytest.mark.parametrize("name_or_path", [str(CASE2), "paper_case2_3d"])
def test_paper_case2_loads(name_or_path):
    sc = load_scenario(name_or_path)
    assert (sc.dim, sc.n, sc.duration, sc.timestep) == (3, 6, 200.0, 0.001)
    q0 = np.array([[-10, 1, 0], [-1, -10, 0.3], [10, 0, 1], [0, 0.5, 10], [0, 10, 0.3], [0, 0, -10]])
    np.testing.assert_array_equal(_positions(sc), q0)
    np.testing.assert_array_equal(sc.ctrlrange, [-100.0, 100.0])
    o = sc.outer
    assert (o.R, o.d, o.chi.rho) == (5.0, 2.0, 0.1)
    assert o.l == pytest.approx(math.sqrt(2) * 5, rel=1e-15)
    assert o.ring_order.tolist() == list(range(6))  # auto: index order in 3D
    np.testing.assert_array_equal(o.ring_gain, np.full(6, 2.0))
    np.testing.assert_array_equal(o.radius_gain, np.full(6, 2.0))
    for t in (0.0, 7.0, 123.4):
        np.testing.assert_allclose(sc.target.position(t), [0.1 * t, 3 + 0.1 * t, math.sin(0.1 * t)],
                                   atol=1e-12)
    assert len(sc.obstacles) == 1
    np.testing.assert_allclose(sc.obstacle_positions(0.0), [[15, 3, -4.5]])
    np.testing.assert_allclose(sc.obstacle_positions(100.0), [[15, 3, -4.5]])
    assert sc.position_noise_std == 0.2 and sc.velocity_noise_std == 0.0
    dist = Disturbance(sc.disturbance, 1, sc.n, sc.dim, [sc.seed])
    for t in (0.0, 3.3, 150.0):
        expected = 0.5 * np.array([math.sin(0.5 * t), math.sin(0.7 * t), math.cos(0.5 * t)])
        np.testing.assert_allclose(dist.force(t)[0], np.tile(expected, (6, 1)), atol=1e-12)


# ---------------------------------------------------------------- --set overrides take effect

def _gains(sc, name="irpd_smc"):
    return make_controller(name, controller_overrides(name, sc.controller)).gains


def test_set_controller_gain_reaches_the_controller():
    assert _gains(load_scenario(str(CASE1))).k_a == 5.0
    sc = load_scenario(str(CASE1), ["controller.k_a=4"])
    g = _gains(sc)
    assert g.k_a == 4.0 and (g.k_b, g.lam, g.kappa, g.switch) == (6.0, 5.5, 0.2, "tanh")
    # a nested per-controller key wins over a flat one
    sc = load_scenario(str(CASE1), ["controller.k_a=4", "controller.irpd_smc.k_a=7", "controller.switch=sign"])
    assert (_gains(sc).k_a, _gains(sc).switch) == (7.0, "sign")
    # a flat key applies to whichever controller runs
    sc = load_scenario(str(CASE1), ["controller.switch=sign", "controller.irpd_smc.k_a=7"])
    assert (_gains(sc, "asmc").switch, _gains(sc, "pd_smc").switch) == ("sign", "sign")


def test_set_outer_R_and_other_paths():
    sc = load_scenario(str(CASE1), ["outer.R=6"])
    assert sc.outer.R == 6.0
    assert sc.outer.l == pytest.approx(2 * 6 * math.sin(math.pi / 5))  # auto follows R
    sc = load_scenario(str(CASE1), ["robots.initial_positions.0.1=11", "robots.ctrlrange=[-10, 10]",
                                    "disturbance.1.start=30", "disturbance.0.until=30"])
    assert sc.initial_positions[0].tolist() == [5.0, 11.0]
    assert sc.ctrlrange.tolist() == [-10.0, 10.0]
    assert (sc.disturbance[0].until, sc.disturbance[1].start) == (30.0, 30.0)


def test_cli_set_reaches_run(tmp_path, monkeypatch, capsys):
    import nsb_mujoco.core.controllers as controllers

    seen = {}
    real = controllers.make_controller

    def spy(name, options=None, paths=None):
        seen[name] = dict(options or {})
        return real(name, options, paths)

    monkeypatch.setattr(controllers, "make_controller", spy)
    status = run_cli(["run", str(CASE1), *RUN_ARGS, "--set", "controller.k_a=4", "--set", "outer.R=6",
                      "--out", str(tmp_path)])
    out, err = capsys.readouterr()
    assert status == 0, err
    assert (out, err) == ("", "")
    assert seen == {"irpd_smc": {"k_a": 4}}
    with np.load(tmp_path / "trajectory.npz") as arrays:
        assert float(arrays["R"]) == 6.0
