"""The benchmark's metrics: per-step errors, their sums, and the values of a run.

One batch row at a time, every control step: :func:`step_errors` gives the errors of the true state
against the task (also the env's ``info`` and reward terms), :func:`accumulate` folds the step into
the row's sums (:data:`SUMS`, per robot :data:`ROBOT_SUMS`, the last command), so that the log may
be decimated; :func:`metric_values` turns the sums of a batch into each row's metrics.
:func:`log_metrics` runs the same functions over a logged run.

"Final window": the last 10 s, or the last 20 % of a run shorter than 50 s. Norms are Euclidean per
robot; "max" is over robots. A metric that does not apply (no obstacle, never settled) is ``None``.
A robot removed from the formation (a ``robot_lost`` fault) or with an actuator failed (gain 0 on an axis)
is *disabled*: while it is, it counts in no metric, nor do the ring edges that end or start at it;
``disabled_robots`` lists the robots that ever were, each with the time from which it was (``start_time``);
a run in which every robot was disabled through the final window fails, saying so.

The verdict (:data:`VERDICT_KEYS`): ``success`` is whether the task was done — the final-window means
of the tracking, radius and spacing errors within the scenario's tolerances (``success:``), and the
closest obstacle approach no nearer than ``d − clearance_margin``, with robot avoidance no two robots
nearer than ``d_r − separation_margin``, and with ``final_separation`` none nearer than that in the final
window; ``failure`` names the first
criterion missed with its value, tolerance and robot (``None`` on success). ``settling_time`` uses the
same tolerances on 1 s moving means.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .jit import jit
from .outer import distance
from .records import record_type, records

@dataclass(frozen=True)
class Metric:
    """One metric of a run, as every table, file and figure shows it: its key, unit, one-line definition
    (docs/metrics.md says it at length, in this order: a test checks), the direction in which it is better
    (``lower``, ``higher``, or ``""``: a flag), how it is read back from results.csv (``float`` or ``int``), and
    where it appears beside metrics.json and results.csv: a column of report.md's comparison tables
    (``report``), a panel of the sweep figure (``sweep``), a median column of the leaderboard (``leaderboard``).
    A new metric is an entry here and its fold (``accumulate`` and ``metric_values``)."""

    name: str
    unit: str
    doc: str
    better: str = "lower"
    kind: str = "float"
    report: bool = True
    sweep: bool = False
    leaderboard: bool = False


METRICS = (
    Metric("tracking_rms", "m", "RMS over robots and steps of the position tracking error ‖q_d,i − q_i‖"),
    Metric("tracking_final", "m", "worst robot's mean ‖q_d,i − q_i‖ over the final window", sweep=True,
           leaderboard=True),
    Metric("velocity_error_final", "m/s", "worst robot's mean ‖q̇_d,i − q̇_i‖ over the final window"),
    Metric("radius_error_final", "m", "worst robot's mean |‖q_i − q_t‖ − R| over the final window", sweep=True,
           leaderboard=True),
    Metric("spacing_error_final", "m", "worst ring edge's mean |‖q_{k_j} − q_{k_{j−1}}‖ − l| over the final window",
           sweep=True, leaderboard=True),
    Metric("torque_peak", "N", "largest commanded |τ| (may exceed the actuators' ctrlrange)", sweep=True,
           leaderboard=True),
    Metric("torque_applied_peak", "N", "largest |τ| MuJoCo applied (clipped to ctrlrange)"),
    Metric("torque_final", "N", "largest commanded |τ| in the final window"),
    Metric("saturation_fraction", "1", "share of actuator-steps whose command fell outside ctrlrange", sweep=True,
           leaderboard=True),
    Metric("control_variation", "N", "mean |Δτ| per actuator and step (chattering)", sweep=True),
    Metric("obstacle_clearance_min", "m", "closest approach of a robot's centre to an obstacle's centre",
           better="higher", leaderboard=True),
    Metric("safety_violation_time", "s", "time with some robot within d of an obstacle"),
    Metric("robot_separation_min", "m", "closest approach of two robots' centres", better="higher",
           leaderboard=True),
    Metric("robot_separation_final", "m", "closest approach of two robots' centres in the final window",
           better="higher"),
    Metric("collision_time", "s", "first time two working robots' bodies overlapped (centres closer than "
                                  "2 × robots.radius)", better="", report=False),
    Metric("obstacle_collision_time", "s", "first time a working robot's body overlapped an obstacle's (centres "
                                           "closer than the two radii)", better="", report=False),
    Metric("reference_capped_steps", "1", "control steps at which a robot's NSB reference speed was cut to "
                                          "outer.max_reference_speed (a failure of the task)", kind="int",
           report=False),
    Metric("settling_time", "s", "when the 1 s moving means of every robot's errors enter the success tolerances "
                                 "for good"),
    Metric("diverged", "", "the simulation stopped early (non-finite, beyond the divergence bounds, MuJoCo warning)",
           better="", report=False),
)
METRIC_KEYS = tuple(m.name for m in METRICS)
# the verdict, and the pair of robots of the first collision ("i-j", None if none: the words of a failure, not a number)
VERDICT_KEYS = ("success", "failure", "collision_pair")
COLLISION_RULES = ("forbid", "allow")  # success.collisions: bodies that overlap fail the task | robots are points
METRIC_UNITS = {m.name: m.unit for m in METRICS}
METRIC_GLOSSARY = {m.name: m.doc for m in METRICS}
HIGHER_IS_BETTER = frozenset(m.name for m in METRICS if m.better == "higher")  # for "best" marks, "worst" values
REPORT_METRICS = tuple(m.name for m in METRICS if m.report)
SWEEP_METRICS = tuple(m.name for m in METRICS if m.sweep)
LEADERBOARD_METRICS = tuple(m.name for m in METRICS if m.leaderboard)
INTEGER_METRICS = tuple(m.name for m in METRICS if m.kind == "int")

SETTLING_WINDOW = 1.0  # s: settling_time judges 1 s moving means of the errors

# what the sums need to know of the task and the run
METRIC_PARAMS = record_type({
    "R": "f8",  # distance to the target, m
    "d": "f8",  # safety distance, m
    "window_start": "f8",  # first time (s) in the final window
    "tracking_tolerance": "f8",  # the success tolerances (m), which settling_time applies to moving means
    "radius_tolerance": "f8",
    "spacing_tolerance": "f8",
    "minimum_clearance": "f8",  # d − the clearance margin: closer to an obstacle fails the task
    "minimum_separation": "f8",  # with robot avoidance, two robots closer than this fail the task; else 0
    "final_separation": "f8",  # two robots closer than this in the final window fail the task (0: not judged)
    "collision_distance": "f8",  # 2 × robots.radius: two robots' centres closer than this are bodies that overlap
    "forbid_collisions": "i8",  # 1: a collision (of two robots, or of a robot and an obstacle) fails the task
    "reference_speed_cap": "f8",  # outer.max_reference_speed, m/s
    "settling_steps": "i8",  # control steps in a moving mean (SETTLING_WINDOW)
})

# a row's sums over its steps (counts as floats)
SUMS = record_type({
    "steps": "f8",  # control steps folded in
    "robot_steps": "f8",  # Σ over steps of the robots that count
    "actuator_steps": "f8",
    "sum_e2": "f8",  # Σ ‖e_i‖²
    "win_steps": "f8",  # steps in the final window
    "peak": "f8",  # max |τ_cmd|
    "applied_peak": "f8",  # max |τ applied| (clipped by MuJoCo)
    "peak_final": "f8",  # max |τ_cmd| in the final window
    "saturated": "f8",  # actuator-steps with the command outside ctrlrange
    "variation": "f8",  # Σ |Δτ| over actuator-steps with a previous step
    "diff_steps": "f8",  # those actuator-steps
    "clearance": "f8",  # min ‖q_i − q_o‖
    "separation": "f8",  # min ‖q_i − q_j‖ over pairs of robots
    "separation_final": "f8",  # the same over the final window
    "separation_pair": "f8",  # its pair's robots i < j as i·n + j (−1: none)
    "violations": "f8",  # steps with some robot inside d of an obstacle
    "last_unsettled": "f8",  # last step at which a moving mean was beyond its tolerance (−1: none)
    "capped_steps": "f8",  # steps at which some counted robot's reference speed was capped
    "capped_robot": "f8",  # at the first such step, the robot whose reference was the fastest before its cap (−1)
    "capped_speed": "f8",  # that speed, m/s
    "collision_step": "f8",  # first step at which two counted robots' bodies overlapped (−1: none)
    "collision_pair": "f8",  # its pair i < j as i·n + j
    "collision_gap": "f8",  # the pair's closest approach from then on (centre distance, m)
    "contact_step": "f8",  # first step at which a counted robot's body overlapped an obstacle's (−1: none)
    "contact_pair": "f8",  # its robot and obstacle as i·m + o
    "contact_gap": "f8",  # their closest approach from then on (centre distance, m)
})

# a row's per-robot sums over the final window
ROBOT_SUMS = record_type({
    "tracking": "f8",  # Σ ‖e_i‖
    "velocity": "f8",  # Σ ‖ė_i‖
    "radius": "f8",  # Σ |‖q_i − q_t‖ − R|
    "spacing": "f8",  # Σ |‖q_{k_j} − q_{k_{j−1}}‖ − l| of the ring edge ending at robot i
    "edge_count": "f8",  # window steps in which that edge counted (both its ends working)
    "count": "f8",  # window steps in which the robot counted
    "disabled_steps": "f8",  # steps in which it did not (disabled)
    "recent_tracking": "f8",  # Σ over the last settling_steps steps (the moving means' sums)
    "recent_radius": "f8",
    "recent_spacing": "f8",
})

RECENT = 3  # errors kept per robot and step for the moving means: tracking, radius, spacing


class StepErrors(NamedTuple):
    """The errors of one step, each (n,): per robot, and per ring position for spacing."""

    tracking: np.ndarray  # ‖q_d,i − q_i‖
    velocity: np.ndarray  # ‖q̇_d,i − q̇_i‖
    radius: np.ndarray  # |‖q_i − q_t‖ − R|
    spacing: np.ndarray  # |‖q_{k_j} − q_{k_{j−1}}‖ − l| at ring position j


class Step(NamedTuple):
    """One control step of one batch row as the sums take it (true state, state at t_k before the step)."""

    k: int
    t: float
    q: np.ndarray  # (n, p)
    qdot: np.ndarray
    q_d: np.ndarray
    qdot_d: np.ndarray
    tau: np.ndarray  # commanded force
    tau_applied: np.ndarray  # the force MuJoCo applied (NaN: none)
    target: np.ndarray  # (p,)
    obstacles: np.ndarray  # (m, p)
    lost: np.ndarray  # (n,) nonzero for a robot that does not count (disabled: lost, or its actuators dead)
    lower: float  # the row's actuator range (ctrlrange, N): a command outside it saturates
    upper: float
    capped: np.ndarray  # (n,) the robot's reference speed before its cap where it was capped, else 0
    #                     (outer.bound_reference_speed)
    contact: np.ndarray  # (m,) obstacle radius + robot radius: centres closer than this are bodies that overlap


class Motion(NamedTuple):
    """A logged run's motion, time-leading (T, ...): true state, reference, target and obstacles."""

    q: np.ndarray  # (T, n, p)
    qdot: np.ndarray
    q_d: np.ndarray
    qdot_d: np.ndarray
    target: np.ndarray  # (T, p)
    obstacles: np.ndarray  # (T, m, p)


