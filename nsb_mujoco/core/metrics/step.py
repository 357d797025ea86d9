"""The per-step row functions of the metrics (compiled, one batch row, allocating nothing): the errors of a step
(:func:`step_errors`, also the env's ``info`` and reward terms), the distances to obstacles and between robots,
and :func:`accumulate`, which folds a :class:`~.sums.Step` into the row's sums every control step, so that the
log may be decimated."""

from __future__ import annotations

import numpy as np

from ..jit import jit
from ..outer import distance


@jit
def step_errors(q, qdot, q_d, qdot_d, target, ring, R, out):
    """The errors of the true state q, qdot against the reference q_d, qdot_d and the task (R, ring)."""
    n, p = q.shape
    for i in range(n):
        se, sv, sr = 0.0, 0.0, 0.0
        for a in range(p):
            u = q_d[i, a] - q[i, a]
            se += u * u
            u = qdot_d[i, a] - qdot[i, a]
            sv += u * u
            u = q[i, a] - target[a]
            sr += u * u
        out.tracking[i], out.velocity[i], out.radius[i] = np.sqrt(se), np.sqrt(sv), abs(np.sqrt(sr) - R)
    order = ring.order
    nr = order.shape[0]
    for j in range(nr):
        prev = order[j - 1] if j > 0 else order[nr - 1]
        sq = 0.0
        for a in range(p):
            u = q[order[j], a] - q[prev, a]
            sq += u * u
        out.spacing[j] = abs(np.sqrt(sq) - ring.spacing)
    for j in range(nr, n):
        out.spacing[j] = 0.0


@jit
def obstacle_distances(q, obstacles, lost, d, collide_at, depth):
    """(min ‖q_i − q_o‖ over robots that count (lost[i] = 0) and obstacles, inf without; whether one is inside
    the safety distance d; the robot and obstacle i·m + o that overlap deepest, ‖q_i − q_o‖ − collide_at[o] < 0
    (collide_at (m,)), −1 if none); depth (n,) ← Σ_o max(d − ‖q_i − q_o‖, 0)."""
    n, p = q.shape
    m = obstacles.shape[0]
    closest = np.inf
    inside = False
    contact, deepest = -1, 0.0
    for i in range(n):
        depth[i] = 0.0
        if lost[i] != 0:
            continue
        for o in range(obstacles.shape[0]):
            sq = 0.0
            for a in range(p):
                u = q[i, a] - obstacles[o, a]
                sq += u * u
            dist = np.sqrt(sq)
            closest = min(closest, dist)
            inside = inside or dist < d
            if dist - collide_at[o] < deepest:
                contact, deepest = i * m + o, dist - collide_at[o]
            depth[i] += max(d - dist, 0.0)
    return closest, inside, contact


@jit
def settle_step(robot_sums, recent, k, errors, spacing_by_robot, lost, params):
    """Step k's tracking, radius and spacing errors (spacing_by_robot (n,): of the ring edge ending at each
    robot, 0 off the ring) into the moving sums of the last settling_steps steps (recent (L, n, RECENT) holds
    them); whether every counted robot's moving means (over min(k + 1, L) steps) are within the tolerances."""
    n = lost.shape[0]
    L = recent.shape[0]
    slot = k % L
    steps = min(k + 1, L)
    for i in range(n):
        recent_spacing = spacing_by_robot[i]
        r = robot_sums[i]
        if k >= L:
            r.recent_tracking -= recent[slot, i, 0]
            r.recent_radius -= recent[slot, i, 1]
            r.recent_spacing -= recent[slot, i, 2]
        recent[slot, i, 0], recent[slot, i, 1], recent[slot, i, 2] = (errors.tracking[i], errors.radius[i],
                                                                     recent_spacing)
        r.recent_tracking += errors.tracking[i]
        r.recent_radius += errors.radius[i]
        r.recent_spacing += recent_spacing
    settled = True
    for i in range(n):
        if lost[i] != 0:
            continue
        r = robot_sums[i]
        settled = (settled and r.recent_tracking / steps <= params.tracking_tolerance
                   and r.recent_radius / steps <= params.radius_tolerance
                   and r.recent_spacing / steps <= params.spacing_tolerance)
    return settled


@jit
def closest_pair(q, lost):
    """(min ‖q_i − q_j‖ over pairs of robots that count (inf with fewer than two), its pair as i·n + j, i < j
    (−1: none))."""
    n = q.shape[0]
    closest = np.inf
    pair = -1
    for i in range(n):
        if lost[i] != 0:
            continue
        for j in range(i + 1, n):
            if lost[j] != 0:
                continue
            dist = distance(q[i], q[j])
            if dist < closest:
                closest, pair = dist, i * n + j
    return closest, pair


