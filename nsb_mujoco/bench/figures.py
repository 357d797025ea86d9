"""Benchmark figures (matplotlib, PNG): one consistent colour per controller across all figures.

* ``{scenario}__{controller}.png``: trajectories, adjacent distances against l, distances to
  the target against R, position and velocity tracking errors, commanded forces;
* ``{scenario}__comparison.png``: the controllers side by side;
* ``{scenario}__forces_irpd_vs_rpd.png``: commanded forces of IRPD-SMC and RPD-SMC (paper Figs. 7–8);
* ``{scenario}__obstacle_distance.png``: distance to the obstacle against d (paper Fig. 10);
* ``sweep__{key}.png``: each metric against a swept scenario value.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..core.metrics import error_series  # noqa: E402
from .plan import figure_tag  # noqa: E402

CONTROLLER_COLOURS = {"irpd_smc": "#d62728", "rpd_smc": "#ff7f0e", "pd_smc": "#1f77b4",
                      "apd_smc": "#2ca02c", "asmc": "#9467bd"}
_EXTRA = ["#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf"]
ROBOT_CMAP = plt.get_cmap("tab10")
SWEEP_METRICS = ("tracking_final", "spacing_error_final", "radius_error_final", "torque_peak",
                 "saturation_fraction", "control_variation")


def controller_colour(name: str, others=()) -> str:
    if name in CONTROLLER_COLOURS:
        return CONTROLLER_COLOURS[name]
    extra = sorted(n for n in others if n not in CONTROLLER_COLOURS)
    return _EXTRA[extra.index(name) % len(_EXTRA)] if name in extra else _EXTRA[0]


def _save(fig, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _rings(run):
    """[(from time, ring order, l)]: the scenario's ring, then one per robot-lost fault (``ring_t``)."""
    rings = [(-np.inf, np.asarray(run["ring_order"]), float(run["l"]))]
    for t, order, l in zip(run.get("ring_t", ()), run.get("ring_orders", ()), run.get("ring_l", ())):
        rings.append((float(t), order[order >= 0], float(l)))
    return rings


def series(run) -> dict:
    """The per-step errors of a logged run (core.metrics.error_series: tracking, velocity, radius, spacing (T, n),
    clearance (T,)), over the ring in effect at each time; after a robot is lost its entries are NaN."""
    rings = _rings(run)
    if len(rings) == 1:
        return error_series(run, R=float(run["R"]), l=rings[0][2], order=rings[0][1])
    t = run["t"]
    out = None
    for (since, order, l), (until, _, _) in zip(rings, rings[1:] + [(np.inf, None, None)]):
        now = (t >= since) & (t < until)
        part = error_series({key: run[key][now] for key in ("q", "qdot", "q_d", "qdot_d", "target", "obstacles")},
                            R=float(run["R"]), l=l, order=order)
        if out is None:
            out = {key: np.full((len(t),) + value.shape[1:], np.nan) for key, value in part.items()}
        gone = np.setdiff1d(np.arange(run["q"].shape[1]), order)
        for key, value in part.items():
            out[key][now] = value
            if value.ndim == 2 and key != "spacing":
                out[key][np.ix_(now, gone)] = np.nan
        out["spacing"][np.ix_(now, np.arange(len(order), run["q"].shape[1]))] = np.nan
    return out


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
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title)
    ax.legend(fontsize=6, loc="best")
    return ax


def run_figure(run: dict, scenario: str, controller: str, path: Path) -> Path:
    """Six panels for one scenario and controller (first seed)."""
    t = run["t"]
    errors = series(run)
    n = errors["tracking"].shape[1]
    fig = plt.figure(figsize=(13, 7.5))
    grid = fig.add_gridspec(2, 3)
    _trajectory_axes(fig, grid[0, 0], run, "trajectories")
    panels = [
        (grid[0, 1], errors["spacing"], "spacing error |edge − l| (m)", "ring edge"),
        (grid[0, 2], errors["radius"], "radius error |‖q_i − q_t‖ − R| (m)", "robot"),
        (grid[1, 0], errors["tracking"], "position tracking error ‖e‖ (m)", "robot"),
        (grid[1, 1], errors["velocity"], "velocity tracking error ‖ė‖ (m/s)", "robot"),
    ]
    for spec, values, ylabel, what in panels:
        ax = fig.add_subplot(spec)
        for i in range(n):
            ax.plot(t, values[:, i], color=ROBOT_CMAP(i % 10), lw=0.9, label=f"{what} {i}")
        _mark_faults(ax, run)
        ax.set_xlabel("t (s)")
        ax.set_ylabel(ylabel)
        ax.legend(fontsize=6, ncol=2)
    ax = fig.add_subplot(grid[1, 2])
    _mark_faults(ax, run)
    tau = run["tau_cmd"]
    for i in range(n):
        for a in range(tau.shape[2]):
            ax.plot(t, tau[:, i, a], color=ROBOT_CMAP(i % 10), lw=0.7, ls=["-", "--", ":"][a])
    ax.set_xlabel("t (s)")
    ax.set_ylabel("commanded force τ (N)")
    ax.set_title("line style: axis x, y, z", fontsize=8)
    fig.suptitle(f"{scenario} · {controller}")
    fig.tight_layout()
    return _save(fig, path)


