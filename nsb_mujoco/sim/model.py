"""The MuJoCo model of a scenario, composed with MjSpec from the MJCF fragments in assets/.

Robot i is attached with the prefix ``robot{i}_`` to a frame at the world origin,
so its slide joints' qpos is its position (an attached frame's position would be
added to qpos otherwise); the initial positions go into the keyframe ``initial``.
Joints and actuators are ordered robot-major: index ``i·p + axis``.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import mujoco
import numpy as np

# distinct, colour-blind friendly robot colours (Okabe–Ito), cycled
ROBOT_COLOURS = np.array([
    [0.00, 0.45, 0.70, 1], [0.90, 0.62, 0.00, 1], [0.00, 0.62, 0.45, 1], [0.80, 0.47, 0.65, 1],
    [0.34, 0.71, 0.91, 1], [0.84, 0.37, 0.00, 1], [0.94, 0.89, 0.26, 1], [0.40, 0.40, 0.40, 1],
])


def asset_path(name: str) -> Path:
    return Path(str(resources.files("nsb_mujoco.assets").joinpath(name)))


@dataclass(frozen=True)
class ScenarioModel:
    model: mujoco.MjModel
    n: int
    p: int
    target_mocap: int  # index into mocap_pos
    obstacle_mocap: tuple  # mocap index per obstacle, -1 for a static one
    initial_qpos: np.ndarray  # (n·p,)


def _load(name: str) -> mujoco.MjSpec:
    return mujoco.MjSpec.from_file(str(asset_path(name)))


def build_spec(scenario) -> tuple[mujoco.MjSpec, list[bool]]:
    """The MjSpec of a scenario, and which obstacles are mocap bodies."""
    p, n = scenario.dim, scenario.n
    spec = _load("scene.xml")
    spec.option.timestep = scenario.timestep
    spec.option.gravity = [0.0, 0.0, -9.81] if scenario.gravity else [0.0, 0.0, 0.0]
    if p == 2:
        spec.geom("floor").pos = [0.0, 0.0, -2.0 * scenario.robot_radius]
    robot_file = "robot_2d.xml" if p == 2 else "robot_3d.xml"
    lo, hi = scenario.ctrlrange
    for i in range(n):
        child = _load(robot_file)
        body = child.body("body")
        body.mass = float(scenario.mass[i])
        for axis in "xyz"[:p]:
            child.joint(axis).damping[0] = float(scenario.damping[i])  # linear coefficient
            child.actuator(axis).ctrlrange = [lo, hi]
        geom = child.geom("sphere")
        geom.size[0] = scenario.robot_radius
        geom.rgba = ROBOT_COLOURS[i % len(ROBOT_COLOURS)]
        if scenario.contacts:
            geom.contype, geom.conaffinity = 1, 1
        spec.attach(child, prefix=f"robot{i}_", frame=spec.worldbody.add_frame())

    spec.attach(_load("target.xml"), prefix="target_", frame=spec.worldbody.add_frame())
    moving = []
    for k, obstacle in enumerate(scenario.obstacles):
        child = _load("obstacle.xml")
        body = child.body("body")
        placed = scenario.randomize is not None and scenario.randomize.obstacle is not None
        # a moving obstacle, or one each seed places anew (randomize.obstacle), is a mocap body
        is_moving = obstacle.motion.moving or (placed and scenario.randomize.obstacle.obstacle == k)
        body.mocap = is_moving
        body.pos = _xyz(obstacle.motion.position(0.0))
        child.geom("sphere").size[0] = obstacle.radius
        if scenario.contacts:
            child.geom("sphere").contype, child.geom("sphere").conaffinity = 1, 1
        spec.attach(child, prefix=f"obstacle{k}_", frame=spec.worldbody.add_frame())
        moving.append(is_moving)

    q0 = scenario.initial_positions.reshape(-1)
    spec.add_key(name="initial", qpos=q0, mpos=_mocap_positions(scenario, moving, 0.0).reshape(-1))
    return spec, moving


def _xyz(v) -> list[float]:
    v = np.asarray(v, dtype=float)
    return [float(v[0]), float(v[1]), float(v[2]) if len(v) > 2 else 0.0]


def _mocap_positions(scenario, moving, t: float) -> np.ndarray:
    """(nmocap, 3): the target, then the moving obstacles, in attach order."""
    rows = [_xyz(scenario.target.position(t))]
    rows += [_xyz(o.motion.position(t)) for o, mv in zip(scenario.obstacles, moving) if mv]
    return np.array(rows)


def build_model(scenario) -> ScenarioModel:
    spec, moving = build_spec(scenario)
    model = spec.compile()
    n, p = scenario.n, scenario.dim
    assert model.nq == model.nv == model.nu == n * p, "robot joints must be the only joints"
    return ScenarioModel(
        model=model, n=n, p=p,
        target_mocap=int(model.body("target_body").mocapid[0]),
        obstacle_mocap=tuple(int(model.body(f"obstacle{k}_body").mocapid[0]) if mv else -1
                             for k, mv in enumerate(moving)),
        initial_qpos=scenario.initial_positions.reshape(-1).copy(),
    )
