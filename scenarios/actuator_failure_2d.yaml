# Case 1 with a robot whose actuators fail: it leaves the task (disabled); the others must hold theirs.
name: actuator_failure_2d
description: "Case 1 with robot 2's actuators dead from t = 20 s"
dim: 2
duration: 80.0
timestep: 0.001
robots:
  initial_positions: [[5, 10], [-5, 5], [-5, -5], [5, -10], [5, 0]]
  mass: 1.0
  ctrlrange: [-100, 100]
target:
  motion: {start: [3, 0], velocity: [0.1, 0]}
outer:
  R: 5.0
  d: 2.0
  l: auto
  gains: {ring: 2.0, radius: 2.0}
  chi: {mode: adaptive, rho: 0.1}
disturbance:
  - {kind: sine, amplitude: [0.5, 0.5], omega: [0.5, 0.7], until: 40}
  - {kind: constant, value: [2, 2], start: 40}
faults:
  - {kind: actuator_failure, robots: [2], start: 20, scale: 0}