def comparison_figure(runs: dict, scenario: str, path: Path) -> Path:
    """The controllers side by side: worst-robot errors and the largest force over time."""
    fig, axes = plt.subplots(2, 2, figsize=(12, 7.5))
    names = list(runs)
    for name, run in runs.items():
        t = run["t"]
        errors = series(run)
        colour = controller_colour(name, names)
        axes[0, 0].semilogy(t, np.maximum(np.nanmax(errors["tracking"], axis=1), 1e-6), color=colour, lw=1, label=name)
        axes[0, 1].semilogy(t, np.maximum(np.nanmax(errors["radius"], axis=1), 1e-6), color=colour, lw=1)
        axes[1, 0].semilogy(t, np.maximum(np.nanmax(errors["spacing"], axis=1), 1e-6), color=colour, lw=1)
        axes[1, 1].plot(t, np.abs(run["tau_cmd"]).max(axis=(1, 2)), color=colour, lw=1)
    labels = [("max ‖e_i‖ (m)", "position tracking error"), ("max |‖q_i − q_t‖ − R| (m)", "radius error"),
              ("max |edge − l| (m)", "spacing error"), ("max |τ| (N)", "largest commanded force")]
    for ax, (ylabel, title) in zip(axes.flat, labels):
        ax.set_xlabel("t (s)")
        ax.set_ylabel(ylabel)
        ax.set_title(title, fontsize=9)
    axes[0, 0].legend(fontsize=8)
    for ax in axes.flat:
        _mark_faults(ax, next(iter(runs.values())))
    fig.suptitle(f"{scenario}: controllers compared (first seed)")
    fig.tight_layout()
    return _save(fig, path)


def forces_figure(runs: dict, scenario: str, path: Path, names=("irpd_smc", "rpd_smc")) -> Path:
    """Commanded forces of two controllers on a shared axis (the paper's Figs. 7–8)."""
    fig, axes = plt.subplots(1, len(names), figsize=(12, 4.2), sharey=True)
    for ax, name in zip(np.atleast_1d(axes), names):
        run = runs[name]
        tau, t = run["tau_cmd"], run["t"]
        for i in range(tau.shape[1]):
            for a in range(tau.shape[2]):
                ax.plot(t, tau[:, i, a], color=ROBOT_CMAP(i % 10), lw=0.7, ls=["-", "--", ":"][a])
        ax.set_title(f"{name}: peak {np.abs(tau).max():.1f} N", color=controller_colour(name))
        ax.set_xlabel("t (s)")
    np.atleast_1d(axes)[0].set_ylabel("commanded force τ (N), colour = robot, style = axis")
    fig.suptitle(f"{scenario}: commanded forces")
    fig.tight_layout()
    return _save(fig, path)


def obstacle_figure(runs: dict, scenario: str, path: Path) -> Path:
    """Each robot's distance to the nearest obstacle against the safety distance d (paper Fig. 10)."""
    fig, ax = plt.subplots(figsize=(8, 4.2))
    names = list(runs)
    d = None
    for name, run in runs.items():
        ax.plot(run["t"], series(run)["clearance"], color=controller_colour(name, names), lw=1,
                label=f"{name} (closest robot)")
        d = float(run["d"])
    ax.axhline(d, color="k", ls="--", lw=1, label="d")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("distance to obstacle (m)")
    ax.legend(fontsize=8)
    ax.set_title(f"{scenario}: obstacle clearance")
    fig.tight_layout()
    return _save(fig, path)


def sweep_figure(rows, key: str, path: Path) -> Path:
    """Each metric's mean over seeds against the swept value, one line per controller."""
    names = sorted({r["controller"] for r in rows})
    fig, axes = plt.subplots(2, 3, figsize=(13, 7))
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
            ax.plot(xv, [np.mean(pts[x]) for x in xs], "o-", color=controller_colour(name, names), label=name)
        ax.set_xlabel(key)
        ax.set_ylabel(metric)
    axes.flat[0].legend(fontsize=8)
    fig.suptitle(f"metrics against {key} (mean over seeds and scenarios)")
    fig.tight_layout()
    return _save(fig, path)


def bench_figures(out: Path, units, rows, grid_keys) -> list[Path]:
    """All figures of a bench, from the first seed's saved trajectory of each unit."""
    fig_dir = out / "figures"
    paths = []
    by_scenario: dict = {}
    for u in units:
        f = out / "trajectories" / f"{u.slug}.npz"
        if f.exists():
            by_scenario.setdefault((u.name, u.grid), {})[u.controller] = dict(np.load(f))
    for (name, grid), runs in by_scenario.items():
        tag = figure_tag(name, grid)
        for controller, run in runs.items():
            paths.append(run_figure(run, tag, controller, fig_dir / f"{tag}__{controller.replace(':', '-')}.png"))
        paths.append(comparison_figure(runs, tag, fig_dir / f"{tag}__comparison.png"))
        if "irpd_smc" in runs and "rpd_smc" in runs:
            paths.append(forces_figure(runs, tag, fig_dir / f"{tag}__forces_irpd_vs_rpd.png"))
        if any(r["obstacles"].shape[1] for r in runs.values()):
            paths.append(obstacle_figure(runs, tag, fig_dir / f"{tag}__obstacle_distance.png"))
    for key in grid_keys:
        paths.append(sweep_figure(rows, key, fig_dir / f"sweep__{key}.png"))
    return paths
