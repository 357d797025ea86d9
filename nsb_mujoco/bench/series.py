"""The per-step errors of a logged run over the ring in effect at each time (robots lost drop out)."""

from __future__ import annotations

import numpy as np

from ..core.metrics import error_series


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
