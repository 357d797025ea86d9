"""Case 1's steady error after the constant 2 N push, with the switching function tanh (default) and sign.

Run:  python benchmarks/switch_steady_error.py [--scenario paper_case1_2d] [--controllers pd_smc apd_smc asmc irpd_smc rpd_smc]

Prints each controller's ``tracking_final`` (max over robots of the mean ‖e_i‖ over the final window) and
``control_variation`` (mean |Δτ| per step), ``torque_peak`` and ``saturation_fraction`` with ``switch: tanh`` and ``switch: sign``, and the tanh boundary
layer of PD-SMC: at rest (ė = 0, s = r e) the command k_p e + k tanh(r e) balances the 2 N on each axis, so
e solves 5e + 10 tanh(4e) = 2 per axis and ‖e‖ = √2 e over Case 1's two axes. A script, not a test.
"""

from __future__ import annotations

import argparse
import math


def boundary_layer(k_p: float = 5.0, k: float = 10.0, r: float = 4.0, push: float = 2.0, axes: int = 2) -> float:
    """‖e‖ at which k_p e + k tanh(r e) = push on every axis (bisection)."""
    lo, hi = 0.0, push / k_p
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if k_p * mid + k * math.tanh(r * mid) < push else (lo, mid)
    return math.sqrt(axes) * lo


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper_case1_2d")
    ap.add_argument("--controllers", nargs="+", default=["pd_smc", "apd_smc", "asmc", "irpd_smc", "rpd_smc"])
    args = ap.parse_args()
    from nsb_mujoco import load_scenario
    from nsb_mujoco.sim import simulate

    sc = load_scenario(args.scenario)
    print(f"PD-SMC's tanh boundary layer: 5e + 10 tanh(4e) = 2 per axis -> |e| = {boundary_layer():.4f} m")
    for controller in args.controllers:
        for switch in ("tanh", "sign"):
            m = simulate(sc, controller, controller_options={"switch": switch}, log_every=1000).metrics[0]
            print(f"{controller:9s} switch={switch:4s} tracking_final={m['tracking_final']:.4g} m "
                  f"control_variation={m['control_variation']:.4g} N torque_peak={m['torque_peak']:.4g} N "
                  f"saturation_fraction={m['saturation_fraction']:.3g} success={m['success']}", flush=True)


if __name__ == "__main__":
    main()
