"""`nsb-mujoco bench`: outputs, resume, user and failing controllers, sweeps, bad input."""

import csv
import json
import re
import textwrap

import numpy as np
import pytest

from nsb_mujoco import cli
from nsb_mujoco.bench import TAIL_COLUMNS, plan, run_bench
from nsb_mujoco.core.metrics import METRIC_KEYS
from nsb_mujoco.scenario import load_scenario

SHORT = ["--duration", "0.3", "--quiet"]


def read_csv(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def small_bench(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench")
    rc = cli.main(["bench", "paper_case1_2d", "obstacle_path_2d", "--controllers", "irpd_smc,pd_smc",
                   "--seeds", "2", "--workers", "2", "--out", str(out), *SHORT])
    return rc, out


def test_results_csv_has_the_documented_columns(small_bench):
    rc, out = small_bench
    assert rc == 0
    rows = read_csv(out / "results.csv")
    assert len(rows) == 2 * 2 * 2
    assert list(rows[0]) == ["scenario", "controller", "seed", *TAIL_COLUMNS]
    assert set(METRIC_KEYS) <= set(rows[0])
    assert {(r["scenario"], r["controller"], r["seed"]) for r in rows} == {
        (s, c, str(k)) for s in ("paper_case1_2d", "obstacle_path_2d") for c in ("irpd_smc", "pd_smc") for k in (0, 1)}
    assert all(r["status"] == "ok" and r["version"] for r in rows)


def test_summary_and_report(small_bench):
    _, out = small_bench
    summary = json.loads((out / "summary.json").read_text())
    assert len(summary) == 4
    entry = next(e for e in summary if e["scenario"] == "obstacle_path_2d" and e["controller"] == "irpd_smc")
    rows = [r for r in read_csv(out / "results.csv")
            if r["scenario"] == "obstacle_path_2d" and r["controller"] == "irpd_smc"]
    vals = np.array([float(r["torque_peak"]) for r in rows])
    assert entry["metrics"]["torque_peak"]["mean"] == pytest.approx(vals.mean())
    assert entry["metrics"]["torque_peak"]["worst"] == pytest.approx(vals.max())
    clear = np.array([float(r["obstacle_clearance_min"]) for r in rows])
    assert entry["metrics"]["obstacle_clearance_min"]["worst"] == pytest.approx(clear.min())  # worst = closest
    report = (out / "report.md").read_text()
    assert "## paper_case1_2d" in report and "## obstacle_path_2d" in report
    assert "| irpd_smc |" in report and "**" in report
    assert "figures/obstacle_path_2d__obstacle_distance.png" in report


def test_figures_are_written_and_not_empty(small_bench):
    _, out = small_bench
    figs = sorted((out / "figures").glob("*.png"))
    names = {f.name for f in figs}
    for want in ("paper_case1_2d__irpd_smc.png", "paper_case1_2d__pd_smc.png", "paper_case1_2d__comparison.png",
                 "obstacle_path_2d__obstacle_distance.png"):
        assert want in names
    from matplotlib.image import imread

    img = imread(figs[0])
    assert img.shape[0] > 300 and img.shape[1] > 500
    assert img[..., :3].std() > 0.05  # not a blank canvas


def test_resume_skips_finished_rows(tmp_path):
    first = cli.main(["bench", "paper_case1_2d", "--controllers", "pd_smc", "--out", str(tmp_path),
                      "--no-figures", *SHORT])
    assert first == 0
    before = read_csv(tmp_path / "results.csv")
    units = plan(["paper_case1_2d"], "pd_smc,asmc", seeds=1, duration=0.3)
    seen = []
    run_bench(units, tmp_path, resume=True, figures=False, progress=lambda d, t, u: seen.append(u.controller))
    after = read_csv(tmp_path / "results.csv")
    assert seen == ["asmc"]  # pd_smc was finished
    assert after[0] == before[0]  # kept as it was, wall time and all
    assert [r["controller"] for r in after] == ["pd_smc", "asmc"]


def test_foreign_results_file_is_reported_not_overwritten(tmp_path, capsys):
    (tmp_path / "results.csv").write_text("a,b\n1,2\n")
    args = ["bench", "paper_case1_2d", "--controllers", "pd_smc", "--out", str(tmp_path), *SHORT]
    assert cli.main(args) == 2
    assert "holds another bench's files (results.csv)" in capsys.readouterr().err
    assert cli.main(args + ["--resume"]) == 2
    assert "not the results of this bench" in capsys.readouterr().err
    assert cli.main(args + ["--overwrite"]) == 2  # no bench.json lists it: not ours to remove
    assert "a results.csv that no bench.json lists" in capsys.readouterr().err
    assert (tmp_path / "results.csv").read_text() == "a,b\n1,2\n"


def test_a_second_bench_into_a_used_out_is_refused_and_overwrite_removes_only_its_files(tmp_path, capsys):
    out = tmp_path / "out"
    args = ["bench", "paper_case1_2d", "--controllers", "pd_smc", "--out", str(out), *SHORT]
    assert cli.main(args) == 0
    manifest = json.loads((out / "bench.json").read_text())
    assert {"bench.json", "results.csv", "summary.json", "report.md"} <= set(manifest["files"])
    assert any(f.startswith("figures/") for f in manifest["files"])
    assert all((out / f).exists() for f in manifest["files"])
    (out / "notes.txt").write_text("mine")
    (out / "figures" / "mine.png").write_bytes(b"not the bench's")
    before = (out / "results.csv").read_text()
    assert cli.main(["bench", "paper_case1_2d", "--controllers", "asmc", "--out", str(out), *SHORT]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "holds another bench's files" in err and "--overwrite" in err
    assert (out / "results.csv").read_text() == before  # nothing touched
    assert cli.main(["bench", "paper_case1_2d", "--controllers", "asmc", "--out", str(out), "--no-figures",
                     "--overwrite", *SHORT]) == 0
    assert [r["controller"] for r in read_csv(out / "results.csv")] == ["asmc"]
    assert not (out / "figures" / "paper_case1_2d__pd_smc.png").exists()  # the old bench's figure: removed
    assert (out / "notes.txt").read_text() == "mine" and (out / "figures" / "mine.png").exists()  # not ours
    assert cli.main(args + ["--resume", "--overwrite"]) == 2


USER_MODULE = '''
import numpy as np

class StiffPD:
    name = "stiff_pd"

    def __init__(self, k_p=9.0):
        self.k_p = k_p

    def reset(self, batch, n, p, dt):
        pass

    def __call__(self, x):
        return self.k_p * x.e + 6.0 * x.edot

class Exploding(StiffPD):
    name = "exploding"

    def __call__(self, x):
        if x.t > 0.1:
            raise RuntimeError("boom")
        return super().__call__(x)
'''


def test_user_and_failing_controllers(tmp_path, monkeypatch, capsys):
    (tmp_path / "user_ctrl_mod.py").write_text(textwrap.dedent(USER_MODULE))
    monkeypatch.syspath_prepend(str(tmp_path))
    out = tmp_path / "out"
    rc = cli.main(["bench", "paper_case1_2d", "--controllers",
                   "user_ctrl_mod:StiffPD,user_ctrl_mod:Exploding,pd_smc", "--workers", "1",
                   "--out", str(out), "--no-figures", *SHORT])
    assert rc == 1  # some run failed
    rows = {r["controller"]: r for r in read_csv(out / "results.csv")}
    assert rows["user_ctrl_mod:StiffPD"]["status"] == "ok"
    assert float(rows["user_ctrl_mod:StiffPD"]["torque_peak"]) > 0
    assert rows["pd_smc"]["status"] == "ok"  # the others go on
    assert rows["user_ctrl_mod:Exploding"]["status"] == "error"
    assert "RuntimeError: boom" in rows["user_ctrl_mod:Exploding"]["message"]


def test_grid_sweeps_the_cartesian_product(tmp_path):
    units = plan(["paper_case1_2d"], "pd_smc", seeds=1, duration=0.3,
                 grid=["robots.mass=1,2", "disturbance.1.value=[1,1],[3,3]"])
    assert len(units) == 4
    res = run_bench(units, tmp_path, figures=True)
    rows = read_csv(tmp_path / "results.csv")
    assert list(rows[0])[3:5] == ["robots.mass", "disturbance.1.value"]
    assert {(r["robots.mass"], r["disturbance.1.value"]) for r in rows} == {
        ("1", "[1, 1]"), ("1", "[3, 3]"), ("2", "[1, 1]"), ("2", "[3, 3]")}
    # a heavier robot responds more slowly: larger tracking error with the same gains
    err = {r["robots.mass"]: float(r["tracking_rms"]) for r in rows if r["disturbance.1.value"] == "[1, 1]"}
    assert err["2"] > err["1"]
    assert (tmp_path / "figures" / "sweep__paper_case1_2d__robots.mass.png").stat().st_size > 10_000
    names = [p.name for p in (tmp_path / "figures").iterdir()] + [p.name for p in (tmp_path / "trajectories").iterdir()]
    assert "paper_case1_2d__mass-2__value-3-3__pd_smc.png" in names
    assert all(re.fullmatch(r"[a-z0-9_.-]+", name) for name in names), names  # no spaces, brackets, =
    report = (tmp_path / "report.md").read_text()
    assert "figures/paper_case1_2d__mass-2__value-3-3__comparison.png" in report
    assert "figures/sweep__paper_case1_2d__robots.mass.png" in report
    assert res.failed == 0


def test_a_batch_row_gives_the_metrics_of_a_single_run(tmp_path):
    units = plan(["paper_case2_3d"], "irpd_smc", seeds=3, duration=0.2)
    run_bench(units, tmp_path, figures=False, workers=1)
    rows = read_csv(tmp_path / "results.csv")
    from nsb_mujoco.run import run_scenario

    single = run_scenario(load_scenario("paper_case2_3d"), "irpd_smc", seed=2, duration=0.2).metrics
    row = next(r for r in rows if r["seed"] == "2")
    for key in ("tracking_rms", "torque_peak", "control_variation"):
        assert float(row[key]) == single[key]


def test_a_scenario_that_draws_nothing_per_seed_runs_once_and_its_seeds_copy_that_run(tmp_path, monkeypatch):
    """Case 1 (no noise, no gaussian disturbance, no randomize) runs one row for its 3 seeds under a built-in
    controller, and every seed's row holds the metrics of its own single run; with noise (Case 2) or a Python
    controller every seed runs."""
    from nsb_mujoco.bench import execute
    from nsb_mujoco.run import run_scenario

    calls = []
    simulate = execute.simulate_controller
    monkeypatch.setattr(execute, "simulate_controller", lambda *a, **kw: (calls.append(list(kw["seeds"])), simulate(*a, **kw))[1])
    run_bench(plan(["paper_case1_2d", "paper_case2_3d"], "pd_smc", seeds=3, duration=0.3), tmp_path / "a",
              figures=False, workers=1)
    assert sorted(calls) == [[0], [0, 1, 2]]
    rows = read_csv(tmp_path / "a" / "results.csv")
    case1 = [r for r in rows if r["scenario"] == "paper_case1_2d"]
    assert [r["seed"] for r in case1] == ["0", "1", "2"]
    alone = run_scenario(load_scenario("paper_case1_2d"), "pd_smc", seed=2, duration=0.3).metrics
    for key in ("tracking_rms", "torque_peak", "control_variation", "spacing_error_final"):
        assert float(case1[2][key]) == alone[key]
    noisy = [float(r["tracking_rms"]) for r in rows if r["scenario"] == "paper_case2_3d"]
    assert len(set(noisy)) == 3
    (tmp_path / "mine.py").write_text("from nsb_mujoco.core.controllers.pd_smc import PDSMC\n\n"
                                      "class Mine(PDSMC):\n    pass\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    mine = plan(["paper_case1_2d"], "mine:Mine", seeds=2, duration=0.2)
    assert not execute.runs_once(mine[0], load_scenario("paper_case1_2d"))  # a Python controller may draw:
    run_bench(mine, tmp_path / "b", figures=False, workers=1)  # every seed runs (in a worker process: issue 29)
    assert [r["seed"] for r in read_csv(tmp_path / "b" / "results.csv")] == ["0", "1"]


def test_a_mass_and_damping_sweep_runs_as_one_batch_with_the_numbers_of_single_runs(tmp_path, monkeypatch):
    """Grid points that differ only in robot masses and damping are the rows of one batch (each row on
    its own plant: its own MjModel), and each row scores as the single run of its point."""
    from nsb_mujoco import bench
    from nsb_mujoco.bench import execute
    from nsb_mujoco.run import run_scenario

    units = plan(["paper_case1_2d"], "irpd_smc", seeds=2, duration=0.3,
                 grid=["robots.mass=1,2.5", "robots.damping=0,0.4", "outer.R=5,6"])
    groups = bench.plant_groups(units)
    assert len(units) == 8 and sorted(len(g) for g in groups) == [4, 4]  # one batch per outer.R
    calls = []
    simulate = execute.simulate_controller
    monkeypatch.setattr(execute, "simulate_controller", lambda *a, **kw: (calls.append(len(kw["seeds"])), simulate(*a, **kw))[1])
    run_bench(units, tmp_path, figures=False, workers=1)
    assert calls == [4, 4]  # 4 grid points per batch, one row each: Case 1 draws nothing per seed
    rows = read_csv(tmp_path / "results.csv")
    row = next(r for r in rows if (r["robots.mass"], r["robots.damping"], r["outer.R"], r["seed"]) == ("2.5", "0.4",
                                                                                                        "6", "1"))
    alone = run_scenario(load_scenario("paper_case1_2d", ["robots.mass=2.5", "robots.damping=0.4", "outer.R=6"]),
                         "irpd_smc", seed=1, duration=0.3).metrics
    for key in ("tracking_rms", "torque_peak", "control_variation", "spacing_error_final"):
        assert float(row[key]) == pytest.approx(alone[key], rel=1e-12)
    heavy = [float(r["tracking_rms"]) for r in rows if r["robots.mass"] == "2.5" and r["robots.damping"] == "0"]
    light = [float(r["tracking_rms"]) for r in rows if r["robots.mass"] == "1" and r["robots.damping"] == "0"]
    assert min(heavy) > max(light)  # the rows really ran on their own plants


@pytest.mark.parametrize("args, fragment", [
    (["no_such_scenario"], "neither a file nor a shipped scenario"),
    (["paper_case1_2d", "--controllers", "lqr"], "unknown controller 'lqr'"),
    (["paper_case1_2d", "--set", "outer.R=-1"], "outer.R: expected a positive number"),
    (["paper_case1_2d", "--grid", "robots.mass"], "--grid 'robots.mass': expected key=v1,v2"),
    (["paper_case1_2d", "--grid", "robots.mass=1,-2"], "robots.mass: expected a positive number"),
    (["paper_case1_2d", "--seeds", "0"], "--seeds: expected a positive number"),
    (["paper_case1_2d", "--out", "/proc/no_such_dir"], "--out /proc/no_such_dir: not a writable directory"),
])
def test_bad_input_fails_before_any_run(args, fragment, capsys, monkeypatch):
    import nsb_mujoco.bench as bench

    monkeypatch.setattr(bench, "run_units", lambda *a, **k: pytest.fail("a run started"))
    rc = cli.main(["bench", *args, "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2
    assert len(err.strip().splitlines()) == 1 and fragment in err, err


def test_ray_executor_on_a_local_instance(tmp_path):
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        rc = cli.main(["bench", "paper_case1_2d", "--controllers", "pd_smc,asmc", "--seeds", "2",
                       "--executor", "ray", "--out", str(tmp_path), *SHORT])
    finally:
        ray.shutdown()
    assert rc == 0
    rows = read_csv(tmp_path / "results.csv")
    assert [(r["controller"], r["seed"]) for r in rows] == [("pd_smc", "0"), ("pd_smc", "1"), ("asmc", "0"), ("asmc", "1")]
    local = tmp_path / "local"
    assert cli.main(["bench", "paper_case1_2d", "--controllers", "pd_smc,asmc", "--seeds", "2", "--workers", "1",
                     "--out", str(local), "--no-figures", *SHORT]) == 0
    for a, b in zip(rows, read_csv(local / "results.csv")):
        assert a["tracking_rms"] == b["tracking_rms"]  # the same numbers wherever they ran
    assert (tmp_path / "figures" / "paper_case1_2d__comparison.png").exists()


def test_bench_video_tiles_the_controllers(tmp_path):
    import imageio.v3 as iio

    units = plan(["paper_case1_2d"], "irpd_smc,pd_smc", seeds=1, duration=0.5)
    res = run_bench(units, tmp_path, figures=False, video=True, workers=1)
    video = tmp_path / "videos" / "paper_case1_2d.mp4"
    assert video in res.figures
    frames = iio.imread(video)
    assert frames.shape[0] >= 10 and frames.shape[2] == 2 * 480 and frames.shape[1] == 360
    assert "videos/paper_case1_2d.mp4" in (tmp_path / "report.md").read_text()


def test_an_actuator_range_sweep_runs_as_one_batch_each_row_with_its_own_range(tmp_path, monkeypatch):
    """robots.ctrlrange is a plant key: ±5 N and ±100 N are rows of one batch, each clipped by MuJoCo, counted
    as saturated and (anti_windup conditional) learning against its own range, as its single run."""
    from nsb_mujoco.bench import execute
    from nsb_mujoco.run import run_scenario
    from nsb_mujoco.variants import load_variants

    units = plan(["saturated_near_bound_2d"], "irpd_smc_aw", duration=2.0, grid=["robots.ctrlrange=[-5,5],[-100,100]"],
                 variants=load_variants())
    calls = []
    simulate = execute.simulate_controller
    monkeypatch.setattr(execute, "simulate_controller", lambda *a, **kw: (calls.append(len(kw["seeds"])), simulate(*a, **kw))[1])
    run_bench(units, tmp_path, figures=False, workers=1)
    assert calls == [2]
    rows = {r["robots.ctrlrange"]: r for r in read_csv(tmp_path / "results.csv")}
    assert float(rows["[-5, 5]"]["saturation_fraction"]) > 0 == float(rows["[-100, 100]"]["saturation_fraction"])
    assert float(rows["[-5, 5]"]["torque_applied_peak"]) <= 5.0 < float(rows["[-100, 100]"]["torque_applied_peak"])
    for text, bound in (("[-5, 5]", 5), ("[-100, 100]", 100)):
        alone = run_scenario(load_scenario("saturated_near_bound_2d", [f"robots.ctrlrange=[-{bound},{bound}]",
                                                                       "controller.anti_windup=conditional"]),
                             "irpd_smc", duration=2.0).metrics
        for key in ("tracking_rms", "torque_peak", "saturation_fraction", "control_variation"):
            assert float(rows[text][key]) == pytest.approx(alone[key], rel=1e-12), (text, key)
