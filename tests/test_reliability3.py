"""Issue 29, reliability's third round: no mislabelled row, no success without the robots, no hang in one
process. Each test is one case of the issue, and fails without its fix."""

import csv
import textwrap

import numpy as np
import pytest

from nsb_mujoco import cli
from nsb_mujoco.scenario import load_scenario
from nsb_mujoco.sim.loop import ClosedLoop, command_array

PLUGINS = '''
import numpy as np

class Shaped:
    name = "shaped"
    kind = "good"

    def reset(self, batch, n, p, dt):
        pass

    def __call__(self, x):
        tau = 9.0 * x.e + 6.0 * x.edot  # (B, n, p)
        B, n, p = tau.shape
        return {
            "good": tau,
            "scalar": 1.0,
            "numpy_scalar": np.float64(1.0),
            "vector": tau[0, 0],
            "column": tau[..., :1],
            "no_batch": tau[0],
            "list": tau.tolist(),
            "bool": tau > 0,
            "string": tau.astype(str),
            "complex": tau.astype(complex),
            "object": tau.astype(object),
        }[self.kind]
'''

KINDS = ["scalar", "numpy_scalar", "vector", "column", "no_batch", "list", "bool", "string", "complex", "object"]


@pytest.fixture
def plugins(tmp_path, monkeypatch):
    (tmp_path / "issue29_plugins.py").write_text(textwrap.dedent(PLUGINS))
    monkeypatch.syspath_prepend(str(tmp_path))
    import importlib

    import issue29_plugins

    return importlib.reload(issue29_plugins)


def shaped(module, kind):
    controller = module.Shaped()
    controller.kind = kind
    return controller


# ---------------------------------------------------------------- 1. a command is what the controller returned

@pytest.mark.parametrize("kind", KINDS)
def test_a_python_command_of_the_wrong_shape_or_type_is_an_error_never_broadcast(plugins, kind):
    sc = load_scenario("paper_case1_2d")
    loop = ClosedLoop(sc, shaped(plugins, kind), seeds=[0, 1, 2], duration=3 * sc.control_dt)
    with pytest.raises((ValueError, TypeError)) as err:
        loop.run()
    message = str(err.value)
    assert "expected a numpy array of real numbers of shape (3, 5, 2)" in message, message
    assert "(5, 2)" not in message.split("expected")[1].replace("(3, 5, 2)", ""), message  # (n, p) only at B = 1


def test_a_python_command_of_the_right_shape_runs_and_n_by_p_only_with_one_row(plugins):
    sc = load_scenario("paper_case1_2d")
    ClosedLoop(sc, shaped(plugins, "good"), seeds=[0, 1, 2], duration=3 * sc.control_dt).run()
    one = ClosedLoop(sc, shaped(plugins, "no_batch"), seeds=[0], duration=3 * sc.control_dt).run()
    full = ClosedLoop(sc, shaped(plugins, "good"), seeds=[0], duration=3 * sc.control_dt).run()
    assert one.metrics == full.metrics


def test_command_array_names_the_type_and_shape_got():
    with pytest.raises(ValueError, match=r"returned a command of shape \(5, 2\); expected .*\(3, 5, 2\)"):
        command_array(np.zeros((5, 2)), 3, 5, 2, "mine")
    with pytest.raises(TypeError, match="returned an array of bool"):
        command_array(np.zeros((3, 5, 2), dtype=bool), 3, 5, 2)
    with pytest.raises(TypeError, match="returned float 1.0"):
        command_array(1.0, 3, 5, 2)
    assert command_array(np.zeros((3, 5, 2), dtype=np.float32), 3, 5, 2).dtype == np.float64
    assert command_array(np.zeros((5, 2), dtype=int), 1, 5, 2).shape == (1, 5, 2)


