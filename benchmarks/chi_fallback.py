"""How often eq. 26's adaptive obstacle gain falls back to χ_min, measured from a run's log.

Run:  python benchmarks/chi_fallback.py [--scenario obstacle_path_3d] [--controllers irpd_smc ...]
                                        [--seeds 0 1 2 3 4] [--check 200]

For each run (log_every = 1: every control step) it rebuilds, at every control step k and for every robot i
whose reference q_d,i(k) lies inside the safety distance d of an obstacle (task 1 active: the tasks are
evaluated on the reference by default), the inputs of eq. 26 exactly as the loop forms them
(nsb_mujoco/sim/stages.py, outer_layer): f̃ = d − ‖q_d,i − q_o‖, ‖e_i‖ = ‖q_d,i(k) − q̂_i(k)‖ with the
*measured* (noisy) position, ‖q̂̇_i(k)‖ the measured speed; then a = f̃², b = 2f̃(‖q̂̇‖ − 2r‖e‖),
c = γ²‖e‖² + 2r‖e‖‖q̂̇‖ − ‖q̂̇‖², and classifies the step:

- fallback, a ≈ 0: a ≤ 1e-12 m² (f̃ below 1e-6 m), so χ = χ_min without ϱ;
- fallback, negative discriminant: b² + 4ac < 0, so χ = χ_min without ϱ;
- clipped low: χ* + ϱ < χ_min, so χ = χ_min all the same;
- clipped high: χ* + ϱ > χ_max;
- interior: χ = χ* + ϱ.

It prints the shares over the active control steps (some robot inside d) and over the active robot-steps,
and the largest reference speed ‖q̇_d‖ of the run. ``--check K`` recomputes q̇_d at K active steps with the
dense-numpy oracle of the NSB layer (tests/oracle/nsb.py) from the same inputs and compares it with the
logged q̇_d: the inputs above are then the ones the loop used. A script, not a test.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent


def eq26_classes(depth, e_norm, speed, chi):
    """The class of each eq. 26 evaluation (0 a ≈ 0, 1 negative discriminant, 2 clipped low, 3 clipped high,
    4 interior) and χ, from the oracle's eq. 26 (tests/oracle/nsb.py)."""
    sys.path.insert(0, str(HERE.parent / "tests"))
    from oracle.nsb import adaptive_chi, eq26

    a, disc, raw = eq26(depth, e_norm, speed, chi)
    cls = np.where(a <= 1e-12, 0, np.where(disc < 0.0, 1, np.where(raw < chi.min, 2, np.where(raw > chi.max, 3, 4))))
    return cls, adaptive_chi(depth, e_norm, speed, chi)


