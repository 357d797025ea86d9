"""Benchmark figures (matplotlib, PNG): one consistent colour and line style per controller.

Drawn from each run's figure data (:mod:`.figure_data`: min/max envelopes of the full log, so no
spike is hidden and a panel costs the same whatever the run's length):

* ``{scenario}__{controller}.png``: trajectories, spacing and radius errors, position and velocity
  tracking errors, commanded forces against ``ctrlrange`` over the run and over its first seconds;
* ``{scenario}__comparison.png``: the controllers side by side (worst robot at each time);
* ``{scenario}__forces_irpd_vs_rpd.png``: commanded forces of IRPD-SMC and RPD-SMC (paper Figs. 7–8);
* ``{scenario}__obstacle_distance.png``: distance to the obstacle against d (paper Fig. 10);
* ``sweep__{scenario}__{key}.png``: each metric against a swept scenario value;
* ``leaderboard__{suite}.png``: a suite's success rate per scenario × controller (a heat map).

File names hold only ``[a-z0-9_.-]``.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..core.metrics import SWEEP_METRICS  # noqa: E402
from ..files import atomic_write  # noqa: E402
from .figure_data import HEAD_SECONDS  # noqa: E402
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


def axis_names(dim: int) -> str:
    return "x, y, z"[:3 * dim - 2]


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


def _time_panel(ax, t, values, what, ylabel):
    """One line per robot (colours as in the trajectories' legend) or, for what="ring edge", per ring edge
    (its own legend)."""
    for i in range(values.shape[1]):
        ax.plot(t, values[:, i], color=ROBOT_CMAP(i % 10), lw=0.9, label=f"{what} {i}")
    ax.set_xlabel("t (s)")
    ax.set_ylabel(ylabel)
    if what != "robot":
        ax.legend(fontsize=6, ncol=2)


def _force_panel(ax, t, tau, ctrlrange, dim: int, title: str):
    """Commanded forces (colour = robot, line style = axis) against the actuators' range."""
    for i in range(tau.shape[1]):
        for a in range(tau.shape[2]):
            ax.plot(t, tau[:, i, a], color=ROBOT_CMAP(i % 10), lw=0.7, ls=AXIS_STYLES[a])
    for bound in np.asarray(ctrlrange, dtype=float):
        ax.axhline(bound, color="k", lw=0.8, ls=(0, (4, 2)))
    ax.set_xlabel("t (s)")
    ax.set_ylabel("commanded force τ (N)")
    ax.set_title(f"{title}; line style: axis {axis_names(dim)}; dashed black: ctrlrange", fontsize=8)


def run_figure(data: dict, scenario: str, controller: str, path: Path) -> Path:
    """Seven panels for one scenario and controller (first seed), from its figure data."""
    t = data["env_t"]
    dim = int(data["dim"])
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
    _force_panel(ax, t, data["env_tau"], data["ctrlrange"], dim, "whole run")
    ax = fig.add_subplot(grid[1, 3])
    _force_panel(ax, data["head_t"], data["head_tau"], data["ctrlrange"], dim, f"first {HEAD_SECONDS:g} s")
    fig.suptitle(f"{scenario} · {controller} (first seed; colour = robot as in the trajectories; each line the "
                 "min/max of its samples per pixel)")
    return _save(fig, path)


def _positive(values: np.ndarray) -> np.ndarray:
    """values with the non-positive ones (which a log axis cannot show) as NaN."""
    return np.where(values > 0, values, np.nan)


def comparison_figure(runs: dict, scenario: str, path: Path) -> Path:
    """The controllers side by side: the worst robot's errors at each time and the largest force."""
    fig, axes = plt.subplots(2, 2, figsize=(12, 7.5), gridspec_kw=MARGINS)
    names = list(runs)
    zeros = set()
    for name, data in runs.items():
        t, style = data["env_t"], controller_style(name, names)
        for ax, key in zip(axes.flat[:3], ("worst_tracking", "worst_radius", "worst_spacing")):
            values = data[f"env_{key}"]
            if np.any(values <= 0):
                zeros.add(name)
            ax.semilogy(t, _positive(values), lw=1, label=name, **style)
        axes[1, 1].plot(t, data["env_peak_tau"], lw=1, label=name, **style)
    labels = [("max_i ‖e_i‖ (m)", "position tracking error, worst robot"),
              ("max_i |‖q_i − q_t‖ − R| (m)", "radius error, worst robot"),
              ("max_j |edge_j − l| (m)", "spacing error, worst ring edge"),
              ("max |τ| (N)", "largest commanded force")]
    for ax, (ylabel, title) in zip(axes.flat, labels):
        ax.set_xlabel("t (s)")
        ax.set_ylabel(ylabel)
        ax.set_title(title, fontsize=9)
        _mark_faults(ax, next(iter(runs.values())))
    axes[0, 0].legend(fontsize=8)
    note = f"; exact zeros not drawn ({', '.join(sorted(zeros))})" if zeros else ""
    fig.suptitle(f"{scenario}: controllers compared (first seed){note}")
    return _save(fig, path)


def forces_figure(runs: dict, scenario: str, path: Path, names=("irpd_smc", "rpd_smc")) -> Path:
    """Commanded forces of two controllers against ctrlrange, over the run and its first seconds (the
    paper's Figs. 7–8)."""
    fig, axes = plt.subplots(2, len(names), figsize=(12, 7.5), sharey="row", gridspec_kw=MARGINS)
    for col, name in enumerate(names):
        data = runs[name]
        dim = int(data["dim"])
        peak = float(data["torque_peak"]) if "torque_peak" in data else float(np.nanmax(data["env_peak_tau"]))
        _force_panel(axes[0, col], data["env_t"], data["env_tau"], data["ctrlrange"], dim, "whole run")
        _force_panel(axes[1, col], data["head_t"], data["head_tau"], data["ctrlrange"], dim,
                     f"first {HEAD_SECONDS:g} s")
        axes[0, col].set_title(f"{name}: peak {peak:.1f} N", color=controller_colour(name))
    fig.suptitle(f"{scenario}: commanded forces (colour = robot, line style = axis {axis_names(dim)})")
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
        ax.set_ylabel(metric)
    axes.flat[0].legend(fontsize=8)
    fig.suptitle(f"{scenario}: metrics against {key} (each point the mean over seeds)")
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
    """The success rate of each scenario (rows) × controller (columns), 0 red to 1 green, the share written in
    each cell ("—" where not run)."""
    grid = np.array([[np.nan if r is None else r for r in line] for line in rates], dtype=float)
    fig, ax = plt.subplots(figsize=(1.6 + 0.9 * len(controllers), 1.2 + 0.42 * len(scenarios)))
    fig.subplots_adjust(left=min(0.5, 0.25 + 0.012 * max(map(len, scenarios))), right=0.98, bottom=0.3, top=0.9)
    ax.imshow(np.ma.masked_invalid(grid), cmap="RdYlGn", vmin=0.0, vmax=1.0, aspect="auto")
    for i in range(len(scenarios)):
        for j in range(len(controllers)):
            ax.text(j, i, "—" if np.isnan(grid[i, j]) else f"{grid[i, j]:.0%}", ha="center", va="center", fontsize=8)
    ax.set_xticks(range(len(controllers)), controllers, rotation=40, ha="right", fontsize=8)
    ax.set_yticks(range(len(scenarios)), scenarios, fontsize=8)
    ax.set_title(f"suite {suite}: share of runs that did the task", fontsize=10)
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
