"""The scenario's randomize section: per-seed draws of starts, masses, disturbance amplitude and an obstacle on
a robot's path; the same draws for every controller and batch position of a seed; in results.csv."""

import csv

import numpy as np
import pytest

from nsb_mujoco import cli
from nsb_mujoco.errors import ScenarioError
from nsb_mujoco.scenario import load_scenario
from nsb_mujoco.sim import simulate
from nsb_mujoco.sim.loop import ClosedLoop

BASE = """\
name: rand_case
dim: 2
duration: 0.2
robots:
  initial_positions: [[5, 10], [-5, 5], [-5, -5], [5, -10], [5, 0]]
  mass: [1, 2, 1, 1, 1]
target:
  motion: {start: [3, 0], velocity: [0.1, 0]}
obstacles:
  - motion: {start: [4.8, 7.0]}
outer: {R: 5.0, d: 2.0}
disturbance:
  - {kind: constant, value: [2, -1]}
"""


def scenario(tmp_path, randomize: str, name="r.yaml"):
    path = tmp_path / name
    path.write_text(BASE + "randomize:\n" + "".join(f"  {line}\n" for line in randomize.splitlines()))
    return load_scenario(str(path))


def test_a_seed_draws_the_same_whatever_the_controller_and_batch(tmp_path):
    sc = scenario(tmp_path, "jitter: 1.0\nmass: [0.5, 1.5]\ndisturbance: [0.5, 1.5]\nobstacle: {robot: 0}")
    batch = simulate(sc, "pd_smc", seeds=[4, 7, 9])
    alone = simulate(sc, "irpd_smc", seeds=[7])
    assert batch.meta["draws"][1] == alone.meta["draws"][0]
    np.testing.assert_array_equal(batch.arrays["q"][1, 0], alone.arrays["q"][0, 0])
    assert batch.meta["draws"][0] != batch.meta["draws"][1]  # another seed, other draws


def test_jitter_mass_and_disturbance_stay_in_their_ranges(tmp_path):
    sc = scenario(tmp_path, "jitter: 0.5\nmass: [0.5, 1.5]\ndisturbance: [0.2, 0.4]")
    loop = ClosedLoop(sc, "pd_smc", seeds=list(range(6)))
    starts = loop.draws.initial_positions
    assert (np.abs(starts - sc.initial_positions) <= 0.5).all() and not (starts == sc.initial_positions).any()
    scale = loop.draws.mass_scale
    assert ((0.5 <= scale) & (scale <= 1.5)).all()
    for b, model in enumerate(loop.row_models):  # each row's robots carry the scenario's mass × its multiplier
        masses = [model.body(f"robot{i}_body").mass[0] for i in range(sc.n)]
        np.testing.assert_allclose(masses, sc.mass * scale[b], rtol=1e-12)
    traj = loop.run()
    np.testing.assert_allclose(traj.arrays["q"][:, 0], starts)
    for b, k in enumerate(loop.draws.disturbance_scale):
        assert 0.2 <= k <= 0.4
        np.testing.assert_allclose(traj.arrays["disturbance"][b, -1], np.tile([2.0, -1.0], (sc.n, 1)) * k, rtol=1e-12)


@pytest.mark.parametrize("dim", [2, 3])
def test_an_annulus_puts_every_robot_between_its_radii(tmp_path, dim):
    if dim == 2:
        sc = scenario(tmp_path, "annulus: [8, 12]")
    else:
        sc = load_scenario("paper_case2_3d", ["randomize.annulus=[6, 7]", "duration=0.1"])
    loop = ClosedLoop(sc, "pd_smc", seeds=list(range(5)))
    start = sc.target.position(np.array(0.0))
    distances = np.linalg.norm(loop.draws.initial_positions - start, axis=-1)
    lo, hi = sc.randomize.annulus
    assert ((lo <= distances) & (distances <= hi)).all()
    assert distances.std() > 0.1


def test_the_obstacle_lies_on_the_robots_path_to_the_ring(tmp_path):
    sc = scenario(tmp_path, "jitter: 1.0\nobstacle: {robot: 3, fraction: 0.25, at: 0}")
    traj = simulate(sc, "pd_smc", seeds=[0, 1])
    target = np.array([3.0, 0.0])
    for b in range(2):
        start = traj.arrays["q"][b, 0, 3]
        slot = target + 5.0 * (start - target) / np.linalg.norm(start - target)
        obstacle = traj.row(b)["obstacles"][0, 0]
        np.testing.assert_allclose(obstacle, start + 0.25 * (slot - start), atol=1e-12)
        np.testing.assert_allclose(traj.row(b)["obstacles"][-1, 0], obstacle)  # a static obstacle stays
    assert not np.allclose(traj.row(0)["obstacles"][0], traj.row(1)["obstacles"][0])


def test_results_csv_records_the_draws(tmp_path):
    path = tmp_path / "r.yaml"
    path.write_text(BASE + "randomize:\n  mass: [0.5, 1.5]\n  disturbance: [1, 2]\n")
    out = tmp_path / "b"
    assert cli.main(["bench", str(path), "--controllers", "pd_smc,asmc", "--seeds", "2", "--out", str(out),
                     "--no-figures", "--quiet"]) == 0
    with open(out / "results.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    by = {(r["controller"], r["seed"]): r for r in rows}
    assert by[("pd_smc", "0")]["draw_mass_scale"] == by[("asmc", "0")]["draw_mass_scale"]
    assert by[("pd_smc", "0")]["draw_mass_scale"] != by[("pd_smc", "1")]["draw_mass_scale"]
    assert 1 <= float(by[("asmc", "1")]["draw_disturbance_scale"]) <= 2
    assert by[("asmc", "1")]["draw_start"] == "" and by[("asmc", "1")]["draw_obstacle"] == ""


@pytest.mark.parametrize("randomize, message", [
    ("jitter: 1\nannulus: [1, 2]", r"randomize\.annulus: give jitter or annulus, not both"),
    ("mass: [1.5, 0.5]", r"randomize\.mass: expected low ≤ high"),
    ("mass: [0, 1]", r"randomize\.mass\[0\]"),
    ("disturbance: 2", r"randomize\.disturbance: expected \[low, high\]"),
    ("obstacle: {robot: 9}", r"randomize\.obstacle\.robot: expected a robot index below 5"),
    ("obstacle: {robot: 0, obstacle: 1}", r"randomize\.obstacle\.obstacle: expected an obstacle index below 1"),
    ("obstacle: {robot: 0, fraction: 2}", r"randomize\.obstacle\.fraction"),
    ("spin: 1", r"randomize\.spin: unknown key"),
])
def test_a_bad_randomize_section_is_named(tmp_path, capsys, randomize, message):
    with pytest.raises(ScenarioError, match=message):
        scenario(tmp_path, randomize)
    rc = cli.main(["run", str(tmp_path / "r.yaml"), "--quiet"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1
