"""Errors that point at the input, and output a reader can use (issue 30, item 9): a bad --set (or --grid,
--duration) names the flag and the key, not the shipped file's path; a plug-in that cannot be imported says how
to make it importable; `render --still` after the run's end and a bad `list --variants` are one line before
anything else; `run` prints its metrics with units; the bench's tables fit 120 columns; `--version` imports
none of numpy, numba, MuJoCo or Gymnasium."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from nsb_mujoco import cli
from nsb_mujoco.core.metrics import METRIC_KEYS, METRIC_UNITS
from nsb_mujoco.scenario import scenario_dir

ROOT = Path(__file__).resolve().parents[1]


def one_error(capsys, argv) -> str:
    status = cli.main(argv)
    out, err = capsys.readouterr()
    assert status == 2, (out, err)
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert out == "", out  # nothing printed before the error
    return err.strip()


@pytest.mark.parametrize("argv, said", [
    (["run", "paper_case1_2d", "--set", "outer.R=-5"],
     "--set outer.R=-5: outer.R: expected a positive number, got -5 (scenario paper_case1_2d)"),
    (["run", "paper_case1_2d", "--set", "outer.radius=5"],
     "--set outer.radius=5: outer.radius: unknown key (allowed: "),
    (["run", "paper_case1_2d", "--set", "controller.k_b=-1"],  # a gain: checked as the controller is built
     "--set controller.k_b=-1: controller.k_b: "),
    (["run", "paper_case1_2d", "--duration", "1e7"], "--duration 1e+07: duration: 1e+07 s is "),
    (["bench", "paper_case1_2d", "--controllers", "pd_smc", "--set", "controller.k_p=-1", "--quiet"],
     "--set controller.k_p=-1: controller.k_p: "),
    (["bench", "paper_case1_2d", "--controllers", "pd_smc", "--grid", "outer.R=5,-2", "--quiet"],
     "--grid outer.R=-2: outer.R: expected a positive number, got -2 (scenario paper_case1_2d)"),
    (["bench", "paper_case1_2d", "--set", "robots.initial_positions.9.0=1", "--quiet"],
     "--set 'robots.initial_positions.9.0=1': robots.initial_positions.9: expected a list index below 5 "
     "(scenario paper_case1_2d)"),
])
def test_a_bad_override_names_its_flag_and_key_not_the_shipped_file(capsys, tmp_path, argv, said):
    err = one_error(capsys, [*argv, *(["--out", str(tmp_path / "b")] if argv[0] == "bench" else [])])
    assert err.startswith(f"nsb-mujoco: error: {said}"), err
    assert str(scenario_dir()) not in err and ".yaml" not in err


def test_a_variants_bad_option_names_the_variant(tmp_path, capsys):
    variants = tmp_path / "variants.yaml"
    variants.write_text("stiff:\n  controller: pd_smc\n  options: {k_p: -3}\n")
    err = one_error(capsys, ["run", "paper_case1_2d", "--variants", str(variants), "--controller", "stiff"])
    assert err.startswith(f"nsb-mujoco: error: variant stiff ({variants}): options.k_p=-3: controller.pd_smc.k_p: "), err
    assert "--set" not in err


@pytest.mark.parametrize("argv", [
    ["run", "paper_case1_2d", "--controller", "mypkg_nowhere.controllers:SaturatedPD"],
    ["bench", "paper_case1_2d", "--controllers", "pd_smc,mypkg_nowhere.controllers:SaturatedPD", "--quiet"],
    ["render", "paper_case1_2d", "--controller", "mypkg_nowhere.controllers:SaturatedPD", "--out", "x.mp4"],
])
def test_a_plugin_that_cannot_be_imported_says_how_to_make_it_importable(capsys, tmp_path, monkeypatch, argv):
    monkeypatch.chdir(tmp_path)
    err = one_error(capsys, argv)
    flag = "--controllers" if argv[0] == "bench" else "--controller"
    assert err.startswith(f"nsb-mujoco: error: {flag}: controller 'mypkg_nowhere.controllers:SaturatedPD': cannot "
                          "import (No module named 'mypkg_nowhere'); no module mypkg_nowhere on Python's path: "
                          "install it, or put the folder that holds mypkg_nowhere/ (or mypkg_nowhere.py) on "
                          "PYTHONPATH"), err
    assert not any(tmp_path.iterdir())  # nothing written


def test_a_plugin_whose_module_is_found_gets_no_path_hint(capsys, tmp_path, monkeypatch):
    (tmp_path / "mine_broken.py").write_text("import numpy\nclass Thing:\n    pass\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    err = one_error(capsys, ["run", "paper_case1_2d", "--controller", "mine_broken:Missing"])
    assert "cannot import" in err and "PYTHONPATH" not in err


@pytest.mark.parametrize("still, duration", [("50", "10"), ("10.5", "10")])
def test_render_still_after_the_end_of_the_run_is_an_error(capsys, tmp_path, still, duration):
    out = tmp_path / "frame.png"
    err = one_error(capsys, ["render", "paper_case1_2d", "--still", still, "--duration", duration, "--out", str(out)])
    assert err == (f"nsb-mujoco: error: --still {float(still):g}: after the end of the run (t = {float(duration):g} s, "
                   f"--duration); give a time in 0 … {float(duration):g} s")
    assert not out.exists()


def test_list_checks_its_files_before_printing_anything(capsys, tmp_path):
    err = one_error(capsys, ["list", "--variants", str(tmp_path / "missing.yaml")])
    assert "missing.yaml" in err
    bad = tmp_path / "suites.yaml"
    bad.write_text("tiny: [1, 2]\n")
    one_error(capsys, ["list", "--suites", str(bad)])
    assert cli.main(["list"]) == 0
    assert capsys.readouterr().out.startswith("scenarios:\n")


def test_run_prints_each_metric_with_its_unit(capsys):
    assert cli.main(["run", "paper_case1_2d", "--duration", "0.05"]) == 0
    lines = capsys.readouterr().out.splitlines()
    for key in METRIC_KEYS:
        line = next(line for line in lines if line.split()[:1] == [key])
        unit = METRIC_UNITS.get(key)
        if unit and unit != "1" and line.split()[1] != "—":
            assert line.endswith(f" {unit}"), line
        else:  # a share, a count, a flag, or a value the run has none of
            assert len(line.split()) == 2, line
    by_key = {line.split()[0]: line for line in lines if line.split()}
    assert by_key["tracking_final"].endswith(" m") and by_key["torque_peak"].endswith(" N")
    assert by_key["velocity_error_final"].endswith(" m/s")


def test_a_wide_table_prints_in_parts_that_fit_each_with_the_naming_columns(capsys):
    header = ["controller", *[f"metric_{k}_with_a_long_name [m]" for k in range(8)], "status"]
    rows = [[name, *[f"{k}.25e-04" for k in range(8)], "ok"] for name in ("irpd_smc", "pd_smc_much_longer")]
    cli._print_table([header, *rows], left=1, width=120)
    parts = capsys.readouterr().out.split("\n\n")
    assert len(parts) > 1
    for part in parts:
        lines = part.strip("\n").splitlines()
        assert len(lines) == 3 and all(len(line) <= 120 for line in lines)
        assert lines[0].split()[0] == "controller" and [line.split()[0] for line in lines[1:]] == [
            "irpd_smc", "pd_smc_much_longer"]
    cells = " ".join(parts).split()
    assert all(title.split()[0] in cells for title in header)  # every column printed, once
    assert sum(c == "status" for c in cells) == 1
    cli._print_table([header[:3], *[r[:3] for r in rows]], left=1, width=120)
    assert "\n\n" not in capsys.readouterr().out.strip()  # a narrow table: one part


def test_the_benchs_tables_fit_120_columns(tmp_path, capsys):
    suites = tmp_path / "suites.yaml"
    suites.write_text("tiny:\n  description: one short case\n  scenarios: [paper_case1_2d]\n")
    assert cli.main(["bench", "--suite", "tiny", "--suites", str(suites), "--controllers", "all", "--duration", "0.2",
                     "--no-figures", "--workers", "1", "--out", str(tmp_path / "b")]) == 0
    printed = capsys.readouterr().out
    tables = printed.split("failed the task")[0]  # the reasons below are a line each (report.md has them too)
    assert "leaderboard, suite tiny" in tables
    assert max(len(line) for line in tables.splitlines()) <= 120
    for column in ("tracking_final [m]", "velocity_error_final [m/s]", "obstacle_clearance_min [m]", "status",
                   "saturation_fraction"):
        assert column in tables
    report = (tmp_path / "b" / "report.md").read_text()
    assert max(len(line) for line in report.splitlines()) > 120  # the full table stays whole there


def test_version_imports_none_of_numpy_numba_mujoco_gymnasium():
    script = ("import sys; from nsb_mujoco.cli import main; code = main(['--version']); "
              "print(sorted(m for m in ('numpy', 'numba', 'mujoco', 'gymnasium') if m in sys.modules)); "
              "sys.exit(code)")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    done = subprocess.run([sys.executable, "-c", script], cwd=ROOT, env=env, capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stderr
    from nsb_mujoco import __version__

    assert done.stdout.splitlines() == [f"nsb-mujoco {__version__}", "[]"]
    assert done.stderr == ""


@pytest.mark.parametrize("order", ["nsb_mujoco first", "gymnasium first"])
def test_importing_the_package_registers_the_ids_whichever_comes_first(order):
    imports = ["import nsb_mujoco", "import gymnasium as gym"]
    if order == "gymnasium first":
        imports.reverse()
    script = "; ".join([*imports, "import gymnasium as gym",
                        "print(set(nsb_mujoco.ENV_IDS) <= set(gym.registry))"])
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    done = subprocess.run([sys.executable, "-c", script], cwd=ROOT, env=env, capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "True"
