"""nsb-mujoco tune (issue 16): the search space from the controller's Gains, the objective by hand, a short
study's files, resuming after an interrupt without repeating trials, held-out seeds, bad input in one line."""

import csv
import os
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass

import numpy as np
import pytest

from nsb_mujoco import cli
from nsb_mujoco.core.controllers.base import fixed, tunable
from nsb_mujoco.tune.objective import FAILED_RATIO, reduce
from nsb_mujoco.tune.space import default_space
from nsb_mujoco.variants import load_variants, read_variants

optuna = pytest.importorskip("optuna")

SHORT = ["--duration", "1", "--seeds", "1"]


def tune(tmp_path, *args, out="study"):
    return cli.main(["tune", *args, "--out", str(tmp_path / out), "--quiet"])


def rows(path):
    with open(path) as fh:
        return list(csv.DictReader(fh))


# ---------------------------------------------------------------- the space and the objective

def test_the_default_space_is_a_decade_either_side_of_each_positive_gain_on_a_log_scale():
    space = default_space("pd_smc")
    assert list(space) == ["k", "r", "k_p", "k_d"]  # switch (a word) is not searched
    assert (space["k_p"].low, space["k_p"].high, space["k_p"].log) == (0.5, 50.0, True)
    apd = default_space("apd_smc")
    assert "leakage" not in apd and "rho_max" not in apd  # 0 (switched off) and inf (no bound) stay
    assert apd["rho0"].low == pytest.approx(0.01)


@dataclass(frozen=True)
class _PluginGains:
    k_p: float = tunable(3.0, range=(1.0, 9.0), log=False)
    k_d: float = fixed(2.0)
    k: float = 5.0


def test_a_plugin_declares_its_ranges_the_way_the_built_ins_do(monkeypatch):
    from nsb_mujoco.core.controllers import base
    import nsb_mujoco.tune.space as space_module

    class Plugin(base.GainsController):
        name = "plugin"
        Gains = _PluginGains

    monkeypatch.setattr(space_module, "controller_class", lambda name: Plugin)
    space = default_space("mypkg:Plugin")
    assert list(space) == ["k_p", "k"]
    assert (space["k_p"].low, space["k_p"].high, space["k_p"].log) == (1.0, 9.0, False)
    assert (space["k"].low, space["k"].high) == (0.5, 50.0)


def test_the_score_is_success_first_then_the_cost_relative_to_the_defaults():
    base = [{"success": 1.0, "tracking_rms": 0.2, "torque_peak": 50.0, "control_variation": 1.0}] * 2
    same = reduce(base, base)
    assert same["score"] == pytest.approx(0.5) and same["cost"] == 1.0
    better = [{"success": 1.0, "tracking_rms": 0.4, "torque_peak": 50.0, "control_variation": 1.0},
              {"success": 0.5, "tracking_rms": 0.2, "torque_peak": 25.0, "control_variation": None}]
    r = reduce(better, base)
    # ratios: tracking (2 + 1)/2, torque (1 + 0.5)/2, variation (1 + FAILED_RATIO)/2; success 0.75
    c = np.mean([1.5, 0.75, (1 + FAILED_RATIO) / 2])
    assert r["cost"] == pytest.approx(c) and r["success_rate"] == 0.75
    assert r["score"] == pytest.approx(10 * 0.25 + c / (1 + c))
    assert r["tracking"] == pytest.approx(2.5 + 1.5) and r["effort"] == pytest.approx(2.5 + np.mean([0.75, 50.5]))
    assert 0 < c / (1 + c) < 1  # any loss of success outweighs any cost


# ---------------------------------------------------------------- a short study

def test_a_trial_runs_every_scenario_as_its_own_batch_of_seeds():
    from nsb_mujoco.tune.objective import Cases, means, run_cases

    rows = run_cases("pd_smc", {"k_p": 7.0}, Cases(("paper_case1_2d", "noisy_case2_3d"), 2, 1000, 0.5))
    assert [[r["scenario"] for r in scenario] for scenario in rows] == [["paper_case1_2d"] * 2, ["noisy_case2_3d"] * 2]
    assert [r["seed"] for r in rows[1]] == [1000, 1001]
    assert all(r["status"] == "ok" for scenario in rows for r in scenario)
    assert rows[1][0]["tracking_rms"] != rows[1][1]["tracking_rms"]  # noise: the seeds differ
    assert all(m["tracking_rms"] > 0 for m in means(rows))


