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


def test_rl_quickstart_runs_where_the_rl_extra_is_installed(capsys, tmp_path, monkeypatch):
    """The README's training block (256 steps instead of 1M) evaluates and saves a policy that the bench's plan
    accepts as policy:ppo_follow on escort_2d_v1."""
    import pytest

    pytest.importorskip("stable_baselines3")
    monkeypatch.chdir(tmp_path)
    code = code_block_after("### Reinforcement learning").replace(".learn(1_000_000)", ".learn(256)")
    exec(compile(code, "README.md", "exec"), {})
    printed = capsys.readouterr().out.splitlines()
    assert len(printed) == 1 and "success_rate" in printed[0]
    from nsb_mujoco.bench import plan

    assert (tmp_path / "ppo_follow.zip").is_file() and (tmp_path / "ppo_follow.json").is_file()
    assert [u.controller for u in plan(["escort_2d_v1"], "irpd_smc,policy:ppo_follow")] == ["irpd_smc",
                                                                                          "policy:ppo_follow"]


def test_the_command_line_synopsis_lists_every_command_and_option():
    """README's synopsis (the block under "## Command line") names every subcommand and each of its options, as
    the parser has them."""
    start = README.index("## Command line")
    block = re.search(r"```\n(.*?)```", README[start:], re.S).group(1)
    listed: dict[str, str] = {}
    command = None
    for line in block.splitlines():
        if line.startswith("nsb-mujoco "):
            command = line.split()[1]
        listed[command] = listed.get(command, "") + " " + line
    parser = cli._parser()
    commands = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction").choices
    assert sorted(listed) == sorted(commands)
    for name, sub in commands.items():
        for action in sub._actions:
            for option in action.option_strings:
                if option.startswith("--") and option != "--help":
                    assert re.search(rf"\[?{re.escape(option)}\b", listed[name]), f"nsb-mujoco {name} {option}"
