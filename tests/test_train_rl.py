"""The learned-baseline script (issue 14, part 3) end to end on a few hundred steps, where the rl extra is
installed (training itself is a benchmark, never part of the test run)."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_train_rl_smoke_writes_the_policy_the_curve_and_the_table(tmp_path):
    pytest.importorskip("stable_baselines3")
    out = tmp_path / "rl"
    run = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "train_rl.py"), "--modes", "velocity",
                          "--steps", "256", "--envs", "2", "--eval-seeds", "2", "--out", str(out)],
                         capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr[-2000:]
    for name in ("ppo_velocity.zip", "learning_curve_velocity.png", "eval_velocity.json", "table.md"):
        assert (out / name).stat().st_size > 0, name
    episodes = json.loads((out / "eval_velocity.json").read_text())
    assert set(episodes) == {"ppo", "nsb", "zero", "random"}
    assert [e["seed"] for e in episodes["ppo"]] == [1000, 1001]
    assert all(e["success"] for e in episodes["nsb"]) and not any(e["success"] for e in episodes["zero"])
    assert "| velocity | ppo | 256 |" in (out / "table.md").read_text()
    assert run.stdout.count("| mode | policy |") == 1 and run.stdout.count("| velocity | ppo | 256 |") == 1


def test_train_rl_with_normalisation_saves_and_reloads_its_statistics(tmp_path):
    pytest.importorskip("stable_baselines3")
    out = tmp_path / "rl"
    base = [sys.executable, str(ROOT / "benchmarks" / "train_rl.py"), "--modes", "force", "--eval-seeds", "2",
            "--out", str(out)]
    run = subprocess.run([*base, "--steps", "256", "--envs", "2", "--normalize", "--log-std-init", "-1"],
                         capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr[-2000:]
    assert (out / "vecnormalize_force.pkl").stat().st_size > 0
    again = subprocess.run([*base, "--evaluate-only"], capture_output=True, text=True, timeout=600)
    assert again.returncode == 0, again.stderr[-2000:]
    first, second = (json.loads((out / name).read_text())["ppo"] for name in ("eval_force.json", "eval_force_again.json"))
    assert [e["return"] for e in first] == [e["return"] for e in second]  # the same policy, statistics included
