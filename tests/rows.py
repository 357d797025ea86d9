"""Batched calls of the package's row functions for the tests: a loop over batch rows in Python around
the production code (nothing here computes a law)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from nsb_mujoco.core.outer import (OUTER, Ring, Scene, TaskErrors, adaptive_chi as chi_row, outer_params,
                                    task_velocity, workspace)
from nsb_mujoco.core.records import records
from nsb_mujoco.sim import stages
from nsb_mujoco.sim.state import FAULT, LOOP, NOISE, RING, TARGET, Setup, Window, allocate_state


class Reference(NamedTuple):
    q_d: np.ndarray
    qdot_d: np.ndarray
    qddot_d: np.ndarray
    errors: TaskErrors


def adaptive_chi(err1, e_norm, qdot_norm, chi):
    """core.outer.adaptive_chi elementwise over broadcast arrays, χ's numbers from a ChiConfig."""
    outer = records(OUTER, chi_rho=chi.rho, chi_r=chi.r, chi_gamma=chi.gamma, chi_min=chi.min, chi_max=chi.max)[0]
    err1, e_norm, qdot_norm = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (err1, e_norm, qdot_norm)))
    out = np.empty(err1.shape)
    for index in np.ndindex(err1.shape):
        out[index] = chi_row(err1[index], e_norm[index], qdot_norm[index], outer)
    return out


def _rows(x, B, shape):
    return np.ascontiguousarray(np.broadcast_to(np.asarray(x, dtype=float), (B,) + shape))


def nsb_velocity(q, q_target, qdot_target, q_obs, cfg, e_norm, qdot_norm):
    """core.outer.task_velocity for every batch row: (q̇_d (B, n, p), TaskErrors of (B, ...) arrays)."""
    q = np.ascontiguousarray(q, dtype=float)
    B, n, p = q.shape
    obstacles = np.zeros((B, 0, p)) if q_obs is None else _rows(q_obs, B, np.shape(q_obs)[-2:])
    m = obstacles.shape[1]
    target, velocity = _rows(q_target, B, (p,)), _rows(qdot_target, B, (p,))
    e_norm, qdot_norm = _rows(e_norm, B, (n,)), _rows(qdot_norm, B, (n,))
    outer = outer_params(cfg)[0]
    ring = Ring(np.asarray(cfg.ring_order, dtype=np.int64), np.asarray(cfg.ring_gain, dtype=float), float(cfg.l))
    radius_gain = np.asarray(cfg.radius_gain, dtype=float)
    out = np.empty((B, n, p))
    errors = TaskErrors(np.empty((B, n, m)), np.empty((B, n)), np.empty((B, n)))
    work = workspace(n, p, m, cfg.robot_distance > 0.0)
    for b in range(B):
        task_velocity(q[b], Scene(target[b], velocity[b], obstacles[b]), outer, ring, radius_gain, e_norm[b],
                      qdot_norm[b], TaskErrors(errors.obstacle[b], errors.ring[b], errors.radius[b]), out[b], work)
    return out, errors


class ReferenceStages:
    """The loop's stages 2 and 3 (sim.stages.outer_layer, advance_reference) on given measurements: the
    integrated reference, as the closed loop computes it, for a configuration and control period h."""

    def __init__(self, cfg, h: float):
        self.cfg, self.h = cfg, float(h)
        ring = cfg.ring_order
        n = len(cfg.radius_gain)
        rings = records(RING, 1)
        rings[0] = (len(ring), cfg.l)
        self._order, self._gain = np.full((1, n), -1, dtype=np.int64), np.zeros((1, n))
        self._order[0, :len(ring)], self._gain[0, :len(ring)] = ring, cfg.ring_gain
        self._rings = rings
        self.setup = self.state = None

    def reset(self, q0) -> None:
        q0 = np.asarray(q0, dtype=float)
        B, n, p = q0.shape
        cfg = self.cfg  # every row on the configuration's ring (B, K = 1, n)
        self.setup = Setup(records(LOOP, h=self.h), outer_params(cfg), np.asarray(cfg.radius_gain, dtype=float),
                           np.repeat(self._order[None], B, axis=0), np.repeat(self._gain[None], B, axis=0),
                           self._rings, records(FAULT, 0), np.zeros((0, n)))
        self.state = allocate_state(B, n, p, 0)
        self.state.rows["alive"] = 1
        self.state.axes["q_meas"] = q0

    def step(self, q_meas, qdot_meas, q_target, qdot_target, q_obs):
        """(q_d, q̇_d, q̈_d, TaskErrors) of this step; the reference moves on."""
        axes = self.state.axes
        B, n, p = axes.shape
        obstacles = np.zeros((B, 0, p)) if q_obs is None else _rows(q_obs, B, np.shape(q_obs)[-2:])
        m = obstacles.shape[1]
        if self.state.obstacle_errors.shape[2] != m:
            self.state = self.state._replace(obstacle_errors=np.zeros((B, n, m)))
        axes["q_meas"], axes["qdot_meas"] = q_meas, qdot_meas
        target = records(TARGET, (1, B, p))
        target["position"], target["velocity"] = _rows(q_target, B, (p,)), _rows(qdot_target, B, (p,))
        window = Window(target, obstacles[None].copy(), np.zeros((1, 1, B, 1, 3)), np.zeros((1, 1, B, n, p)),
                        records(NOISE, (1, B, n, p)))
        work = workspace(n, p, m, self.cfg.robot_distance > 0.0)
        for b in range(B):
            stages.outer_layer(b, 0, self.setup, self.state, window, work)
            stages.advance_reference(b, self.setup, self.state)
        self.state.rows["clock"] += 1
        robots = self.state.robots
        errors = TaskErrors(self.state.obstacle_errors.copy(), robots["ring_task"].copy(), robots["radius_task"].copy())
        return Reference(axes["q_d"].copy(), axes["qdot_d"].copy(), axes["qddot_d"].copy(), errors)

    @property
    def q_d(self):
        """The reference position of the next step."""
        return self.state.axes["q_d_next"].copy()