def final_window_length(duration: float) -> float:
    """The final window: the last 10 s, or the last 20 % of a run shorter than 50 s."""
    return 10.0 if duration >= 50.0 else 0.2 * duration


def settling_steps(dt: float) -> int:
    return max(1, int(round(SETTLING_WINDOW / dt)))


def metric_params(R, d, dt: float, duration: float, steps: int, tolerances, robot_radius: float,
                  reference_speed_cap: float = np.inf) -> np.ndarray:
    """The METRIC_PARAMS record of a run of ``steps`` control steps of dt (its final window ends at the
    planned last step); tolerances as the scenario's ``success`` (tracking, radius, spacing, m; collisions
    forbid | allow), robots spheres of ``robot_radius`` (m)."""
    return records(METRIC_PARAMS, R=R, d=d, window_start=(steps - 1) * dt - final_window_length(duration) + 0.5 * dt,
                   tracking_tolerance=tolerances.tracking, radius_tolerance=tolerances.radius,
                   spacing_tolerance=tolerances.spacing, minimum_clearance=d - tolerances.clearance_margin,
                   minimum_separation=tolerances.minimum_separation, final_separation=tolerances.final_separation,
                   collision_distance=2.0 * robot_radius, forbid_collisions=int(tolerances.collisions == "forbid"),
                   reference_speed_cap=reference_speed_cap, settling_steps=settling_steps(dt))


