"""Named variants (a controller with options and outer keys): the shipped file, --variants FILE, a variant
as an entry of --controllers in results and file names, and every bad file refused with one line."""

import csv
import json
import textwrap

import pytest

from nsb_mujoco import cli
from nsb_mujoco.bench import plan
from nsb_mujoco.core.controllers import CONTROLLERS
from nsb_mujoco.errors import ScenarioError
from nsb_mujoco.variants import load_variants, read_variants, shipped_variants_path


def read_csv(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_the_shipped_variants_are_valid_on_every_shipped_scenario():
    from nsb_mujoco.scenario import shipped_scenarios

    variants = load_variants()
    assert {"irpd_smc_aw", "rpd_smc_aw", "irpd_smc_rel", "apd_smc_leak", "asmc_leak", "irpd_smc_formation"} <= set(variants)
    assert all(v.controller in CONTROLLERS and v.description for v in variants.values())
    units = plan(shipped_scenarios(), ",".join(variants), variants=variants)  # every scenario × variant loads
    assert {u.runs for u in units} <= set(CONTROLLERS)


def test_a_variants_keys_reach_the_scenario():
    variants = load_variants()
    (unit,) = plan(["paper_case2_3d"], "irpd_smc_formation", variants=variants)
    assert unit.controller == "irpd_smc_formation" and unit.runs == "irpd_smc"
    from nsb_mujoco.scenario import load_scenario

    sc = load_scenario(unit.scenario, unit.overrides)
    assert (sc.outer.centroid_gain, sc.outer.robot_distance) == (2.0, 1.0)
    (aw,) = plan(["paper_case1_2d"], "irpd_smc_aw", overrides=["controller.anti_windup=none"], variants=variants)
    assert aw.overrides[-1] == 'controller.irpd_smc.anti_windup="conditional"'  # wins over the flat key


def test_a_parallel_bench_holds_the_one_driver_before_its_workers_fork(tmp_path, monkeypatch):
    """The bench warms the loop up once before its workers fork (they inherit it), whatever the controllers and the
    NSB tasks they turn on (the formation variant's beyond the paper's): the one driver has them all."""
    from nsb_mujoco.bench import execute
    from nsb_mujoco.sim import drive, loop as sim_loop

    warmed = []
    monkeypatch.setattr(execute, "warm_up", lambda: (warmed.append(1), sim_loop.warm_up()))
    units = plan(["paper_case1_2d"], "pd_smc,irpd_smc_formation", duration=0.02, variants=load_variants())
    execute.run_bench(units, tmp_path / "out", figures=False, workers=2)
    assert warmed == [1] and len(drive._DRIVER) == 1
    rows = read_csv(tmp_path / "out" / "results.csv")
    assert {r["controller"] for r in rows} == {"pd_smc", "irpd_smc_formation"}


def test_a_variant_runs_beside_its_controller_under_its_own_name(tmp_path):
    """±5 N against 4.5 N: the printed IRPD-SMC fails and its anti-windup variant succeeds, in one bench;
    the variant's name is in results.csv, summary.json, the report and the figure files."""
    out = tmp_path / "b"
    rc = cli.main(["bench", "saturated_near_bound_2d", "--controllers", "irpd_smc,irpd_smc_aw", "--out", str(out),
                   "--quiet"])
    assert rc == 0
    rows = {r["controller"]: r for r in read_csv(out / "results.csv")}
    assert rows["irpd_smc"]["success"] == "False" and rows["irpd_smc_aw"]["success"] == "True"
    assert float(rows["irpd_smc_aw"]["tracking_final"]) < 0.005
    assert {e["controller"] for e in json.loads((out / "summary.json").read_text())} == {"irpd_smc", "irpd_smc_aw"}
    assert "| irpd_smc_aw |" in (out / "report.md").read_text()
    assert (out / "figures" / "saturated_near_bound_2d__irpd_smc_aw.png").is_file()


def test_run_takes_a_variant_from_a_file(tmp_path, capsys):
    variants = tmp_path / "mine.yaml"
    variants.write_text("pd_soft:\n  controller: pd_smc\n  options: {k: 2.5}\n  description: a softer PD-SMC\n")
    out = tmp_path / "r"
    rc = cli.main(["run", "paper_case1_2d", "--controller", "pd_soft", "--variants", str(variants), "--duration", "0.5",
                   "--out", str(out), "--quiet"])
    assert rc == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert (metrics["controller"], metrics["variant_of"]) == ("pd_soft", "pd_smc")
    plain = tmp_path / "p"
    assert cli.main(["run", "paper_case1_2d", "--controller", "pd_smc", "--duration", "0.5", "--out", str(plain),
                     "--quiet"]) == 0
    assert json.loads((plain / "metrics.json").read_text())["torque_peak"] != metrics["torque_peak"]
    capsys.readouterr()
    assert cli.main(["list", "--variants", str(variants)]) == 0
    assert "pd_soft" in capsys.readouterr().out


@pytest.mark.parametrize("text, message", [
    ("irpd_smc:\n  controller: pd_smc\n", r"irpd_smc: is a built-in controller"),
    ("irpd_smc_aw:\n  controller: pd_smc\n", r"irpd_smc_aw: is already a variant"),
    ("mine:\n  controller: pd_smc\nmine:\n  controller: asmc\n", r"'mine' is defined twice"),
    ("Mine-1:\n  controller: pd_smc\n", r"variant name 'Mine-1': expected lower-case letters, digits and _"),
    ("mine:\n  controller: nope\n", r"mine\.controller: expected one of"),
    ("mine:\n  controller: pd_smc\n  gains: {k: 1}\n", r"mine\.gains: unknown key"),
    ("mine:\n  controller: pd_smc\n  options: [1]\n", r"mine\.options: expected a mapping"),
    ("- a\n", r"expected a mapping from variant names"),
    ("mine: [\n", r"not valid YAML at line"),
])
def test_a_bad_variants_file_is_refused_with_one_line(tmp_path, capsys, text, message):
    path = tmp_path / "v.yaml"
    path.write_text(text)
    rc = cli.main(["bench", "paper_case1_2d", "--variants", str(path), "--controllers", "pd_smc", "--duration", "0.1",
                   "--out", str(tmp_path / "o"), "--quiet"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1, err
    assert str(path) in err
    with pytest.raises(ScenarioError, match=message):
        load_variants(path)


def test_a_variants_bad_option_names_the_variant(tmp_path, capsys):
    path = tmp_path / "v.yaml"
    path.write_text(textwrap.dedent("""\
        mine:
          controller: pd_smc
          options: {leakage: 0.1}
        """))
    rc = cli.main(["bench", "paper_case1_2d", "--variants", str(path), "--controllers", "mine", "--out",
                   str(tmp_path / "o"), "--quiet"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1
    assert err.startswith(f"nsb-mujoco: error: variant mine ({path}):") and "leakage" in err


def test_unknown_and_repeated_names_in_controllers_are_refused():
    with pytest.raises(ScenarioError, match=r"unknown controller 'irpd_smc_xx' \(valid: .*a variant \(irpd_smc_aw"):
        plan(["paper_case1_2d"], "irpd_smc_xx", variants=load_variants())
    with pytest.raises(ScenarioError, match="'pd_smc' is listed twice"):
        plan(["paper_case1_2d"], "pd_smc,pd_smc")
    with pytest.raises(ScenarioError, match="'asmc' is listed twice"):
        plan(["paper_case1_2d"], "all,asmc")


def test_all_in_a_list_is_the_five_built_ins():
    units = plan(["paper_case1_2d"], "all,irpd_smc_aw", variants=load_variants())
    assert [u.controller for u in units] == [*CONTROLLERS, "irpd_smc_aw"]


def test_the_shipped_file_is_a_plain_variants_file():
    assert read_variants(shipped_variants_path()) == load_variants()
