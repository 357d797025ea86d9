"""Benchmark figures (matplotlib, PNG): one consistent colour and line style per controller.

Drawn from each run's figure data (:mod:`.figure_data`: min/max envelopes of the full log, so no
spike is hidden and a panel costs the same whatever the run's length):

* ``{scenario}__{controller}.png``: trajectories, spacing and radius errors, position and velocity
  tracking errors (log axes, the final window shaded), commanded forces against ``ctrlrange`` over the run
  and over its first seconds;
* ``{scenario}__comparison.png``: the controllers side by side (worst robot at each time, log axes);
* ``{scenario}__forces_irpd_vs_rpd.png``: commanded forces of IRPD-SMC and RPD-SMC, a panel per axis
  (paper Figs. 7–8);
* ``{scenario}__obstacle_distance.png``: distance to the obstacle against d (paper Fig. 10);
* ``sweep__{scenario}__{key}.png``: each metric against a swept scenario value;
* ``leaderboard__{suite}.png``: a suite's success rate per scenario × controller (a heat map, its colour bar);
* ``pareto__{suite}.png``: a suite's controllers, tracking term against effort term of the leaderboard's
  cost, the Pareto front drawn.

Error axes are logarithmic, so that the steady state the paper's claims are about is not flattened by the
transient at t ≈ 0 (an exact zero, which a log axis cannot show, is left out and the title says so).

File names hold only ``[a-z0-9_.-]``.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.ticker import FuncFormatter, NullFormatter  # noqa: E402

from ..core.metrics import METRIC_UNITS, SWEEP_METRICS, final_window_length  # noqa: E402
from ..files import atomic_write  # noqa: E402
from .figure_data import HEAD_SECONDS  # noqa: E402
from .leaderboard import SATURATION_WEIGHT, pareto_front  # noqa: E402
from .plan import figure_tag, safe_name  # noqa: E402
from .series import series  # noqa: E402,F401 (figures and tests read it here too)

CONTROLLER_COLOURS = {"irpd_smc": "#d62728", "rpd_smc": "#ff7f0e", "pd_smc": "#1f77b4",
                      "apd_smc": "#2ca02c", "asmc": "#9467bd"}
_EXTRA = ["#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf"]
CONTROLLER_STYLES = ("-", "--", "-.", ":", (0, (5, 1, 1, 1)), (0, (1, 1)))
CONTROLLER_MARKERS = ("o", "s", "^", "v", "D", "x", "+", "*")
AXIS_STYLES = ("-", "--", ":")
ROBOT_CMAP = plt.get_cmap("tab10")
# fixed margins (tight_layout would cost a third of a figure's time), in figure fractions
MARGINS = {"left": 0.07, "right": 0.985, "bottom": 0.08, "top": 0.9, "wspace": 0.3, "hspace": 0.35}
MARGINS_ONE = {"left": 0.11, "right": 0.97, "bottom": 0.13, "top": 0.9}


def controller_colour(name: str, others=()) -> str:
    if name in CONTROLLER_COLOURS:
        return CONTROLLER_COLOURS[name]
    extra = sorted(n for n in others if n not in CONTROLLER_COLOURS)
    return _EXTRA[extra.index(name) % len(_EXTRA)] if name in extra else _EXTRA[0]


def controller_style(name: str, names) -> dict:
    """Colour, line style and marker of a controller, so that overlapping lines stay apart."""
    k = list(names).index(name) if name in names else 0
    return {"color": controller_colour(name, names), "ls": CONTROLLER_STYLES[k % len(CONTROLLER_STYLES)],
            "marker": CONTROLLER_MARKERS[k % len(CONTROLLER_MARKERS)], "markevery": (0.02 * (k % 5), 0.1), "ms": 4}


def _save(fig, path: Path) -> Path:
    """The figure as a PNG at path, written whole or not at all (files.atomic_write)."""
    try:
        atomic_write(path, lambda f: fig.savefig(f, dpi=110, format="png"))
    finally:
        plt.close(fig)
    return path


def _mark_faults(ax, run):
    """Dotted vertical lines at the times faults start."""
    for t, label in zip(run.get("fault_t", ()), run.get("fault_label", ())):
        if np.isfinite(t):
            ax.axvline(float(t), color="grey", ls=":", lw=1)
            ax.annotate(str(label), (float(t), 1.0), xycoords=("data", "axes fraction"), rotation=90, fontsize=5,
                        va="top", ha="right", color="grey")


def _trajectory_axes(fig, spec, run, title):
    q, target, dim = run["q"], run["target"], int(run["dim"])
    n = q.shape[1]
    if dim == 3:
        ax = fig.add_subplot(spec, projection="3d")
        for i in range(n):
            ax.plot(q[:, i, 0], q[:, i, 1], q[:, i, 2], color=ROBOT_CMAP(i % 10), lw=1, label=f"robot {i}")
            ax.scatter(*q[-1, i], color=ROBOT_CMAP(i % 10), s=15)
        ax.plot(target[:, 0], target[:, 1], target[:, 2], "k--", lw=1.2, label="target")
        for o in run["obstacles"][-1] if run["obstacles"].shape[1] else []:
            ax.scatter(*o, color="grey", s=60, marker="o")
        ax.set_zlabel("z (m)")
    else:
        ax = fig.add_subplot(spec)
        for i in range(n):
            ax.plot(q[:, i, 0], q[:, i, 1], color=ROBOT_CMAP(i % 10), lw=1, label=f"robot {i}")
            ax.plot(*q[-1, i], "o", color=ROBOT_CMAP(i % 10), ms=4)
        ax.plot(target[:, 0], target[:, 1], "k--", lw=1.2, label="target")
        ring = np.linspace(0, 2 * np.pi, 100)
        ax.plot(target[-1, 0] + float(run["R"]) * np.cos(ring), target[-1, 1] + float(run["R"]) * np.sin(ring),
                ":", color="grey", lw=1)
        for o in run["obstacles"][-1] if run["obstacles"].shape[1] else []:
            ax.add_patch(plt.Circle(o, float(run["d"]), color="grey", alpha=0.25))
        ax.set_aspect("equal", adjustable="datalim")
    if "collision_q" in run:  # the first time two robots' bodies overlapped
        i, j = (int(k) for k in run["collision_pair"])
        where = np.asarray(run["collision_q"])
        ax.plot(*where.T, "x", color="red", ms=8, mew=2, ls="none",
                label=f"robots {i} and {j} collide, t = {float(run['collision_t']):.1f} s")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title)
    ax.legend(fontsize=6, loc="best")
    return ax


def _positive(values: np.ndarray) -> np.ndarray:
    """values with the non-positive ones (which a log axis cannot show) as NaN."""
    return np.where(values > 0, values, np.nan)


PLAIN = FuncFormatter(lambda v, _: f"{v:g}")  # 0.3 and 1e-05, not 3 × 10⁻¹ and 10⁻⁵


def _plain_log_labels(ax, axis=None, limits=None) -> None:
    """Tick labels of a log axis (default: ax's y axis) as plain numbers; within about a decade the minor ticks
    (2, 3, … 9 × 10^k) are labelled, beyond none of them."""
    axis = ax.yaxis if axis is None else axis
    low, high = ax.get_ylim() if limits is None else limits
    axis.set_major_formatter(PLAIN)
    axis.set_minor_formatter(PLAIN if 0 < low and high / low < 30 else NullFormatter())


def _final_window(ax, t) -> None:
    """Shade the final window (core.metrics.final_window_length), over which the verdict's means are taken."""
    t = np.asarray(t, dtype=float)
    if len(t) > 1 and np.isfinite(t[[0, -1]]).all():
        end = float(t[-1])
        ax.axvspan(max(float(t[0]), end - final_window_length(end - float(t[0]))), end, color="0.85", zorder=0,
                   label="final window")


def _time_panel(ax, t, values, what, ylabel):
    """One line per robot (colours as in the trajectories' legend) or, for what="ring edge", per ring edge
    (its own legend), on a log axis; the final window shaded."""
    zeros = bool(np.any(values <= 0))
    for i in range(values.shape[1]):
        ax.semilogy(t, _positive(values[:, i]), color=ROBOT_CMAP(i % 10), lw=0.9, label=f"{what} {i}")
    _final_window(ax, t)
    _plain_log_labels(ax)
    ax.set_xlabel("t (s)")
    ax.set_ylabel(ylabel)
    if zeros:
        ax.set_title("exact zeros not drawn", fontsize=7)
    ax.legend(fontsize=6, ncol=2, loc="upper right")


def _force_panel(ax, t, tau, ctrlrange, title: str, axes=None, legend: bool = True, inset: bool = False):
    """Commanded forces against the actuators' range: colour = robot; with ``axes`` one axis (a one-index list),
    else every axis, line style = axis. ``inset``: the final window again in an inset on its own scale (the
    steady-state forces, a few newtons under a ±100 N range)."""
    axes = list(range(tau.shape[2])) if axes is None else list(axes)
    styles = {a: AXIS_STYLES[a] if len(axes) > 1 else "-" for a in axes}

    def draw(target, keep=slice(None)):
        for i in range(tau.shape[1]):
            for a in axes:
                target.plot(t[keep], tau[keep, i, a], color=ROBOT_CMAP(i % 10), lw=0.7, ls=styles[a],
                            label=f"robot {i}" if a == axes[0] else None)

    draw(ax)
    for k, bound in enumerate(np.asarray(ctrlrange, dtype=float)):
        ax.axhline(bound, color="k", lw=0.8, ls=(0, (4, 2)), label="ctrlrange" if k == 0 else None)
    if len(axes) > 1:
        for a in axes:  # the line styles' key
            ax.plot([], [], color="grey", lw=0.7, ls=styles[a], label=f"axis {'xyz'[a]}")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("commanded force τ (N)" if len(axes) > 1 else f"commanded force τ_{'xyz'[axes[0]]} (N)")
    ax.set_title(title, fontsize=8)
    if inset and len(t) > 1:
        start = float(t[-1]) - final_window_length(float(t[-1] - t[0]))
        zoom = ax.inset_axes([0.42, 0.58, 0.55, 0.32])
        keep = t >= start
        draw(zoom, keep)
        values = tau[keep][..., axes]
        if np.isfinite(values).any():  # at least 2 % of the range tall: no micro-newton wiggles blown up
            low, high = float(np.nanmin(values)), float(np.nanmax(values))
            half = 0.55 * max(high - low, 0.02 * float(np.max(np.abs(ctrlrange))))
            zoom.set_ylim((low + high) / 2 - half, (low + high) / 2 + half)
        zoom.ticklabel_format(axis="y", useOffset=False)
        zoom.set_title(f"final window, {start:.4g}–{float(t[-1]):.4g} s (N)", fontsize=6, pad=2)
        zoom.tick_params(labelsize=5, pad=1)
    if legend:
        ax.legend(fontsize=6, ncol=2, loc="lower right")


def run_figure(data: dict, scenario: str, controller: str, path: Path) -> Path:
    """Seven panels for one scenario and controller (first seed), from its figure data."""
    t = data["env_t"]
    fig = plt.figure(figsize=(17, 7.5))
    grid = fig.add_gridspec(2, 4, **MARGINS)
    _trajectory_axes(fig, grid[:, 0], data, "trajectories")
    panels = [(grid[0, 1], "spacing", "spacing error |edge − l| (m)", "ring edge"),
              (grid[0, 2], "radius", "radius error |‖q_i − q_t‖ − R| (m)", "robot"),
              (grid[0, 3], "tracking", "position tracking error ‖e‖ (m)", "robot"),
              (grid[1, 1], "velocity", "velocity tracking error ‖ė‖ (m/s)", "robot")]
    for spec, key, ylabel, what in panels:
        ax = fig.add_subplot(spec)
        _time_panel(ax, t, data[f"env_{key}"], what, ylabel)
        _mark_faults(ax, data)
    ax = fig.add_subplot(grid[1, 2])
    _mark_faults(ax, data)
    _force_panel(ax, t, data["env_tau"], data["ctrlrange"], "commanded forces, whole run", inset=True)
    ax = fig.add_subplot(grid[1, 3])
    _force_panel(ax, data["head_t"], data["head_tau"], data["ctrlrange"], f"commanded forces, first {HEAD_SECONDS:g} s",
                 legend=False)
    fig.suptitle(f"{scenario}, controller {controller}: trajectories, errors (log scale; grey: the final window "
                 "the verdict judges) and commanded forces, first seed; colour = robot; each line the min/max of "
                 "its samples per pixel", fontsize=10)
    return _save(fig, path)


def comparison_figure(runs: dict, scenario: str, path: Path) -> Path:
    """The controllers side by side: the worst robot's errors at each time and the largest force, on log axes
    (the final window shaded)."""
    fig, axes = plt.subplots(2, 2, figsize=(12, 7.5), gridspec_kw=MARGINS)
    names = list(runs)
    zeros = set()
    for name, data in runs.items():
        t, style = data["env_t"], controller_style(name, names)
        for ax, key in zip(axes.flat, ("worst_tracking", "worst_radius", "worst_spacing", "peak_tau")):
            values = data[f"env_{key}"]
            if np.any(values <= 0):
                zeros.add(name)
            ax.semilogy(t, _positive(values), lw=1, label=name, **style)
    labels = [("max_i ‖e_i‖ (m)", "position tracking error of the worst robot"),
              ("max_i |‖q_i − q_t‖ − R| (m)", "radius error of the worst robot"),
              ("max_j |edge_j − l| (m)", "spacing error of the worst ring edge"),
              ("max |τ| (N)", "largest commanded force of any robot and axis")]
    first = next(iter(runs.values()))
    for ax, (ylabel, title) in zip(axes.flat, labels):
        _final_window(ax, first["env_t"])
        _plain_log_labels(ax)
        ax.set_xlabel("t (s)")
        ax.set_ylabel(ylabel)
        ax.set_title(title, fontsize=9)
        _mark_faults(ax, first)
    axes[1, 1].axhline(float(np.max(np.abs(first["ctrlrange"]))), color="k", lw=0.8, ls=(0, (4, 2)),
                       label="actuator bound")
    axes[0, 0].legend(fontsize=8)
    axes[1, 1].legend(fontsize=7)
    note = f"; exact zeros not drawn ({', '.join(sorted(zeros))})" if zeros else ""
    fig.suptitle(f"{scenario}: how each controller's errors and largest force evolve (first seed; log scale; "
                 f"grey: the final window){note}", fontsize=10)
    return _save(fig, path)


def forces_figure(runs: dict, scenario: str, path: Path, names=("irpd_smc", "rpd_smc")) -> Path:
    """Commanded forces of two controllers against ctrlrange (the paper's Figs. 7–8): a row per axis, for each
    controller a column over the whole run and one over its first seconds; colour = robot (the legend)."""
    dim = int(runs[names[0]]["dim"])
    fig, axes = plt.subplots(dim, 2 * len(names), figsize=(4.2 * len(names) * 2, 2.6 * dim + 1.2), sharey="row",
                             squeeze=False, gridspec_kw=MARGINS | {"top": 0.86})
    for col, name in enumerate(names):
        data = runs[name]
        peak = float(data["torque_peak"]) if "torque_peak" in data else float(np.nanmax(data["env_peak_tau"]))
        for a in range(dim):
            for k, (t, tau, span) in enumerate(((data["env_t"], data["env_tau"], "whole run"),
                                                (data["head_t"], data["head_tau"], f"first {HEAD_SECONDS:g} s"))):
                ax = axes[a, 2 * col + k]
                _force_panel(ax, t, tau, data["ctrlrange"], f"{name}, axis {'xyz'[a]}, {span}", axes=[a],
                             legend=(col, k) == (0, 0), inset=k == 0)
                ax.title.set_color(controller_colour(name))
        axes[0, 2 * col].set_title(f"{name}, axis x, whole run (peak |τ| {peak:.1f} N)", fontsize=8,
                                   color=controller_colour(name))
    fig.suptitle(f"{scenario}: commanded forces of {' and '.join(names)} per axis against the actuators' range "
                 "(first seed; colour = robot; dashed: ctrlrange)", fontsize=10)
    return _save(fig, path)


def obstacle_figure(runs: dict, scenario: str, path: Path) -> Path:
    """The closest robot's distance to an obstacle against the safety distance d (paper Fig. 10)."""
    fig, ax = plt.subplots(figsize=(8, 4.2), gridspec_kw=MARGINS_ONE)
    names = list(runs)
    d = None
    for name, data in runs.items():
        ax.plot(data["env_t"], data["env_clearance"], lw=1, label=name, **controller_style(name, names))
        d = float(data["d"])
    ax.axhline(d, color="k", ls="--", lw=1, label="d")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("closest robot's distance to an obstacle (m)")
    ax.legend(fontsize=8)
    ax.set_title(f"{scenario}: obstacle clearance (first seed)")
    return _save(fig, path)


def sweep_figure(rows, scenario: str, key: str, path: Path) -> Path:
    """Each metric's mean over seeds against the swept value, one line per controller, for one scenario."""
    rows = [r for r in rows if r["scenario"] == scenario]
    names = sorted({r["controller"] for r in rows})
    fig, axes = plt.subplots(2, 3, figsize=(13, 7), gridspec_kw=MARGINS)
    for ax, metric in zip(axes.flat, SWEEP_METRICS):
        for name in names:
            pts: dict = {}
            for r in rows:
                if r["controller"] == name and r["status"] != "error" and r.get(metric) is not None:
                    pts.setdefault(r[key], []).append(float(r[metric]))
            if not pts:
                continue
            try:
                xs = sorted(pts, key=float)
                xv = [float(x) for x in xs]
            except (TypeError, ValueError):
                xs = sorted(pts, key=str)
                xv = list(range(len(xs)))
                ax.set_xticks(xv, [str(x) for x in xs])
            style = controller_style(name, names) | {"markevery": None}
            ax.plot(xv, [np.mean(pts[x]) for x in xs], label=name, **style)
        ax.set_xlabel(key)
        unit = METRIC_UNITS.get(metric, "")
        ax.set_ylabel(f"{metric} ({unit})" if unit and unit != "1" else f"{metric} (share)" if unit else metric)
    axes.flat[0].legend(fontsize=8)
    fig.suptitle(f"{scenario}: each metric against {key} (each point the mean over seeds)")
    return _save(fig, path)


def scenario_figures(runs: dict, tag: str, fig_dir: Path) -> list[Path]:
    """The figures that compare a scenario variant's controllers (runs: controller → figure data)."""
    paths = [comparison_figure(runs, tag, fig_dir / f"{tag}__comparison.png")]
    if "irpd_smc" in runs and "rpd_smc" in runs:
        paths.append(forces_figure(runs, tag, fig_dir / f"{tag}__forces_irpd_vs_rpd.png"))
    if any(np.asarray(r["obstacles"]).shape[1] for r in runs.values()):
        paths.append(obstacle_figure(runs, tag, fig_dir / f"{tag}__obstacle_distance.png"))
    return paths


def leaderboard_figure(scenarios, controllers, rates, suite: str, path: Path) -> Path:
    """The success rate of each scenario (rows) × controller (columns), 0 red to 1 green (its colour bar), the
    share written in each cell ("—" where not run)."""
    grid = np.array([[np.nan if r is None else r for r in line] for line in rates], dtype=float)
    labels = 0.3 + 0.065 * max(map(len, scenarios))  # inches for the scenario names (8 pt)
    width = labels + 1.4 + 0.9 * len(controllers)
    fig, ax = plt.subplots(figsize=(width, 1.4 + 0.42 * len(scenarios)))
    fig.subplots_adjust(left=labels / width, right=1 - 1.1 / width, bottom=0.3, top=0.86)
    image = ax.imshow(np.ma.masked_invalid(grid), cmap="RdYlGn", vmin=0.0, vmax=1.0, aspect="auto")
    for i in range(len(scenarios)):
        for j in range(len(controllers)):
            ax.text(j, i, "—" if np.isnan(grid[i, j]) else f"{grid[i, j]:.0%}", ha="center", va="center", fontsize=8)
    ax.set_xticks(range(len(controllers)), controllers, rotation=40, ha="right", fontsize=8)
    ax.set_yticks(range(len(scenarios)), scenarios, fontsize=8)
    bar = fig.colorbar(image, ax=ax, fraction=0.05, pad=0.02)
    bar.set_label("share of runs that did the task", fontsize=8)
    bar.ax.tick_params(labelsize=7)
    ax.set_title(f"suite {suite}: share of each scenario's runs that did the task,\nper controller", fontsize=9)
    return _save(fig, path)


TRACKING_TERM_LABEL = "tracking term: tracking_final [m] / success.tracking [m]"
EFFORT_TERM_LABEL = f"effort term: torque_peak [N] / actuator bound [N] + {SATURATION_WEIGHT:g} × saturation_fraction"


def pareto_figure(board, suite: str, path: Path) -> Path:
    """A suite's controllers (bench.leaderboard's entries): the median tracking term against the median effort
    term of their runs' costs, one marker per controller (its rank and success rate in the legend), the Pareto
    front (the controllers no other is lower than on both) as a staircase, and the lines where each term is 1
    (the tracking error at the tolerance, a commanded peak at the actuators' bound). Log axes where every value
    is positive."""
    fig, ax = plt.subplots(figsize=(9.5, 5.2))
    fig.subplots_adjust(left=0.1, right=0.64, bottom=0.12, top=0.88)
    names = [e["controller"] for e in board]
    drawn = [e for e in board if e["median_tracking_term"] is not None and e["median_effort_term"] is not None]
    for e in drawn:
        style = controller_style(e["controller"], names)
        ax.plot(e["median_tracking_term"], e["median_effort_term"], ls="none", marker=style["marker"], ms=8,
                color=style["color"], label=f"{e['rank']}. {e['controller']} ({e['success_rate']:.0%} success)")
        ax.annotate(str(e["rank"]), (e["median_tracking_term"], e["median_effort_term"]), xytext=(5, 4),
                    textcoords="offset points", fontsize=8)
    front = pareto_front(board)
    if front:
        xs = [e["median_tracking_term"] for e in front]
        ys = [e["median_effort_term"] for e in front]
        ax.step(xs, ys, where="post", color="k", lw=1.2, label="Pareto front: no controller lower on both")
    ax.axvline(1.0, color="grey", ls=":", lw=1, label="tracking error at the tolerance")
    ax.axhline(1.0, color="grey", ls="--", lw=1, label="commanded peak at the actuators' bound")
    values = [v for e in drawn for v in (e["median_tracking_term"], e["median_effort_term"])]
    if values and min(values) > 0:
        ax.set_xscale("log")
        ax.set_yscale("log")
        _plain_log_labels(ax, ax.xaxis, ax.get_xlim())
        _plain_log_labels(ax, ax.yaxis, ax.get_ylim())
    if not drawn:
        ax.text(0.5, 0.5, "no run has tracking_final, torque_peak and saturation_fraction", ha="center",
                transform=ax.transAxes)
    ax.set_xlabel(TRACKING_TERM_LABEL, fontsize=8)
    ax.set_ylabel(EFFORT_TERM_LABEL, fontsize=8)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0), title="rank. controller", title_fontsize=7)
    ax.set_title(f"suite {suite}: tracking against effort per controller\n(medians over its runs; lower left is "
                 "better; equal success ranks by the sum of the two terms)", fontsize=9)
    return _save(fig, path)