def start_sums(batch: int, n: int):
    """Zeroed sums of a batch: SUMS (B,), ROBOT_SUMS (B, n)."""
    sums = records(SUMS, batch, clearance=np.inf, separation=np.inf, separation_final=np.inf, separation_pair=-1.0,
                   last_unsettled=-1.0, capped_robot=-1.0, collision_step=-1.0, collision_pair=-1.0,
                   collision_gap=np.inf, contact_step=-1.0, contact_pair=-1.0, contact_gap=np.inf)
    return sums, records(ROBOT_SUMS, (batch, n))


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


def disabled_text(disabled) -> str:
    """``disabled_robots`` (metric_values') as words: 'robot 2 disabled from t = 0 s; robot 4 disabled from
    t = 30 s' ('' for none)."""
    return "; ".join(f"robot {d['robot']} disabled" + ("" if d.get("start_time") is None
                                                        else f" from t = {d['start_time']:g} s") for d in disabled)


def metric_values(sums, robot_sums, diverged, params, dt: float, obstacles: int, disabled_from=None) -> list[dict]:
    """Each row's metrics and verdict from its sums (SUMS (B,), ROBOT_SUMS (B, n)), ``diverged`` (B,) bool,
    the run's METRIC_PARAMS (1,), the scene's number of obstacles. The ratios and the final-window means are
    taken for all rows at once. ``disabled_from`` (n,): the time (s) from which each robot is disabled by the
    faults (NaN: never), for ``disabled_robots`` (a list of {robot, start_time}: the robots that were disabled
    at some step the row took)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        tracking_rms = np.sqrt(sums["sum_e2"] / sums["robot_steps"]).tolist()
        saturation = (sums["saturated"] / sums["actuator_steps"]).tolist()
        variation = (sums["variation"] / sums["diff_steps"]).tolist()
        # the final-window means of each robot (of each ring edge, by its end robot, for the spacing) that has one:
        # the largest per row (NaN as the largest), and its robot
        worst_means = {}
        for key in ("tracking", "velocity", "radius", "spacing"):
            count = robot_sums["edge_count" if key == "spacing" else "count"]
            counted = count > 0
            means = robot_sums[key] / np.where(counted, count, 1.0)
            at = np.argmax(np.where(counted, np.where(np.isnan(means), np.inf, means), -np.inf), axis=1)
            worst_means[key] = (np.take_along_axis(means, at[:, None], axis=1)[:, 0].tolist(), at.tolist())
    rows = [dict(zip(SUMS.names, values)) for values in sums.tolist()]
    any_counted = (robot_sums["count"] > 0).any(axis=1).tolist()
    disabled = robot_sums["disabled_steps"] > 0
    n = robot_sums.shape[1]
    starts = np.full(n, np.nan) if disabled_from is None else np.asarray(disabled_from, dtype=float).reshape(n)
    out = []
    for b, s in enumerate(rows):
        T, W = int(s["steps"]), int(s["win_steps"])
        gone = bool(diverged[b])
        if T == 0:  # stopped before its first step: nothing to measure
            out.append({**dict.fromkeys(METRIC_KEYS), "diverged": gone, **verdict(None, {}, params[0], dt, gone),
                        "collision_pair": None, "disabled_robots": []})
            continue
        off = [{"robot": int(i), "start_time": float(starts[i]) if math.isfinite(starts[i]) else None}
               for i in np.flatnonzero(disabled[b])]
        worst = ({key: (values[b], robots[b]) for key, (values, robots) in worst_means.items()}
                 if W and any_counted[b] else {})  # final-window mean: (max over robots, the robot)
        last = int(s["last_unsettled"])
        settle = 0.0 if last < 0 else (None if last == T - 1 else (last + 1) * dt)
        metrics = {
            "tracking_rms": tracking_rms[b],
            "tracking_final": worst["tracking"][0] if worst else None,
            "velocity_error_final": worst["velocity"][0] if worst else None,
            "radius_error_final": worst["radius"][0] if worst else None,
            "spacing_error_final": worst["spacing"][0] if worst else None,
            "torque_peak": s["peak"],
            "torque_applied_peak": s["applied_peak"],
            "torque_final": s["peak_final"] if W else None,
            "saturation_fraction": saturation[b],
            "control_variation": variation[b] if T > 1 else 0.0,
            "obstacle_clearance_min": s["clearance"] if obstacles else None,
            "safety_violation_time": s["violations"] * dt,
            "robot_separation_min": s["separation"] if math.isfinite(s["separation"]) else None,
            "robot_separation_final": s["separation_final"] if math.isfinite(s["separation_final"]) else None,
            "collision_time": s["collision_step"] * dt if s["collision_step"] >= 0 else None,
            "obstacle_collision_time": s["contact_step"] * dt if s["contact_step"] >= 0 else None,
            "reference_capped_steps": int(s["capped_steps"]),
            "settling_time": settle,
            "diverged": gone,
        }
        if W and not any_counted[b]:
            worst["all disabled"] = off
        if s["capped_steps"]:
            worst["reference"] = (int(s["capped_steps"]), int(s["capped_robot"]), s["capped_speed"])
        if s["separation_pair"] >= 0:
            worst["separation"] = (s["separation_final"], divmod(int(s["separation_pair"]), n))
        pair = None
        if s["collision_step"] >= 0:
            pair = divmod(int(s["collision_pair"]), n)
            worst["collision"] = (s["collision_step"], pair, s["collision_gap"])
        if s["contact_step"] >= 0:
            worst["contact"] = (s["contact_step"], divmod(int(s["contact_pair"]), obstacles), s["contact_gap"])
        out.append({**metrics, **verdict(metrics, worst, params[0], dt, gone),
                    "collision_pair": None if pair is None else f"{pair[0]}-{pair[1]}",
                    "disabled_robots": off})
    return out


def verdict(metrics, worst, params, dt: float, diverged: bool) -> dict:
    """``success`` and ``failure`` (the first criterion missed, its value, tolerance and robot; None on success)
    of a run's metrics; worst: each final-window mean's (value, robot), "reference": (steps, robot, speed): the
    robot whose reference was fastest at the first step capped and that speed before the cap, "collision": (step, (i, j), closest
    approach) of the first two robots whose bodies overlapped, "contact": (step, (robot, obstacle), closest
    approach) of the first robot whose body overlapped an obstacle's."""
    def failed(reason):
        return {"success": False, "failure": reason}

    if diverged:
        return failed("the run diverged")
    if "all disabled" in worst:
        return failed("every robot was disabled in the final window ("
                      + (disabled_text(worst["all disabled"]) or "lost or with a dead actuator") + ")")
    if "tracking" not in worst:
        return failed("no step in the final window")
    if "reference" in worst:
        steps, robot, speed = worst["reference"]
        return failed(f"robot {robot}'s reference speed {speed:.3g} m/s capped at {params['reference_speed_cap']:.3g}"
                      f" m/s (outer.max_reference_speed) on {steps} control step(s)")
    for key, name, tolerance, where in (
            ("tracking", "tracking error", params["tracking_tolerance"], "robot"),
            ("radius", "radius error", params["radius_tolerance"], "robot"),
            ("spacing", "spacing error", params["spacing_tolerance"], "ring edge ending at robot")):
        value, robot = worst[key]
        if not value <= tolerance:
            return failed(f"{name} {value:.3g} m > {tolerance:.3g} m ({where} {robot})")
    clearance = metrics["obstacle_clearance_min"]
    if clearance is not None and not clearance >= params["minimum_clearance"]:
        return failed(f"obstacle clearance {clearance:.3g} m < {params['minimum_clearance']:.3g} m "
                      "(d − clearance margin)")
    if params["forbid_collisions"]:  # the earlier of a robot's body in an obstacle's and two robots' bodies
        hits = []
        if "contact" in worst:
            step, (robot, obstacle), gap = worst["contact"]
            hits.append((step, f"robot {robot} hits obstacle {obstacle} from t = {step * dt:.1f} s: their centres "
                               f"come {gap:.3g} m apart < the sum of their radii (success.collisions: forbid)"))
        if "collision" in worst:
            step, (i, j), gap = worst["collision"]
            hits.append((step, f"robots {i} and {j} collide from t = {step * dt:.1f} s: their centres come {gap:.3g} "
                               f"m apart < {params['collision_distance']:.3g} m (success.collisions: forbid)"))
        if hits:
            return failed(min(hits)[1])
    separation = metrics["robot_separation_min"]
    if params["minimum_separation"] > 0 and separation is not None and not separation >= params["minimum_separation"]:
        return failed(f"robot separation {separation:.3g} m < {params['minimum_separation']:.3g} m "
                      "(robot avoidance distance − separation margin)")
    if params["final_separation"] > 0 and "separation" in worst:
        value, (i, j) = worst["separation"]
        if not value >= params["final_separation"]:
            return failed(f"robots {i} and {j} {value:.3g} m apart in the final window < "
                          f"{params['final_separation']:.3g} m (success.final_separation)")
    return {"success": True, "failure": None}


