"""The NSB outer layer (the paper's eqs. 2–5 and 26): task errors, Jacobian products, composition.

Row functions on one batch row: positions ``q`` (n, p), a :class:`Scene` (target, its velocity,
obstacles), the outer layer's :data:`OUTER` record, a :class:`Ring` and preallocated workspace
(:func:`workspace`); they allocate nothing. Stacked vectors are (n, p) arrays, robot-major.

Tasks, highest priority first (task k's error f̃_k = f_d − f, Jacobian J_k, q̇_k = J_k⁺ Λ_k f̃_k):

1. obstacle avoidance (:func:`obstacle_task`): f̃ = max(d − ‖q_i − q_o‖, 0), row r̂ᵀ in robot i's block,
   active only inside d, with the gain χ of eq. 26 (:func:`adaptive_chi`) or a constant;
2. even spacing on the ring (:func:`ring_task`): f̃_j = l²/2 − ‖q_{k_j} − q_{k_{j−1}}‖²/2, with the true
   gradient (δ_jᵀ in block k_j, −δ_jᵀ in block k_{j−1}) or the paper's printed block-diagonal form;
3. distance R to the target (:func:`radius_task`): f̃_i = R²/2 − ‖q_i − q_t‖²/2, J_3 = blockdiag((q_i − q_t)ᵀ).

Options beyond the paper (off unless the scenario's outer section turns them on):

- inter-robot avoidance (``robot_avoidance``, :func:`avoidance_task`), in task 1 beside the obstacles: a row
  f̃ = d_r − ‖q_i − q_j‖ for each pair closer than d_r, r̂ᵀ in block i and −r̂ᵀ in block j;
- the centroid (``centroid_task``, :func:`centroid_task`), task 4 below task 3: f̃_4 = q_t − mean_i q_i,
  J_4 = (1/n)[I … I], J_4⁺ = [I; …; I].

:func:`task_velocity` composes them (eq. 2): q̇_d = q̇_1 + N_1 [q̇_2 + N_2 (q̇_3 + N_3 q̇_4)] (q̇_4 = 0 without the
centroid task), with N_k x = x − J_k⁺(J_k x) applied without forming N_k. The ring of a :class:`Ring` may cover a
subset of the robots (the others lost: their desired velocity and task errors are zero, and no task sees them).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .jit import jit
from .linalg import solve_in_place, symmetric_pinv_solve
from .records import record_type

EPS = 1e-12
GRAM_RCOND = 1e-10  # eigenvalues of a singular ring Gram matrix below this share of the largest count as zero
OBSTACLE_RCOND = 1e-12

RING_JACOBIANS = ("gradient", "paper")  # the true gradient of f_2 | the paper's printed form
FEEDFORWARDS = ("none", "radial", "translation")  # target velocity feedforward in task 3 (radius_task)
EVALUATE_ON = ("reference", "measured")  # where the tasks are evaluated: q_d or the measured q̂
CHI_MODES = ("adaptive", "constant")  # eq. 26 | a fixed χ
# the codes compiled code compares with (a record's field holds the index of its word in the tuple)
PAPER_JACOBIAN = RING_JACOBIANS.index("paper")
RADIAL_FEEDFORWARD, TRANSLATION_FEEDFORWARD = FEEDFORWARDS.index("radial"), FEEDFORWARDS.index("translation")
ON_REFERENCE = EVALUATE_ON.index("reference")
ADAPTIVE_CHI = CHI_MODES.index("adaptive")

# the outer layer's numbers (a scenario's outer section); codes index the tuples above
OUTER = record_type({
    "R": "f8",  # distance to the target, m
    "d": "f8",  # safety distance to an obstacle (centre to centre), m
    "ring_jacobian": "i8",
    "feedforward": "i8",
    "evaluate_on": "i8",
    "chi_mode": "i8",
    "chi_value": "f8",  # χ in constant mode
    "chi_rho": "f8",  # ϱ in eq. 26
    "chi_r": "f8",  # r in eq. 26
    "chi_gamma": "f8",  # γ in eq. 26
    "chi_min": "f8",
    "chi_max": "f8",
    "centroid_gain": "f8",  # Λ_4 of the centroid task; 0: off
    "robot_distance": "f8",  # d_r of inter-robot avoidance, m; 0: off
    "max_reference_speed": "f8",  # m/s: bound of each robot's composed q̇_d (bound_reference_speed)
})


def outer_params(cfg) -> np.ndarray:
    """The OUTER record of an outer-layer configuration (a scenario's ``outer``: nsb_mujoco.scenario.OuterConfig)."""
    from .records import records

    chi = cfg.chi
    return records(OUTER, R=cfg.R, d=cfg.d, ring_jacobian=RING_JACOBIANS.index(cfg.ring_jacobian),
                   feedforward=FEEDFORWARDS.index(cfg.target_feedforward),
                   evaluate_on=EVALUATE_ON.index(cfg.evaluate_on), chi_mode=CHI_MODES.index(chi.mode),
                   chi_value=chi.value, chi_rho=chi.rho, chi_r=chi.r, chi_gamma=chi.gamma, chi_min=chi.min,
                   chi_max=chi.max, centroid_gain=cfg.centroid_gain, robot_distance=cfg.robot_distance,
                   max_reference_speed=cfg.max_reference_speed)


class Scene(NamedTuple):
    """What the outer layer sees of the world at one step, for one batch row."""

    target: np.ndarray  # (p,)
    target_velocity: np.ndarray  # (p,)
    obstacles: np.ndarray  # (m, p) centres


class Ring(NamedTuple):
    """The ring of task 2: robots in ring order, the gain Λ_2 of each ring row, the spacing l."""

    order: np.ndarray  # (nr,) int64: k_1 … k_nr (k_0 ≡ k_nr)
    gain: np.ndarray  # (nr,) diagonal of Λ_2
    spacing: float  # l, m


class TaskErrors(NamedTuple):
    """f̃ of each task at one step (zero where inactive or for a robot outside the ring)."""

    obstacle: np.ndarray  # (n, m) f̃_1
    ring: np.ndarray  # (n,) f̃_2 by ring position (rows past the ring's length zero)
    radius: np.ndarray  # (n,) f̃_3


class Workspace(NamedTuple):
    """Scratch arrays of task_velocity for n robots, p axes and m obstacles (see workspace())."""

    task3: np.ndarray  # (n, p) q̇_3
    edges: np.ndarray  # (n, p) ring edges δ_j
    gram: np.ndarray  # (n, n) J_2 J_2ᵀ
    gram_copy: np.ndarray  # (n, n)
    eig: np.ndarray  # (n, n) eigenvectors for the pseudoinverse
    rhs: np.ndarray  # (n,) right-hand side, then solution, of the ring solve
    rhs_copy: np.ndarray  # (n,)
    tmp: np.ndarray  # (n,)
    member: np.ndarray  # (n,) 1 for a robot in the ring
    rows: np.ndarray  # (k, p) unit rows r̂ of task 1's active rows (one robot's, or all with robot avoidance)
    normal: np.ndarray  # (k, k) their Gram matrix J_1 J_1ᵀ
    normal_eig: np.ndarray  # (k, k)
    obstacle_rhs: np.ndarray  # (k,)
    obstacle_tmp: np.ndarray  # (k,)
    active: np.ndarray  # (2k,) int64: the active obstacles of one robot; with robot avoidance each row's blocks


@jit(nrt=True)
def workspace(n, p, m, pairs=False):
    """The scratch arrays of task_velocity (allocated once per caller, reused every step); ``pairs``: room for
    robot avoidance's rows (k = n m + n(n − 1)/2 rows in task 1, else k = m)."""
    k = n * m + n * (n - 1) // 2 if pairs else m
    return Workspace(np.empty((n, p)), np.empty((n, p)), np.empty((n, n)), np.empty((n, n)), np.empty((n, n)),
                     np.empty(n), np.empty(n), np.empty(n), np.empty(n), np.empty((k, p)), np.empty((k, k)),
                     np.empty((k, k)), np.empty(k), np.empty(k), np.empty(max(2 * k, m), dtype=np.int64))


@jit
def adaptive_chi(error, tracking_norm, speed, outer):
    """χ = χ* + ϱ of eq. 26 for a task-1 error f̃ > 0, the robot's ‖e_i‖ and ‖q̂̇_i‖:
    χ* = (b + √(b² + 4ac)) / (2a), a = f̃², b = 2f̃(‖q̇‖ − 2r‖e‖), c = γ²‖e‖² + 2r‖e‖‖q̇‖ − ‖q̇‖²;
    χ_min where a ≈ 0 or the discriminant is negative; kept in [χ_min, χ_max]."""
    a = error * error
    b = 2.0 * error * (speed - 2.0 * outer.chi_r * tracking_norm)
    c = (outer.chi_gamma * outer.chi_gamma * tracking_norm * tracking_norm
         + 2.0 * outer.chi_r * tracking_norm * speed - speed * speed)
    disc = b * b + 4.0 * a * c
    if a > 1e-12 and disc >= 0.0:
        chi = (b + np.sqrt(disc)) / (2.0 * a) + outer.chi_rho
    else:
        chi = outer.chi_min
    return min(max(chi, outer.chi_min), outer.chi_max)


@jit
def avoidance_gain(error, tracking_norm, speed, outer):
    """χ of a task-1 row with error f̃ > 0: eq. 26 (adaptive_chi) from ‖e‖ and ‖q̂̇‖, or the constant."""
    if outer.chi_mode == ADAPTIVE_CHI:
        return adaptive_chi(error, tracking_norm, speed, outer)
    return outer.chi_value


@jit
def radius_task(q, scene, outer, gain, member, errors, out):
    """Task 3: f̃_3 into errors.radius and q̇_3 = J_3⁺ Λ_3 f̃_3 into out (n, p), J_3⁺ = (q_i − q_t)/‖q_i − q_t‖²;
    with the target feedforward ``radial`` (+ J_3⁺ J_3 (1 ⊗ q̇_t)) or ``translation`` (+ 1 ⊗ q̇_t)."""
    n, p = q.shape
    target, target_velocity = scene.target, scene.target_velocity
    for i in range(n):
        if member[i] == 0.0:
            errors.radius[i] = 0.0
            for a in range(p):
                out[i, a] = 0.0
            continue
        sq = 0.0
        for a in range(p):
            u = q[i, a] - target[a]
            sq += u * u
        errors.radius[i] = 0.5 * outer.R * outer.R - 0.5 * sq
        inv = 1.0 / max(sq, EPS)
        coef = gain[i] * errors.radius[i] * inv
        if outer.feedforward == RADIAL_FEEDFORWARD:
            proj = 0.0
            for a in range(p):
                proj += (q[i, a] - target[a]) * target_velocity[a]
            coef += proj * inv
        for a in range(p):
            out[i, a] = (q[i, a] - target[a]) * coef
            if outer.feedforward == TRANSLATION_FEEDFORWARD:
                out[i, a] += target_velocity[a]


@jit
def centroid_task(q, scene, outer, member, task3, v4):
    """Task 4 under task 3: task3 (q̇_3, n × p) += N_3 q̇_4 with q̇_4 = J_4⁺ Λ_4 f̃_4 = 1 ⊗ v4, v4 = Λ_4 (q_t − mean
    q) over the ring's robots (v4: a (p,) scratch); N_3 v = v − u_i (u_i·v)/‖u_i‖² per robot, u_i = q_i − q_t."""
    n, p = q.shape
    count = 0.0
    for i in range(n):
        count += member[i]
    if count == 0.0:
        return
    target = scene.target
    for a in range(p):
        mean = 0.0
        for i in range(n):
            mean += member[i] * q[i, a]
        v4[a] = outer.centroid_gain * (target[a] - mean / count)
    for i in range(n):
        if member[i] == 0.0:
            continue
        sq = 0.0
        dot = 0.0
        for a in range(p):
            u = q[i, a] - target[a]
            sq += u * u
            dot += u * v4[a]
        coef = dot / max(sq, EPS)
        for a in range(p):
            task3[i, a] += v4[a] - (q[i, a] - target[a]) * coef


@jit
def ring_gram_solve(edges, nr, y, work):
    """y ← (J_2 J_2ᵀ)⁺ y for the ring edges (nr, p): the cyclic tridiagonal Gram matrix (G_jj = 2‖δ_j‖²,
    G_{j,j+1} = −δ_j·δ_{j+1}) by a plain solve, unless it fails or the solution is far larger than the
    data (a near-singular matrix), then by the pseudoinverse with GRAM_RCOND."""
    p = edges.shape[1]
    G = work.gram[:nr, :nr]
    for i in range(nr):
        for k in range(nr):
            G[i, k] = 0.0
    for j in range(nr):
        nxt = (j + 1) % nr
        sq = 0.0
        dot = 0.0
        for a in range(p):
            sq += edges[j, a] * edges[j, a]
            dot += edges[j, a] * edges[nxt, a]
        G[j, j] = 2.0 * sq
        G[j, nxt] += -dot
        G[nxt, j] += -dot
    Gc, yc = work.gram_copy[:nr, :nr], work.rhs_copy[:nr]
    scale = 0.0
    ymax = 0.0
    for i in range(nr):
        yc[i] = y[i]
        ymax = max(ymax, abs(y[i]))
        for k in range(nr):
            Gc[i, k] = G[i, k]
            scale = max(scale, abs(G[i, k]))
    ok = solve_in_place(G, y)
    if ok:
        zmax = 0.0
        for i in range(nr):
            zmax = max(zmax, abs(y[i]))
        ok = zmax == zmax and zmax * scale <= 1e8 * (ymax + 1e-300)
    if not ok:
        for i in range(nr):
            y[i] = yc[i]
        symmetric_pinv_solve(Gc, y, work.eig[:nr, :nr], work.tmp[:nr], GRAM_RCOND)


@jit
def ring_task(q, outer, ring, errors, task3, out, work):
    """Task 2 on top of task 3: f̃_2 into errors.ring and out = q̇_2 + N_2 q̇_3 = q̇_3 + J_2⁺(Λ_2 f̃_2 − J_2 q̇_3),
    one solve with J_2 J_2ᵀ (the true gradient) or the printed pseudoinverse δ_j/‖δ_j‖² in block k_j."""
    n, p = q.shape
    order = ring.order
    nr = order.shape[0]
    paper = outer.ring_jacobian == PAPER_JACOBIAN
    edges, y = work.edges, work.rhs
    for j in range(nr, n):
        errors.ring[j] = 0.0
    for j in range(nr):
        prev = order[j - 1] if j > 0 else order[nr - 1]
        sq = 0.0
        jx = 0.0
        for a in range(p):
            dl = q[order[j], a] - q[prev, a]
            edges[j, a] = dl
            sq += dl * dl
            if paper:
                jx += dl * task3[order[j], a]
            else:
                jx += dl * (task3[order[j], a] - task3[prev, a])
        errors.ring[j] = 0.5 * ring.spacing * ring.spacing - 0.5 * sq
        y[j] = ring.gain[j] * errors.ring[j] - jx
    for i in range(n):
        for a in range(p):
            out[i, a] = task3[i, a]
    if paper:
        for j in range(nr):
            sq = 0.0
            for a in range(p):
                sq += edges[j, a] * edges[j, a]
            coef = y[j] / max(sq, EPS)
            for a in range(p):
                out[order[j], a] += edges[j, a] * coef
    else:
        ring_gram_solve(edges, nr, y, work)
        for j in range(nr):
            prev = order[j - 1] if j > 0 else order[nr - 1]
            for a in range(p):
                w = edges[j, a] * y[j]
                out[order[j], a] += w
                out[prev, a] -= w


@jit
def obstacle_task(q, scene, outer, tracking_norm, speed, errors, out, work):
    """Task 1 on top of the others (out holds q̇_2 + N_2 q̇_3, per robot v_i): f̃_1 into errors.obstacle and
    out_i = v_i + J⁺(χ f̃ − J v_i) for each robot inside the safety distance of some obstacle, J's rows the
    unit vectors r̂_o of its active obstacles: with one, J⁺ = r̂ (χ f̃ r̂ + (I − r̂ r̂ᵀ) v_i); with several
    J⁺ = Jᵀ(JJᵀ)⁺. χ by eq. 26 from tracking_norm ‖e_i‖ and speed ‖q̂̇_i‖ (n,), or constant."""
    n, p = q.shape
    obstacles = scene.obstacles
    m = obstacles.shape[0]
    rows, rhs, active = work.rows, work.obstacle_rhs, work.active
    for i in range(n):
        if work.member[i] == 0.0:
            for o in range(m):
                errors.obstacle[i, o] = 0.0
            continue
        count = 0
        for o in range(m):
            sq = 0.0
            for a in range(p):
                r = q[i, a] - obstacles[o, a]
                sq += r * r
            depth = outer.d - np.sqrt(sq)
            errors.obstacle[i, o] = depth if depth > 0.0 else 0.0
            if depth > 0.0:
                active[count] = o
                count += 1
        if count == 0:
            continue
        for c in range(count):
            o = active[c]
            depth = errors.obstacle[i, o]
            inv = 1.0 / max(outer.d - depth, EPS)
            chi = avoidance_gain(depth, tracking_norm[i], speed[i], outer)
            proj = 0.0
            for a in range(p):
                rows[c, a] = (q[i, a] - obstacles[o, a]) * inv
                proj += rows[c, a] * out[i, a]
            rhs[c] = chi * depth - proj
        if count > 1:
            H = work.normal[:count, :count]
            for c in range(count):
                for c2 in range(count):
                    acc = 0.0
                    for a in range(p):
                        acc += rows[c, a] * rows[c2, a]
                    H[c, c2] = acc
            symmetric_pinv_solve(H, rhs[:count], work.normal_eig[:count, :count], work.obstacle_tmp[:count],
                                 OBSTACLE_RCOND)
        for c in range(count):
            for a in range(p):
                out[i, a] += rows[c, a] * rhs[c]


@jit
def distance(x, y):
    """‖x − y‖ of two (p,) points."""
    sq = 0.0
    for a in range(x.shape[0]):
        u = x[a] - y[a]
        sq += u * u
    return np.sqrt(sq)


@jit
def add_row(work, count, x, y, dist, i, j, target_rate, out):
    """Row ``count`` of avoidance_task's J_1: r̂ = (x − y)/dist in block i and, for a pair (j ≥ 0), −r̂ in block
    j; its right-hand side target_rate − J_1 out (J_1 out = r̂·(out_i − out_j))."""
    inv = 1.0 / max(dist, EPS)
    proj = 0.0
    for a in range(x.shape[0]):
        r = (x[a] - y[a]) * inv
        work.rows[count, a] = r
        proj += r * (out[i, a] - out[j, a]) if j >= 0 else r * out[i, a]
    work.active[2 * count], work.active[2 * count + 1] = i, j
    work.obstacle_rhs[count] = target_rate - proj


@jit
def close_pairs(q, outer, member):
    """Whether two of the ring's robots are closer than robot avoidance's d_r."""
    n = q.shape[0]
    for i in range(n):
        for j in range(i + 1, n):
            if member[i] != 0.0 and member[j] != 0.0 and distance(q[i], q[j]) < outer.robot_distance:
                return True
    return False


@jit
def avoidance_task(q, scene, outer, tracking_norm, speed, errors, out, work):
    """Task 1 with inter-robot avoidance, on top of the others (out holds q̇_2 + N_2 q̇_3): f̃_1 into
    errors.obstacle and out += J_1⁺(χ f̃_1 − J_1 out), J_1's rows every active row at once: r̂_oᵀ in block i for
    an obstacle o inside d of robot i (as obstacle_task), and for each pair of the ring's robots closer than
    d_r a row f̃ = d_r − ‖q_i − q_j‖ with r̂ᵀ in block i and −r̂ᵀ in block j, r̂ = (q_i − q_j)/‖q_i − q_j‖;
    J_1⁺ = J_1ᵀ(J_1 J_1ᵀ)⁺."""
    n, p = q.shape
    obstacles = scene.obstacles
    m = obstacles.shape[0]
    rows, rhs, blocks = work.rows, work.obstacle_rhs, work.active
    count = 0
    for i in range(n):
        for o in range(m):
            errors.obstacle[i, o] = 0.0
        if work.member[i] == 0.0:
            continue
        for o in range(m):
            dist = distance(q[i], obstacles[o])
            depth = outer.d - dist
            if depth > 0.0:
                errors.obstacle[i, o] = depth
                chi = avoidance_gain(depth, tracking_norm[i], speed[i], outer)
                add_row(work, count, q[i], obstacles[o], dist, i, -1, chi * depth, out)
                count += 1
    for i in range(n):
        for j in range(i + 1, n):
            if work.member[i] == 0.0 or work.member[j] == 0.0:
                continue
            dist = distance(q[i], q[j])
            depth = outer.robot_distance - dist
            if depth > 0.0:
                # a pair's χ: eq. 26 with the larger ‖e‖ and the larger ‖q̂̇‖ of the two robots
                chi = avoidance_gain(depth, max(tracking_norm[i], tracking_norm[j]), max(speed[i], speed[j]), outer)
                add_row(work, count, q[i], q[j], dist, i, j, chi * depth, out)
                count += 1
    if count == 0:
        return
    H = work.normal[:count, :count]
    for c in range(count):
        for c2 in range(count):
            share = 0.0  # Σ over the blocks the two rows share of the product of their signs
            for x in range(2):
                for y in range(2):
                    if blocks[2 * c + x] >= 0 and blocks[2 * c + x] == blocks[2 * c2 + y]:
                        share += (1.0 - 2.0 * x) * (1.0 - 2.0 * y)
            acc = 0.0
            if share != 0.0:
                for a in range(p):
                    acc += rows[c, a] * rows[c2, a]
            H[c, c2] = share * acc
    symmetric_pinv_solve(H, rhs[:count], work.normal_eig[:count, :count], work.obstacle_tmp[:count], OBSTACLE_RCOND)
    for c in range(count):
        i, j = blocks[2 * c], blocks[2 * c + 1]
        for a in range(p):
            w = rows[c, a] * rhs[c]
            out[i, a] += w
            if j >= 0:
                out[j, a] -= w


@jit
def task_velocity(q, scene, outer, ring, radius_gain, tracking_norm, speed, errors, out, work):
    """q̇_d = q̇_1 + N_1 [q̇_2 + N_2 (q̇_3 + N_3 q̇_4)] (eq. 2; q̇_4 = 0 without the centroid task) at positions q
    (n, p) into out (n, p), the task errors into errors. tracking_norm and speed (n,) feed the adaptive
    obstacle gain (eq. 26). Task 1 is solved per robot (obstacle_task) unless robot avoidance has a pair
    inside d_r (avoidance_task: all rows at once). The optional tasks are on where the outer record's
    centroid gain and d_r are positive."""
    n = q.shape[0]
    member = work.member
    for i in range(n):
        member[i] = 0.0
    for j in range(ring.order.shape[0]):
        member[ring.order[j]] = 1.0
    radius_task(q, scene, outer, radius_gain, member, errors, work.task3)
    if outer.centroid_gain > 0.0:
        centroid_task(q, scene, outer, member, work.task3, work.edges[0])  # edges: free until ring_task
    ring_task(q, outer, ring, errors, work.task3, out, work)
    if outer.robot_distance > 0.0 and close_pairs(q, outer, member):
        avoidance_task(q, scene, outer, tracking_norm, speed, errors, out, work)
        return
    obstacle_task(q, scene, outer, tracking_norm, speed, errors, out, work)


@jit
def bound_reference_speed(v, cap, capped):
    """Scale each robot's composed q̇_d (v (n, p), in place) down to speed ``cap`` where it is faster: a task is
    singular there (a robot on the target, two robots at one point, a ring edge of zero length) and its
    pseudoinverse would command a spike. capped (n,) ← the speed before scaling where it was scaled, else 0;
    returns how many were."""
    n, p = v.shape
    count = 0
    for i in range(n):
        s2 = 0.0
        for a in range(p):
            s2 += v[i, a] * v[i, a]
        capped[i] = 0.0
        if s2 > cap * cap and np.isfinite(s2):  # a non-finite q̇_d is left to the divergence check
            scale = cap / np.sqrt(s2)
            for a in range(p):
                v[i, a] *= scale
            capped[i] = np.sqrt(s2)
            count += 1
    return count
