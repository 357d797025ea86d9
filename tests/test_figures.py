"""The bench's figures as a control engineer reads them (their artists, not their pixels): error axes on a log
scale with the final window shaded, a force panel per axis with a legend of the robots and ctrlrange, a colour
bar on the heat map, units on every axis, titles in words, and the leaderboard's Pareto figure (tracking term
against effort term, the front drawn through exactly the controllers no other beats on both)."""

import numpy as np
import pytest

from nsb_mujoco.bench import figures
from nsb_mujoco.bench.figure_data import figure_data
from nsb_mujoco.bench.leaderboard import CostScale, leaderboard, pareto_front
from nsb_mujoco.scenario import load_scenario
from nsb_mujoco.sim import simulate


@pytest.fixture
def drawn(monkeypatch):
    """The figures drawn, not saved (their matplotlib Figure objects)."""
    out = []
    monkeypatch.setattr(figures, "_save", lambda fig, path: out.append(fig) or path)
    return out


@pytest.fixture(scope="module")
def case2_runs():
    """3D figure data of IRPD-SMC and RPD-SMC, 4 s of Case 2 (6 robots, 3 axes)."""
    sc = load_scenario("paper_case2_3d", ["duration=4"])
    return {c: figure_data(simulate(sc, c), sc) for c in ("irpd_smc", "rpd_smc")}


def _legend_texts(ax):
    legend = ax.get_legend()
    assert legend is not None, f"no legend on {ax.get_title()!r}"
    return [t.get_text() for t in legend.get_texts()]


def _has_unit(label: str) -> bool:
    return any(unit in label for unit in ("(m)", "(m/s)", "(N)", "(s)", "[m]", "[N]"))


def test_the_run_figure_has_log_error_axes_the_final_window_and_legends(drawn, case2_runs, tmp_path):
    data = case2_runs["irpd_smc"]
    figures.run_figure(data, "paper_case2_3d", "irpd_smc", tmp_path / "r.png")
    fig = drawn[0]
    trajectories, spacing, radius, tracking, velocity, forces, head = fig.axes
    for ax in (spacing, radius, tracking, velocity):
        assert ax.get_yscale() == "log" and _has_unit(ax.get_ylabel()) and _has_unit(ax.get_xlabel())
        shades = [p for p in ax.patches if p.get_label() == "final window"]
        assert len(shades) == 1  # the last 20 % of a 4 s run: 3.2 … 4 s
        x0, x1 = shades[0].get_x(), shades[0].get_x() + shades[0].get_width()
        assert x1 == pytest.approx(float(data["env_t"][-1])) and x1 - x0 == pytest.approx(0.2 * x1, rel=1e-3)
        assert "final window" in _legend_texts(ax)
    assert {f"robot {i}" for i in range(6)} <= set(_legend_texts(tracking))
    assert {"robot 0", "ctrlrange", "axis x", "axis y", "axis z"} <= set(_legend_texts(forces))
    assert forces.get_ylabel() == "commanded force τ (N)" and forces.get_yscale() == "linear"
    (inset,) = forces.child_axes  # the final window again, on its own scale
    end = float(data["env_t"][-1])
    assert inset.get_title().startswith("final window") and not head.child_axes
    assert all(line.get_xdata().min() >= 0.8 * end - 1e-9 for line in inset.get_lines())
    low, high = inset.get_ylim()
    assert high - low >= 0.02 * 100.0 and high - low < forces.get_ylim()[1] - forces.get_ylim()[0]
    title = fig.get_suptitle()
    assert title.startswith("paper_case2_3d, controller irpd_smc: trajectories, errors") and "log scale" in title


def test_the_comparison_figure_draws_every_panel_on_a_log_axis_with_a_legend(drawn, case2_runs, tmp_path):
    figures.comparison_figure(case2_runs, "paper_case2_3d", tmp_path / "c.png")
    axes = drawn[0].axes
    assert [ax.get_yscale() for ax in axes] == ["log"] * 4
    assert all(_has_unit(ax.get_ylabel()) and _has_unit(ax.get_xlabel()) for ax in axes)
    assert set(_legend_texts(axes[0])) == {"irpd_smc", "rpd_smc", "final window"}
    assert "actuator bound" in _legend_texts(axes[3])
    assert [ax.get_title() for ax in axes][0] == "position tracking error of the worst robot"
    assert "how each controller's errors and largest force evolve" in drawn[0].get_suptitle()