def measure(sc, controller: str, seeds, check: int) -> list[dict]:
    from nsb_mujoco.sim import simulate

    traj = simulate(sc, controller, seeds=seeds, log_every=1)
    chi, d = sc.outer.chi, sc.outer.d
    obstacles = np.asarray(traj.obstacles)
    out = []
    for b, seed in enumerate(seeds):
        row = traj.row(b)
        q_d, q_meas, qdot_d = row["q_d"], row["q_meas"], row["qdot_d"]
        qdot_meas = row["qdot"]  # the velocity measurement is noise-free in these scenarios (asserted below)
        assert sc.velocity_noise_std == 0.0
        obs = obstacles[b] if obstacles.ndim == 4 else obstacles
        T = q_d.shape[0]
        obs = obs[:T]
        peak_speed = float(np.linalg.norm(qdot_d, axis=-1).max())
        rec = {"controller": controller, "seed": int(seed), "steps": T, "peak_reference_speed": peak_speed}
        dist = np.linalg.norm(q_d[:, :, None, :] - obs[:, None, :, :], axis=-1)  # (T, n, m)
        depth = np.maximum(d - dist, 0.0)
        active = depth > 0.0  # (T, n, m)
        if not active.any():
            rec.update(active_steps=0, reference_clearance_min=float(dist.min()) if dist.size else float("nan"))
            out.append(rec)
            continue
        e_norm = np.linalg.norm(q_d - q_meas, axis=-1)  # (T, n)
        speed = np.linalg.norm(qdot_meas, axis=-1)
        cls, value = eq26_classes(depth, e_norm[..., None], speed[..., None], chi)
        step_active = active.any(axis=(1, 2))
        fallback_step = (active & (cls <= 1)).any(axis=(1, 2))
        n_active = int(active.sum())
        counts = {name: int((active & (cls == k)).sum()) for k, name in
                  enumerate(("a_zero", "negative_discriminant", "clipped_low", "clipped_high", "interior"))}
        chi_min_any = int((active & (value == chi.min)).sum())
        # where the discriminant is real: ‖e‖ ≥ 2r‖q̂̇‖/(4r² + γ²)
        ratio = e_norm / np.maximum(speed, 1e-300)
        act_i = active.any(axis=2)
        rec.update(active_steps=int(step_active.sum()), active_time_s=float(step_active.sum() * sc.control_dt),
                   fallback_steps=int(fallback_step.sum()), robot_steps=n_active, **counts,
                   chi_min_robot_steps=chi_min_any,
                   depth_median=float(np.median(depth[active])), depth_max=float(depth[active].max()),
                   median_e_norm=float(np.median(e_norm[act_i])), median_speed=float(np.median(speed[act_i])),
                   median_e_over_speed=float(np.median(ratio[act_i])),
                   chi_median=float(np.median(value[active])) if n_active else float("nan"),
                   chi_max_seen=float(value[active].max()) if n_active else float("nan"),
                   min_clearance=float(np.linalg.norm(row["q"][:, :, None, :] - obs[:, None], axis=-1).min()))
        if check and step_active.any():
            rec["oracle_max_abs_diff"] = oracle_check(sc, row, obs, e_norm, speed, np.flatnonzero(step_active), check)
        out.append(rec)
    return out


def oracle_check(sc, row, obs, e_norm, speed, steps, count: int) -> float:
    """The largest |q̇_d(oracle) − q̇_d(logged)| over ``count`` of the active steps."""
    sys.path.insert(0, str(HERE.parent / "tests"))
    from oracle.nsb import nsb_velocity

    pick = steps[np.linspace(0, len(steps) - 1, min(count, len(steps))).astype(int)]
    t = row["t"]
    worst = 0.0
    for k in pick:
        qt = sc.target.position(t[k])
        vt = sc.target.velocity_at(t[k])
        v, _ = nsb_velocity(row["q_d"][k][None], qt, vt, obs[k], sc.outer, e_norm[k][None], speed[k][None])
        worst = max(worst, float(np.abs(v[0] - row["qdot_d"][k]).max()))
    return worst


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="obstacle_path_3d")
    ap.add_argument("--controllers", nargs="+", default=["irpd_smc"])
    ap.add_argument("--seeds", nargs="+", type=int, default=None)
    ap.add_argument("--check", type=int, default=200, help="active steps to recompute with the oracle (0: none)")
    args = ap.parse_args()
    from nsb_mujoco import load_scenario

    sc = load_scenario(args.scenario)
    seeds = args.seeds or [sc.seed]
    print(f"{args.scenario}: d = {sc.outer.d}, chi = {sc.outer.chi}, h = {sc.control_dt} s")
    for controller in args.controllers:
        for rec in measure(sc, controller, seeds, args.check):
            if rec["active_steps"]:
                rec["fallback_share_of_steps"] = rec["fallback_steps"] / rec["active_steps"]
                rec["fallback_share_of_robot_steps"] = (rec["a_zero"] + rec["negative_discriminant"]) / rec["robot_steps"]
                rec["chi_min_share_of_robot_steps"] = rec["chi_min_robot_steps"] / rec["robot_steps"]
            print(" ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in rec.items()),
                  flush=True)


if __name__ == "__main__":
    main()
