"""A re-runnable quickstart (issue 30, item 3): the same bench into its own --out runs again there, each unit's
new rows replacing its earlier ones; another bench's folder is still refused unless --resume or --overwrite."""

import csv
import json

import pytest

from nsb_mujoco import cli
from nsb_mujoco.bench import plan, run_bench

SHORT = ["--duration", "0.3", "--no-figures", "--workers", "1"]


def read_csv(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def bench(out, *extra, controllers="pd_smc,asmc"):
    return cli.main(["bench", "paper_case1_2d", "--controllers", controllers, "--out", str(out), *SHORT, *extra])


def test_the_same_bench_twice_in_a_row_runs_twice_and_replaces_its_rows(tmp_path, capsys):
    out = tmp_path / "results"
    assert bench(out) == 0
    first = read_csv(out / "results.csv")
    first_record = json.loads((out / "bench.json").read_text())
    (out / "notes.txt").write_text("mine")
    capsys.readouterr()
    assert bench(out) == 0
    captured = capsys.readouterr()
    assert f"bench: {out}/ holds this same bench from an earlier run: running it again there" in captured.err
    assert "2 runs in " in captured.out  # it ran, and printed its tables and end line again
    second = read_csv(out / "results.csv")
    assert [(r["controller"], r["seed"]) for r in second] == [(r["controller"], r["seed"]) for r in first]
    assert [r["tracking_final"] for r in second] == [r["tracking_final"] for r in first]  # the same runs again
    assert json.loads((out / "bench.json").read_text()) == first_record
    assert (out / "notes.txt").read_text() == "mine"


def test_an_interrupted_rerun_leaves_a_whole_results_file_of_the_one_bench(tmp_path):
    out = tmp_path / "results"
    units = plan(["paper_case1_2d"], "pd_smc,asmc", seeds=1, duration=0.3)
    run_bench(units, out, workers=1, figures=False)
    before = {r["controller"]: r for r in read_csv(out / "results.csv")}

    def stop_after_the_first_unit(done, total, unit):
        if unit is not None:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_bench(units, out, workers=1, figures=False, progress=stop_after_the_first_unit)
    after = read_csv(out / "results.csv")
    assert [r["controller"] for r in after] == ["pd_smc", "asmc"]  # every run of the bench, once
    rerun = next(r for r in after if r["wall_time_s"] != before[r["controller"]]["wall_time_s"])
    kept = next(r for r in after if r is not rerun)
    assert kept == before[kept["controller"]]  # the unit that did not run again keeps its earlier row


@pytest.mark.parametrize("change, says", [
    (["--seeds", "2"], "it ran another --seeds"),
    (["--set", "outer.R=6"], "paper_case1_2d__pd_smc ran with another overrides"),
    (["--first-seed", "3"], "paper_case1_2d__pd_smc ran with another first seed"),
])
def test_another_bench_into_the_folder_is_refused_naming_what_differs(tmp_path, capsys, change, says):
    out = tmp_path / "results"
    assert bench(out) == 0
    before = (out / "results.csv").read_text()
    capsys.readouterr()
    assert bench(out, *change) == 2
    err = capsys.readouterr().err
    assert err.splitlines() == [f"nsb-mujoco: error: --out {out}: holds another bench's files (bench.json: {says}): "
                                "--resume to finish that bench, --overwrite to replace it, or another --out"]
    assert (out / "results.csv").read_text() == before  # nothing touched
    assert bench(out, *change, "--overwrite") == 0  # --overwrite keeps its meaning


def test_other_controllers_or_outputs_are_another_bench_and_resume_keeps_its_meaning(tmp_path, capsys):
    out = tmp_path / "results"
    assert bench(out) == 0
    capsys.readouterr()
    assert bench(out, controllers="pd_smc") == 2
    assert "(bench.json: it ran other scenarios or controllers)" in capsys.readouterr().err
    assert cli.main(["bench", "paper_case1_2d", "--controllers", "pd_smc,asmc", "--out", str(out), "--duration", "0.3",
                     "--workers", "1"]) == 2  # with figures: another bench's outputs
    assert "(bench.json: it ran without figures (--no-figures))" in capsys.readouterr().err
    rows = read_csv(out / "results.csv")
    seen = []
    units = plan(["paper_case1_2d"], "pd_smc,asmc,irpd_smc", seeds=1, duration=0.3)
    run_bench(units, out, resume=True, figures=False, progress=lambda d, t, u: seen.append(u and u.controller))
    assert [c for c in seen if c] == ["irpd_smc"]  # --resume: the finished rows are kept, the rest runs
    assert read_csv(out / "results.csv")[:2] == rows