@jit(nrt=True)
def _fold_log(sums, robot_sums, tau_last, recent, t, tau, tau_applied, motion, lost, ctrlrange, contact, ring, params,
              errors):
    """Every logged step of a run (Motion; t (T,), tau and tau_applied (T, n, p); ctrlrange (2,); contact (m,) the
    centre distances at which a robot's and an obstacle's bodies touch) into its sums."""
    scratch, no_cap = np.empty(motion.q.shape[1]), np.zeros(motion.q.shape[1])  # a log holds no capping
    for k in range(t.shape[0]):
        accumulate(sums[0], robot_sums[0], tau_last, recent,
                   Step(k, t[k], motion.q[k], motion.qdot[k], motion.q_d[k], motion.qdot_d[k], tau[k], tau_applied[k],
                        motion.target[k], motion.obstacles[k], lost, ctrlrange[0], ctrlrange[1], no_cap, contact),
                   ring, params[0], errors, scratch)


@jit(nrt=True)
def _series(motion, ring, R, series, clearance):
    """The per-step errors of a run (Motion) into series (StepErrors of (T, n) arrays) and clearance (T,)."""
    n = motion.q.shape[1]
    lost, depth = np.zeros(n), np.empty(n)
    for k in range(motion.q.shape[0]):
        step_errors(motion.q[k], motion.qdot[k], motion.q_d[k], motion.qdot_d[k], motion.target[k], ring, R,
                    StepErrors(series.tracking[k], series.velocity[k], series.radius[k], series.spacing[k]))
        obstacles = motion.obstacles[k]
        clearance[k] = obstacle_distances(motion.q[k], obstacles, lost, 0.0, obstacles[:, 0], depth)[0]


