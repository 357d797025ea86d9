"""A scenario mapping (as read from YAML) validated into a :class:`~nsb_mujoco.scenario.config.Scenario`:
:func:`validate` reads the top level, the robots, target, obstacles, the NSB layer (``outer``) and the success
tolerances here, the schedules' sections in :mod:`.schedule_sections`, and every plain key the code does not
read itself from the schema alone (``Scenario.settings``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .. import scenario_schema as schema
from ..scenario_schema import default_of, keys_of
from .checker import MAX_CONTROL_STEPS, MAX_OBSTACLES, MAX_ROBOTS, MIN_MASS, Checker, describe, join_key
from .config import ChiConfig, Obstacle, OuterConfig, Scenario, SuccessTolerances
from .formation import auto_ring_order, auto_spacing, same_start
from .schedule_sections import disturbance_section, faults_section, motion_section, randomize_section

TOP_KEYS = keys_of("")  # the schema's (scenario_schema.SCHEMA); a structure's own keys: schedule_sections


def _feedforward(ck: Checker, raw: dict) -> str:
    """false/none (the paper), true/radial (J_3⁺J_3(1 ⊗ q̇_t)) or translation (1 ⊗ q̇_t)."""
    if isinstance(raw.get("target_feedforward"), bool):
        return ck.keep("outer.target_feedforward", "radial" if raw["target_feedforward"] else "none")
    return ck.setting(raw, "outer.target_feedforward")


def _outer(ck: Checker, raw, n: int, p: int, q0: np.ndarray, target0: np.ndarray) -> OuterConfig:
    raw = ck.section(raw, "outer")
    R = ck.setting(raw, "outer.R")
    d = ck.setting(raw, "outer.d")
    l_raw = raw.get("l", default_of("outer.l"))
    if l_raw == "auto":
        l = auto_spacing(R, n, p)
        if l is None:
            ck.fail("outer.l", f"'auto' in 3D supports 4 or 6 robots, got {n}: give l explicitly")
    else:
        l = ck.number("outer.l", l_raw, positive=True)
    if l > 2.0 * R:
        ck.fail("outer.l", f"{l:g} m is longer than the circle's diameter 2R = {2.0 * R:g} m: no ring edge between "
                           "two robots at distance R from the target can reach it")
    order_raw = raw.get("ring_order", default_of("outer.ring_order"))
    if order_raw == "auto":
        order = auto_ring_order(q0, target0)
    else:
        if not isinstance(order_raw, list):
            ck.fail("outer.ring_order", f"expected 'auto' or a list of robot indices, got {describe(order_raw)}")
        order = np.array([ck.number(f"outer.ring_order[{i}]", v, integer=True) for i, v in enumerate(order_raw)])
        if sorted(order.tolist()) != list(range(n)):
            ck.fail("outer.ring_order", f"expected a permutation of 0..{n - 1}, got {order.tolist()}")
    gains = ck.section(raw.get("gains"), "outer.gains")
    chi_raw = ck.section(raw.get("chi"), "outer.chi")
    chi = ChiConfig(**{key: ck.setting(chi_raw, f"outer.chi.{key}")  # in this order: γ defaults to r
                       for key in ("mode", "value", "r", "min", "max", "rho", "gamma")})
    if chi.min > chi.max:
        ck.fail("outer.chi.min", f"must not exceed outer.chi.max ({chi.max}), got {chi.min}")
    return OuterConfig(
        R=R, d=d, l=l, ring_order=order,
        ring_jacobian=ck.setting(raw, "outer.ring_jacobian"),
        ring_gain=ck.setting(gains, "outer.gains.ring", n=n),
        radius_gain=ck.setting(gains, "outer.gains.radius", n=n),
        chi=chi,
        evaluate_on=ck.setting(raw, "outer.evaluate_on"),
        target_feedforward=_feedforward(ck, raw),
        centroid_gain=_optional_task(ck, "outer.centroid_task", raw),
        robot_distance=_optional_task(ck, "outer.robot_avoidance", raw),
        ring_auto=order_raw == "auto",
        max_reference_speed=ck.setting(raw, "outer.max_reference_speed"),
    )


def _optional_task(ck: Checker, path: str, raw: dict) -> float:
    """The number of an optional task's section (``{key: value}``, its one key in the schema; absent, null or
    false: off, 0.0)."""
    section = raw.get(path.split(".")[-1])
    if section is None or section is False:
        return 0.0
    (key,) = keys_of(path)
    return ck.setting(ck.section(section, path), f"{path}.{key}")


def validate(raw, source: str = "<scenario>") -> Scenario:
    """Validate a scenario mapping (as read from YAML) into a Scenario."""
    ck = Checker(source)
    raw = ck.section(raw, "")
    p = ck.setting(raw, "dim")
    if p not in (2, 3):
        ck.fail("dim", f"expected 2 or 3, got {p}")
    duration = ck.setting(raw, "duration")
    timestep = ck.setting(raw, "timestep")
    decimation = ck.setting(raw, "control_decimation")
    if duration < timestep * decimation:
        ck.fail("duration", f"must be at least one control period ({timestep * decimation} s), got {duration}")
    if duration / (timestep * decimation) > MAX_CONTROL_STEPS:
        ck.fail("duration", f"{duration:g} s is {duration / (timestep * decimation):.3g} control steps of "
                f"{timestep * decimation:g} s (limit {MAX_CONTROL_STEPS:.0e}): shorten it (--duration), or raise "
                "timestep or control_decimation")
    seed = ck.setting(raw, "seed")
    divergence_raw = raw.get("divergence")
    if isinstance(divergence_raw, dict) and "position" in divergence_raw:
        ck.fail("divergence.position", "replaced by divergence.distance (m from the target: the bound moves with "
                "the target instead of boxing the origin)")
    divergence = ck.section(divergence_raw, "divergence")
    divergence_distance = ck.setting(divergence, "divergence.distance")
    velocity_bound = ck.setting(divergence, "divergence.velocity")

    robots = ck.section(raw["robots"], "robots")
    q0_raw = robots["initial_positions"]
    if not isinstance(q0_raw, list):
        ck.fail("robots.initial_positions", f"expected a list of {p}-vectors, got {describe(q0_raw)}")
    if not 3 <= len(q0_raw) <= MAX_ROBOTS:
        ck.fail("robots.initial_positions", f"expected 3 to {MAX_ROBOTS} robots, got {len(q0_raw)}")
    q0 = np.stack([ck.vector(f"robots.initial_positions[{i}]", v, p) for i, v in enumerate(q0_raw)])
    n = len(q0)
    same = same_start(q0[None])
    if same is not None:
        ck.fail("robots.initial_positions", same[1])
    ctrl = robots.get("ctrlrange", default_of("robots.ctrlrange"))
    ctrlrange = ck.vector("robots.ctrlrange", ctrl, 2)
    if not ctrlrange[0] < ctrlrange[1]:
        ck.fail("robots.ctrlrange", f"expected [lower, upper] with lower < upper, got {ctrlrange.tolist()}")

    target = motion_section(ck, "target.motion", ck.section(raw["target"], "target")["motion"], p)
    start_distance = np.linalg.norm(q0 - target.position(0.0), axis=1)
    if start_distance.max() > divergence_distance:
        i = int(np.argmax(start_distance))
        ck.fail(f"robots.initial_positions[{i}]", f"starts {start_distance[i]:g} m from the target, beyond "
                f"divergence.distance ({divergence_distance:g} m): the run would diverge at its first step")

    obstacles_raw = raw.get("obstacles")
    obstacles_raw = [] if obstacles_raw is None else obstacles_raw
    if not isinstance(obstacles_raw, list):
        ck.fail("obstacles", f"expected a list, got {describe(obstacles_raw)}")
    if len(obstacles_raw) > MAX_OBSTACLES:
        ck.fail("obstacles", f"expected at most {MAX_OBSTACLES} obstacles, got {len(obstacles_raw)}")
    obstacles = []
    for k, item in enumerate(obstacles_raw):
        item = ck.section(item, "obstacles[k]", f"obstacles[{k}]")
        obstacles.append(Obstacle(motion_section(ck, f"obstacles[{k}].motion", item["motion"], p),
                                  ck.setting(item, "obstacles[k].radius", where=f"obstacles[{k}].radius")))

    outer = _outer(ck, raw["outer"], n, p, q0, target.position(0.0))
    robot_radius = ck.setting(robots, "robots.radius")
    for k, obstacle in enumerate(obstacles):
        if outer.d < obstacle.radius + robot_radius:
            ck.fail("outer.d", f"{outer.d:g} m is below obstacle {k}'s radius + robots.radius = "
                    f"{obstacle.radius + robot_radius:g} m: the safety distance (centre to centre) would let a robot's "
                    "body into the obstacle's")
    controller_raw = raw.get("controller")
    controller = ck.mapping("controller", controller_raw,
                            set(controller_raw) if isinstance(controller_raw, dict) else set())
    noise = ck.section(raw.get("noise"), "noise")
    physics = ck.section(raw.get("physics"), "physics")
    mass = ck.setting(robots, "robots.mass", n=n)
    if mass.min() < MIN_MASS:
        i = int(np.argmin(mass))
        ck.fail("robots.mass" + (f"[{i}]" if isinstance(robots.get("mass"), list) else ""),
                f"expected at least {MIN_MASS:g} kg (MuJoCo's smallest mass of a moving body), got {mass[i]:g}")

    name = raw.get("name", Path(source).stem)
    if not isinstance(name, str) or not name.strip() or any(c in name for c in "\n\r\x00\x0b\x0c\x85\u2028\u2029"):
        ck.fail("name", f"expected a one-line string, got {describe(name) if not isinstance(name, str) else repr(name)}")
    ck.keep("name", name)
    description = ck.keep("description", str(raw.get("description") or default_of("description")))
    damping = ck.setting(robots, "robots.damping", n=n)
    contacts, gravity = ck.setting(physics, "physics.contacts"), ck.setting(physics, "physics.gravity")
    success = _success(ck, raw.get("success"), outer)
    disturbance = disturbance_section(ck, raw.get("disturbance"), n, p)
    faults = faults_section(ck, raw.get("faults"), n, p, outer,
                            isinstance(raw["outer"], dict) and raw["outer"].get("l", "auto") == "auto")
    position_noise_std = ck.setting(noise, "noise.position_std")
    velocity_noise_std = ck.setting(noise, "noise.velocity_std")
    randomize = randomize_section(ck, raw.get("randomize"), n, len(obstacles), q0, target.position(0.0),
                                  divergence_distance, mass)
    settings = _other_settings(ck, raw, n)
    return Scenario(
        name=name, source=source, description=description,
        dim=p, duration=duration, timestep=timestep, control_decimation=decimation, seed=seed,
        initial_positions=q0, mass=mass, damping=damping, robot_radius=robot_radius, ctrlrange=ctrlrange,
        contacts=contacts, gravity=gravity, target=target, obstacles=tuple(obstacles), outer=outer,
        success=success, controller=dict(controller), disturbance=disturbance, faults=faults,
        position_noise_std=position_noise_std, velocity_noise_std=velocity_noise_std,
        divergence_distance=divergence_distance, velocity_bound=velocity_bound, randomize=randomize,
        raw=raw, settings=settings,
    )


def _other_settings(ck: Checker, raw: dict, n: int) -> dict:
    """Every plain key of the schema that the code above does not read (one the schema alone adds), checked and
    defaulted, by path (``Scenario.settings``), its sections checked as mappings of their keys; none inside an
    optional section (default absent: off) that is absent, null or false."""
    out = {}
    for key in schema.plain_keys():
        if key.path in ck.values:
            continue
        section, path = raw, ""
        for part in key.section.split(".") if key.section else ():
            path = join_key(path, part)
            value = section.get(part)
            try:
                optional = schema.key(path).default is None
            except KeyError:
                optional = False
            if optional and (value is None or value is False):
                break
            section = ck.section(value, path)
        else:
            out[key.path] = ck.setting(section, key.path, n=n)
    return out


def _success(ck: Checker, raw, outer: OuterConfig) -> SuccessTolerances:
    section = ck.section(raw, "success")
    relative = {"R": outer.R, "l": outer.l, "d": outer.d, "d_r": outer.robot_distance}  # what the defaults scale
    values = {key: ck.setting(section, f"success.{key}", relative=relative)
              for key in ("tracking", "radius", "spacing", "clearance_margin")}
    margin = ck.setting(section, "success.separation_margin", relative=relative)
    if "separation_margin" in section and not outer.robot_distance:
        ck.fail("success.separation_margin", "applies only with outer.robot_avoidance")
    if outer.robot_distance and margin >= outer.robot_distance:
        ck.fail("success.separation_margin", f"must be below outer.robot_avoidance.distance ({outer.robot_distance})"
                f", got {margin}")
    return SuccessTolerances(**values, minimum_separation=max(outer.robot_distance - margin, 0.0),
                             final_separation=ck.setting(section, "success.final_separation"),
                             collisions=ck.setting(section, "success.collisions"))
