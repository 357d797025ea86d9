"""Nothing a user controller does loses results or lies (issue 15): whatever it raises, even SystemExit,
KeyboardInterrupt inside a worker or GeneratorExit, in its constructor or its step, becomes its unit's
error rows; the other units run and are recorded; the bench's exit status says some failed."""

import csv
import os
from pathlib import Path
import json
import re
import textwrap

import numpy as np
import pytest

from nsb_mujoco import cli

USER_MODULE = '''
import sys

class Fine:
    name = "fine"

    def __init__(self):
        pass

    def reset(self, batch, n, p, dt):
        pass

    def __call__(self, x):
        return 9.0 * x.e + 6.0 * x.edot

class Exits0(Fine):
    def __call__(self, x):
        if x.t > 0.05:
            sys.exit(0)
        return super().__call__(x)

class Exits3(Fine):
    def __call__(self, x):
        if x.t > 0.05:
            sys.exit(3)
        return super().__call__(x)

class Interrupts(Fine):
    def __call__(self, x):
        raise KeyboardInterrupt

class GenExit(Fine):
    def __call__(self, x):
        raise GeneratorExit("closed")

class BadInit(Fine):
    def __init__(self):
        raise RuntimeError("cannot build")

class ExitInit(Fine):
    def __init__(self):
        sys.exit(0)

class Writes(Fine):
    def __call__(self, x):
        x.q_d[...] = 1e9  # into the loop's reference, if it could
        return super().__call__(x)
'''

SHORT = ["--duration", "0.2", "--no-figures", "--quiet"]


@pytest.fixture
def user_module(tmp_path, monkeypatch):
    (tmp_path / "rel_ctrl.py").write_text(textwrap.dedent(USER_MODULE))
    monkeypatch.syspath_prepend(str(tmp_path))
    return "rel_ctrl"


def rows_of(out):
    with open(out / "results.csv", newline="") as f:
        return {r["controller"]: r for r in csv.DictReader(f)}


@pytest.mark.parametrize("workers", ["1", "2"])
def test_whatever_a_controller_raises_is_its_units_error_and_the_bench_goes_on(tmp_path, user_module, workers):
    names = ["Exits0", "Exits3", "GenExit", "BadInit", "ExitInit", "Writes"] + (["Interrupts"] if workers == "2" else [])
    controllers = ",".join([f"{user_module}:{n}" for n in names] + [f"{user_module}:Fine", "pd_smc"])
    out = tmp_path / "b"
    rc = cli.main(["bench", "paper_case1_2d", "--controllers", controllers, "--workers", workers, "--out", str(out),
                   *SHORT])
    assert rc == 1  # some units failed: never 0 (a false success) nor the controller's own exit status
    rows = rows_of(out)
    assert len(rows) == len(names) + 2
    assert rows["pd_smc"]["status"] == "ok" and rows[f"{user_module}:Fine"]["status"] == "ok"
    expected = {"Exits0": "SystemExit: 0", "Exits3": "SystemExit: 3", "GenExit": "GeneratorExit: closed",
                "BadInit": "RuntimeError: cannot build", "ExitInit": "SystemExit: 0", "Interrupts": "KeyboardInterrupt",
                "Writes": "ValueError: assignment destination is read-only"}
    for name in names:
        row = rows[f"{user_module}:{name}"]
        assert row["status"] == "error" and row["message"].startswith(expected[name]), row
    assert len(json.loads((out / "summary.json").read_text())) == len(names) + 2
    assert (out / "report.md").is_file()


def test_a_controller_spec_that_is_not_a_class_is_refused_with_one_line(tmp_path, capsys):
    rc = cli.main(["bench", "paper_case1_2d", "--controllers", "sys:exit", "--out", str(tmp_path / "o"), *SHORT])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1, err
    assert "controller 'sys:exit': exit is a builtin_function_or_method, not a class" in err
    assert not (tmp_path / "o").exists()


def test_run_with_a_controller_that_exits_fails_with_one_line(user_module, capsys):
    rc = cli.main(["run", "paper_case1_2d", "--controller", f"{user_module}:Exits0", "--duration", "0.2", "--quiet"])
    err = capsys.readouterr().err.strip()
    assert rc == 1 and len(err.splitlines()) == 1, err
    assert err.startswith("nsb-mujoco: error: the run failed: SystemExit: 0 (at rel_ctrl.py:")


BOMB = "a: &a [x, x, x, x, x, x, x, x, x, x]\n" + "".join(
    f"{chr(98 + i)}: &{chr(98 + i)} [{', '.join([f'*{chr(97 + i)}'] * 10)}]\n" for i in range(8)) + "name: *i\n"