def test_a_five_trial_study_writes_best_yaml_trials_csv_and_the_study(tmp_path):
    assert tune(tmp_path, "pd_smc", "paper_case1_2d", "--trials", "5", *SHORT) == 0
    out = tmp_path / "study"
    for name in ("best.yaml", "trials.csv", "study.db", "convergence.png", "report.md"):
        assert (out / name).stat().st_size > 0, name
    table = rows(out / "trials.csv")
    assert [r["state"] for r in table] == ["COMPLETE"] * 5
    assert [float(table[0][k]) for k in ("k", "r", "k_p", "k_d")] == [10.0, 4.0, 5.0, 6.0]  # trial 0: defaults
    assert float(table[0]["score"]) == pytest.approx(10.5)  # 1 s is too short to reach the ring: the defaults fail
    best = min(table, key=lambda r: float(r["score"]))
    variants = load_variants(out / "best.yaml")
    tuned = variants["pd_smc_tuned"]
    assert tuned.controller == "pd_smc"
    assert tuned.options["k_p"] == pytest.approx(float(best["k_p"]), rel=1e-5)
    # best.yaml is a variant entry the bench runs
    rc = cli.main(["bench", "paper_case1_2d", "--variants", str(out / "best.yaml"), "--controllers",
                   "pd_smc,pd_smc_tuned", "--duration", "1", "--workers", "1", "--no-figures", "--quiet",
                   "--out", str(tmp_path / "bench")])
    assert rc == 0
    assert "pd_smc_tuned" in (tmp_path / "bench" / "results.csv").read_text()
    # the same command again: the study already holds its trials, nothing runs, the files are the same
    before = (out / "trials.csv").read_text()
    assert tune(tmp_path, "pd_smc", "paper_case1_2d", "--trials", "5", *SHORT) == 0
    assert (out / "trials.csv").read_text().splitlines()[1:] == before.splitlines()[1:]


def test_an_interrupted_study_continues_to_the_requested_count_without_repeating_trials(tmp_path):
    out = tmp_path / "study"
    cmd = [sys.executable, "-m", "nsb_mujoco.cli", "tune", "pd_smc", "paper_case1_2d", "--trials", "8",
           "--duration", "10", "--seeds", "1", "--out", str(out), "--quiet"]  # trials long enough to be caught
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    storage = f"sqlite:///{out / 'study.db'}"
    deadline = time.time() + 240
    done = 0
    while time.time() < deadline and proc.poll() is None:
        time.sleep(0.2)
        try:
            study = optuna.load_study(study_name="pd_smc-score", storage=storage)
            done = sum(t.state.name == "COMPLETE" for t in study.trials)
        except Exception:  # not made yet
            continue
        if done >= 2:
            break
    assert proc.poll() is None and done >= 2, "the study should be running"
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130 and err.strip().splitlines()[-1] == "nsb-mujoco: interrupted"
    study = optuna.load_study(study_name="pd_smc-score", storage=storage)
    held = sum(t.state.name == "COMPLETE" for t in study.trials)
    assert 2 <= held < 8
    assert all(t.state.name in ("COMPLETE", "FAIL") for t in study.trials)  # one cut off is failed, not running
    rerun = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert rerun.returncode == 0, rerun.stderr
    study = optuna.load_study(study_name="pd_smc-score", storage=storage)
    complete = [t for t in study.trials if t.state.name == "COMPLETE"]
    assert len(complete) == 8
    draws = {tuple(sorted(t.params.items())) for t in complete}
    assert len(draws) == 8  # no trial repeats another's gains


def test_a_trial_left_running_by_a_killed_process_is_failed_when_the_study_is_opened_again(tmp_path):
    from nsb_mujoco.tune import Cases, TuneSettings, default_space
    from nsb_mujoco.tune.study import open_study

    settings = TuneSettings("pd_smc", Cases(("paper_case1_2d",), 1, 0, 1.0), default_space("pd_smc"), 3,
                            out=tmp_path)
    study = open_study(settings)
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                          text=True).stdout.strip()
    for pid in (int(dead), os.getpid()):  # a process that is gone, and one that runs (this one)
        trial = study.ask()
        trial.set_user_attr("host", socket.gethostname())
        trial.set_user_attr("pid", pid)
    study = open_study(settings)
    assert [t.state.name for t in study.trials] == ["FAIL", "RUNNING"]


