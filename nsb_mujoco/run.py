"""One closed-loop run end to end: simulate, compute metrics, save metrics.json and trajectory.npz, and read
them back (load_saved_run)."""

from __future__ import annotations

import json
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from . import __version__
from .errors import ScenarioError
from .files import atomic_write, json_text
from .core.metrics import METRIC_KEYS
from .sim import PER_RUN_KEYS, Trajectory, simulate, trajectory_metrics


@dataclass
class RunResult:
    scenario: object
    trajectory: Trajectory
    metrics: dict  # the metrics (core.metrics.METRIC_KEYS) plus the run's description

    def save(self, out_dir) -> tuple[Path, Path]:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        metrics_path, traj_path = out / "metrics.json", out / "trajectory.npz"
        atomic_write(metrics_path, lambda f: f.write(json_text(self.metrics)))  # strict JSON: non-finite → null
        atomic_write(traj_path, lambda f: np.savez(f, **self.trajectory_arrays()))
        return metrics_path, traj_path

    def trajectory_arrays(self) -> dict:
        """The logged arrays of the single run (batch axis dropped), and the task constants."""
        row = self.trajectory.row(0)
        sc = self.scenario
        arrays = {key: row[key] for key in ("t", *PER_RUN_KEYS, "target", "obstacles")}
        arrays.update(R=np.float64(sc.outer.R), l=np.float64(sc.outer.l),
                      d=np.float64(sc.outer.d), ctrlrange=sc.ctrlrange, dim=np.int64(sc.dim),
                      log_every=np.int64(self.trajectory.log_every))
        arrays.update(self.trajectory.ring_arrays(0))
        return arrays


def simulate_controller(scenario, controller: str, seeds=None, duration=None, progress=None, **options) -> Trajectory:
    """The runs of any controller name: ``sim.simulate``, or for a saved policy (``policy:PATH``)
    ``envs.learned.simulate_policy`` (its env on ``scenario``, the same Trajectory and metrics)."""
    from .envs.learned import is_policy

    if is_policy(controller):
        from .envs.learned import simulate_policy

        return simulate_policy(scenario, controller, [scenario.seed] if seeds is None else seeds, duration, progress,
                               log_every=options.get("log_every"))
    return simulate(scenario, controller, seeds=seeds, duration=duration, progress=progress, **options)


def run_scenario(scenario, controller: str = "irpd_smc", *, seed=None, duration=None,
                 progress=None, log_every=None) -> RunResult:
    """Simulate one run (B = 1) and compute its metrics (exact whatever ``log_every``)."""
    if seed is not None:
        scenario = replace(scenario, seed=int(seed))
    traj = simulate_controller(scenario, controller, duration=duration, progress=progress, log_every=log_every)
    metrics = trajectory_metrics(traj, scenario)[0]
    steps = traj.steps if traj.diverged_step[0] < 0 else int(traj.diverged_step[0]) + 1
    info = {
        "scenario": scenario.name,
        "controller": traj.meta["controller"],
        "seed": scenario.seed,
        "duration": traj.meta["duration"],
        "dt": traj.meta["dt"],
        "steps": steps,
        "wall_time_s": traj.wall_time_s,
        "steps_per_s": steps / traj.wall_time_s if traj.wall_time_s > 0 else None,
        "version": __version__,
    }
    if traj.meta.get("faults"):
        info["faults"] = [label for _, label in traj.meta["faults"]]
    if traj.diverged_step[0] >= 0:
        info["diverged_at_step"] = int(traj.diverged_step[0])
        info["diverged_at_time"] = float(traj.diverged_step[0] * traj.meta["dt"])
        info["diverged_reason"] = traj.diverged_reason[0]
    assert set(METRIC_KEYS) <= set(metrics)
    return RunResult(scenario, traj, {**metrics, **info})


def load_saved_run(run_dir, scenario=None):
    """``(label, scenario, arrays)`` of a directory written by ``nsb-mujoco run --out DIR``.

    The scenario is the one named in metrics.json unless given; the task constants
    saved with the trajectory (R, d, l) replace the scenario's, and its ring_order is
    drawn (nsb_mujoco.render draws the run), so the picture shows what ran: the
    reader of what :meth:`RunResult.save` writes.
    """
    from .scenario import load_scenario

    run_dir = Path(run_dir)
    metrics_path, traj_path = run_dir / "metrics.json", run_dir / "trajectory.npz"
    for path in (metrics_path, traj_path):
        if not path.is_file():
            raise ScenarioError(f"--from {run_dir}: no {path.name} (expected a directory written by "
                                "`nsb-mujoco run --out DIR`)")
    try:
        metrics = json.loads(metrics_path.read_text())
        name, controller = metrics["scenario"], metrics["controller"]
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise ScenarioError(f"{metrics_path}: not a run's metrics.json naming scenario and controller ({err})") \
            from None
    if scenario is None:
        try:
            scenario = load_scenario(str(name))
        except ScenarioError:
            raise ScenarioError(f"{metrics_path}: scenario {name!r} is not a shipped scenario; pass its file: "
                                f"nsb-mujoco render FILE.yaml --from {run_dir}") from None
    try:
        with np.load(traj_path) as z:
            arrays = {key: z[key] for key in z.files}
    except (OSError, ValueError) as err:
        raise ScenarioError(f"{traj_path}: not a readable trajectory.npz ({err})") from None
    missing = [k for k in ("t", "q", "target", "obstacles") if k not in arrays]
    if missing:
        raise ScenarioError(f"{traj_path}: missing {', '.join(missing)}")
    q = arrays["q"]
    if q.ndim != 3 or q.shape[1:] != (scenario.n, scenario.dim):
        raise ScenarioError(f"{traj_path}: q has shape {q.shape}, but scenario {scenario.name} has "
                            f"{scenario.n} robots in {scenario.dim}D")
    if arrays["obstacles"].ndim != 3 or arrays["obstacles"].shape[1] != len(scenario.obstacles):
        raise ScenarioError(f"{traj_path}: obstacles has shape {arrays['obstacles'].shape}, but scenario "
                            f"{scenario.name} has {len(scenario.obstacles)} obstacles")
    outer = scenario.outer
    updates = {key: float(arrays[key]) for key in ("R", "d", "l") if key in arrays}
    scenario = replace(scenario, outer=replace(outer, **updates))
    return str(controller), scenario, arrays