@jit
def accumulate(sums, robot_sums, tau_last, recent, step, ring, params, errors, scratch):
    """Fold a Step into a row's sums (sums a SUMS record, robot_sums (n,) ROBOT_SUMS, tau_last (n, p) the
    previous step's command, updated; recent (L, n, RECENT) the errors of the moving means); errors
    (StepErrors) receives the step's errors; scratch (n,)."""
    q, tau, obstacles, lost = step.q, step.tau, step.obstacles, step.lost
    n, p = q.shape
    m = obstacles.shape[0]
    step_errors(q, step.qdot, step.q_d, step.qdot_d, step.target, ring, params.R, errors)
    window = step.t >= params.window_start
    counting = 0
    for i in range(n):
        if lost[i] == 0:
            counting += 1
    sums.steps += 1.0
    sums.robot_steps += counting
    sums.actuator_steps += counting * p
    for i in range(n):
        if lost[i] != 0:
            robot_sums[i].disabled_steps += 1.0
            continue
        sums.sum_e2 += errors.tracking[i] * errors.tracking[i]
        if window:
            robot_sums[i].tracking += errors.tracking[i]
            robot_sums[i].velocity += errors.velocity[i]
            robot_sums[i].radius += errors.radius[i]
            robot_sums[i].count += 1.0
    order = ring.order
    for i in range(n):
        scratch[i] = 0.0
    nr = order.shape[0]
    for j in range(nr):
        if lost[order[j]] != 0 or lost[order[j - 1 if j > 0 else nr - 1]] != 0:
            continue  # an edge at a disabled robot
        scratch[order[j]] = errors.spacing[j]
        if window:
            robot_sums[order[j]].spacing += errors.spacing[j]
            robot_sums[order[j]].edge_count += 1.0
    if not settle_step(robot_sums, recent, step.k, errors, scratch, lost, params):
        sums.last_unsettled = step.k
    peak, applied_peak, saturated, change = 0.0, 0.0, 0.0, 0.0
    for i in range(n):
        for a in range(p):
            x = tau[i, a]
            if lost[i] == 0:
                peak = max(peak, abs(x))
                applied = step.tau_applied[i, a]
                if applied == applied:
                    applied_peak = max(applied_peak, abs(applied))
                if x < step.lower or x > step.upper:
                    saturated += 1.0
                if step.k > 0:
                    change += abs(x - tau_last[i, a])
            tau_last[i, a] = x
    sums.peak = max(sums.peak, peak)
    sums.applied_peak = max(sums.applied_peak, applied_peak)
    sums.saturated += saturated
    if step.k > 0:
        sums.variation += change
        sums.diff_steps += counting * p
    if window:
        sums.win_steps += 1.0
        sums.peak_final = max(sums.peak_final, peak)
    closest, pair = closest_pair(q, lost)
    sums.separation = min(sums.separation, closest)
    if window and closest < sums.separation_final:
        sums.separation_final, sums.separation_pair = closest, pair
    if sums.collision_step < 0.0:
        if closest < params.collision_distance:
            sums.collision_step, sums.collision_pair, sums.collision_gap = step.k, pair, closest
    else:  # the first collision's pair: its closest approach from then on, while both count
        i, j = int(sums.collision_pair) // n, int(sums.collision_pair) % n
        if lost[i] == 0 and lost[j] == 0:
            sums.collision_gap = min(sums.collision_gap, distance(q[i], q[j]))
    capped, fastest, speed = False, -1, 0.0
    for i in range(n):
        if step.capped[i] != 0.0 and lost[i] == 0:
            capped = True
            if step.capped[i] > speed:
                fastest, speed = i, step.capped[i]
    if capped:
        sums.capped_steps += 1.0
        if sums.capped_robot < 0.0:  # the first step capped: where the singular task began
            sums.capped_robot, sums.capped_speed = fastest, speed
    if m:
        closest, inside, contact = obstacle_distances(q, obstacles, lost, params.d, step.contact, scratch)
        sums.clearance = min(sums.clearance, closest)
        if inside:
            sums.violations += 1.0
        if sums.contact_step < 0.0:
            if contact >= 0:
                i, o = contact // m, contact % m
                sums.contact_step, sums.contact_pair = step.k, contact
                sums.contact_gap = distance(q[i], obstacles[o])
        else:
            i, o = int(sums.contact_pair) // m, int(sums.contact_pair) % m
            if lost[i] == 0:
                sums.contact_gap = min(sums.contact_gap, distance(q[i], obstacles[o]))
