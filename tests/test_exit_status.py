"""Exit statuses of the installed ``nsb-mujoco`` command (README "When things go wrong"):
0 success; 1 the run diverged (run) or some run failed or diverged (bench); 2 bad usage or bad input,
with exactly one line on stderr saying why; 130 interrupted. Real processes, run side by side."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

EXE = Path(sys.executable).with_name("nsb-mujoco")
SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"
DIVERGE = ["--set", "controller.k_a=1e6", "--set", "divergence.velocity=5"]

CASES = {
    "run_ok": (["run", "paper_case1_2d", "--duration", "0.02", "--quiet"], 0, None),
    "run_diverged": (["run", "paper_case1_2d", "--duration", "1", "--quiet", *DIVERGE], 1, None),
    "run_mujoco_warning": (["run", "paper_case1_2d", "--duration", "0.05", "--quiet", "--set",
                            "disturbance=[{kind: constant, value: [1e10, 0], robots: [2]},"
                            " {kind: constant, value: [1e10, 0], robots: [2]}]"], 1, None),
    "run_with_faults_ok": (["run", "paper_case1_2d", "--duration", "0.05", "--quiet", "--set",
                            "faults=[{kind: robot_lost, robots: [1], start: 0.01}]"], 0, None),
    "bench_ok": (["bench", "paper_case1_2d", "--controllers", "pd_smc", "--duration", "0.02", "--quiet",
                  "--no-figures", "--out", "{tmp}/ok"], 0, None),
    "bench_some_diverged": (["bench", "paper_case1_2d", "--controllers", "irpd_smc,pd_smc", "--duration", "1",
                             "--quiet", "--no-figures", "--workers", "1", "--out", "{tmp}/div",
                             "--set", "controller.irpd_smc.k_a=1e6", "--set", "divergence.velocity=5"], 1, None),
    "bad_file": (["run", "{tmp}/missing.yaml", "--quiet"], 2, "missing.yaml: no such scenario file"),
    "bad_key": (["run", "paper_case1_2d", "--quiet", "--set", "outer.R=-5"], 2,
                "error: --set outer.R=-5: outer.R: expected a positive number, got -5 (scenario paper_case1_2d)"),
    "bad_fault": (["run", "paper_case1_2d", "--quiet", "--set", "faults=[{kind: robot_lost, robots: [0, 1, 2]}]"],
                  2, "faults[0].robots: leaves 2 robot(s) from the start"),
    "too_big": (["run", "paper_case1_2d", "--quiet", "--duration", "1e7"], 2,
                "duration: 1e+07 s is 1e+10 control steps of 0.001 s (limit 1e+09)"),
    "bad_usage": (["run"], 2, "the following arguments are required: scenario"),
    "bad_option": (["bench", "--workers", "-1"], 2, "--workers: expected a non-negative number of processes"),
    "corrupt_results": (["bench", "paper_case1_2d", "--quiet", "--resume", "--out", "{tmp}/corrupt"], 2,
                        "cannot read the earlier results"),
    "used_out": (["bench", "paper_case1_2d", "--quiet", "--out", "{tmp}/corrupt"], 2,
                 "holds another bench's files (results.csv): --resume to finish that bench, --overwrite"),
}


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    """Every case started at once (each process imports MuJoCo and numba), then waited for."""
    if not EXE.exists():
        pytest.skip(f"{EXE} is not installed")
    tmp = tmp_path_factory.mktemp("exit")
    (tmp / "corrupt").mkdir()
    (tmp / "corrupt" / "results.csv").write_bytes(b"\xff\xfe\x00garbage")
    env = {**os.environ, "MUJOCO_GL": "egl"}
    procs = {}
    for name, (args, _, _) in CASES.items():
        argv = [str(EXE), *[a.replace("{tmp}", str(tmp)) for a in args]]
        procs[name] = subprocess.Popen(argv, cwd=tmp, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                       text=True)
    done = {name: (p.wait(timeout=600), *p.communicate()) for name, p in procs.items()}
    return {**done, "cwd": tmp}


@pytest.mark.parametrize("name", list(CASES))
def test_exit_status(name, finished):
    _, status, fragment = CASES[name]
    code, out, err = finished[name]
    assert code == status, (out, err)
    assert "Traceback" not in err
    if status == 2:
        assert len(err.splitlines()) == 1, err
        assert err.startswith(("nsb-mujoco: error: ", "nsb-mujoco run: error: ")) and fragment in err, err
    else:  # --quiet: nothing on stderr, not even MuJoCo's own warning (the run records it), nor its log file
        assert err == "", err
        assert not (finished["cwd"] / "MUJOCO_LOG.TXT").exists()


def test_a_bench_too_large_for_memory_is_refused_before_any_run(capsys, monkeypatch, tmp_path):
    import nsb_mujoco.bench as bench
    from nsb_mujoco import cli

    monkeypatch.setattr(bench, "run_units", lambda *a, **k: pytest.fail("a run started"))
    rc = cli.main(["bench", "paper_case2_3d", "--seeds", "100000", "--duration", "10", "--quiet",
                   "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert rc == 2 and len(err.splitlines()) == 1
    # the default log decimates to 64 MB; the metric accumulator's and random streams' buffers do not
    assert "paper_case2_3d.yaml: 100000 run(s) × 10000 steps × 6 robots would need " in err
    assert "GiB (limit 4 GiB): 0.1 GiB of log and " in err and "run fewer seeds at once" in err
