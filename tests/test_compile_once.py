"""One driver for every built-in controller, option and env mode: after one warm-up, nothing compiles again.

A fresh package cache (its own XDG_CACHE_HOME), as on a new installation; one process runs ``nsb-mujoco run``
(which says that it compiles, and when the driver is done) and warms the loop up (``sim.loop.warm_up``: the
driver and the built-in laws' batch function); a second, fresh process then runs every built-in controller,
shipped variant (the optional NSB tasks among them), controller option, shipped scenario and env mode, and
the CLI again, and counts numba's compile events of the package's functions, which must be none.
"""

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from nsb_mujoco.core.jit import DISABLED

pytestmark = pytest.mark.skipif(DISABLED, reason="compiles: not under NUMBA_DISABLE_JIT")

ROOT = Path(__file__).resolve().parents[1]

FIRST = ("import sys; from nsb_mujoco import cli; from nsb_mujoco.sim.loop import warm_up; "
         "code = cli.main(['run', 'paper_case1_2d', '--duration', '0.05']); warm_up(); sys.exit(code)")

EVERYTHING = r'''
import contextlib, io, json, sys
import numpy as np
from numba.core import event

compiled = []


class Count(event.Listener):
    def on_start(self, e):
        fn = e.data["dispatcher"].py_func
        if fn.__module__.startswith("nsb_mujoco"):
            compiled.append(f"{fn.__module__}.{fn.__qualname__}")

    def on_end(self, e):
        pass


event.register("numba:compile", Count())

import gymnasium as gym
import nsb_mujoco
import nsb_mujoco.cli
from nsb_mujoco.bench.execute import run_bench
from nsb_mujoco.bench.plan import plan
from nsb_mujoco.core.controllers import CONTROLLERS
from nsb_mujoco.envs import policies
from nsb_mujoco.scenario import load_scenario, shipped_scenarios
from nsb_mujoco.sim import ClosedLoop, simulate
from nsb_mujoco.variants import load_variants

ran = []
for name in shipped_scenarios():  # contacts (the Python-stepped physics), faults, noise, obstacles, 3D, ...
    sc = load_scenario(name)
    simulate(sc, "irpd_smc", duration=3 * sc.control_dt)
    ran.append(name)
# every built-in controller and shipped variant (options, the optional NSB tasks), each with its metrics
units = plan(["paper_case1_2d", "paper_case2_3d"], ",".join([*CONTROLLERS, *load_variants()]), duration=0.05,
             variants=load_variants())
run_bench(units, sys.argv[1], figures=False, workers=1)
ran.append(f"{len(units)} bench units")
for option in ("switch=\"sign\"", "anti_windup=\"conditional\"", "leakage=0.01", "rbf_input=\"relative\"",
               "rho_max=3.0"):
    for controller in CONTROLLERS:
        try:
            sc = load_scenario("paper_case1_2d", [f"controller.{option}", "duration=0.05"])
            simulate(sc, controller)
        except nsb_mujoco.ScenarioError:
            continue  # not an option of this controller
        ran.append(f"{controller} {option}")
for outer in ("outer.robot_avoidance.distance=1.0", "outer.centroid_task.gain=1.0", "outer.evaluate_on=\"measured\""):
    sc = load_scenario("paper_case1_2d", [outer, "duration=0.05"])
    simulate(sc, "apd_smc", seeds=[0, 1])
    ran.append(outer)
loop = ClosedLoop(load_scenario("paper_case1_2d", ["duration=0.05"]), "asmc")
loop.run(compiled=False)  # the stepping API, one stage per call
# env modes: every id, each action mode, the vector env, a classical controller as the policy, PettingZoo
for env_id, (kwargs, _) in nsb_mujoco.ENV_IDS.items():
    modes = ("force", "velocity", "residual") if env_id.endswith("Escort2D-v1") else ("force",)
    for mode in modes:
        env = gym.make(env_id, action_mode=mode, **({} if kwargs else {"scenario": "paper_case1_2d"}))
        env.reset(seed=0)
        for _ in range(3):
            env.step(env.action_space.sample())
        env.close()
        ran.append(f"{env_id} {mode}")
env = gym.make("nsb_mujoco/Escort2D-v1")
obs, _ = env.reset(seed=1)
policy = policies.make("irpd_smc", env)
for _ in range(3):
    obs, *_ = env.step(policy(obs))
vec = gym.make_vec("nsb_mujoco/Escort2D-v1", num_envs=3, vectorization_mode="vector_entry_point")
vec.reset(seed=0)
for _ in range(3):
    vec.step(vec.action_space.sample())
ran.append("vector")
try:
    from nsb_mujoco.envs.pettingzoo import parallel_env
except ImportError:
    parallel_env = None
if parallel_env is not None:
    zoo = parallel_env()
    zoo.reset(seed=0)
    for _ in range(3):
        zoo.step({agent: zoo.action_space(agent).sample() for agent in zoo.agents})
    ran.append("pettingzoo")
said = io.StringIO()
with contextlib.redirect_stderr(said):
    assert nsb_mujoco.cli.main(["run", "paper_case1_2d", "--duration", "0.05"]) == 0
print(json.dumps({"compiled": sorted(set(compiled)), "ran": ran, "cli_stderr": said.getvalue()}))
'''


def test_after_one_warm_up_no_controller_option_scenario_or_env_mode_compiles(tmp_path):
    env = {**os.environ, "XDG_CACHE_HOME": str(tmp_path / "cache"), "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    env.pop("NUMBA_CACHE_DIR", None)
    warm = subprocess.run([sys.executable, "-c", FIRST], cwd=ROOT, env=env, capture_output=True, text=True,
                          timeout=1800)
    assert warm.returncode == 0, warm.stderr[-3000:]
    said = warm.stderr.splitlines()
    assert said[0] == ("compiling the closed loop for first use in this installation (once: later runs load it from "
                       "the cache)…")
    assert re.fullmatch(r"compiled the closed loop in \d+ s", said[1]), said
    assert not any("sim.stages.advance" in line for line in said), said  # the library's warning: held back
    times = json.loads((tmp_path / "cache" / "nsb-mujoco" / "compile-seconds.json").read_text())
    assert times["nsb_mujoco.sim.stages.advance"] > 0  # kept beside the cache, for the next compile's estimate
    script = tmp_path / "everything.py"
    script.write_text(EVERYTHING)
    run = subprocess.run([sys.executable, str(script), str(tmp_path / "bench")], cwd=ROOT, env=env,
                         capture_output=True, text=True, timeout=1800)
    assert run.returncode == 0, run.stderr[-3000:]
    report = json.loads(run.stdout.strip().splitlines()[-1])
    assert len(report["ran"]) > 40 and "pettingzoo" in report["ran"]
    assert report["compiled"] == []
    assert "compil" not in report["cli_stderr"]