def _motion(run: dict) -> Motion:
    """The Motion of a logged run's dict (float64, C-contiguous; obstacles (T, m, p) also where m = 0)."""
    q = np.ascontiguousarray(run["q"], dtype=float)
    T, _, p = q.shape
    return Motion(q, *(np.ascontiguousarray(run[key], dtype=float) for key in ("qdot", "q_d", "qdot_d", "target")),
                  np.ascontiguousarray(np.reshape(run["obstacles"], (T, -1, p)), dtype=float))


def error_series(run: dict, *, R, l, order) -> dict:
    """The per-step errors of a logged run (time-leading arrays q, qdot, q_d, qdot_d, target, obstacles): tracking,
    velocity, radius (T, n) per robot, spacing (T, n) by ring position (past the ring's length 0), clearance (T,)
    the closest robot-obstacle distance (inf without obstacles); the quantities the metrics sum."""
    from .outer import Ring

    motion = _motion(run)
    T, n, _ = motion.q.shape
    series = StepErrors(*(np.zeros((T, n)) for _ in StepErrors._fields))
    clearance = np.empty(T)
    ring = Ring(np.asarray(order, dtype=np.int64), np.ones(len(order)), float(l))
    _series(motion, ring, float(R), series, clearance)
    return {"tracking": series.tracking, "velocity": series.velocity, "radius": series.radius,
            "spacing": series.spacing, "clearance": clearance}