@pytest.mark.parametrize("content, message", [
    (BOMB, "more than 100,000 values once its aliases are expanded"),
    ("name: x\nrobots: [" + "1, " * 600_000 + "1]\n", "bytes: larger than the 1,048,576 accepted"),
    ("name: ok\n\0dim: 2\n", "a NUL character at line 2: not a text file"),
])
def test_an_oversized_or_binary_scenario_file_is_refused_with_one_line_before_it_is_built(tmp_path, capsys,
                                                                                         content, message):
    path = tmp_path / "big.yaml"
    path.write_text(content)
    rc = cli.main(["run", str(path), "--quiet"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and message in err and str(path) in err, err


def test_a_circular_alias_in_an_override_is_refused_with_one_line(tmp_path, capsys):
    rc = cli.main(["bench", "paper_case1_2d", "--grid", "robots.mass=&a [*a]", "--out", str(tmp_path / "o"), *SHORT])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and "an alias refers to its own anchor" in err, err


def test_a_scenario_name_never_writes_outside_out(tmp_path):
    """A name with ../ or an absolute path becomes a file-name-safe tag (fixed in fad9593: safe_name)."""
    out = tmp_path / "inside" / "out"
    for name in ("../../escape", str(tmp_path / "abs")):
        rc = cli.main(["bench", "paper_case1_2d", "--set", f"name={name}", "--controllers", "pd_smc", "--duration",
                       "0.2", "--quiet", "--overwrite", "--out", str(out)])
        assert rc == 0
        written = [p for p in tmp_path.rglob("*") if p.is_file()]
        assert written and all(out in p.parents for p in written), [p for p in written if out not in p.parents]


def test_output_piped_to_a_reader_that_leaves_is_not_a_traceback(tmp_path):
    """`nsb-mujoco list | head`: the reader is gone before the first line (its end closed at once)."""
    import subprocess
    import sys

    err_path = tmp_path / "err.txt"
    with open(err_path, "w") as err:
        proc = subprocess.Popen([sys.executable, "-m", "nsb_mujoco.cli", "list"], stdout=subprocess.PIPE, stderr=err)
        proc.stdout.close()
        rc = proc.wait(timeout=120)
    assert err_path.read_text() == "" and rc == 0


@pytest.mark.parametrize("mode", ["force", "velocity"])
@pytest.mark.parametrize("bad", [float("nan"), float("inf"), 1e300])
def test_a_non_finite_or_absurd_action_ends_the_episode_with_a_finite_reward(mode, bad):
    import gymnasium as gym
    import numpy as np

    env = gym.make("nsb_mujoco/EscortPaper2D-v0", action_mode=mode, overrides=["duration=0.5"])
    env.reset(seed=0)
    action = np.zeros(env.action_space.shape)
    obs, reward, terminated, truncated, info = env.step(action)
    assert np.isfinite(reward) and not terminated
    action[3] = bad  # robot 1, axis y
    obs, reward, terminated, truncated, info = env.step(action)
    assert terminated and not truncated
    assert np.isfinite(reward) and np.isfinite(obs).all()
    assert info["diverged"] and info["diverged_reason"].startswith("action of robot 1 non-finite or beyond")
    assert info["reward_termination"] < 0  # the episode's end is paid for, as a divergence is
    for _ in range(2):  # a step after the end stays frozen and finite (reward 0)
        obs, reward, terminated, truncated, info = env.unwrapped.step(np.zeros(env.action_space.shape))
        assert reward == 0.0 and terminated and np.isfinite(obs).all()


@pytest.mark.parametrize("seed, status, problem", [
    ("zero", "ok", "seed 'zero' is not an integer"),
    ("1.5", "ok", "seed 1.5 is not an integer"),
    ("0", "fine", "status 'fine' is not one of ok, diverged, error"),
])
def test_resume_refuses_an_edited_results_row_with_one_line(tmp_path, capsys, seed, status, problem):
    out = tmp_path / "b"
    args = ["bench", "paper_case1_2d", "--controllers", "pd_smc,asmc", "--out", str(out), *SHORT]
    assert cli.main(args) == 0
    lines = (out / "results.csv").read_text().splitlines()
    cells = lines[2].split(",")
    cells[2], cells[3] = seed, status
    lines[2] = ",".join(cells)
    (out / "results.csv").write_text("\n".join(lines) + "\n")
    capsys.readouterr()
    assert cli.main(args + ["--resume"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and f"results.csv: line 3: {problem}" in err, err


@pytest.mark.parametrize("action, message", [
    (np.zeros(10, complex) + 1j, "action: expected real numbers, got an array of complex128"),
    ("abc", "action: expected real numbers, got an array of <U3"),
    (np.zeros(9), "action: expected 10 values (5 robots × 2 axes), got shape (9,)"),
    (np.zeros((3, 3)), "action: expected 10 values (5 robots × 2 axes), got shape (3, 3)"),  # the shape as given
    ([[0.0] * 4] * 3, "action: expected 10 values (5 robots × 2 axes), got shape (3, 4)"),
])
def test_a_complex_string_or_misshapen_action_raises_a_clear_error(action, message):
    import gymnasium as gym

    from nsb_mujoco.errors import ScenarioError

    env = gym.make("nsb_mujoco/EscortPaper2D-v0", overrides=["duration=0.5"]).unwrapped
    env.reset(seed=0)
    with pytest.raises(ScenarioError) as err:
        env.step(action)
    assert str(err.value) == message or str(err.value).startswith(message)


@pytest.mark.parametrize("env_id, kwargs", [("nsb_mujoco/Escort2D-v1", {}),
                                            ("nsb_mujoco/EscortPaper-v0", {"scenario": "paper_case2_3d",
                                                                      "action_mode": "velocity",
                                                                      "overrides": ["duration=0.5"]})])
def test_a_deep_copy_mid_episode_goes_on_exactly_as_the_original_and_apart_from_it(env_id, kwargs):
    """Issue 15, case 13: the copy failed on its next step (EzPickle's copy had never been reset)."""
    import copy

    import gymnasium as gym

    env = gym.make(env_id, **kwargs)
    env.reset(seed=5)
    rng = np.random.default_rng(1)
    for _ in range(30):
        env.step(rng.uniform(-1, 1, env.action_space.shape).astype(env.action_space.dtype))
    twin = copy.deepcopy(env)
    assert twin.unwrapped.core is not env.unwrapped.core
    for _ in range(20):
        action = rng.uniform(-1, 1, env.action_space.shape).astype(env.action_space.dtype)
        ours, theirs = env.step(action), twin.step(action)
        for a, b in zip(ours[:4], theirs[:4]):
            np.testing.assert_array_equal(a, b)
        assert ours[4].keys() == theirs[4].keys()
        for key in ours[4]:
            np.testing.assert_array_equal(ours[4][key], theirs[4][key], err_msg=key)
    env.action_space.seed(7)
    twin.action_space.seed(7)
    np.testing.assert_array_equal(copy.deepcopy(env).action_space.sample(), env.action_space.sample())
    before = env.unwrapped.core.scene()[0].copy()
    twin.step(np.ones(env.action_space.shape, dtype=env.action_space.dtype))  # the copy's steps are its own
    np.testing.assert_array_equal(env.unwrapped.core.scene()[0], before)
    # the random generator came along: resets without a seed draw the same episode
    np.testing.assert_array_equal(env.reset()[0], twin.reset()[0])


def test_a_pickled_env_is_rebuilt_from_its_arguments():
    import pickle

    import gymnasium as gym

    env = gym.make("nsb_mujoco/EscortPaper2D-v0", overrides=["duration=0.5"]).unwrapped
    env.reset(seed=0)
    env.step(np.zeros(10))
    again = pickle.loads(pickle.dumps(env))  # EzPickle rebuilds it from its arguments: reset it
    again.reset(seed=0)
    fresh = gym.make("nsb_mujoco/EscortPaper2D-v0", overrides=["duration=0.5"]).unwrapped
    fresh.reset(seed=0)
    assert again.step(np.full(10, 0.1))[1] == fresh.step(np.full(10, 0.1))[1]


def test_a_vector_env_still_refuses_a_deep_copy():
    import copy

    from nsb_mujoco.envs import EscortVectorEnv

    venv = EscortVectorEnv(2, "paper_case1_2d", overrides=["duration=0.5"])
    with pytest.raises(TypeError, match="cannot be deep-copied: make another with the same arguments"):
        copy.deepcopy(venv)


def test_at_the_divergence_step_the_disturbance_is_logged_and_the_applied_force_is_nan():
    """Nothing was applied at the step a run stopped (NaN, by design); the disturbance of that step is there."""
    from nsb_mujoco.scenario import load_scenario
    from nsb_mujoco.sim import simulate

    tr = simulate(load_scenario("paper_case1_2d", ["controller.k_a=1e6", "divergence.velocity=5"]), "irpd_smc",
                  duration=1)
    k = int(tr.diverged_step[0])
    assert k > 0 and np.isfinite(tr.disturbance[0, k]).all() and np.isfinite(tr.tau_cmd[0, k]).all()
    assert np.isnan(tr.tau_applied[0, k]).all() and np.isfinite(tr.tau_applied[0, k - 1]).all()


def test_an_out_another_live_bench_writes_to_is_refused_and_a_dead_ones_lock_is_taken_over(tmp_path, capsys):
    import subprocess
    import sys

    out = tmp_path / "b"
    out.mkdir()
    args = ["bench", "paper_case1_2d", "--controllers", "pd_smc", "--out", str(out), *SHORT]
    other = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        (out / ".bench.lock").write_text(f"{other.pid}\n")
        assert cli.main(args) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and f"another bench (pid {other.pid}) is writing there" in err, err
        assert not (out / "results.csv").exists()
    finally:
        other.kill()
        other.wait()
    assert cli.main(args) == 0  # the lock of a bench that is gone is stale
    assert (out / "results.csv").is_file() and not (out / ".bench.lock").exists()


def test_resume_refuses_other_settings_with_one_line_and_accepts_more_seeds_and_controllers(tmp_path, capsys):
    out = tmp_path / "b"
    base = ["bench", "paper_case1_2d", "--controllers", "pd_smc", "--out", str(out), "--no-figures", "--quiet"]
    assert cli.main(base + ["--duration", "0.2"]) == 0
    capsys.readouterr()
    for extra, what in ((["--duration", "0.3"], "paper_case1_2d__pd_smc ran in {} with another duration (0.2, now 0.3)"),
                        (["--duration", "0.2", "--set", "outer.R=6"], "paper_case1_2d__pd_smc ran in {} with another "
                                                                      "overrides ([], now [\"outer.R=6\"])")):
        assert cli.main(base + extra + ["--resume"]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and what.format(out) in err, err
    scenario = tmp_path / "mine.yaml"  # a scenario file edited between a bench and its resume
    from nsb_mujoco.scenario import scenario_dir

    scenario.write_text((scenario_dir() / "paper_case1_2d.yaml").read_text())
    mine = ["bench", str(scenario), "--controllers", "pd_smc", "--out", str(tmp_path / "m"), "--no-figures", "--quiet",
            "--duration", "0.2"]
    assert cli.main(mine) == 0
    scenario.write_text(scenario.read_text().replace("R: 5.0", "R: 6.0"))
    assert cli.main(mine + ["--resume"]) == 2
    assert "with another scenario file" in capsys.readouterr().err
    assert cli.main(base + ["--duration", "0.2", "--seeds", "2", "--controllers", "pd_smc,asmc", "--resume"]) == 0
    rows = list(csv.DictReader(open(out / "results.csv")))
    assert sorted((r["controller"], r["seed"]) for r in rows) == [("asmc", "0"), ("asmc", "1"), ("pd_smc", "0"),
                                                                  ("pd_smc", "1")]


HANGING = '''
import time

class Hangs:
    name = "hangs"

    def reset(self, batch, n, p, dt):
        pass

    def __call__(self, x):
        while True:
            time.sleep(0.05)
'''


def _children(pid: int) -> list[int]:
    from pathlib import Path

    kids = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            kids.append(int(stat.parent.name))
    return kids


def _running(pid: int) -> bool:
    """The process exists and is not a zombie."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


@pytest.mark.skipif(not __import__("sys").platform.startswith("linux"), reason="the parent-death signal is Linux's")
def test_the_workers_of_a_killed_bench_die_with_it(tmp_path):
    import os
    import signal
    import subprocess
    import sys
    import time

    (tmp_path / "hang_ctrl.py").write_text(HANGING)
    env = {**os.environ, "PYTHONPATH": str(tmp_path)}
    bench = subprocess.Popen([sys.executable, "-m", "nsb_mujoco.cli", "bench", "paper_case1_2d", "--controllers",
                              "hang_ctrl:Hangs,pd_smc,asmc", "--workers", "2", "--duration", "0.2", "--quiet",
                              "--no-figures", "--out", str(tmp_path / "o")], env=env, stderr=subprocess.DEVNULL)
    try:
        deadline = time.time() + 120
        while len(_children(bench.pid)) < 2 and time.time() < deadline:
            time.sleep(0.2)
        workers = _children(bench.pid)
        assert len(workers) >= 2, "the bench never started its workers"
    finally:
        bench.send_signal(signal.SIGKILL)
        bench.wait()
    deadline = time.time() + 10
    while any(map(_running, workers)) and time.time() < deadline:
        time.sleep(0.1)
    alive = [w for w in workers if _running(w)]
    assert not alive, f"workers {alive} outlived the bench"


def assert_only_the_hanging_unit_timed_out(rows, timeout: str) -> None:
    """pd_smc and asmc ran, hang_ctrl:Hangs is its timeout's error rows."""
    assert rows["pd_smc"]["status"] == rows["asmc"]["status"] == "ok"
    assert rows["hang_ctrl:Hangs"]["status"] == "error"
    assert rows["hang_ctrl:Hangs"]["message"].startswith(f"TimeoutError: the unit ran longer than --timeout {timeout} s")


def test_a_hanging_unit_is_stopped_at_its_timeout_and_the_others_finish(tmp_path, capsys, monkeypatch):
    import time

    (tmp_path / "hang_ctrl.py").write_text(HANGING)
    monkeypatch.syspath_prepend(str(tmp_path))
    out = tmp_path / "b"
    began = time.monotonic()
    rc = cli.main(["bench", "paper_case2_3d", "--controllers", "hang_ctrl:Hangs,pd_smc,asmc", "--workers", "2",
                   "--timeout", "3", "--out", str(out), *SHORT])
    assert rc == 1 and time.monotonic() - began < 60
    rows = rows_of(out)
    assert_only_the_hanging_unit_timed_out(rows, "3")


def test_a_unit_queued_behind_others_is_timed_from_its_own_start(tmp_path, monkeypatch):
    """One worker, two units: the first hangs, the second waits in the pool's queue. With a clock 1000 s ahead
    of the workers' and a 100 s timeout, the first is overdue as soon as its worker says it began; the second,
    never begun, is not timed out but run again (the pool's queue used to start the clock). No wall-clock
    margin decides it (issue 29: this test relied on 6 s sleeps against an 8 s timeout and failed under load)."""
    import time

    from nsb_mujoco.bench import plan
    from nsb_mujoco.bench.execute import _run_pool, plant_groups

    (tmp_path / "hang_ctrl.py").write_text(HANGING)
    monkeypatch.syspath_prepend(str(tmp_path))
    groups = plant_groups(plan(["paper_case1_2d"], "hang_ctrl:Hangs,pd_smc", 1, 0.05))
    assert [g[0].controller for g in groups] == ["hang_ctrl:Hangs", "pd_smc"]
    done = []
    broken, timed_out = _run_pool(groups, 1, (False, None, None, False), lambda u, r: done.append(u), 100.0,
                                  clock=lambda: time.monotonic() + 1000.0)
    assert timed_out == [groups[0]] and broken == [groups[1]] and done == []


def test_overdue_counts_from_each_units_own_start():
    from nsb_mujoco.bench.execute import overdue

    running, queued, fresh = "running", "queued", "fresh"
    started = {running: 0.0, fresh: 95.0}
    assert overdue({running, queued, fresh}, started, 101.0, 100.0) == {running}
    assert overdue({running, queued, fresh}, started, 1e9, 100.0) == {running, fresh}  # queued: never
    assert overdue({running}, started, 1e9, None) == set()


STUBBORN = HANGING.replace("""        while True:
            time.sleep(0.05)""", """        while True:
            try:
                time.sleep(0.05)
            except Exception:
                pass""")


def _bench_with_hanging_unit(tmp_path, source, *args, wait=180):
    """`nsb-mujoco bench` in a process of its own (so that a bench that never stops fails the test instead of
    hanging it), with the controller module ``source`` importable as hang_ctrl: (exit status, seconds, rows)."""
    import subprocess
    import sys
    import time

    (tmp_path / "hang_ctrl.py").write_text(source)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")])}
    out = tmp_path / "b"
    began = time.monotonic()
    proc = subprocess.run([sys.executable, "-m", "nsb_mujoco.cli", "bench", "paper_case2_3d", *args,
                           "--out", str(out), *SHORT], env=env, capture_output=True, text=True, timeout=wait)
    return proc.returncode, time.monotonic() - began, rows_of(out)


@pytest.mark.parametrize("source", [HANGING, STUBBORN], ids=["sleeps", "catches-exception"])
def test_a_hanging_unit_in_the_benchs_own_process_is_stopped_at_its_timeout(source, tmp_path):
    rc, took, rows = _bench_with_hanging_unit(tmp_path, source, "--controllers", "pd_smc,hang_ctrl:Hangs,asmc",
                                              "--workers", "1", "--timeout", "2")
    assert rc == 1 and took < 90, (rc, took)
    assert_only_the_hanging_unit_timed_out(rows, "2")


def test_the_deadline_interrupts_python_and_leaves_no_alarm_behind():
    import signal
    import time

    from nsb_mujoco.bench.execute import UnitTimeout, deadline

    began = time.monotonic()
    with pytest.raises(UnitTimeout):
        with deadline(0.2):
            time.sleep(10)
    assert time.monotonic() - began < 5
    with deadline(5):
        pass
    assert signal.getitimer(signal.ITIMER_REAL) == (0.0, 0.0)
    assert signal.getsignal(signal.SIGALRM) is signal.SIG_DFL
    with deadline(1e10):  # beyond setitimer's range (it raised OverflowError): no limit in practice, no alarm
        assert signal.getitimer(signal.ITIMER_REAL) == (0.0, 0.0)
    signal.setitimer(signal.ITIMER_REAL, 100.0)  # the caller's own alarm is left alone
    try:
        with deadline(5):
            pass
        assert signal.getitimer(signal.ITIMER_REAL)[0] > 90.0
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)


def test_a_timeout_ends_every_unit_of_a_batch_split_unit_by_unit(tmp_path, monkeypatch):
    """A batch too large for one run goes unit by unit; the alarm is one for the batch: it used to end the
    first unit only and leave the next one hanging with no alarm."""
    import nsb_mujoco.bench.execute as execute
    from nsb_mujoco.errors import ScenarioError

    def too_large(sc, batch, duration=None, log_every=None):
        if batch > 1:
            raise ScenarioError("too large at once")
    monkeypatch.setattr(execute, "check_size", too_large)
    (tmp_path / "hang_ctrl.py").write_text(HANGING)
    monkeypatch.syspath_prepend(str(tmp_path))
    out = tmp_path / "b"
    assert cli.main(["bench", "paper_case1_2d", "--controllers", "hang_ctrl:Hangs", "--grid", "robots.mass=1,2",
                     "--workers", "1", "--timeout", "2", "--out", str(out), *SHORT]) == 1
    with open(out / "results.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 2 and all(r["message"].startswith("TimeoutError: the unit ran longer") for r in rows)


def test_a_hanging_ray_task_is_cancelled_at_its_timeout(tmp_path):
    """The timeout holds each task from a fresh Ray worker's start (Ray, the package, numba's cache): 75 s, at least
    5× what pd_smc's and asmc's tasks take with the cores busy (they timed out at 20 s beside two CPU-bound
    processes), while the hanging unit is cut."""
    pytest.importorskip("ray")
    rc, took, rows = _bench_with_hanging_unit(tmp_path, HANGING, "--controllers", "hang_ctrl:Hangs,pd_smc,asmc",
                                              "--executor", "ray", "--timeout", "75", wait=900)
    assert rc == 1 and took < 600, (rc, took)
    assert_only_the_hanging_unit_timed_out(rows, "75")


def test_sigint_to_the_bench_alone_stops_it_at_once_and_keeps_what_finished(tmp_path):
    import os
    import signal
    import subprocess
    import sys
    import time

    (tmp_path / "hang_ctrl.py").write_text(HANGING)
    env = {**os.environ, "PYTHONPATH": str(tmp_path)}
    out = tmp_path / "o"
    bench = subprocess.Popen([sys.executable, "-m", "nsb_mujoco.cli", "bench", "paper_case1_2d", "--controllers",
                              "pd_smc,hang_ctrl:Hangs,asmc", "--workers", "2", "--duration", "0.2", "--no-figures",
                              "--out", str(out)], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    while time.time() < deadline and not any(r["controller"] == "asmc" for r in _rows_if_any(out)):
        time.sleep(0.2)  # pd_smc and asmc finish; the hanging unit holds a worker
    try:
        began = time.monotonic()
        bench.send_signal(signal.SIGINT)  # to the bench's process only, not its workers
        rc = bench.wait(timeout=30)
        stopped = time.monotonic() - began
    finally:
        bench.kill()
    assert rc == 130 and stopped < 10, (rc, stopped)
    assert "nsb-mujoco: interrupted" in bench.stderr.read()
    assert {r["controller"] for r in _rows_if_any(out)} == {"pd_smc", "asmc"}


def _rows_if_any(out):
    try:
        with open(out / "results.csv", newline="") as f:
            return list(csv.DictReader(f))
    except OSError:
        return []


def test_bound_reference_speed_scales_only_the_robots_beyond_the_cap():
    from nsb_mujoco.core.outer import bound_reference_speed

    v = np.array([[0.6, 0.8], [60.0, -80.0], [np.nan, 1.0], [30.0, 40.0]])
    capped = np.full(4, 7.0)
    assert bound_reference_speed(v, 50.0, capped) == 1
    np.testing.assert_allclose(v[[0, 3]], [[0.6, 0.8], [30.0, 40.0]])  # at or below the cap: untouched
    np.testing.assert_allclose(v[1], [30.0, -40.0], rtol=1e-15)  # 100 m/s → 50 m/s, same direction
    assert np.isnan(v[2, 0])  # non-finite: left to the divergence check
    assert capped.tolist() == [0.0, 100.0, 0.0, 0.0]  # the speed before the cap, where it was capped


def test_a_robot_starting_on_the_target_is_capped_reported_and_fails_the_task(tmp_path):
    """Issue 15, case 5: the radius task is singular at the target (its Jacobian's direction is undefined);
    the reference speed spiked to 4.85e4 m/s and the run read ok. Now q̇_d is cut to max_reference_speed,
    results.csv counts the steps, and the verdict fails."""
    from nsb_mujoco.scenario import load_scenario
    from nsb_mujoco.sim import simulate, trajectory_metrics

    on_target = ["robots.initial_positions=[[3, 0], [-5, 5], [-5, -5], [5, -10], [5, 0]]"]
    sc = load_scenario("paper_case1_2d", on_target + ["outer.max_reference_speed=20"])
    tr = simulate(sc, "pd_smc", duration=0.5)
    m = trajectory_metrics(tr, sc)[0]
    speed = np.linalg.norm(np.diff(tr.q_d[0], axis=0), axis=-1) / sc.control_dt
    assert speed.max() <= 20.0 + 1e-9 and m["reference_capped_steps"] > 0
    assert m["success"] is False
    # the robot whose reference was fastest at the first capped step (the ring task carries robot 0's singular
    # radius task to its neighbours), the speed it asked for, and the cap
    found = re.fullmatch(r"robot \d's reference speed (\S+) m/s capped at 20 m/s \(outer.max_reference_speed\) on "
                         rf"{m['reference_capped_steps']} control step\(s\)", m["failure"])
    assert found and float(found.group(1)) > 20.0, m["failure"]
    assert "singular" not in m["failure"]  # what happened, not a guess at why
    healthy = load_scenario("paper_case1_2d")
    assert trajectory_metrics(simulate(healthy, "pd_smc", duration=0.5), healthy)[0]["reference_capped_steps"] == 0
    out = tmp_path / "b"
    assert cli.main(["bench", "paper_case1_2d", "--set", on_target[0], "--controllers", "pd_smc", "--out", str(out),
                     "--duration", "0.5", "--no-figures", "--quiet"]) == 0
    (row,) = rows_of(out).values()
    assert int(row["reference_capped_steps"]) > 0 and row["success"] == "False"


def _lost_robot(order, robot, *more):
    return [f"outer.ring_order={order}", f"faults=[{{kind: robot_lost, robots: [{robot}], start: 30}}]", *more]


def test_a_robot_lost_with_an_explicit_ring_order_spikes_no_reference_and_fails_the_task():
    """Issue 15, case 5: with ring order [0, 1, 3, 2, 4], robots 1 and 2 settle 0.33 m apart (the ring leaves
    them free to); losing robot 3 makes them ring neighbours, an edge of 0.33 m against l = 5.9 m: the ring
    task is nearly singular there (its pseudo-inverse grows as 1/edge) and q̇_d jumps to 101 m/s (2.18e5 m/s
    at the issue's commit). Capped, counted, failed."""
    from nsb_mujoco.scenario import load_scenario
    from nsb_mujoco.sim import simulate, trajectory_metrics

    def reference_speed(sc):
        tr = simulate(sc, "pd_smc", duration=32)
        return np.linalg.norm(np.diff(tr.q_d[0], axis=0), axis=-1).max() / sc.control_dt, trajectory_metrics(tr, sc)[0]

    uncapped, _ = reference_speed(load_scenario("paper_case1_2d", _lost_robot([0, 1, 3, 2, 4], 3,
                                                                              "outer.max_reference_speed=1e9")))
    assert uncapped > 80.0  # the singular edge, as the layer computes it
    speed, m = reference_speed(load_scenario("paper_case1_2d", _lost_robot([0, 1, 3, 2, 4], 3)))
    assert speed <= 50.0 + 1e-9 and m["reference_capped_steps"] > 0
    assert m["success"] is False
    found = re.fullmatch(r"robot (\d)'s reference speed (\S+) m/s capped at 50 m/s \(outer.max_reference_speed\) on "
                         r"\d+ control step\(s\)", m["failure"])
    assert found and float(found.group(2)) > 50.0, m["failure"]


def test_two_robots_at_one_point_show_in_the_final_separation_and_fail_where_it_is_judged():
    """Issue 15, case 5: ring order [0, 1, 2, 4, 3] with robot 0 lost closes the four others' ring with the
    pentagon's edge l: every edge is l and every robot on the circle, yet two robots stand at one point. That
    read as a perfect formation; robot_separation_final shows it, the bodies' collision fails it (success.collisions:
    forbid, the default), and success.final_separation judges the final window alone."""
    from nsb_mujoco.scenario import load_scenario
    from nsb_mujoco.sim import simulate, trajectory_metrics

    sc = load_scenario("paper_case1_2d", _lost_robot([0, 1, 2, 4, 3], 0))
    m = trajectory_metrics(simulate(sc, "pd_smc"), sc)[0]
    assert m["spacing_error_final"] < 0.01 and m["radius_error_final"] < 0.25
    assert m["robot_separation_final"] < 1e-3
    assert m["success"] is False and m["collision_time"] > 30.0  # after the loss
    assert re.fullmatch(r"robots \d and \d collide from t = \S+ s: their centres come \S+ m apart < 0.6 m "
                        r"\(success.collisions: forbid\)", m["failure"]), m["failure"]
    point_masses = load_scenario("paper_case1_2d", _lost_robot([0, 1, 2, 4, 3], 0, "success.collisions=allow"))
    m = trajectory_metrics(simulate(point_masses, "pd_smc"), point_masses)[0]
    assert m["success"] is True and m["collision_pair"] is not None  # measured, not judged
    judged = load_scenario("paper_case1_2d", _lost_robot([0, 1, 2, 4, 3], 0, "success.final_separation=0.6",
                                                         "success.collisions=allow"))
    m = trajectory_metrics(simulate(judged, "pd_smc"), judged)[0]
    assert m["success"] is False
    assert m["failure"].endswith("m apart in the final window < 0.6 m (success.final_separation)")
    healthy = load_scenario("paper_case1_2d", ["success.final_separation=0.6"])
    m = trajectory_metrics(simulate(healthy, "pd_smc"), healthy)[0]
    assert m["success"] is True and m["robot_separation_final"] == pytest.approx(healthy.outer.l, rel=0.01)


def _full_disk(*args, **kwargs):
    import errno

    raise OSError(errno.ENOSPC, "No space left on device")


def test_a_full_disk_in_a_bench_ends_with_one_line_and_keeps_the_finished_rows(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(np, "savez", _full_disk)  # the first unit's figure data cannot be written
    out = tmp_path / "b"
    rc = cli.main(["bench", "paper_case1_2d", "--controllers", "pd_smc,asmc", "--workers", "1", "--duration", "0.2",
                   "--quiet", "--out", str(out)])
    err = capsys.readouterr().err.strip()
    assert rc == 1 and len(err.splitlines()) == 1, err
    assert err == f"nsb-mujoco: error: cannot write {out}/trajectories/paper_case1_2d__pd_smc.npz: No space left on device"
    assert [r["controller"] for r in _rows_if_any(out)] == ["pd_smc"]  # the finished unit's rows are there
    assert not list(out.rglob("*.npz")) and not list(out.rglob(".*.tmp"))  # nothing half written


def test_a_full_disk_in_run_ends_with_one_line_and_leaves_no_partial_file(tmp_path, capsys, monkeypatch):
    import json

    monkeypatch.setattr(np, "savez", _full_disk)
    rc = cli.main(["run", "paper_case1_2d", "--duration", "0.2", "--quiet", "--out", str(tmp_path)])
    err = capsys.readouterr().err.strip()
    assert rc == 1 and err == f"nsb-mujoco: error: cannot write {tmp_path}/trajectory.npz: No space left on device"
    assert json.loads((tmp_path / "metrics.json").read_text())["steps"] == 200  # written before, and whole
    assert not (tmp_path / "trajectory.npz").exists() and not list(tmp_path.glob(".*"))


def test_a_video_that_cannot_be_finished_is_not_reported_written(tmp_path, capsys, monkeypatch):
    from nsb_mujoco.render import video

    monkeypatch.setattr(video._Mp4Writer, "close", _full_disk)
    out = tmp_path / "v.mp4"
    rc = cli.main(["render", "paper_case1_2d", "--duration", "0.2", "--width", "160", "--height", "120", "--out",
                   str(out)])
    captured = capsys.readouterr()
    assert rc == 1 and "wrote" not in captured.out
    assert captured.err.strip().startswith(f"nsb-mujoco: error: cannot write {out}: writing the video failed")
    assert not out.exists() and not list(tmp_path.glob(".*"))


# ---------------------------------------------------------------- issue 15, cases 17 and 18: one line, exit 2

def _scenario_text(**replace_lines):
    from nsb_mujoco.scenario import scenario_dir

    text = (scenario_dir() / "paper_case1_2d.yaml").read_text()
    for old, new in replace_lines.items():
        assert old in text
        text = text.replace(old, new)
    return text


@pytest.mark.parametrize("args, fragment", [
    (["run", "{dup}"], "line 5: 'dim' is defined twice"),  # YAML kept the last 'dim' silently
    (["run", "paper_case1_2d", "--set", "outer.gains={ring: 1, ring: 2}"], "'ring' is defined twice"),
    (["run", "paper_case1_2d", "--out", ""], "--out: expected a directory, got ''"),
    (["bench", "paper_case1_2d", "--out", " "], "--out: expected a directory, got ' '"),
    (["run", "paper_case1_2d", "--set", "outer.l=10.5"], "outer.l: 10.5 m is longer than the circle's diameter"),
    (["bench", "paper_case1_2d", "--controllers", "pd_smc,pd_smc", "--out", "{tmp}/b"], "'pd_smc' is listed twice"),
    (["bench", "paper_case1_2d", "--grid", "outer.R=5,6,5.0", "--out", "{tmp}/b"], "the value 5.0 is listed twice"),
    (["run", "{tmp}"], "is a directory; expected a scenario file"),
    (["run", "{fifo}"], "not a regular file (a FIFO, socket or device)"),
    (["run", "{unhashable}"], "line 2: a key must be a plain value, got a list"),
])
def test_what_was_accepted_silently_is_refused_in_one_line(args, fragment, tmp_path, capsys):
    (tmp_path / "dup.yaml").write_text(_scenario_text(**{"dim: 2\n": "dim: 2\ndim: 3\n"}))
    fifo = tmp_path / "fifo.yaml"
    os.mkfifo(fifo)
    (tmp_path / "unhashable.yaml").write_text("name: x\n[1, 2]: 3\n")
    places = {"{tmp}": str(tmp_path), "{dup}": str(tmp_path / "dup.yaml"), "{fifo}": str(fifo),
              "{unhashable}": str(tmp_path / "unhashable.yaml")}
    filled = [places.get(a, a.replace("{tmp}", str(tmp_path))) for a in args]
    assert cli.main([*filled, "--duration", "0.1", "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and fragment in err, err
    assert not (tmp_path / "b").exists() or not list((tmp_path / "b").iterdir())


def test_duration_rescues_a_scenario_too_long_to_run(tmp_path, capsys):
    long = tmp_path / "long.yaml"
    long.write_text(_scenario_text(**{"duration: 80.0": "duration: 1.0e+7"}))
    assert cli.main(["run", str(long), "--quiet"]) == 2
    assert "1e+10 control steps of 0.001 s (limit 1e+09): shorten it (--duration)" in capsys.readouterr().err
    assert cli.main(["run", str(long), "--duration", "0.1", "--quiet"]) == 0
    assert cli.main(["bench", str(long), "--controllers", "pd_smc", "--duration", "0.1", "--quiet", "--no-figures",
                     "--out", str(tmp_path / "b")]) == 0


def test_coinciding_robots_given_at_reset_are_refused():
    import gymnasium as gym

    from nsb_mujoco.envs import EscortVectorEnv
    from nsb_mujoco.errors import ScenarioError

    starts = np.array([[5, 10], [-5, 5], [-5, -5], [5, -10], [5, 0]], dtype=float)
    env = gym.make("nsb_mujoco/EscortPaper2D-v0", overrides=["duration=0.1"])
    env.reset(seed=0, options={"initial_positions": starts})
    starts_together = starts.copy()
    starts_together[3] = starts_together[1]
    with pytest.raises(ScenarioError, match=r"initial_positions: robots 1 and 3 start at the same position \[-5.0, 5.0\]"):
        env.reset(seed=0, options={"initial_positions": starts_together})
    venv = EscortVectorEnv(2, "paper_case1_2d", overrides=["duration=0.1"])
    with pytest.raises(ScenarioError, match=r"initial_positions \(env 1\): robots 1 and 3"):
        venv.reset(seed=0, options={"initial_positions": np.stack([starts, starts_together])})


@pytest.mark.parametrize("damage, fragment", [
    ("repeat", "line 4: the same run as line 2 (paper_case1_2d, pd_smc, seed 0)"),
    ("cut", "line 3: 7 fields where the header has"),
])
def test_a_repeated_or_cut_row_under_resume_is_refused(damage, fragment, tmp_path, capsys):
    out = tmp_path / "b"
    args = ["bench", "paper_case1_2d", "--controllers", "pd_smc,asmc", "--duration", "0.1", "--quiet", "--no-figures",
            "--out", str(out)]
    assert cli.main(args) == 0
    lines = (out / "results.csv").read_text().splitlines(keepends=True)
    lines = lines + [lines[1]] if damage == "repeat" else lines[:2] + [",".join(lines[2].split(",")[:7]) + "\n"]
    (out / "results.csv").write_text("".join(lines))
    capsys.readouterr()
    assert cli.main([*args, "--resume"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and fragment in err, err


def test_no_more_worker_processes_than_batches(tmp_path, monkeypatch):
    import nsb_mujoco.bench.execute as execute

    asked = []
    real = execute.ProcessPoolExecutor
    monkeypatch.setattr(execute, "ProcessPoolExecutor", lambda max_workers, **kw: asked.append(max_workers) or
                        real(max_workers=max_workers, **kw))
    assert cli.main(["bench", "paper_case1_2d", "--controllers", "pd_smc,asmc", "--workers", "32", "--duration", "0.1",
                     "--quiet", "--no-figures", "--out", str(tmp_path / "b")]) == 0
    assert asked == [2]


def test_yaml_merge_keys_are_read_and_their_keys_may_be_given_again(tmp_path):
    from nsb_mujoco.scenario import read_yaml

    path = tmp_path / "m.yaml"
    path.write_text("base: &base {a: 1, c: 2}\nx: {<<: *base, a: 3}\n")
    assert read_yaml(path) == {"base": {"a": 1, "c": 2}, "x": {"a": 3, "c": 2}}