def test_a_pareto_study_marks_its_front(tmp_path):
    assert tune(tmp_path, "pd_smc", "paper_case1_2d", "--trials", "4", "--objective", "pareto", *SHORT) == 0
    out = tmp_path / "study"
    assert (out / "pareto.png").stat().st_size > 0
    variants = read_variants(out / "best.yaml")
    assert "pd_smc_tuned" in variants and all(v.controller == "pd_smc" for v in variants.values())
    table = rows(out / "trials.csv")
    assert all(r["tracking"] and r["effort"] for r in table)


def test_held_out_seeds_are_checked_where_a_scenario_draws_per_seed(tmp_path):
    assert tune(tmp_path, "pd_smc", "mass_uncertain_2d", "--trials", "2", "--duration", "1", "--seeds", "2") == 0
    report = (tmp_path / "study" / "report.md").read_text()
    assert "| held out (1000…1001) |" in report
    study = optuna.load_study(study_name="pd_smc-score", storage=f"sqlite:///{tmp_path / 'study' / 'study.db'}")
    assert "baseline_seed1000" in study.user_attrs and study.user_attrs["held_out"]


def test_two_local_workers_fill_one_study(tmp_path, monkeypatch):
    from nsb_mujoco.sim import loop

    warmed = []  # the parent holds the compiled loop before forking
    real = loop.warm_up
    monkeypatch.setattr(loop, "warm_up", lambda: (warmed.append(1), real()))
    assert tune(tmp_path, "pd_smc", "paper_case1_2d", "--trials", "4", "--workers", "2", *SHORT) == 0
    table = rows(tmp_path / "study" / "trials.csv")
    assert sum(r["state"] == "COMPLETE" for r in table) >= 4
    assert warmed == [1]


def test_ray_tasks_fill_one_study_on_a_local_instance(tmp_path):
    pytest.importorskip("ray")
    assert tune(tmp_path, "pd_smc", "paper_case1_2d", "--trials", "3", "--workers", "2", "--executor", "ray",
                *SHORT) == 0
    table = rows(tmp_path / "study" / "trials.csv")
    assert sum(r["state"] == "COMPLETE" for r in table) >= 3
    assert len({(r["k_p"], r["k_d"]) for r in table}) == len(table)


# ---------------------------------------------------------------- bad input: one line, exit 2

@pytest.mark.parametrize("text,message", [
    ("k_x: {range: [1, 2]}\n", "k_x: not a numeric gain of pd_smc"),
    ("k_p: {range: [5, 1]}\n", "k_p.range: expected [lo, hi] with finite lo < hi"),
    ("k_p: {range: [0, 1]}\n", "a log scale needs lo > 0"),
    ("k_p: {range: [1, 2], log: maybe}\n", "k_p.log: expected true or false"),
    ("k_p: [1, 2]\n", "k_p: expected {range: [lo, hi]}"),
    ("k: false\nr: false\nk_p: false\nk_d: false\n", "leaves no gain to search"),
    ("- 1\n", "expected a mapping from gain names"),
])
def test_a_bad_space_file_exits_2_with_one_line(tmp_path, capsys, text, message):
    space = tmp_path / "space.yaml"
    space.write_text(text)
    assert tune(tmp_path, "pd_smc", "paper_case1_2d", "--trials", "2", "--space", str(space), *SHORT) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0] and str(space) in err[0]
    assert not (tmp_path / "study" / "study.db").exists()


@pytest.mark.parametrize("args,message", [
    (["nope", "paper_case1_2d"], "unknown controller 'nope'"),
    (["pd_smc"], "give scenarios or --suite"),
    (["pd_smc", "no_such_scenario"], "no_such_scenario"),
    (["pd_smc", "paper_case1_2d", "--trials", "0"], "--trials: expected a positive number"),
])
def test_bad_arguments_exit_2_with_one_line(tmp_path, capsys, args, message):
    assert tune(tmp_path, *args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]


def test_a_space_file_narrows_the_search(tmp_path):
    space = tmp_path / "space.yaml"
    space.write_text("k_p: {range: [2, 3], log: false}\nk: false\n")
    assert tune(tmp_path, "pd_smc", "paper_case1_2d", "--trials", "3", "--space", str(space), *SHORT) == 0
    table = rows(tmp_path / "study" / "trials.csv")
    assert "k" not in table[0] or all(r["k"] == "" for r in table)
    assert all(2.0 <= float(r["k_p"]) <= 3.0 for r in table)



