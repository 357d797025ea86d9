"""What the bench keeps of a run for its figures and video, computed where the run ran (a worker).

The figures never draw every logged sample (80,000–200,000 per line): each time series is reduced to
a min/max *envelope*, two points per pixel column, from the whole log, so that no logged spike is
lost (the log holds every control step unless it would pass 64 MB: a 200 s Case 2 run logs every
5th; its metrics, such as ``torque_peak``, which titles quote, are exact either way). The video needs positions only, at a stride. ``--save-trajectories`` keeps the full
log as well. Keys of the saved ``trajectories/<unit>.npz``:

* ``t``, ``q``, ``target``, ``obstacles``: the run at a stride (≤ VIDEO_SAMPLES steps), for the
  trajectory panel and the video (the full log with ``--save-trajectories``, with every logged array);
* ``env_t`` (2C,) and ``env_<name>``: envelopes over C columns of the errors per robot
  (``tracking``, ``velocity``, ``radius``, ``spacing`` (2C, n)), their worst robot (``worst_…``),
  ``clearance``, the commanded forces ``tau`` (2C, n, p) and ``peak_tau`` (max |τ|);
* ``head_t``, ``head_tau``: the commanded forces' envelope over the first HEAD_SECONDS;
* the task's constants (``R``, ``l``, ``d``, ``ring_order``, ``ctrlrange``, ``dim``), the faults, and
  the run's ``torque_peak`` (N, over every step).
"""

from __future__ import annotations

import math

import numpy as np

from ..sim import PER_RUN_KEYS
from .series import series

COLUMNS = 1000  # envelope columns: about the width of a panel in pixels
VIDEO_SAMPLES = 4000
HEAD_SECONDS = 3.0


def envelope(t: np.ndarray, values: np.ndarray, columns: int = COLUMNS) -> tuple[np.ndarray, np.ndarray]:
    """(t_env (2C,), values_env (2C, ...)): per column of consecutive samples, its first and last time
    carrying the column's smaller and larger value, in the order they occur (per entry of the trailing
    axes); NaN where a column holds only NaN. A series of at most 2·columns samples is returned as it is."""
    T = len(t)
    if T <= 2 * columns:
        return t, values
    width = -(-T // columns)  # samples per column
    C = -(-T // width)  # columns actually filled
    flat = values.reshape(T, -1)
    blocks = np.concatenate([flat, np.full((C * width - T, flat.shape[1]), np.nan)]).reshape(C, width, -1)
    missing = np.isnan(blocks)
    lo = np.where(missing, np.inf, blocks).argmin(axis=1)[:, None]  # (C, 1, k)
    hi = np.where(missing, -np.inf, blocks).argmax(axis=1)[:, None]
    low, high = np.take_along_axis(blocks, lo, 1)[:, 0], np.take_along_axis(blocks, hi, 1)[:, 0]
    rising = (lo <= hi)[:, 0]
    pairs = np.stack([np.where(rising, low, high), np.where(rising, high, low)], axis=1)  # (C, 2, k)
    pairs[missing.all(axis=1)[:, None].repeat(2, axis=1)] = np.nan
    starts = np.arange(C) * width
    times = np.stack([t[starts], t[np.minimum(starts + width, T) - 1]], axis=1).reshape(-1)
    return times, pairs.reshape((2 * C,) + values.shape[1:])


def figure_data(traj, scenario, b: int = 0, full: bool = False) -> dict:
    """Batch row b's run (a unit's first seed) as the figures and the video need it (module docstring)."""
    row = traj.row(b)
    constants = dict(R=scenario.outer.R, l=scenario.outer.l, d=scenario.outer.d, ctrlrange=scenario.ctrlrange,
                     dim=scenario.dim)
    constants.update(traj.ring_arrays(b))
    t = row["t"]
    if traj.metrics:
        constants["torque_peak"] = traj.metrics[b]["torque_peak"]
        constants.update(_collision(traj.metrics[b], t, row["q"]))
    errors = series({**row, **constants})
    tau = row["tau_cmd"]
    curves = {key: errors[key] for key in ("tracking", "velocity", "radius", "spacing")}
    with np.errstate(all="ignore"):
        worst = {f"worst_{key}": _nanmax(value, axis=1) for key, value in curves.items()}
    curves.update(worst, clearance=errors["clearance"], tau=tau, peak_tau=np.abs(tau).max(axis=(1, 2)))
    out = dict(constants)
    for key, value in curves.items():
        out["env_t"], out[f"env_{key}"] = envelope(t, value)
    head = t <= t[0] + HEAD_SECONDS
    out["head_t"], out["head_tau"] = envelope(t[head], tau[head])
    if full:
        out.update({k: v for k, v in row.items() if k in ("t", "target", "obstacles", *PER_RUN_KEYS)})
    else:
        every = max(1, math.ceil(len(t) / VIDEO_SAMPLES))
        out.update({k: row[k][::every] for k in ("t", "q", "target", "obstacles")})
    return out


def _collision(metrics: dict, t: np.ndarray, q: np.ndarray) -> dict:
    """Where a run's first collision of two robots was, for the trajectory figure's marker: ``collision_t`` (s),
    ``collision_pair`` (2,) and ``collision_q`` (2, p) the pair's logged positions nearest that time; nothing
    without a collision."""
    when, pair = metrics.get("collision_time"), metrics.get("collision_pair")
    if when is None or not pair:
        return {}
    robots = np.array([int(i) for i in pair.split("-")])
    at = int(np.argmin(np.abs(t - when)))  # the logged sample nearest the collision
    return {"collision_t": float(when), "collision_pair": robots, "collision_q": q[at, robots]}


def _nanmax(values: np.ndarray, axis: int) -> np.ndarray:
    """max over axis ignoring NaN (NaN where all are), without numpy's all-NaN warning."""
    filled = np.where(np.isnan(values), -np.inf, values).max(axis=axis)
    return np.where(np.isneginf(filled), np.nan, filled)
