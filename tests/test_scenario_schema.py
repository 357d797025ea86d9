"""One table of scenario keys (nsb_mujoco.scenario_schema.SCHEMA): the validation's allowed keys, defaults and
checks, docs/scenarios.md's key tables (written by tests/write_scenario_docs.py) and the fuzzer's key names
follow it; a key added to the table alone is accepted, defaulted, checked and — once the docs are rewritten —
documented."""

import copy
from pathlib import Path

import pytest

from nsb_mujoco import scenario_schema as schema
from nsb_mujoco.core import metrics, outer
from nsb_mujoco.errors import ScenarioError
from nsb_mujoco.scenario import ChiConfig, load_scenario, read_raw, validate

DOCS = Path(__file__).resolve().parents[1] / "docs" / "scenarios.md"


def test_docs_key_tables_are_the_schemas():
    """docs/scenarios.md's key tables are what the schema writes (else: python tests/write_scenario_docs.py), and
    every key of the schema is in one of them."""
    text = DOCS.read_text()
    assert schema.render_docs(text) == text, "docs/scenarios.md is stale: run python tests/write_scenario_docs.py"
    assert schema.undocumented(text) == []
    for k in schema.SCHEMA:
        assert f"| `{k.path}` | {k.type_words()} |" in text


def test_one_entry_per_path_and_choices_from_where_the_words_are_used():
    paths = [k.path for k in schema.SCHEMA]
    assert len(paths) == len(set(paths))
    assert schema.key("outer.chi.mode").choices is outer.CHI_MODES
    assert schema.key("outer.ring_jacobian").choices is outer.RING_JACOBIANS
    assert schema.key("outer.evaluate_on").choices is outer.EVALUATE_ON
    assert schema.key("outer.target_feedforward").choices is outer.FEEDFORWARDS
    assert schema.key("success.collisions").choices is metrics.COLLISION_RULES


def test_defaults_are_the_schemas():
    """A scenario that gives only what is required gets its defaults from the schema, once: the dataclass
    defaults are the same values; every shipped key has its field, so Scenario.settings is empty."""
    raw, source = read_raw("paper_case1_2d")
    minimal = {"dim": raw["dim"], "robots": {"initial_positions": raw["robots"]["initial_positions"]},
               "target": raw["target"], "outer": {"R": raw["outer"]["R"], "d": raw["outer"]["d"]}}
    sc = validate(minimal, source)
    assert sc.duration == schema.default_of("duration") and sc.timestep == schema.default_of("timestep")
    assert sc.robot_radius == schema.default_of("robots.radius") and sc.seed == schema.default_of("seed")
    assert sc.ctrlrange.tolist() == schema.default_of("robots.ctrlrange")
    assert sc.mass.tolist() == [schema.default_of("robots.mass")] * sc.n
    assert sc.outer.chi == ChiConfig()  # the dataclass's defaults are the schema's
    assert sc.outer.chi.mode == schema.default_of("outer.chi.mode") == "adaptive"
    assert sc.outer.max_reference_speed == schema.default_of("outer.max_reference_speed")
    assert sc.success.tracking == pytest.approx(0.02 * sc.outer.R)  # Relative(0.02, "R")
    assert sc.outer.chi.gamma == sc.outer.chi.r  # Relative(1.0, "outer.chi.r")
    assert sc.success.collisions == schema.default_of("success.collisions")
    assert sc.divergence_distance == schema.default_of("divergence.distance")
    assert sc.settings == {}


def test_gamma_null_means_r_and_a_given_gamma_is_kept():
    raw, source = read_raw("paper_case1_2d")
    raw["outer"]["chi"] = {"r": 3.0, "gamma": None}
    assert validate(copy.deepcopy(raw), source).outer.chi.gamma == 3.0
    raw["outer"]["chi"]["gamma"] = 2.5
    assert validate(raw, source).outer.chi.gamma == 2.5


NEW = schema.Key("physics.wind", float, "a steady wind speed (for a feature that reads Scenario.settings)",
                 default=0.0, unit="m/s", nonnegative=True)
NEW_SECTION = schema.Key("wind.gust", float, "a gust", default=1.0, unit="m/s", positive=True)


@pytest.fixture
def added(monkeypatch):
    """The schema with a new key, as a contributor would add one: one entry in SCHEMA and nothing else."""
    def add(*keys):
        monkeypatch.setattr(schema, "SCHEMA", schema.SCHEMA + keys)
    return add


def test_a_key_added_to_the_schema_alone_is_accepted_defaulted_and_checked(added):
    raw, source = read_raw("paper_case1_2d")
    with pytest.raises(ScenarioError, match=r"physics\.wind: unknown key \(allowed: contacts, gravity\)"):
        validate({**copy.deepcopy(raw), "physics": {"wind": 2}}, source)
    added(NEW)
    assert validate(copy.deepcopy(raw), source).settings["physics.wind"] == 0.0  # defaulted
    assert validate({**copy.deepcopy(raw), "physics": {"wind": 2}}, source).settings["physics.wind"] == 2.0
    with pytest.raises(ScenarioError, match=r"physics\.wind: expected a non-negative number, got -1"):
        validate({**copy.deepcopy(raw), "physics": {"wind": -1}}, source)
    with pytest.raises(ScenarioError, match=r"physics\.wind: expected a number, got str 'calm'"):
        validate({**copy.deepcopy(raw), "physics": {"wind": "calm"}}, source)
    with pytest.raises(ScenarioError, match=r"physics\.windy: unknown key \(allowed: contacts, gravity, wind\)"):
        validate({**copy.deepcopy(raw), "physics": {"windy": 2}}, source)
    # a --set of it names the flag, as for every key
    with pytest.raises(ScenarioError, match=r"^--set physics.wind=-3: physics\.wind: expected a non-negative"):
        load_scenario("paper_case1_2d", ["physics.wind=-3"])


def test_a_key_in_a_new_section_makes_the_section_too(added):
    raw, source = read_raw("paper_case1_2d")
    added(NEW_SECTION)
    assert validate(copy.deepcopy(raw), source).settings["wind.gust"] == 1.0
    assert validate({**copy.deepcopy(raw), "wind": {"gust": 4}}, source).settings["wind.gust"] == 4.0
    with pytest.raises(ScenarioError, match=r"wind: expected a mapping, got a list of 1"):
        validate({**copy.deepcopy(raw), "wind": [4]}, source)
    with pytest.raises(ScenarioError, match=r"wind\.gusts: unknown key \(allowed: gust\)"):
        validate({**copy.deepcopy(raw), "wind": {"gusts": 4}}, source)


def test_the_docs_check_fails_until_the_new_key_is_documented(added):
    text = DOCS.read_text()
    added(NEW, NEW_SECTION)
    rendered = schema.render_docs(text)
    assert rendered != text  # the docs test fails until tests/write_scenario_docs.py has run
    assert "| `physics.wind` | number ≥ 0 | m/s | `0.0` | a steady wind speed" in rendered  # physics's table
    assert schema.undocumented(rendered) == ["wind.gust"]  # a new section also needs its <!-- scenario keys -->


def test_the_fuzzer_names_every_key_of_the_schema():
    import test_fuzz

    assert schema.key_names() <= set(test_fuzz.KEY_NAMES)
    assert schema.choice_words() <= set(test_fuzz.WORDS)

