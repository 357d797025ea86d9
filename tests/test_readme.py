"""The README's code examples run as written (durations shortened)."""

import re
from pathlib import Path

from nsb_mujoco import cli

README = (Path(__file__).resolve().parent.parent / "README.md").read_text()


def code_block_after(marker: str) -> str:
    start = README.index(marker)
    return re.search(r"```python\n(.*?)```", README[start:], re.S).group(1)


def test_user_controller_example_runs_in_bench(tmp_path, monkeypatch):
    pkg = tmp_path / "mypkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "mycontrollers.py").write_text(code_block_after("mypkg/mycontrollers.py"))
    monkeypatch.syspath_prepend(str(tmp_path))
    rc = cli.main(["bench", "paper_case1_2d", "--controllers", "mypkg.mycontrollers:SaturatedPD,irpd_smc",
                   "--duration", "0.2", "--workers", "1", "--out", str(tmp_path / "out"), "--no-figures", "--quiet"])
    assert rc == 0
    csv = (tmp_path / "out" / "results.csv").read_text()
    assert "mypkg.mycontrollers:SaturatedPD" in csv
    rc = cli.main(["run", "paper_case1_2d", "--controller", "mypkg.mycontrollers:SaturatedPD",
                   "--set", "controller.k_p=10", "--duration", "0.2", "--quiet"])
    assert rc == 0


def test_python_example_runs(capsys):
    code = code_block_after("## Python").replace('"duration=20"', '"duration=0.2"')
    exec(compile(code, "README.md", "exec"), {})
    printed = capsys.readouterr().out.splitlines()
    assert len(printed) == 4  # one line per seed of the batch


def test_rl_quickstart_runs_where_the_rl_extra_is_installed(capsys):
    import pytest

    pytest.importorskip("stable_baselines3")
    code = code_block_after("### Reinforcement learning").replace(".learn(1_000_000)", ".learn(256)")
    exec(compile(code, "README.md", "exec"), {})
    printed = capsys.readouterr().out.splitlines()
    assert len(printed) == 3 and all("success_rate" in line for line in printed)
