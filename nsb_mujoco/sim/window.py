"""The time-dependent inputs of the next W control steps of every batch row, as a state.Window.

:class:`Inputs` evaluates the scenario's schedules (target and obstacle motion, disturbance) at each
row's own times and reads the rows' random streams (measurement noise, gaussian disturbances)
ahead with ``peek``; ``take(steps)`` then takes the draws of the steps that ran. Every array has the
batch axis, also when the rows share one clock.
"""

from __future__ import annotations

import numpy as np

from ..core.records import records
from ..schedules.disturbance import Disturbance, MeasurementNoise
from .state import NOISE, TARGET, Window


class Inputs:
    """The scenario's inputs for B rows with their seeds; ``window(clocks, W)`` gives a Window."""

    def __init__(self, scenario, model, batch: int, seeds, draws=None):
        """``draws``: the rows' randomize draws (schedules.randomize.Draws): each row's disturbance multiplier
        and obstacle shifts."""
        self.scenario, self.B = scenario, batch
        self.disturbance_scale = None if draws is None else draws.disturbance_scale
        # the draws' arrays, which a reset with new seeds overwrites in place
        self.obstacle_shift = (None if draws is None or scenario.randomize.obstacle is None
                               else draws.obstacle_shift)
        self.n, self.p = scenario.n, scenario.dim
        self.m = len(scenario.obstacles)
        self.h, self.dt, self.dec = scenario.control_dt, scenario.timestep, scenario.control_decimation
        self.target_mocap = model.target_mocap
        self.moving = [(k, idx) for k, idx in enumerate(model.obstacle_mocap) if idx >= 0]
        self.mocap_base = np.asarray(model.model.key_mpos[0], dtype=float).reshape(-1, 3)
        self.static_obstacles = (None if self.moving or any(o.motion.moving for o in scenario.obstacles)
                                 else scenario.obstacle_positions(0.0))
        self.disturbance = Disturbance(scenario.disturbance, batch, self.n, self.p, seeds)
        self.noise = MeasurementNoise(scenario.position_noise_std, scenario.velocity_noise_std, batch, self.n, self.p,
                                      seeds)

    def reset(self, rows=None, *, seeds) -> None:
        """The random streams of batch rows ``rows`` (None: all) start again from ``seeds`` (one per row reset)."""
        self.noise.reset(rows, seeds=seeds)
        self.disturbance.reset(rows, seeds=seeds)

    def take(self, steps: int) -> None:
        """The random draws of ``steps`` control steps of every row are used."""
        self.noise.advance(steps)
        self.disturbance.advance(steps * self.dec)

    def scene(self, times: np.ndarray):
        """Target positions and velocities (*times.shape, p), obstacle centres (*times.shape, m, p) at times."""
        sc = self.scenario
        if self.static_obstacles is not None:
            obstacles = np.broadcast_to(self.static_obstacles, times.shape + self.static_obstacles.shape)
        else:
            obstacles = sc.obstacle_positions(times)
        return sc.target.position(times), sc.target.velocity_at(times), obstacles

    def window(self, clocks: np.ndarray, steps: int) -> Window:
        """The inputs of the next ``steps`` control steps of each row, whose clocks (B,) count its steps so far."""
        B, n, p, dec = self.B, self.n, self.p, self.dec
        clocks = np.asarray(clocks)
        # (W, B), or (W, 1) while the rows share one clock: each input evaluated once, then given to every row
        times = ((clocks[:1] if (clocks == clocks[0]).all() else clocks)[None, :] + np.arange(steps)[:, None]) * self.h
        position, velocity, obstacles = self.scene(times)
        target = records(TARGET, (steps, B, p))
        target["position"], target["velocity"] = position, velocity
        obstacles = np.broadcast_to(obstacles, (steps, B) + obstacles.shape[2:])
        if self.obstacle_shift is not None:
            obstacles = obstacles + self.obstacle_shift
        # each physics step's time (W, dec, B or 1): the mocap bodies (target, moving obstacles) at every one
        substeps = times[:, None, :] + np.arange(dec)[None, :, None] * self.dt
        mocap = np.empty((steps, dec, B) + self.mocap_base.shape)
        mocap[...] = self.mocap_base
        mocap[:, :, :, self.target_mocap, :p] = position[:, None] if dec == 1 else self.scenario.target.position(substeps)
        if self.moving:
            at = obstacles[:, None] if dec == 1 else self.scenario.obstacle_positions(substeps)
            if dec > 1 and self.obstacle_shift is not None:
                at = at + self.obstacle_shift
            for k, idx in self.moving:
                mocap[:, :, :, idx, :p] = at[..., k, :]
        physics_times = substeps.reshape(steps * dec, -1)
        disturbance = self.disturbance.forces(physics_times, peek=True).reshape(steps, dec, B, n, p)
        if self.disturbance_scale is not None:
            disturbance = disturbance * self.disturbance_scale[:, None, None]
        noise = records(NOISE, (steps, B, n, p))
        position_draws, velocity_draws = self.noise.draws(steps, peek=True)
        if position_draws is not None:
            noise["position"] = position_draws
        if velocity_draws is not None:
            noise["velocity"] = velocity_draws
        return Window(target, np.ascontiguousarray(obstacles, dtype=float), mocap, disturbance, noise)
