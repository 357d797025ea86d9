"""The driver's first compile shared among processes (nsb_mujoco.sim.precompile): the stage signatures it
predicts are the ones the driver calls, a worker process's share reaches this one through numba's disk cache,
the shares, and prepare's bookkeeping."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import numba
import numpy as np

from nsb_mujoco.scenario import load_scenario
from nsb_mujoco.sim import ClosedLoop, precompile, stages

ENV_STAGES = {"take_action", "env_outputs"}


def signatures():
    return {name: set(getattr(stages, name).signatures) for name in precompile.COMPILE_SECONDS}


def test_the_driver_calls_each_stage_with_the_signature_predicted_for_it():
    """A copy of the driver (numba.njit of its Python function, not cached) typed for an env's loop asks
    each stage for the predicted signature and no other; the run's driver calls the same stages minus the
    env's. A wrong prediction would only cost time (the driver compiles its own), so only this test sees it."""
    from nsb_mujoco.envs import EscortEnv

    env = EscortEnv()
    env.reset(seed=0)
    loop = env.core.loop
    driver = tuple(numba.typeof(a) for a in loop.step_arguments(env=True))
    predicted = precompile.stage_signatures(driver)
    assert set(predicted) == set(precompile.COMPILE_SECONDS)
    before = signatures()
    numba.njit(stages.advance.py_func).compile(driver)
    after = signatures()
    for name, sig in predicted.items():
        assert sig in after[name], name
        assert after[name] - before[name] <= {sig}, f"{name}: the driver asked for another signature"
    run = tuple(numba.typeof(a) for a in loop.step_arguments(env=False))
    assert precompile.stage_signatures(run) == {k: v for k, v in predicted.items() if k not in ENV_STAGES}


def test_a_driver_for_the_papers_tasks_holds_no_optional_task():
    """A loop whose NSB layer has only the paper's three tasks calls the NSB stage with None for its optional
    tasks, and that stage, compiled for the signature predicted for it, holds neither the centroid task nor robot
    avoidance (pruned by type: less to compile); a loop with one of them on gets the stage that holds both."""
    def stage_code(overrides):
        loop = ClosedLoop(load_scenario("paper_case2_3d", overrides), "irpd_smc", duration=0.01)
        driver = precompile.signature(loop.step_arguments())
        copy = numba.njit(stages.outer_layer.py_func, _nrt=False, error_model="numpy")  # not cached
        sig = precompile.stage_signatures(driver)["outer_layer"]
        copy.compile(sig)
        return driver[8], copy.inspect_llvm(sig)

    kind, code = stage_code([])
    assert kind == numba.types.none
    assert "obstacle_task" in code and "avoidance_task" not in code and "centroid_task" not in code
    for option in ("outer.robot_avoidance.distance=1.0", "outer.centroid_task.gain=2.0"):
        kind, code = stage_code([option])
        assert kind != numba.types.none and "avoidance_task" in code and "centroid_task" in code, option


WORKER = textwrap.dedent("""
    import numba, numpy as np
    from numba import types
    from nsb_mujoco.sim import precompile, stages
    from nsb_mujoco.sim.state import ROW
    i8 = types.int64
    setup, control, state, *_ = precompile.loop_types(numba.typeof(np.zeros(1, [("k", "f8")])))
    calls = [("advance_reference", (i8, setup, state)), ("diverge", (numba.from_dtype(ROW), i8, i8, i8))]
    assert [[name for name, _ in part] for part in precompile.partition(calls, 2)] == [["diverge"],
                                                                                   ["advance_reference"]]
    precompile.share(calls, processes=2)
    for name, sig in calls:
        fn = getattr(stages, name)
        fn.compile(sig)
        print(name, sum(fn.stats.cache_hits.values()), sum(fn.stats.cache_misses.values()))
""")