def test_the_forces_figure_has_a_panel_per_axis_and_a_legend_of_robots_and_ctrlrange(drawn, case2_runs, tmp_path):
    figures.forces_figure(case2_runs, "paper_case2_3d", tmp_path / "f.png")
    fig = drawn[0]
    grid = np.array(fig.axes).reshape(3, 4)  # a row per axis; irpd_smc whole, first 3 s, rpd_smc whole, first 3 s
    n = 6
    for a, row in enumerate(grid):
        for ax in row:
            assert ax.get_ylabel() == f"commanded force τ_{'xyz'[a]} (N)"
            robots = [line for line in ax.get_lines() if line.get_label().startswith("robot")]
            assert len(robots) == n  # one line per robot: the other axes are in their own rows
            assert f"axis {'xyz'[a]}" in ax.get_title()
    assert set(_legend_texts(grid[0, 0])) == {*(f"robot {i}" for i in range(n)), "ctrlrange"}
    data = case2_runs["irpd_smc"]
    np.testing.assert_array_equal(grid[1, 0].get_lines()[2].get_ydata(), data["env_tau"][:, 2, 1])  # robot 2, y
    assert grid[0, 0].get_title().startswith("irpd_smc") and grid[0, 2].get_title().startswith("rpd_smc")
    assert "per axis against the actuators' range" in fig.get_suptitle()


def test_the_heat_map_has_a_colour_bar_from_0_to_1(drawn, tmp_path):
    figures.leaderboard_figure(["s1", "s2"], ["a", "b"], [[1.0, 0.5], [None, 0.0]], "tiny", tmp_path / "h.png")
    fig = drawn[0]
    heat, bar = fig.axes
    image = heat.images[0]
    assert image.colorbar is not None and image.colorbar.ax is bar
    assert image.get_clim() == (0.0, 1.0)
    assert bar.get_ylabel() == "share of runs that did the task"
    assert "share of each scenario's runs that did the task" in heat.get_title()


def test_the_pareto_figure_draws_the_front_through_the_undominated_controllers(drawn, tmp_path):
    def run(controller, scenario, tracking, peak, saturation=0.0):
        return {"controller": controller, "scenario": scenario, "status": "ok", "success": True,
                "tracking_final": tracking, "torque_peak": peak, "saturation_fraction": saturation}

    rows = [run("asmc", "s", 0.018, 279.0, 0.265), run("irpd_smc", "s", 0.07, 40.9),
            run("pd_smc", "s", 0.023, 74.1), run("rpd_smc", "s", 0.075, 65.1)]
    board = leaderboard(rows, lambda r: CostScale(0.1, 100.0))
    figures.pareto_figure(board, "paper", tmp_path / "p.png")
    ax = drawn[0].axes[0]
    assert ax.get_xscale() == "log" and ax.get_yscale() == "log"
    assert "[m]" in ax.get_xlabel() and "success.tracking" in ax.get_xlabel()
    assert "[N]" in ax.get_ylabel() and "saturation_fraction" in ax.get_ylabel()
    texts = _legend_texts(ax)
    assert {f"{e['rank']}. {e['controller']} (100% success)" for e in board} <= set(texts)
    (front,) = [line for line in ax.get_lines() if line.get_label().startswith("Pareto front")]
    expected = pareto_front(board)
    assert [e["controller"] for e in expected] == ["asmc", "pd_smc", "irpd_smc"]  # rpd_smc: irpd_smc beats it
    np.testing.assert_allclose(front.get_xdata(), [e["median_tracking_term"] for e in expected])
    np.testing.assert_allclose(front.get_ydata(), [e["median_effort_term"] for e in expected])
    assert front.get_drawstyle() == "steps-post"
    assert "tracking against effort" in ax.get_title()


def test_the_sweep_figure_labels_each_metric_with_its_unit(drawn, tmp_path):
    rows = [{"scenario": "s", "controller": "a", "status": "ok", "robots.mass": m, "tracking_final": 0.1 * m,
             "spacing_error_final": 0.1, "radius_error_final": 0.1, "torque_peak": 10.0 * m,
             "saturation_fraction": 0.0, "control_variation": 0.01} for m in (1, 2)]
    figures.sweep_figure(rows, "s", "robots.mass", tmp_path / "s.png")
    labels = [ax.get_ylabel() for ax in drawn[0].axes]
    assert labels == ["tracking_final (m)", "radius_error_final (m)", "spacing_error_final (m)", "torque_peak (N)",
                      "saturation_fraction (share)", "control_variation (N)"]  # core.metrics.METRICS' order