def test_a_bench_row_of_an_unbatched_command_is_an_error_not_seed_zeros_copy(plugins, tmp_path, monkeypatch):
    (tmp_path / "issue29_nobatch.py").write_text(textwrap.dedent(PLUGINS) + textwrap.dedent('''
        class NoBatch(Shaped):
            kind = "no_batch"
    '''))
    out = tmp_path / "b"
    rc = cli.main(["bench", "paper_case1_2d", "--controllers", "issue29_nobatch:NoBatch", "--seeds", "3",
                   "--set", "noise.position_std=0.01", "--duration", "0.2", "--no-figures", "--quiet",
                   "--workers", "1", "--out", str(out)])
    with open(out / "results.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert rc == 1 and len(rows) == 3
    for row in rows:
        assert row["status"] == "error", row
        assert "returned a command of shape (5, 2); expected" in row["message"], row["message"]


# ---------------------------------------------------------------- 2. the verdict counts every robot

@pytest.mark.parametrize("pieces, fragment", [
    (["{kind: actuator_failure, robots: [0, 1, 2, 3]}"],
     "faults[0].robots: leaves 1 working robot(s) from the start (robots 0, 1, 2, 3 lost or with a dead actuator)"),
    (["{kind: actuator_failure, robots: all, scale: [1, 0]}"], "leaves 0 working robot(s) from the start"),
    (["{kind: robot_lost, robots: [0]}", "{kind: actuator_failure, robots: [1, 2], start: 3}"],
     "faults[1].robots: leaves 2 working robot(s) after t = 3 s"),
])
def test_faults_that_leave_too_few_working_robots_are_refused_at_load(pieces, fragment, tmp_path, capsys):
    rc = cli.main(["run", "paper_case1_2d", "--set", "faults=[" + ", ".join(pieces) + "]", "--duration", "0.2",
                   "--quiet", "--out", str(tmp_path / "r")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1, err
    assert fragment in err and "a formation needs at least 3" in err, err


def test_a_partial_actuator_failure_on_every_robot_is_not_refused():
    load_scenario("paper_case1_2d", ["faults=[{kind: actuator_failure, robots: all, scale: 0.5}]"])


def test_disabled_robots_carry_their_start_time_and_the_verdict_line_says_so(tmp_path, capsys):
    rc = cli.main(["run", "paper_case1_2d", "--set", "faults=[{kind: actuator_failure, robots: [3]}, "
                   "{kind: robot_lost, robots: [1], start: 0.1}]", "--duration", "0.3", "--out", str(tmp_path / "r")])
    out = capsys.readouterr().out
    import json

    metrics = json.loads((tmp_path / "r" / "metrics.json").read_text())
    assert metrics["disabled_robots"] == [{"robot": 1, "start_time": pytest.approx(0.101)},
                                          {"robot": 3, "start_time": 0.0}]
    verdict = out.splitlines()[0]
    assert verdict.endswith("(robot 1 disabled from t = 0.101 s; robot 3 disabled from t = 0 s)"), verdict
    assert rc in (0, 1)


def test_the_bench_report_and_results_name_the_disabled_robots(tmp_path):
    out = tmp_path / "b"
    cli.main(["bench", "paper_case1_2d", "--controllers", "pd_smc", "--set",
              "faults=[{kind: actuator_failure, robots: [3]}]", "--duration", "0.3", "--no-figures", "--quiet",
              "--workers", "1", "--out", str(out)])
    with open(out / "results.csv", newline="") as f:
        row = next(csv.DictReader(f))
    assert row["disabled_robots"] == "robot 3 disabled from t = 0 s"
    report = (out / "report.md").read_text()
    assert "Disabled robots" in report and "pd_smc: robot 3 disabled from t = 0 s (1/1 runs)" in report
    # resumed, the row keeps it
    cli.main(["bench", "paper_case1_2d", "--controllers", "pd_smc", "--set",
              "faults=[{kind: actuator_failure, robots: [3]}]", "--duration", "0.3", "--no-figures", "--quiet",
              "--workers", "1", "--out", str(out), "--resume"])
    assert "pd_smc: robot 3 disabled from t = 0 s (1/1 runs)" in (out / "report.md").read_text()


def test_a_run_with_every_robot_disabled_says_so_not_no_step_in_the_final_window():
    from nsb_mujoco.core.metrics import metric_params, metric_values, start_sums

    n, dt = 3, 0.01
    params = metric_params(5.0, 1.0, dt, 1.0, 100, load_scenario("paper_case1_2d").success, 0.3, 50.0)
    sums, robot_sums = start_sums(1, n)
    sums["steps"], sums["win_steps"], sums["robot_steps"] = 100, 20, 0
    robot_sums["disabled_steps"] = 100
    m = metric_values(sums, robot_sums, [False], params, dt, 0, np.zeros(n))[0]
    assert m["success"] is False
    assert m["failure"] == ("every robot was disabled in the final window (robot 0 disabled from t = 0 s; "
                            "robot 1 disabled from t = 0 s; robot 2 disabled from t = 0 s)")


# ---------------------------------------------------------------- 3. a row is trusted only with its settings

def bench(out, *extra):
    return cli.main(["bench", "paper_case1_2d", "--controllers", "pd_smc", "--no-figures", "--quiet",
                     "--workers", "1", "--out", str(out), *extra])


@pytest.mark.parametrize("damage, fragment", [
    ("delete", "holds 1 finished row(s) in results.csv but no bench.json"),
    ("oops", "bench.json is not a bench's record"),
    ("no settings", "a bench.json without the bench's settings"),
    ("other unit", "holds a row of paper_case1_2d__pd_smc (seed 0) whose settings bench.json does not record"),
])
def test_resume_refuses_rows_whose_settings_it_cannot_vouch_for(tmp_path, capsys, damage, fragment):
    import json

    out = tmp_path / "b"
    assert bench(out, "--duration", "0.2") == 0
    manifest = out / "bench.json"
    body = json.loads(manifest.read_text())
    if damage == "delete":
        manifest.unlink()
    elif damage == "oops":
        manifest.write_text("{oops")
    elif damage == "no settings":
        del body["settings"]
        manifest.write_text(json.dumps(body))
    else:
        body["settings"]["units"] = {"paper_case1_2d__asmc": body["settings"]["units"]["paper_case1_2d__pd_smc"]}
        manifest.write_text(json.dumps(body))
    before = (out / "results.csv").read_text()
    capsys.readouterr()
    for extra in (["--duration", "5"], ["--duration", "0.2"], ["--duration", "0.2", "--set", "outer.R=6"]):
        assert bench(out, *extra, "--resume") == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and fragment in err, err
        assert "--out" in err  # the way out
    assert (out / "results.csv").read_text() == before  # nothing rewritten


def test_a_resumed_bench_records_the_settings_of_the_rows_it_keeps_but_does_not_run(tmp_path):
    import json

    out = tmp_path / "b"
    assert bench(out, "--duration", "0.2", "--controllers", "pd_smc,asmc") == 0
    assert bench(out, "--duration", "0.2", "--resume") == 0  # pd_smc alone: asmc's row is kept
    units = json.loads((out / "bench.json").read_text())["settings"]["units"]
    assert set(units) == {"paper_case1_2d__pd_smc", "paper_case1_2d__asmc"}
    assert bench(out, "--duration", "0.2", "--controllers", "pd_smc,asmc", "--resume") == 0


@pytest.mark.parametrize("files", ["results.csv", {"a": 1}, ["../outside.txt"], ["/etc/hostname"], [3], ["."]])
def test_overwrite_deletes_only_a_valid_list_of_the_benchs_own_files(tmp_path, capsys, files):
    import json

    out = tmp_path / "b"
    assert bench(out, "--duration", "0.2") == 0
    for name in ("r", "e", "s"):
        (out / name).write_text("mine")
    (tmp_path / "outside.txt").write_text("mine")
    body = json.loads((out / "bench.json").read_text())
    body["files"] = files
    (out / "bench.json").write_text(json.dumps(body))
    capsys.readouterr()
    assert bench(out, "--duration", "0.2", "--overwrite") == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "bench.json" in err and "another --out" in err, err
    assert all((out / name).read_text() == "mine" for name in ("r", "e", "s"))
    assert (tmp_path / "outside.txt").read_text() == "mine" and (out / "results.csv").exists()


def test_bench_json_as_a_directory_is_one_line_exit_2(tmp_path, capsys):
    out = tmp_path / "b"
    (out / "bench.json").mkdir(parents=True)
    (out / "results.csv").write_text("")
    for extra in ([], ["--resume"], ["--overwrite"]):
        assert bench(out, "--duration", "0.2", *extra) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and "is a directory" in err, err


def test_resume_and_overwrite_remove_the_temporaries_a_killed_worker_left(tmp_path):
    out = tmp_path / "b"
    assert bench(out, "--duration", "0.2") == 0
    (out / "figures").mkdir(exist_ok=True)
    stale = [out / "figures" / ".paper_case1_2d__pd_smc.png.a1b2c3d4.tmp", out / ".results.csv.zz99yy88.tmp"]
    mine = [out / "figures" / "notes.tmp", out / ".mine.txt.a1b2c3d4.tmp"]
    for path in stale + mine:
        path.write_text("x")
    assert bench(out, "--duration", "0.2", "--resume") == 0
    assert not any(p.exists() for p in stale) and all(p.exists() for p in mine)
    stale[0].write_text("x")
    assert bench(out, "--duration", "0.2", "--overwrite") == 0
    assert not stale[0].exists() and all(p.exists() for p in mine)


def test_a_finished_units_figure_is_listed_in_bench_json_as_it_is_drawn(tmp_path, monkeypatch):
    import json

    from nsb_mujoco.bench import execute

    seen = []
    real = execute.write_results

    def spy(path, rows, grid_keys):  # every rewrite of results.csv after a unit: bench.json already lists its figure
        real(path, rows, grid_keys)
        if rows:
            seen.append(json.loads((path.parent / "bench.json").read_text())["files"])
    monkeypatch.setattr(execute, "write_results", spy)
    out = tmp_path / "b"
    assert cli.main(["bench", "paper_case1_2d", "--controllers", "pd_smc", "--quiet", "--workers", "1",
                     "--duration", "0.2", "--out", str(out)]) == 0
    assert "figures/paper_case1_2d__pd_smc.png" in seen[0], seen[0]


# ---------------------------------------------------------------- 4. isolation whatever the unit count

ISOLATION = '''
import os
import signal
import sys
import threading
import time


class Base:
    name = "base"

    def reset(self, batch, n, p, dt):
        pass

    def __call__(self, x):
        return 9.0 * x.e + 6.0 * x.edot


class NoAlarm(Base):
    """Cancels SIGALRM and catches everything around its sleep: only a process kill stops it."""
    def __call__(self, x):
        signal.signal(signal.SIGALRM, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        while True:
            try:
                time.sleep(0.05)
            except BaseException:
                pass


class Thread(Base):
    """A non-daemon thread that never ends."""
    def __init__(self):
        threading.Thread(target=lambda: time.sleep(10 ** 6), daemon=False).start()


class Forks(Base):
    """A child process that would outlive the bench; its pid in FORKED_PID."""
    def __init__(self):
        pid = os.fork()
        if pid == 0:
            time.sleep(10 ** 6)
            os._exit(0)
        with open(os.environ["FORKED_PID"], "w") as f:
            f.write(str(pid))


class Moves(Base):
    """Moves the working directory."""
    def __init__(self):
        os.makedirs(os.environ["ELSEWHERE"], exist_ok=True)
        os.chdir(os.environ["ELSEWHERE"])
'''


def _running(pid: int) -> bool:
    from pathlib import Path

    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def isolated_bench(tmp_path, controller, *extra, wait=240, command="bench"):
    """`nsb-mujoco bench` (or run) in a process of its own, cwd tmp_path, with ISOLATION importable as iso_ctrl:
    (exit status, stderr). ``wait`` is far beyond what it needs (a bench that never ends fails the test)."""
    import os
    import subprocess
    import sys

    (tmp_path / "iso_ctrl.py").write_text(ISOLATION)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")]),
           "FORKED_PID": str(tmp_path / "forked.pid"), "ELSEWHERE": str(tmp_path / "elsewhere")}
    if command == "bench":
        args = ["bench", "paper_case1_2d", "--controllers", f"iso_ctrl:{controller}", "--duration", "0.2",
                "--no-figures", "--quiet", "--out", "b", *extra]
    else:
        args = ["run", "paper_case1_2d", "--controller", f"iso_ctrl:{controller}", "--duration", "0.2", "--quiet",
                "--out", "r", *extra]
    proc = subprocess.run([sys.executable, "-m", "nsb_mujoco.cli", *args], env=env, cwd=tmp_path,
                          capture_output=True, text=True, timeout=wait)
    return proc.returncode, proc.stderr


def bench_rows(out):
    with open(out / "results.csv", newline="") as f:
        return list(csv.DictReader(f))


@pytest.mark.parametrize("workers", ["1", "2"])
def test_a_single_plugin_unit_that_cancels_the_alarm_is_stopped_at_its_timeout(tmp_path, workers):
    import time

    began = time.monotonic()
    rc, err = isolated_bench(tmp_path, "NoAlarm", "--workers", workers, "--timeout", "3")
    assert rc == 1, err
    [row] = bench_rows(tmp_path / "b")
    assert row["status"] == "error" and row["message"].startswith("TimeoutError: the unit ran longer"), row
    assert time.monotonic() - began < 200  # (a hang would reach isolated_bench's wait)


def test_a_plugin_with_a_non_daemon_thread_does_not_keep_the_bench_alive(tmp_path):
    rc, err = isolated_bench(tmp_path, "Thread", "--workers", "1")
    assert rc == 0, err
    assert bench_rows(tmp_path / "b")[0]["status"] == "ok"


def test_a_plugins_forked_child_does_not_outlive_the_bench(tmp_path):
    rc, err = isolated_bench(tmp_path, "Forks", "--workers", "1")
    assert rc == 0, err
    pid = int((tmp_path / "forked.pid").read_text())
    import time

    for _ in range(100):  # killed with its worker's group; reaped by init at its own pace
        if not _running(pid):
            break
        time.sleep(0.1)
    assert not _running(pid)


@pytest.mark.parametrize("command", ["bench", "run"])
def test_a_plugins_chdir_does_not_move_the_outputs(tmp_path, command):
    rc, err = isolated_bench(tmp_path, "Moves", command=command)
    assert rc == 0, err
    if command == "bench":
        assert (tmp_path / "b" / "results.csv").is_file() and (tmp_path / "b" / "bench.json").is_file()
    else:
        assert (tmp_path / "r" / "metrics.json").is_file()
    assert not (tmp_path / "elsewhere" / "b").exists() and not (tmp_path / "elsewhere" / "r").exists()


# ---------------------------------------------------------------- 5. outputs are valid JSON

def strict_json(text):
    import json

    def refuse(constant):
        raise ValueError(f"not JSON: {constant}")
    return json.loads(text, parse_constant=refuse)


def test_metrics_json_holds_null_with_the_reason_for_a_non_finite_metric(tmp_path):
    from nsb_mujoco.run import run_scenario

    result = run_scenario(load_scenario("paper_case1_2d"), "pd_smc", duration=0.05)
    result.metrics.update(tracking_rms=float("nan"), torque_peak=float("inf"))
    result.save(tmp_path)
    m = strict_json((tmp_path / "metrics.json").read_text())
    assert m["tracking_rms"] is None and m["torque_peak"] is None
    assert m["null_because"] == {"tracking_rms": "NaN: not a finite number",
                                 "torque_peak": "Infinity: not a finite number"}


def test_summary_json_is_strict_json_when_a_metric_is_infinite(tmp_path):
    from nsb_mujoco.bench.report import summarize
    from nsb_mujoco.files import json_text

    rows = [{"scenario": "s", "controller": "c", "seed": s, "status": "ok", "success": False,
             "torque_peak": float("inf"), "tracking_rms": 1.0} for s in range(2)]
    with np.errstate(invalid="ignore"):  # inf − inf in the std
        summary = strict_json(json_text(summarize(rows, [])).decode())
    peak = summary[0]["metrics"]["torque_peak"]
    assert peak["mean"] is None and peak["null_because"]["mean"] == "Infinity: not a finite number"


def test_a_controller_closing_stdout_is_one_line_not_a_traceback(tmp_path):
    import subprocess
    import sys

    (tmp_path / "closes.py").write_text(textwrap.dedent('''
        import sys

        class Closes:
            name = "closes"

            def reset(self, batch, n, p, dt):
                sys.stdout.close()

            def __call__(self, x):
                return 9.0 * x.e + 6.0 * x.edot
    '''))
    import os

    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.run([sys.executable, "-m", "nsb_mujoco.cli", "run", "paper_case1_2d", "--controller",
                           "closes:Closes", "--duration", "0.05", "--out", str(tmp_path / "r")], env=env,
                          capture_output=True, text=True, timeout=240)
    err = proc.stderr.strip()
    assert proc.returncode == 1 and len(err.splitlines()) == 1, err
    assert "standard output was closed" in err and "Traceback" not in err
    assert (tmp_path / "r" / "metrics.json").is_file()


# ---------------------------------------------------------------- 7. the low cases

@pytest.mark.parametrize("override, fragment", [
    ("name=[1, 2]", "name: expected a one-line string, got a list of 2"),
    ("name=3", "name: expected a one-line string"),
    ('name="two\\nlines"', "name: expected a one-line string, got 'two\\nlines'"),
    ("randomize={jitter: 1.0e9}", "randomize.jitter: 1e+09 m can start robot"),
    ("randomize={annulus: [1, 5000]}", "randomize.annulus: draws starts up to 5000 m from the target, beyond "
                                       "divergence.distance (1000 m)"),
    ("randomize={mass: [1.0e-20, 1]}", "randomize.mass: can draw a mass of 1e-20 kg"),
])
def test_a_bad_name_or_a_randomize_beyond_the_files_own_limits_is_refused_at_load(override, fragment, tmp_path,
                                                                                   capsys):
    rc = cli.main(["run", "paper_case1_2d", "--set", override, "--duration", "0.1", "--quiet"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1, err
    assert fragment in err, err


def test_a_randomize_within_the_limits_loads():
    sc = load_scenario("paper_case1_2d", ["randomize={jitter: 1.0, mass: [0.5, 2]}", "name=mine 2"])
    assert sc.name == "mine 2" and sc.randomize.jitter == 1.0
