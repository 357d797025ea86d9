# Case 1 with actuators of ±5 N against a constant 4.5 N per axis from t = 20 s: a robot may
# hold its place only by spending nearly the whole actuator range. Controllers whose integral or
# adaptive terms wind up while clipped lose the formation; success and failure say which.
name: saturated_near_bound_2d
description: "Case 1 with ctrlrange ±5 N and a 4.5 N constant disturbance from t = 20 s"
dim: 2
duration: 80.0
timestep: 0.001
robots:
  initial_positions: [[5, 10], [-5, 5], [-5, -5], [5, -10], [5, 0]]
  mass: 1.0
  ctrlrange: [-5, 5]
target:
  motion: {start: [3, 0], velocity: [0.1, 0]}
outer:
  R: 5.0
  d: 2.0
  l: auto
  gains: {ring: 2.0, radius: 2.0}
  chi: {mode: adaptive, rho: 0.1}
disturbance:
  - {kind: sine, amplitude: [0.5, 0.5], omega: [0.5, 0.7], until: 20}
  - {kind: constant, value: [4.5, 4.5], start: 20}