def test_a_worker_process_compiles_its_share_into_the_disk_cache(tmp_path):
    """share() on two processes, an empty cache: this process compiles the heavier function, a worker the
    other, which this process then loads from the disk cache instead of compiling it."""
    env = {**os.environ, "XDG_CACHE_HOME": str(tmp_path)}
    out = subprocess.run([sys.executable, "-c", WORKER], capture_output=True, text=True, env=env, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    counts = {line.split()[0]: tuple(map(int, line.split()[1:])) for line in out.stdout.splitlines()}
    assert counts == {"diverge": (0, 1), "advance_reference": (1, 0)}, out.stdout


def test_no_worker_compiles_code_that_holds_a_controllers_gains():
    """numba names compiled code by process-local counters, so a law compiled in a worker could later be loaded
    under the name of another controller's law: every signature with a gains type stays in this process."""
    for name in ("irpd_smc", "apd_smc"):
        sc = load_scenario("paper_case1_2d")
        loop = ClosedLoop(sc, name, duration=2 * sc.control_dt)
        gains = numba.typeof(loop.control.gains)
        for env in (False, True):
            driver = tuple(numba.typeof(a) for a in loop.step_arguments(env=env))
            for processes in (2, 4):
                shares = precompile.partition(list(precompile.stage_signatures(driver).items()), processes)
                assert len(shares) == processes
                for share in shares[1:]:
                    for function, sig in share:
                        assert str(gains.dtype) not in str(sig), function


def test_the_shares_keep_each_function_in_one_process_and_balance_the_compile_time():
    names = list(precompile.COMPILE_SECONDS)
    calls = [(name, (k,)) for name in names for k in range(2 if name == "command" else 1)]
    for processes in (1, 2, 3, 8):
        parts = precompile.partition(calls, processes)
        assert 1 <= len(parts) <= processes and all(parts)
        assert sorted(call for part in parts for call in part) == sorted(calls)
        homes = {name: {i for i, part in enumerate(parts) for n, _ in part if n == name} for name in names}
        assert all(len(h) == 1 for h in homes.values()), homes
    two = precompile.partition(calls, 2)
    loads = [sum(precompile.COMPILE_SECONDS[n] for n, _ in part) for part in two]
    assert abs(loads[0] - loads[1]) <= max(precompile.COMPILE_SECONDS.values())
    assert [n for n, _ in two[1]][0] == "outer_layer"  # the law first into this process, then the longest
    five = [(n, sig) for n, sig in calls if n != "command"] + [("command", (k,)) for k in range(5)]
    first, second = ({n for n, _ in part} for part in precompile.partition(five, 2))  # warm_up's five laws
    assert "command" in first and "outer_layer" in second  # the two longest apart
    for processes in (2, 3, 8):  # a controller's law compiles in this process only
        assert {n for n, _ in precompile.partition(calls, processes)[0]} >= precompile.LAW_STAGES


class Recorder:
    """A stand-in for the driver's dispatcher: its compiled signatures, and what prepare compiles."""

    def __init__(self, signatures=()):
        self.signatures = list(signatures)
        self.compiled = []

    def compile(self, sig):
        self.compiled.append(sig)


def test_prepare_compiles_a_missing_driver_once_and_marks_it(tmp_path, monkeypatch):
    sc = load_scenario("paper_case1_2d")
    loop = ClosedLoop(sc, "irpd_smc", duration=2 * sc.control_dt)
    args = loop.step_arguments()
    driver = tuple(numba.typeof(a) for a in args)
    shared = []
    monkeypatch.setattr(precompile, "CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(precompile, "share", lambda calls: shared.append(calls))
    monkeypatch.setattr(precompile.stages, "advance", Recorder())
    assert not precompile.any_driver()
    precompile.prepare([args, args])  # the same driver twice
    assert stages.advance.compiled == [driver]
    assert precompile.any_driver() and precompile.any_driver(str(tmp_path))  # what the CLI's first-use notice reads
    calls, = shared
    assert dict(calls) == precompile.stage_signatures(driver)
    assert precompile.marker(driver).exists() and str(tmp_path) in str(precompile.marker(driver))
    precompile.prepare([args])  # marked: a later process goes straight to numba's cache
    assert len(shared) == 1 and stages.advance.compiled == [driver]
    # numba files its cache by the sources' absolute path: another checkout of the same sources is not marked
    monkeypatch.setattr(stages, "__file__", str(tmp_path / "elsewhere" / "nsb_mujoco" / "sim" / "stages.py"))
    assert not precompile.any_driver()
    precompile.prepare([args])
    assert len(shared) == 2 and stages.advance.compiled == [driver, driver]
    monkeypatch.setattr(precompile.stages, "advance", Recorder([driver]))
    monkeypatch.setattr(precompile, "CACHE_DIR", str(tmp_path / "empty"))
    precompile.prepare([args])  # compiled in this process: nothing to do
    assert len(shared) == 2 and stages.advance.compiled == []


def test_a_loop_prepares_each_driver_kind_once_before_its_first_call(monkeypatch):
    """run()'s chunks and run_stages ask sim.precompile for the driver before its first call of each kind (the
    run's, the env's), with the arguments the driver then gets, and never again."""
    prepared = []
    real = precompile.prepare
    monkeypatch.setattr(precompile, "prepare", lambda drivers: (prepared.append(drivers), real(drivers)))
    sc = load_scenario("paper_case1_2d")
    loop = ClosedLoop(sc, "irpd_smc", duration=5000 * sc.control_dt)
    assert loop.steps > loop.window_steps  # more than one window of steps
    loop.run()
    loop.reset()
    for _ in range(3):
        loop.run_stages(stages.SENSE, stages.STAGES)
    action = np.zeros(loop.B * loop.n * loop.p)  # an action: the driver with the env's stages
    loop.run_stages(stages.SENSE, stages.STAGES, action=action)
    loop.run_stages(stages.SENSE, stages.STAGES, action=action)
    kinds = [drivers[0][4] is not None for drivers in prepared]
    assert kinds == [False, True], kinds
    assert all(len(drivers) == 1 for drivers in prepared)