def log_metrics(run: dict, *, R, d, l, order, ctrlrange, dt: float, duration: float, diverged: bool, tolerances,
                robot_radius: float, obstacle_radii=(), t_end: float | None = None) -> dict:
    """The metrics of one run from its full log (every control step): ``run`` holds t, q, qdot, q_d,
    qdot_d, tau_cmd, tau_applied, target, obstacles (time-leading). The final window ends at ``t_end``
    (default: the last logged step; a diverged run's planned end, whose final-window metrics are then
    None). tolerances: the success tolerances (tracking, radius, spacing, clearance_margin; m; collisions);
    robots are spheres of ``robot_radius``, obstacles of ``obstacle_radii`` (m,), m."""
    from .outer import Ring

    t = np.ascontiguousarray(run["t"], dtype=float)
    motion = _motion(run)
    n, p = motion.q.shape[1:]
    end = t[-1] if t_end is None else t_end
    steps = int(round(end / dt)) + 1
    params = metric_params(R, d, dt, duration, steps, tolerances, robot_radius)
    m = motion.obstacles.shape[1]
    contact = np.asarray(obstacle_radii, dtype=float).reshape(m) + robot_radius
    sums, robot_sums = start_sums(1, n)
    tau = np.ascontiguousarray(run["tau_cmd"], dtype=float)
    tau_applied = np.ascontiguousarray(run["tau_applied"], dtype=float)
    recent = np.zeros((settling_steps(dt), n, RECENT))
    errors = StepErrors(np.empty(n), np.empty(n), np.empty(n), np.empty(n))
    ring = Ring(np.asarray(order, dtype=np.int64), np.ones(len(order)), float(l))
    _fold_log(sums, robot_sums, np.zeros((n, p)), recent, t, tau, tau_applied, motion, np.zeros(n),
              np.asarray(ctrlrange, dtype=float), contact, ring, params, errors)
    return metric_values(sums, robot_sums, [diverged], params, dt, m)[0]