def test_an_interrupt_while_optuna_stores_a_trial_waits_for_the_trial_to_be_stored():
    """Ctrl-C lands at once inside a trial's runs; outside them (optuna writing to its storage, which an
    interrupt there leaves broken: a RUNNING trial and UnboundLocalError from optuna) it is held until the
    trial is stored, the next trial starts, or the study ends; the previous handler comes back after."""
    from nsb_mujoco.tune.study import TrialInterrupts

    before = signal.getsignal(signal.SIGINT)
    with TrialInterrupts() as interrupts:
        with pytest.raises(KeyboardInterrupt):
            with interrupts.trial():
                os.kill(os.getpid(), signal.SIGINT)
                time.sleep(1.0)  # the handler runs here
        os.kill(os.getpid(), signal.SIGINT)  # between trials: held
        time.sleep(0.05)
        assert interrupts.pending
        with pytest.raises(KeyboardInterrupt):
            interrupts.after_trial()  # optuna's callback once the trial is stored
        interrupts.after_trial()  # raised once
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(0.05)
        with pytest.raises(KeyboardInterrupt):
            with interrupts.trial():  # or at the next trial's start
                pytest.fail("a held interrupt lets no trial start")
    assert signal.getsignal(signal.SIGINT) is before
    with pytest.raises(KeyboardInterrupt):
        with TrialInterrupts():
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)  # held to the end of the study
    assert signal.getsignal(signal.SIGINT) is before


# ---------------------------------------------------------------- the summary: bounds, the best beside the defaults

def test_a_gain_within_one_percent_of_its_range_from_a_bound_sits_on_it_in_the_searched_scale():
    from nsb_mujoco.tune.output import bound_hits
    from nsb_mujoco.tune.space import GainRange

    space = {"k_p": GainRange("k_p", 0.5, 50.0, True, 5.0), "k_d": GainRange("k_d", 0.0, 10.0, False, 6.0)}
    # log scale: 1 % of ln(100) is a factor 1.047 from a bound
    assert [(h.name, h.side, h.bound) for h in bound_hits({"k_p": 0.52, "k_d": 9.95}, space)] == [
        ("k_p", "lower", 0.5), ("k_d", "upper", 10.0)]
    assert bound_hits({"k_p": 0.53, "k_d": 9.85}, space) == []  # 1.06× the bound; 1.5 % of a linear range
    assert bound_hits({"k_p": 47.9, "k_d": 0.05}, space)[0].side == "upper"
    assert bound_hits({"k_p": 47.0, "k_d": 5.0}, space) == []


def test_tune_flags_a_best_gain_on_its_bound_and_prints_the_best_beside_the_defaults(tmp_path, capsys):
    """One trial, the default gains (trial 0), with k_p's range starting at its default 5: the best sits on the
    lower bound, and its tracking and effort, printed beside the defaults', are theirs (ratio 1)."""
    space = tmp_path / "space.yaml"
    space.write_text("k_p: {range: [5, 50]}\n")
    rc = cli.main(["tune", "pd_smc", "paper_case1_2d", "--trials", "1", "--space", str(space), *SHORT,
                   "--out", str(tmp_path / "study")])
    assert rc == 0
    out = capsys.readouterr().out.splitlines()
    flagged = [line for line in out if "sits on its search range's" in line]
    assert flagged == ["  k_p = 5 sits on its search range's lower bound 5: the best may lie beyond it (widen the "
                       "range with --space)"]
    head = next(k for k, line in enumerate(out) if line.split()[:2] == ["gains", "seeds"])
    assert out[head].split()[2:] == ["success", "tracking_rms", "[m]", "torque_peak", "[N]", "control_variation",
                                     "[N]"]
    default, best = out[head + 1].split(), out[head + 2].split()
    assert default[:2] == ["default", "tuning"] and best[:4] == ["best", "(trial", "0)", "tuning"]
    assert len(default) == 6 and all(float(v) > 0 for v in default[3:])
    assert best[4:] == [default[2], default[3], "(1.00×)", default[4], "(1.00×)", default[5], "(1.00×)"]
    report = (tmp_path / "study" / "report.md").read_text()
    assert "best 5, **at the lower bound**" in report
    assert f"| best (trial 0) | tuning | 0% | {default[3]} (1.00×) |" in report
