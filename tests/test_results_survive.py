"""Results survive: a killed worker or Ctrl-C keeps every finished row and --resume finishes the
rest; a corrupt or foreign results.csv is reported and never overwritten."""

import csv
import textwrap

import pytest

from nsb_mujoco import cli
from nsb_mujoco.bench import plan, run_bench

SHORT = ["--duration", "0.05", "--quiet", "--no-figures"]

# controllers that break their process once: the marker file (an environment variable names it) makes
# the second attempt behave, as a transient failure (a worker killed by the OOM killer, a user's Ctrl-C)
MODULE = '''
import os
import signal

from nsb_mujoco.core.controllers import make_controller


class _Once:
    """Fails once (the marker file records it), or while ``always`` until the marker + ".fixed" exists."""

    name = "once"
    always = False

    def __init__(self):
        self.inner = make_controller("pd_smc")

    def reset(self, batch, n, p, dt):
        self.inner.setup(batch, n, p, dt)

    def __call__(self, x):
        marker = os.environ["NSB_TEST_MARKER"]
        if x.t > 0.02 and not os.path.exists(marker + ".fixed" if self.always else marker):
            open(marker, "w").close()
            self.fail()
        return self.inner(x)


class KillsItsWorker(_Once):
    name = "kills_its_worker"

    def fail(self):
        os.kill(os.getpid(), signal.SIGKILL)


class ExitsItsWorker(_Once):
    name = "exits_its_worker"

    def fail(self):
        os._exit(3)


class AlwaysKillsItsWorker(KillsItsWorker):
    always = True


class AlwaysExitsItsWorker(ExitsItsWorker):
    always = True


class Interrupts(_Once):
    name = "interrupts"

    def fail(self):  # Ctrl-C in a terminal: SIGINT reaches the bench's own process, and a worker too
        import multiprocessing

        if multiprocessing.parent_process() is not None:
            os.kill(os.getppid(), signal.SIGINT)
        raise KeyboardInterrupt
'''


def read_csv(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


@pytest.fixture
def breaker(tmp_path, monkeypatch):
    (tmp_path / "breaker_mod.py").write_text(textwrap.dedent(MODULE))
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setenv("PYTHONPATH", str(tmp_path))  # the worker processes import it too
    monkeypatch.setenv("NSB_TEST_MARKER", str(tmp_path / "broke_once"))
    return tmp_path


@pytest.mark.parametrize("killer", ["AlwaysKillsItsWorker", "AlwaysExitsItsWorker"])
def test_a_unit_that_kills_its_worker_fails_alone_and_resume_finishes(breaker, killer):
    """The pool breaks for every unit in flight; each runs again in a process of its own, so only the unit
    that kills its worker ends as error rows (issue 15, case 7) and the healthy ones are ok."""
    out = breaker / "out"
    controllers = f"pd_smc,breaker_mod:{killer},asmc"
    units = plan(["paper_case2_3d"], controllers, seeds=2, duration=0.05)  # noise: every seed runs
    res = run_bench(units, out, workers=2, figures=False)  # no BrokenProcessPool escapes
    rows = read_csv(out / "results.csv")
    assert len(rows) == 6  # every planned row is there: nothing is lost silently
    by = {(r["controller"], r["seed"]): r for r in rows}
    for seed in ("0", "1"):
        row = by[(f"breaker_mod:{killer}", seed)]
        assert row["status"] == "error"
        assert row["message"].startswith("BrokenProcessPool: a worker process died") and "--resume" in row["message"]
    others = [r for r in rows if not r["controller"].startswith("breaker_mod")]
    assert [r["status"] for r in others] == ["ok"] * 4
    assert res.failed == 2
    kept = {(r["controller"], r["seed"]): r for r in others}

    (breaker / "broke_once.fixed").touch()
    seen = []
    again = run_bench(units, out, workers=2, resume=True, figures=False,
                      progress=lambda d, t, u: seen.append(u.controller))
    assert again.failed == 0
    rows = read_csv(out / "results.csv")
    assert len(rows) == 6 and all(r["status"] == "ok" for r in rows)
    assert seen == [f"breaker_mod:{killer}"]  # only the rest ran
    for key, row in kept.items():  # the finished rows are kept as they were, wall time and all
        assert {(r["controller"], r["seed"]): r for r in rows}[key] == row


@pytest.mark.parametrize("killer", ["KillsItsWorker", "ExitsItsWorker"])
def test_a_unit_whose_worker_died_once_succeeds_when_it_runs_again_alone(breaker, killer):
    out = breaker / "out"
    units = plan(["paper_case2_3d"], f"pd_smc,breaker_mod:{killer},asmc", seeds=2, duration=0.05)
    assert run_bench(units, out, workers=2, figures=False).failed == 0
    assert (breaker / "broke_once").exists()  # it did kill its worker once
    assert [r["status"] for r in read_csv(out / "results.csv")] == ["ok"] * 6


@pytest.mark.parametrize("workers", ["1", "2"])
def test_ctrl_c_keeps_the_finished_rows_and_resume_continues(breaker, capsys, workers):
    out = breaker / "out"
    args = ["bench", "paper_case1_2d", "--controllers", "pd_smc,breaker_mod:Interrupts,asmc", "--workers", workers,
            "--out", str(out), *SHORT]
    assert cli.main(args) == 130
    assert capsys.readouterr().err.strip() == "nsb-mujoco: interrupted"
    rows = read_csv(out / "results.csv")
    if workers == "1":  # in plan order: the unit before Ctrl-C finished, the one after did not start
        assert [(r["controller"], r["status"]) for r in rows] == [("pd_smc", "ok")]
    else:  # whatever had finished is there, and nothing else
        assert all(r["status"] == "ok" and r["controller"] != "breaker_mod:Interrupts" for r in rows)
    before = {r["controller"]: r for r in rows}
    assert cli.main(args + ["--resume"]) == 0
    rows = read_csv(out / "results.csv")
    assert [r["controller"] for r in rows] == ["pd_smc", "breaker_mod:Interrupts", "asmc"]
    assert all(r["status"] == "ok" for r in rows)
    assert all(before[r["controller"]] == r for r in rows if r["controller"] in before)  # kept as they were


@pytest.mark.parametrize("content", [
    pytest.param(bytes(range(256)) * 4, id="binary_garbage"),
    pytest.param(b"scenario,controller,seed,status\n\x00\x00\x00garbage\n", id="truncated_foreign"),
    pytest.param(b"", id="empty"),
])
def test_a_corrupt_results_file_is_reported_and_left_alone(tmp_path, capsys, content):
    (tmp_path / "results.csv").write_bytes(content)
    args = ["bench", "paper_case1_2d", "--controllers", "pd_smc", "--out", str(tmp_path), *SHORT]
    for extra, says in (([], "holds another bench's files (results.csv)"),
                        (["--resume"], f"{tmp_path / 'results.csv'}: "),
                        (["--overwrite"], "a results.csv that no bench.json lists")):
        rc = cli.main(args + extra)
        err = capsys.readouterr().err
        assert rc == 2 and len(err.splitlines()) == 1 and "Traceback" not in err
        assert says in err and "another --out" in err, extra
    assert (tmp_path / "results.csv").read_bytes() == content  # never overwritten
    assert not (tmp_path / "summary.json").exists()  # and nothing ran