def unit_figure_path(fig_dir: Path, unit) -> Path:
    return fig_dir / f"{unit.slug}.png"


def bench_figures(out: Path, units, rows, grid_keys, drawn=None) -> dict[str, list[Path]]:
    """All figures of a bench from each unit's saved figure data: tag → its figure files (the per-unit
    figures the workers drew, ``drawn``: unit slug → path, are not drawn again)."""
    fig_dir = out / "figures"
    drawn = drawn or {}
    by_tag: dict = {}
    for u in units:
        f = out / "trajectories" / f"{u.slug}.npz"
        if f.exists():
            with np.load(f) as z:
                by_tag.setdefault(figure_tag(u.name, u.grid), {})[u] = {k: z[k] for k in z.files}
    groups: dict = {}
    for tag, runs in by_tag.items():
        paths = groups.setdefault(tag, [])
        for u, data in runs.items():
            path = drawn.get(u.slug)
            paths.append(path if path is not None and path.exists()
                         else run_figure(data, tag, u.controller, unit_figure_path(fig_dir, u)))
        paths += scenario_figures({u.controller: data for u, data in runs.items()}, tag, fig_dir)
    for name in sorted({u.name for u in units}):
        for key in grid_keys:
            groups.setdefault(f"sweep__{safe_name(name)}", []).append(
                sweep_figure(rows, name, key, fig_dir / f"sweep__{safe_name(name)}__{safe_name(key)}.png"))
    return groups
